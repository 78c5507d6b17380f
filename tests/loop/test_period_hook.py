"""The compiled closed loop's hook (issue 10, section 1: "Registering it by name is all that
is needed: ... the compiled closed loop ... use[s] it without a line elsewhere").

A model says which compiled period loop runs it (``NeuronModel.period_loop``: busbice
``"fused"``, every other shipped model ``"contract"`` through its ``period_call``);
``ClosedLoop.run`` asks ``Simulation.period_loop`` and names no model. A model that offers
no period kernel is stepped. The compiled run leaves ``sim.spike_count`` as step() does.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import compile_network
from worminator.loop.config import LoopConfig
from worminator.loop.runner import ClosedLoop
from worminator.models import available_models
from worminator.models.busbice import BusbiceModel
from worminator.models.lif import LIFModel, _run_lif_range
from worminator.models.lif_lanes import _run_lif_lanes_range

#: hh steps 0.025 ms (8000 steps per 0.2 s period): a shorter run
DURATION_S = {"hh": 1.0}


def _no_step(*_args, **_kwargs):
    raise AssertionError("the compiled run called step()")


def _run_both(cfg: LoopConfig, network=None) -> tuple[ClosedLoop, ClosedLoop]:
    fast, slow = ClosedLoop(cfg, network=network), ClosedLoop(cfg, network=network)
    slow.compiled_run = False
    fast.step = _no_step  # the compiled path is what is compared, not a silent fallback
    fast.traj, slow.traj = fast.run(), slow.run()
    return fast, slow


def _assert_same_counts(fast: ClosedLoop, slow: ClosedLoop) -> None:
    a, b = fast.sim.spike_count, slow.sim.spike_count
    assert (a is None) == (b is None), (a, b)
    if a is not None:
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", available_models())
def test_a_compiled_run_leaves_the_spike_counts_that_stepping_does(name):
    # step() counts the spikes of its call: after a run, the last period's
    cfg = LoopConfig(n_robots=3, duration_s=DURATION_S.get(name, 3.0), seed=3, model=name, random_initial_state=True)
    fast, slow = _run_both(cfg)
    assert fast.traj.equals(slow.traj)
    _assert_same_counts(fast, slow)
    if name == "busbice":
        assert slow.sim.spike_count is None  # its kernels count no spikes
    else:
        assert slow.sim.spike_count.shape == (3, fast.network.n_cells)


def test_spike_counts_over_two_threads_and_several_chunks(monkeypatch):
    # 130 robots: two slices; 7 periods in chunks of 3 (a chunk's last period is a call of its
    # own); the differential motor map: every brain ticks every period, the last one too
    import worminator.loop.runner as runner

    monkeypatch.setattr(runner, "CHUNK_PERIODS", 3)
    cfg = LoopConfig(n_robots=130, duration_s=1.4, seed=5, model="lif", random_initial_state=True,
                     motor_map="differential")
    fast, slow = _run_both(cfg)
    assert fast.traj.equals(slow.traj)
    _assert_same_counts(fast, slow)
    assert slow.sim.spike_count.sum() > 0


def test_each_model_names_its_period_loop():
    steps = {"busbice": "fused", "lif": "contract", "izhikevich": "contract"}
    for name, kind in steps.items():
        loop = ClosedLoop(LoopConfig(n_robots=2, duration_s=0.2, model=name))
        assert loop.sim.period_loop(loop.brain_steps_per_period) == kind, name
    loop = ClosedLoop(LoopConfig(n_robots=2, duration_s=0.2))
    assert loop.sim.period_loop(2) is None  # the fused loop ticks a brain once a period


# (under the names of the models they copy: the engine still reads a readout's semantics
# from the model's name, engine/network.py)
class _SteppedBusbice(BusbiceModel):
    """busbice that offers no compiled period loop."""

    period_loop = None


class _SteppedLIF(LIFModel):
    """lif whose period hook offers no kernel."""

    def period_call(self, *args, **kwargs):
        return None


@pytest.mark.parametrize("model, plain", [(_SteppedBusbice(), "busbice"), (_SteppedLIF(), "lif")])
def test_a_model_that_offers_no_period_kernel_is_stepped(model, plain):
    cfg = LoopConfig(n_robots=2, duration_s=1.0, seed=1, model=plain, random_initial_state=True)
    net = compile_network(load(), model, readout="published")
    declined = ClosedLoop(cfg, network=net)
    steps = []
    step = declined.step
    declined.step = lambda *a, **k: (steps.append(1), step(*a, **k))
    assert declined.sim.period_loop(declined.brain_steps_per_period) is None
    got = declined.run()
    assert len(steps) == 5  # every period through step()
    compiled = ClosedLoop(cfg)  # the same model by name: compiled, the same rollout
    compiled.step = _no_step
    want = compiled.run()
    for col in ("x_m", "y_m", "heading_rad", "v_mps", "touch", "ticked", "action", "motor_left", "motor_right"):
        np.testing.assert_array_equal(getattr(got, col), getattr(want, col), err_msg=col)
    np.testing.assert_array_equal(declined.sim.state, compiled.sim.state)


def test_lif_kernel_args_name_both_range_kernels_parameters():
    # the period hook builds lif's arguments by name; a kernel whose order changes fails here
    from worminator.models.lif_period import LIFKernelArgs

    row = tuple(inspect.signature(_run_lif_range.py_func).parameters)
    lanes = tuple(inspect.signature(_run_lif_lanes_range.py_func).parameters)
    assert LIFKernelArgs._fields == row
    assert len(lanes) == len(row) and lanes[2:] == row[2:]  # (inst_lo, inst_hi: the same instance range)
