"""The lane kernel sums a cell's pull in int8 when its |in-weights| add up to at most 127
(and in the sum dtype otherwise): at that boundary, for sums of either sign, in file and
synchronous order, and for a target that fires itself (its later-cells sum), the lane
kernel's state equals the row kernel's tick by tick."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import Connectome
from worminator.engine import Simulation, compile_network
from worminator.models.busbice import LANE_BLOCK, BusbiceModel

BATCH = LANE_BLOCK + 16  # a full block and a partial one


def _network():
    # T127 / N127: |in-weights| sum to 127 (int8 sums); T128 / N128: 128 (the wide path);
    # M: mixed signs summing past 127 in |w| but not in w. Pre cells come before and after
    # the targets in update order, so fired targets keep only part of their input.
    pres = [f"P{k}" for k in range(8)]
    edges = []
    for target, weights in (("T127", [37, 37, 37, 16]), ("N127", [-37, -37, -37, -16]),
                            ("T128", [37, 37, 37, 17]), ("N128", [-37, -37, -37, -17]),
                            ("M", [37, -37, 37, -37, 20])):
        for k, w in enumerate(weights):
            edges.append((pres[(k * 3) % 8], target, w))
    # the targets feed back so that later ticks fire the pres again
    edges += [("T127", "P0", 31), ("N128", "P5", -31), ("M", "P2", 29), ("T128", "P7", 31)]
    cells = pres[:4] + ["T127", "N127", "T128", "N128", "M"] + pres[4:]
    return Connectome.from_edges(edges, cells=cells)


@pytest.mark.parametrize("order", ["file", "synchronous"])
@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_int8_sums_at_the_boundary_match_the_row_kernel(order, dtype):
    c = _network()
    net = compile_network(c, BusbiceModel(order=order, dtype=dtype), readout=None)
    rng = np.random.default_rng(3)
    init = rng.integers(-45, 46, size=(BATCH, c.n_cells)).astype(dtype)
    pres = [net.index[f"P{k}"] for k in range(8)]
    targets = [net.index[n] for n in ("T127", "N127", "T128", "N128", "M")]
    init[:8, pres] = 31  # every pre fires in the first tick in these lanes: the full sums
    init[:8, targets] = 0
    lanes, rows = Simulation(net, BATCH), Simulation(net, BATCH)
    rows.lane_kernel = False
    for sim in (lanes, rows):
        sim.state = init
    lanes.step()
    rows.step()
    assert np.array_equal(lanes.state, rows.state)
    assert (lanes.state[:8, targets] == [127, -127, 128, -128, 20]).all()
    for _ in range(12):
        fire = rng.random((BATCH, c.n_cells)) < 0.1
        lanes.step(fire=fire)
        rows.step(fire=fire)
        assert np.array_equal(lanes.state, rows.state)
    # several ticks in one call (the block copy path)
    lanes.run(20)
    rows.run(20)
    assert np.array_equal(lanes.state, rows.state)
