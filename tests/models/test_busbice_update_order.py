"""The busbice lane kernel's per-call set-up: the cells' update order from two counting
sorts equals the stable argsort it replaced, and scratch that is no longer zeroed per call
(fired lanes, fired-lane rows, the block copy) is written before it is read: the lane
kernel agrees with the row kernel when the allocator hands it memory full of garbage."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.engine import Simulation, compile_network
from worminator.engine.simulation import _csc_arrays
from worminator.models.busbice import LANE_BLOCK, BusbiceModel, update_order


def _argsort_order(in_ptr, in_split):
    # the order as 5b6bc12 computed it: by (later, earlier) in-degree, stably
    n_late = in_ptr[1:] - in_split
    return np.argsort(n_late * (in_ptr.shape[0] + 1) + (in_split - in_ptr[:-1]), kind="mergesort")


def test_update_order_equals_stable_argsort_on_the_connectome(busbice_connectome):
    net = compile_network(busbice_connectome, BusbiceModel())
    in_ptr, _, _, in_split, _ = _csc_arrays(net, np.int64)
    assert np.array_equal(update_order(in_ptr, in_split), _argsort_order(in_ptr, in_split))


@pytest.mark.parametrize("seed", range(20))
def test_update_order_equals_stable_argsort_on_random_degrees(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    early = rng.integers(0, int(rng.integers(1, n + 2)), n)  # many ties; below N + 2 as in the old key
    late = rng.integers(0, int(rng.integers(1, n + 2)), n)
    in_ptr = np.concatenate([[0], np.cumsum(early + late)]).astype(np.int64)
    in_split = (in_ptr[:-1] + early).astype(np.int64)
    assert np.array_equal(update_order(in_ptr, in_split), _argsort_order(in_ptr, in_split))


def test_update_order_of_no_cells():
    assert update_order(np.zeros(1, np.int64), np.zeros(0, np.int64)).size == 0


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_lane_kernel_ignores_garbage_in_unzeroed_scratch(busbice_connectome, dtype):
    net = compile_network(busbice_connectome, BusbiceModel(dtype=dtype))
    batch = 2 * LANE_BLOCK + 5
    rng = np.random.default_rng(5)
    init = rng.integers(-40, 41, size=(batch, net.n_cells)).astype(dtype)
    lanes, rows = Simulation(net, batch), Simulation(net, batch)
    rows.lane_kernel = False
    for sim in (lanes, rows):
        sim.state = init
    for t in range(12):
        # freed memory full of ones and of 0x55 bytes: the next scratch arrays of the
        # same sizes are likely to be carved from it
        for fill in (-1, 0x55):
            junk = [np.full((net.n_cells, LANE_BLOCK), fill, dtype=d) for d in (np.int8, np.int16, np.int32,
                                                                                    np.int64)]
            del junk
        active = rng.random(batch) < (0.8 if t % 3 else 0.2)  # in place, and mapped lanes
        fire = rng.random((batch, net.n_cells)) < 0.03
        res_l = lanes.step(fire=fire, active=active)
        res_r = rows.step(fire=fire, active=active)
        assert np.array_equal(lanes.state, rows.state), f"tick {t}"
        assert np.array_equal(res_l.motor_left, res_r.motor_left)
        assert np.array_equal(res_l.motor_right, res_r.motor_right)
