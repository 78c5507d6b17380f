"""The compiled period loop keeps a slice's brain state in one of two layouts (cells-major,
ticked in place; robot-major, for gathering the ticking brains): every brain path in either
layout, and the switch between them, gives step()'s numbers."""

from __future__ import annotations

import numba
import numpy as np

from worminator.loop import ClosedLoop, LoopConfig, fused
from worminator.loop.runner import CHUNK_PERIODS, MIN_ROBOTS_PER_THREAD


def _slices(n_robots: int) -> list[tuple[int, int]]:
    """The robot slices run() hands its threads (as ClosedLoop._run_compiled cuts them)."""
    k = max(1, min(numba.get_num_threads(), n_robots // MIN_ROBOTS_PER_THREAD))
    return [(c * n_robots // k, (c + 1) * n_robots // k) for c in range(k)]


def test_every_brain_path_and_layout_switch_equals_stepping():
    """Brains started from random states drift apart within seconds: at first every brain
    ticks together (in place, cells-major), then a minority ticks (gathered from the
    robot-major copy), and a few (the per-instance kernel, reading and writing its robot's
    column while the state is robot-major); each robot's rollout, brain state and random
    stream equal step()'s, also across the compiled chunks (each starts cells-major)."""
    cfg = LoopConfig(n_robots=130, duration_s=120.0, random_initial_state=True, seed=1)
    fast, slow = ClosedLoop(cfg), ClosedLoop(cfg)
    slow.compiled_run = False
    a, b = fast.run(), slow.run()
    # the paths each slice's periods took, from how many of its brains ticked (a call of
    # the period loop runs a chunk of CHUNK_PERIODS periods; it starts cells-major)
    kinds = set()
    for lo, hi in _slices(cfg.n_robots):
        robot_major = False
        for t, n in enumerate(a.ticked[:, lo:hi].sum(axis=1)):
            robot_major &= t % CHUNK_PERIODS != 0
            if n == 0:
                continue
            if n < fused.PER_INSTANCE_MAX:
                kinds.add("per-instance, robot-major" if robot_major else "per-instance")
            elif not robot_major and n >= fused.IN_PLACE_MIN_FRACTION * (hi - lo):
                kinds.add("in place")
            else:
                kinds.add("gathered")
                robot_major = True
    assert {"in place", "gathered", "per-instance, robot-major"} <= kinds
    assert a.n_ticks > CHUNK_PERIODS
    assert a.equals(b)
    np.testing.assert_array_equal(fast.sim.state, slow.sim.state)
    np.testing.assert_array_equal(fast.world.streams, slow.world.streams)
