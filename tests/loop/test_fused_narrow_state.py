"""The compiled period loop ticks gathered brains on an int16 copy of their state while every
value is small enough that a tick cannot leave int16, and goes back to int64 once one is
not: both, and the switch, give step()'s numbers."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.loop import ClosedLoop, LoopConfig


def _room16(loop: ClosedLoop) -> int:
    """The largest |value| the narrow layout takes (run_periods' room16)."""
    headroom = loop.sim.busbice_plan()[14]
    return 32767 - (int(np.iinfo(loop.sim.state.dtype).max) - headroom)


def _pair(cfg: LoopConfig, connectome=None) -> tuple[ClosedLoop, ClosedLoop]:
    fast, slow = ClosedLoop(cfg, connectome=connectome), ClosedLoop(cfg, connectome=connectome)
    slow.compiled_run = False
    return fast, slow


def _assert_same(fast: ClosedLoop, slow: ClosedLoop, duration_s: float) -> None:
    a, b = fast.run(duration_s), slow.run(duration_s)
    assert a.equals(b)
    np.testing.assert_array_equal(fast.sim.state, slow.sim.state)
    np.testing.assert_array_equal(fast.world.streams, slow.world.streams)


def test_the_bundled_brain_stays_narrow_and_equals_stepping():
    # celegans' accumulators stay within a few hundred: the whole run on the int16 copy
    fast, slow = _pair(LoopConfig(n_robots=200, duration_s=60.0, seed=2))
    _assert_same(fast, slow, 60.0)
    assert np.abs(fast.sim.state).max() <= _room16(fast)
    assert fast.sim.busbice_plan()[5].dtype == np.int16


def _with_sink(weight: int):
    """The bundled connectome plus a muscle-named cell (so it cannot fire) outside the motor
    readout (so it is never reset) and without out-edges (so no robot moves differently),
    fed ``weight`` by each of eight often-firing interneurons: its accumulator only grows,
    and its in-weights make the room the narrow layout leaves small."""
    worm = load()
    pres = [worm.cells.index(c) for c in ("AVAL", "AVAR", "AVBL", "AVBR", "AVDL", "AVDR", "PVCL", "PVCR")]
    sink = len(worm.cells)
    return worm.replace(cells=(*worm.cells, "MDL99"), pre=np.r_[worm.pre, pres],
                        post=np.r_[worm.post, [sink] * len(pres)], weight=np.r_[worm.weight, [weight] * len(pres)],
                        synapse_class=np.r_[worm.synapse_class, ["chemical"] * len(pres)])


@pytest.mark.parametrize("n_robots", [130, 512])
def test_values_past_the_int16_room_go_back_to_int64_and_equal_stepping(n_robots):
    # the sink's in-weights (8 x 1500) leave the narrow layout a room of 32767 - (2 * 12000
    # + 1); brains start inside it and the sink leaves it, and then int16, as their
    # interneurons fire: during a compiled call (the gather's and the per-instance path's
    # checks) and between calls (the load's). Without the checks the sink wraps in int16
    # (its state differs from step()'s; nothing else does: it drives nothing). Random
    # initial states: the brains drift apart, so a minority ticks (gathered) per period.
    # 130 robots (slices of 65): periods of fewer than PER_INSTANCE_MAX ticking brains are
    # common, so the per-instance path's check or the gather's (either) sends the slice
    # back to int64 in time (both removed: fails); 512 (slices of 256): such periods are
    # rare, and the gather's check alone does (it removed: fails).
    worm = _with_sink(1500)
    cfg = LoopConfig(n_robots=n_robots, duration_s=60.0, seed=1, random_initial_state=True)
    fast, slow = _pair(cfg, connectome=worm)
    assert fast.sim.busbice_plan()[5].dtype == np.int16
    room = _room16(fast)
    assert room == 32767 - 24001
    assert np.abs(fast.sim.state).max() <= room
    _assert_same(fast, slow, 60.0)
    sink = fast.network.cells.index("MDL99")
    assert np.abs(fast.sim.state[:, sink]).max() > 32767
    _assert_same(fast, slow, 30.0)  # a second run: loaded past the room, int64 from the start
