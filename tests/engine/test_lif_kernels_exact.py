"""lif's fused kernels are bit for bit one another on the C. elegans graph (issue 10, section 5).

The row kernel (one instance at a time), the lane kernel (blocks of 64 instances, a partial
block, several blocks over threads) and the general path must compute the same spikes;
the two fused kernels also the same membrane potentials, bit for bit, because the
benchmark against Brian2 relies on one arithmetic order (fired cells ascending, out-edges
in CSR order, then the electrode set).
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import Schedule, Simulation, compile_network

TOUCH = ("FLPR", "FLPL", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVR", "OLQVL")
FOOD = ("ADFL", "ADFR", "ASGR", "ASGL", "ASIL", "ASIR", "ASJR", "ASJL")


@pytest.fixture(scope="module")
def network():
    return compile_network(load("celegans"), "lif")


def _schedule(network, n_instances, n_ticks, seed):
    """Per instance and tick, with p = 0.2, the touch or the food set fires (the benchmark's input)."""
    touch = np.array([network.index[c] for c in TOUCH if c in network.index], np.int64)
    food = np.array([network.index[c] for c in FOOD if c in network.index], np.int64)
    rng = np.random.default_rng(seed)
    stim = rng.random((n_ticks, n_instances)) < 0.2
    is_touch = rng.random((n_ticks, n_instances)) < 0.5
    ticks, cells, insts = [], [], []
    for t, b in zip(*np.nonzero(stim), strict=True):
        s = touch if is_touch[t, b] else food
        ticks.append(np.full(s.size, t))
        cells.append(s)
        insts.append(np.full(s.size, b))
    return Schedule(np.concatenate(ticks), np.concatenate(cells), np.concatenate(insts))


def _run(network, n_instances, n_ticks, schedule, *, lanes=True, fused=True):
    """Every cell recorded (state and fired)."""
    sim = Simulation(network, n_instances, fused=fused)
    sim.lane_kernel = lanes
    rec = sim.run(n_ticks, schedule)
    return sim, rec


@pytest.mark.parametrize("batch", [70, 150])
def test_lane_kernel_equals_row_kernel_bit_for_bit(network, batch):
    n_ticks = 120
    schedule = _schedule(network, batch, n_ticks, seed=batch)
    lane_sim, lane = _run(network, batch, n_ticks, schedule, lanes=True)
    row_sim, row = _run(network, batch, n_ticks, schedule, lanes=False)
    np.testing.assert_array_equal(lane.fired, row.fired)
    np.testing.assert_array_equal(lane.state, row.state)  # bit for bit, not close
    np.testing.assert_array_equal(lane_sim.spike_count, row_sim.spike_count)
    np.testing.assert_array_equal(lane.motor_left, row.motor_left)
    np.testing.assert_array_equal(lane.motor_right, row.motor_right)
    assert lane.fired.sum() > 10 * batch * n_ticks  # a busy network: ~40 spikes per instance-tick


def test_fused_kernels_equal_the_general_path(network):
    batch, n_ticks = 20, 80
    schedule = _schedule(network, batch, n_ticks, seed=5)
    _, lane = _run(network, batch, n_ticks, schedule, lanes=True)
    _, row = _run(network, batch, n_ticks, schedule, lanes=False)
    _, general = _run(network, batch, n_ticks, schedule, fused=False)
    np.testing.assert_array_equal(lane.fired, general.fired)
    np.testing.assert_array_equal(row.fired, general.fired)
    np.testing.assert_allclose(lane.state, general.state, rtol=0, atol=1e-9)
