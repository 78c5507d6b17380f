"""The lane kernel's pull, with and without compaction of the dead in-edges, is bit for bit
the row kernel (issue 10, section 5).

``lif_lanes._lif_pull_adaptive`` reads a cell's in-edges directly, without dropping those
that add in no lane, where most of them were live in the previous tick (rows of up to 32
lanes: a batch of 64 on two threads runs two such blocks); a dead edge then adds +0.0 in every lane, which
leaves every sum as it was. Blocks of 16 and 32 lanes (one pass of the pull's chunks), a
busy network (most in-edges live: the direct reads) and a quiet one (few live: compaction),
each against the row kernel, state and spikes bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import Schedule, Simulation, compile_network

TOUCH = ("FLPR", "FLPL", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVR", "OLQVL")
FOOD = ("ADFL", "ADFR", "ASGR", "ASGL", "ASIL", "ASIR", "ASJR", "ASJL")


@pytest.fixture(scope="module")
def connectome():
    return load("celegans")


def _schedule(network, n_instances, n_ticks, seed, p):
    touch = np.array([network.index[c] for c in TOUCH if c in network.index], np.int64)
    food = np.array([network.index[c] for c in FOOD if c in network.index], np.int64)
    rng = np.random.default_rng(seed)
    stim = rng.random((n_ticks, n_instances)) < p
    is_touch = rng.random((n_ticks, n_instances)) < 0.5
    ticks, cells, insts = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for t, b in zip(*np.nonzero(stim), strict=True):
        s = touch if is_touch[t, b] else food
        ticks.append(np.full(s.size, t))
        cells.append(s)
        insts.append(np.full(s.size, b))
    return Schedule(np.concatenate(ticks), np.concatenate(cells), np.concatenate(insts))


def _run(network, n_instances, n_ticks, schedule, lanes):
    sim = Simulation(network, n_instances, seed=n_instances, random_initial_state=True)
    sim.lane_kernel = lanes
    rec = sim.run(n_ticks, schedule)
    return sim, rec


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize(("batch", "scale", "p_stim"), [(32, 1.0, 0.2), (32, 3.0, 0.5), (16, 1.0, 0.05),
                                                        (24, 1.0, 0.02)])
def test_lane_pull_equals_row_kernel(connectome, threads, batch, scale, p_stim):
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("one numba thread only")
    network = compile_network(connectome, "lif", params={"lif": {"weight_scale_mv": scale}})
    n_ticks = 150
    schedule = _schedule(network, batch, n_ticks, seed=batch + int(10 * scale), p=p_stim)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        lane_sim, lane = _run(network, batch, n_ticks, schedule, lanes=True)
        row_sim, row = _run(network, batch, n_ticks, schedule, lanes=False)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(lane.fired, row.fired)
    np.testing.assert_array_equal(lane.state.view(np.int64), row.state.view(np.int64))  # bits, not values
    np.testing.assert_array_equal(lane_sim.spike_count, row_sim.spike_count)
    assert row.fired.sum() > 0
