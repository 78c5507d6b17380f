"""The lif lane kernel's whole state equals the row kernel's, bit for bit (issue 10, section 5).

The lane kernel keeps a block's rows only as wide as its lanes in whole groups, takes one
v_inf per cell where every lane of the block has the same injected current (the rows
otherwise), and resets fired cells a chunk of lanes at a time. Every one of those paths
must leave v, the refractory counts and the spike counts exactly as the row kernel does,
over one long call and over a closed loop's one-tick calls, with a held current that is
the same in every instance, different per instance, or absent.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import Schedule, Simulation, compile_network

TOUCH = ("FLPR", "FLPL", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVR", "OLQVL")


@pytest.fixture(scope="module")
def network():
    return compile_network(load("celegans"), "lif")


def _schedule(network, n_instances, n_ticks, seed):
    touch = np.array([network.index[c] for c in TOUCH], np.int64)
    rng = np.random.default_rng(seed)
    t, b = np.nonzero(rng.random((n_ticks, n_instances)) < 0.2)
    return Schedule(np.repeat(t, touch.size), np.tile(touch, t.size), np.repeat(b, touch.size))


def _held_current(network, n_instances, kind):
    """(B, N) nA: none, the same per-cell current in every instance, or one per instance."""
    i_ext = np.zeros((n_instances, network.n_cells))
    cells = np.arange(0, network.n_cells, 7)
    if kind == "uniform":
        i_ext[:, cells] = 1.6  # 16 mV of v_inf at 10 MOhm: these cells fire on their own
    elif kind == "per-instance":
        i_ext[:, cells] = np.random.default_rng(3).uniform(0.0, 2.0, (n_instances, cells.size))
    return i_ext


def _simulate(network, n_instances, n_ticks, schedule, i_ext, *, lanes, ticks_per_call):
    before = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        sim = Simulation(network, n_instances, seed=1)
        sim.lane_kernel = lanes
        sim.population_state(0)["i_ext"][...] = i_ext
        fired, counts = [], np.zeros((n_instances, network.n_cells), np.int64)
        for start in range(0, n_ticks, ticks_per_call):
            part = schedule.tick - start
            keep = (part >= 0) & (part < ticks_per_call)
            rec = sim.run(ticks_per_call, Schedule(schedule.tick[keep], schedule.cell[keep],
                                                   schedule.instance[keep]))
            fired.append(rec.fired)
            counts += sim.spike_count
    finally:
        numba.set_num_threads(before)
    st = sim.population_state(0)
    return np.concatenate(fired), counts, st["v"].copy(), st["refractory_left"].copy()


@pytest.mark.parametrize("kind", ["none", "uniform", "per-instance"])
@pytest.mark.parametrize("batch", [64, 40, 100])
def test_lane_state_equals_row_state_in_one_call(network, batch, kind):
    n_ticks = 90
    schedule = _schedule(network, batch, n_ticks, seed=batch)
    i_ext = _held_current(network, batch, kind)
    lane = _simulate(network, batch, n_ticks, schedule, i_ext, lanes=True, ticks_per_call=n_ticks)
    row = _simulate(network, batch, n_ticks, schedule, i_ext, lanes=False, ticks_per_call=n_ticks)
    for got, want in zip(lane, row, strict=True):
        np.testing.assert_array_equal(got, want)  # fired, counts, v, refractory: bit for bit
    assert row[0].sum() > 10 * batch * n_ticks  # a busy network
    assert (row[3] > 0).any()  # some cells are refractory at the end: the counts are compared


@pytest.mark.parametrize("kind", ["none", "per-instance"])
def test_lane_state_equals_row_state_over_one_tick_calls(network, kind):
    batch, n_ticks = 48, 30
    schedule = _schedule(network, batch, n_ticks, seed=7)
    i_ext = _held_current(network, batch, kind)
    lane = _simulate(network, batch, n_ticks, schedule, i_ext, lanes=True, ticks_per_call=1)
    row = _simulate(network, batch, n_ticks, schedule, i_ext, lanes=False, ticks_per_call=1)
    for got, want in zip(lane, row, strict=True):
        np.testing.assert_array_equal(got, want)
