"""The lif lane kernel split over threads in groups of lanes (issue 10, section 5).

A batch of 64 runs as two blocks of 32 lanes on two threads, a batch of 40 as 32 + 8 lanes:
every split must give the row kernel's spikes and membrane potentials bit for bit, and the
same as one thread running the whole batch.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import Schedule, Simulation, compile_network
from worminator.models.lif_lanes import GROUP_LANES, lane_split

TOUCH = ("FLPR", "FLPL", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVR", "OLQVL")


@pytest.fixture(scope="module")
def network():
    return compile_network(load("celegans"), "lif")


@pytest.mark.parametrize(("n_instances", "n_threads"), [(64, 2), (1024, 2), (40, 2), (17, 2), (100, 3), (5, 4),
                                                         (16, 8), (64, 1)])
def test_lane_split_covers_the_batch_in_whole_groups(n_instances, n_threads):
    cuts = lane_split(n_instances, n_threads)
    assert cuts[0] == 0 and cuts[-1] == n_instances
    assert all(b > a for a, b in zip(cuts, cuts[1:], strict=False))
    assert all(c % GROUP_LANES == 0 for c in cuts[:-1])  # every share starts on a group
    assert len(cuts) - 1 <= n_threads


def test_batch_64_on_two_threads_is_two_blocks_of_32():
    assert lane_split(64, 2) == [0, 32, 64]


def _schedule(network, n_instances, n_ticks, seed):
    touch = np.array([network.index[c] for c in TOUCH], np.int64)
    rng = np.random.default_rng(seed)
    stim = rng.random((n_ticks, n_instances)) < 0.2
    t, b = np.nonzero(stim)
    return Schedule(np.repeat(t, touch.size), np.tile(touch, t.size), np.repeat(b, touch.size))


def _run(network, n_instances, n_ticks, schedule, lanes, threads):
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        sim = Simulation(network, n_instances)
        sim.lane_kernel = lanes
        rec = sim.run(n_ticks, schedule)
    finally:
        numba.set_num_threads(before)
    return sim, rec


@pytest.mark.parametrize("batch", [64, 40])
def test_split_lane_kernel_equals_row_kernel_bit_for_bit(network, batch):
    n_ticks = 110  # batch * ticks >= 4096: the lane kernel uses every thread
    schedule = _schedule(network, batch, n_ticks, seed=batch)
    row_sim, row = _run(network, batch, n_ticks, schedule, lanes=False, threads=1)
    for threads in (1, 2):
        sim, rec = _run(network, batch, n_ticks, schedule, lanes=True, threads=threads)
        np.testing.assert_array_equal(rec.fired, row.fired)
        np.testing.assert_array_equal(rec.state, row.state)  # bit for bit, not close
        np.testing.assert_array_equal(sim.spike_count, row_sim.spike_count)
        np.testing.assert_array_equal(rec.motor_left, row.motor_left)
        np.testing.assert_array_equal(rec.motor_right, row.motor_right)
    assert row.fired.sum() > 10 * batch * n_ticks
