"""The lif lane kernel's bit-sliced state equals the row kernel's, bit for bit (issue 10, section 5).

The lane kernel keeps a block's refractory counts and spike counts as bit slices over its
lanes (bit l of slice k: bit k of lane l's value), resets a fired lane in the integrate
pass (deliveries skip it: the pull drops the edge's lane, an electrode delivery leaves it),
and adds to the accumulators as ``acc - select(fired, -w, +0.0)``. These tests drive the
corners of that state through both fused kernels called directly, over the same inputs:
refractory periods of 0, 1, 2, 5 and 11 ticks (a period of 0 leaves r = -1), starting
counts that are negative, zero, small and large (2^40: many slices), an ``active`` schedule
with held instances, a batch that is no multiple of the lane groups, electrodes firing
cells that fire by themselves in the same tick, counts far above the 2-bit counter's 3,
and v starting at -0.0. v, refractory_left, spike_count, the recorded spikes and v, and
the motor counts must be the same bits.
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import compile_network
from worminator.engine.fire_pack import pack_fire_events
from worminator.models.lif import _run_lif_range
from worminator.models.lif_lanes import _run_lif_lanes_range
from worminator.models.lif_period import kernel_args


@pytest.fixture(scope="module")
def network():
    return compile_network(load("celegans"), "lif")


def _inputs(network, n_instances, n_ticks, seed):
    """(params, state, events, active): varied refractory periods and starting state."""
    rng = np.random.default_rng(seed)
    n = network.n_cells
    params = dict(network.populations[0].params)
    params["refractory_ticks"] = rng.choice(np.array([0, 1, 2, 5, 11], np.int64), n)
    refractory = rng.integers(-5, 8, (n_instances, n)).astype(np.int64)
    refractory[rng.random((n_instances, n)) < 0.01] = np.int64(1) << 40  # held for good
    v = rng.uniform(-66.0, -48.0, (n_instances, n))
    v[rng.random((n_instances, n)) < 0.01] = -0.0
    i_ext = np.zeros((n_instances, n))
    i_ext[:, ::5] = rng.uniform(0.0, 2.5, (n_instances, (n + 4) // 5))  # cells that fire by themselves
    state = {"v": v, "i_ext": i_ext, "refractory_left": refractory}
    # per tick and instance, with p = 0.3, four random cells fire by electrode (some twice)
    t, b = np.nonzero(rng.random((n_ticks, n_instances)) < 0.3)
    cells = rng.integers(0, n, (t.size, 4))
    events = (np.repeat(t, 4), cells.ravel(), np.repeat(b, 4))
    active = rng.random((n_ticks, n_instances)) < 0.8
    return params, state, events, active


def _run(kernel, network, params, state, events, active, n_ticks, left, right):
    state = {k: a.copy() for k, a in state.items()}
    n_instances, n = state["v"].shape
    shared_ptr, shared_cell, inst_ptr, inst_cell = pack_fire_events(n_ticks, n_instances, [events])
    rec_cells = np.arange(0, n, 3, dtype=np.int64)
    out = {"rec_v": np.zeros((n_ticks, n_instances, rec_cells.size)),
           "rec_spikes": np.zeros((n_ticks, n_instances, n), bool),
           "spike_count": np.zeros((n_instances, n), np.int64),
           "motor": np.zeros((n_ticks, n_instances, 2))}
    args = kernel_args(params, state, network, 0, n_instances, shared_ptr=shared_ptr, shared_cell=shared_cell,
                       inst_ptr=inst_ptr, inst_cell=inst_cell, rec_cells=rec_cells, left=left, right=right,
                       active=active, **out)
    kernel(*args)
    return {"v": state["v"], "refractory_left": state["refractory_left"], **out}


@pytest.mark.parametrize("batch,n_ticks", [(37, 60), (64, 25), (70, 1)])
def test_lane_kernel_state_equals_row_kernel_bit_for_bit(network, batch, n_ticks):
    params, state, events, active = _inputs(network, batch, n_ticks, seed=batch)
    left = np.arange(0, 40, dtype=np.int64)
    right = np.arange(20, 60, dtype=np.int64)
    lane = _run(_run_lif_lanes_range, network, params, state, events, active, n_ticks, left, right)
    row = _run(_run_lif_range, network, params, state, events, active, n_ticks, left, right)
    for key in row:
        np.testing.assert_array_equal(lane[key].view(np.uint8), row[key].view(np.uint8), err_msg=key)
    # the corners were reached: spikes, periods of 0 (r = -1), long periods, held lanes
    assert row["rec_spikes"].sum() > batch * n_ticks
    r = row["refractory_left"]
    assert (r == -1).any() and (r > np.int64(1) << 39).any() and (r > 2).any()


def test_counts_above_the_two_bit_counter(network):
    """Cells that fire every other tick for 200 ticks (counts up to 100): the counts pass
    through the 2-bit counter and the wide slices many times."""
    batch, n_ticks = 20, 200
    params, state, events, _ = _inputs(network, batch, n_ticks, seed=11)
    params["refractory_ticks"] = np.full(network.n_cells, 2, np.int64)
    state["i_ext"][:] = 3.0  # 30 mV above rest: every cell fires as soon as its period ends
    state["refractory_left"][:] = 0
    active = np.ones((n_ticks, batch), bool)
    none = np.zeros(0, np.int64)
    lane = _run(_run_lif_lanes_range, network, params, state, events, active, n_ticks, none, none)
    row = _run(_run_lif_range, network, params, state, events, active, n_ticks, none, none)
    for key in row:
        np.testing.assert_array_equal(lane[key], row[key], err_msg=key)
    assert row["spike_count"].max() == n_ticks // 2
