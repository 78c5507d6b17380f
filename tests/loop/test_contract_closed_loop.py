"""The compiled closed loop for every registered model (issue 10, section 1's contract test:
"the compiled closed loop equals stepping").

busbice runs its period loop in loop.fused; every other model that offers its fused kernel
(Simulation.period_call) runs its steps per period in loop.contract_periods. Either way a
run must give step()'s trajectories, brain state and counters bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.loop.config import LoopConfig
from worminator.loop.contract_periods import CHUNK_TICKS
from worminator.loop.runner import ClosedLoop
from worminator.models import available_models


def _no_step(*_args, **_kwargs):
    raise AssertionError("the compiled run called step()")


def _both(cfg: LoopConfig, *, network=None, guard: bool = True) -> tuple[ClosedLoop, ClosedLoop]:
    """(compiled, stepped) loops of ``cfg``, both run; the compiled one must not step()."""
    fast, slow = ClosedLoop(cfg, network=network), ClosedLoop(cfg, network=network)
    slow.compiled_run = False
    if guard:
        fast.step = _no_step  # the compiled path, not a silent fallback, is what is compared
    fast.traj, slow.traj = fast.run(), slow.run()
    return fast, slow


def _assert_same(fast: ClosedLoop, slow: ClosedLoop) -> None:
    a, b = fast.traj, slow.traj
    for col in ("t_s", "x_m", "y_m", "heading_rad", "v_mps", "omega_radps", "touch", "ticked", "action",
                "motor_left", "motor_right", "x_odom_m", "y_odom_m", "heading_odom_rad", "observed"):
        np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
    for pf, ps in zip(fast.sim._state, slow.sim._state, strict=True):
        for name, arr in pf.items():
            if isinstance(arr, np.ndarray):  # the brain's whole state, not only the primary variable
                np.testing.assert_array_equal(arr, ps[name], err_msg=name)
    np.testing.assert_array_equal(fast.world.streams, slow.world.streams)
    for name in ("touch", "ticked", "action", "motor_left", "motor_right"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert (fast.t_s, fast.sim.tick, fast.world.time_s) == (slow.t_s, slow.sim.tick, slow.world.time_s)


#: hh steps 0.025 ms (8000 steps per 0.2 s period): a shorter run
DURATION_S = {"hh": 1.0}


@pytest.mark.parametrize("name", available_models())
def test_every_registered_model_runs_the_compiled_loop_as_stepping(name):
    cfg = LoopConfig(n_robots=3, duration_s=DURATION_S.get(name, 3.0), seed=3, model=name,
                     random_initial_state=True)
    fast, slow = _both(cfg)
    _assert_same(fast, slow)
    assert fast.traj.motor_left.sum() + fast.traj.motor_right.sum() > 0  # the brains drove the robots
    # and it goes on identically in step() after a compiled run
    del fast.step
    fast.step()
    slow.step()
    np.testing.assert_array_equal(fast.pose, slow.pose)


@pytest.mark.parametrize("name", ["lif", "izhikevich"])
def test_two_threads_of_robots_with_the_lane_kernels(name):
    # 130 robots: two slices (two threads where numba has them); lif takes its lane kernel in
    # periods where many brains tick and its per-instance one where few do (busy robots)
    cfg = LoopConfig(n_robots=130, duration_s=2.0, seed=5, model=name, random_initial_state=True)
    _assert_same(*_both(cfg))


@pytest.mark.parametrize("dt_s", [0.2, 0.0005])
def test_one_step_and_several_tick_chunks_per_period(dt_s):
    # 1 step per period (no chunk after the first tick); 400 (a full chunk and a rest)
    steps = round(0.2 / dt_s)
    assert steps == 1 or steps - 1 > CHUNK_TICKS and (steps - 1) % CHUNK_TICKS
    cfg = LoopConfig(n_robots=4, duration_s=2.0, seed=1, model="lif", model_params={"lif": {"dt_s": dt_s}},
                     random_initial_state=True)
    fast, slow = _both(cfg)
    _assert_same(fast, slow)
    assert fast.brain_steps_per_period == steps


def test_resets_ablations_and_stimulation_between_compiled_runs():
    def scenario(loop):
        out = [loop.run(1.0)]
        loop.reset(seed=9)  # new state arrays: the compiled run takes its views again
        out.append(loop.run(1.0))
        loop.set_ablation("table1-gaba", True)
        out.append(loop.run(1.0))
        loop.stimulate("AVAL", instances=[0, 2])  # delivered by step() at the next period
        out.append(loop.run(1.0))
        return out

    cfg = LoopConfig(n_robots=3, seed=4, model="izhikevich", random_initial_state=True)
    fast, slow = ClosedLoop(cfg), ClosedLoop(cfg)
    slow.compiled_run = False
    for a, b in zip(scenario(fast), scenario(slow), strict=True):
        assert a.equals(b)
    np.testing.assert_array_equal(fast.sim.state, slow.sim.state)
    assert fast.sim.tick == slow.sim.tick


def test_a_mixture_has_no_period_kernel_and_steps():
    # a mixed network runs the general three-phase path, which has no compiled period loop
    cfg = LoopConfig(n_robots=2, duration_s=0.4, seed=2, model="lif", populations=(("izhikevich", "AVA*"),))
    fast, slow = _both(cfg, guard=False)
    assert not fast.sim.has_period_call and fast.sim.period_call(0, 2, 1) is None
    _assert_same(fast, slow)


def test_declared_stimuli_take_the_stepping_path():
    cfg = LoopConfig(n_robots=2, duration_s=0.4, seed=2, model="lif")
    loop = ClosedLoop(cfg)
    assert loop.sim.has_period_call
    loop.sim.stimulate("AVAL", mode="fire", ticks=[3])
    assert not loop.sim.has_period_call  # step() applies declared electrodes; the period loop does not
