"""The ROS brain asks the simulation which compiled period loop its model offers
(Simulation.period_loop / fused_plan), as the embedded loop does, not a model by name."""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from worminator.models.busbice import BusbiceModel
from worminator.ros.params import BRAIN_PARAMS, resolve


class SteppedBusbice(BusbiceModel):
    """busbice that offers no compiled period loop: every consumer must step() it."""

    name: ClassVar[str] = "busbice-stepped"
    period_loop: ClassVar[str | None] = None


def _scans(core, n: int = 120):
    """The brain's outcomes for ``n`` seeded scans: (tick, outcome, left, right, fired)."""
    rng = np.random.default_rng(1)
    t, out = 0.0, []
    for _ in range(n):
        t += float(rng.uniform(0.05, 0.3))
        r = np.full(360, 2.0, np.float32)
        if rng.random() < 0.5:
            r[int(rng.integers(-30, 31)) % 360] = 0.3
        a = core.on_scan(r, 0.0, math.radians(1), 0.12, 3.5, "base_scan", t)
        core.advance(t + 0.1)
        if a is not None:
            out.append((a.tick, a.outcome, a.motor_left, a.motor_right, a.fired.tobytes()))
    return out


def _counting_step(sim) -> list:
    """Count the brain's Simulation.step calls (the real step runs)."""
    calls = []
    real = sim.step

    def step(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    sim.step = step
    return calls


def test_brain_steps_a_model_without_a_period_loop():
    """A busbice subclass that declares period_loop = None is stepped by the brain
    (step() every tick), with the same ticks as the compiled busbice brain."""
    from worminator.ros.brain import BrainCore

    params = resolve(BRAIN_PARAMS, {"motor_map": "differential"})
    ref = BrainCore(params, compiled=True)
    ref.warm_up()
    assert ref.sim.period_loop(1) == "fused" and ref.sim.fused_plan() is not None
    ref_calls = _counting_step(ref.sim)
    stepped = BrainCore({**params, "model": SteppedBusbice()}, compiled=True)
    stepped.warm_up()
    assert stepped.sim.period_loop(1) is None
    calls = _counting_step(stepped.sim)
    a, b = _scans(ref), _scans(stepped)
    assert a == b and len(a) > 20
    assert not ref_calls  # the busbice brain really takes its compiled tick
    assert len(calls) == len(b)


def test_brain_runs_lif_compiled_as_stepped():
    """A non-busbice model (lif) runs in the ROS brain; compiled=True gives the ticks of
    the reference path (compiled=False)."""
    from worminator.ros.brain import BrainCore

    params = resolve(BRAIN_PARAMS, {"motor_map": "differential", "model": "lif"})
    fast, ref = BrainCore(params, compiled=True), BrainCore(params, compiled=False)
    fast.warm_up()
    ref.warm_up()
    a, b = _scans(fast), _scans(ref)
    assert a == b and len(a) > 20
    assert np.array_equal(fast.sim.state, ref.sim.state)
