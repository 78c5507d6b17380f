"""The lane kernel adds the electrode input straight into the targets' state, in the lanes
where the target did not fire (a fired cell loses it): against the row kernel, for a
target that fires in some lanes of a block and not in others, reached by two electrode
cells at once, named twice in one lane's set (a set: counted once), in file and
synchronous order, int32 and int64, one tick in place and several on the block copy."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import Connectome
from worminator.engine import Simulation, compile_network
from worminator.models.busbice import LANE_BLOCK, BusbiceModel

BATCH = LANE_BLOCK + 16  # a full block and a partial one


def _network():
    # E1, E2: electrode cells; T: reached by both and by P (which fires in some lanes);
    # U: reached by E1 only, and feeds T back so that T's own input changes tick to tick
    edges = [("E1", "T", 7), ("E2", "T", -3), ("E1", "U", 11), ("P", "T", 5), ("U", "T", 2), ("T", "P", 4),
             ("T", "U", -6)]
    return Connectome.from_edges(edges, cells=["E1", "P", "T", "U", "E2"])


def _fire(net, rng, n_ticks):
    """(n_ticks, BATCH, N) bool: E1 and E2 fired, each in a random half of the lanes."""
    fire = np.zeros((n_ticks, BATCH, net.n_cells), bool)
    for cell in ("E1", "E2"):
        fire[:, :, net.index[cell]] = rng.random((n_ticks, BATCH)) < 0.5
    return fire


@pytest.mark.parametrize("order", ["file", "synchronous"])
@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_electrode_input_reaches_only_unfired_lanes_as_in_the_row_kernel(order, dtype):
    c = _network()
    net = compile_network(c, BusbiceModel(order=order, dtype=dtype), readout=None)
    rng = np.random.default_rng(17)
    init = rng.integers(-40, 41, size=(BATCH, c.n_cells)).astype(dtype)
    lanes, rows = Simulation(net, BATCH), Simulation(net, BATCH)
    rows.lane_kernel = False
    for sim in (lanes, rows):
        sim.state = init
    fire = _fire(net, rng, 30)
    fired_t = 0
    for t in range(30):
        before = lanes.state.copy()
        lanes.step(fire=fire[t])
        rows.step(fire=fire[t])
        assert np.array_equal(lanes.state, rows.state), f"tick {t}"
        fired_t += int((np.abs(before[:, net.index["T"]]) > 30).sum())
    assert fired_t > 0  # T fired in some lanes while the electrodes reached it
    # several ticks in one call: the block copy, the per-instance sets as a schedule
    from worminator.engine.electrodes import Schedule

    t_idx, b_idx, cell_idx = np.nonzero(fire)
    # every event twice: a cell named twice in one tick's set counts once
    schedule = Schedule(tick=np.concatenate([t_idx, t_idx]) + lanes.tick,
                        cell=np.concatenate([cell_idx, cell_idx]), instance=np.concatenate([b_idx, b_idx]))
    lanes.run(30, schedule, record=False)
    rows.run(30, schedule, record=False)
    assert np.array_equal(lanes.state, rows.state)
