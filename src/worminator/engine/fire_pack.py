"""Packing fire events into the fused kernels' CSR arrays, compiled.

:func:`pack_fire_events` has the contract of :func:`worminator.engine.electrodes.fire_csr`
(same arrays; events outside the run dropped; an instance out of range raises ConfigError;
duplicates kept, the kernels treat a tick's electrode set as a set) at a fraction of its
cost for the large per-instance schedules of batched runs: one counting pass and one fill
pass in numba, and no fill at all when the events come as one array ordered by (tick,
instance), as a closed loop or a time-major schedule makes them (1.8 M events: ~3 ms
against ~40 ms).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from worminator.errors import ConfigError


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _count_fire_events(tick, inst, n_ticks, n_inst, shared_ptr, inst_ptr, info):
    """Count events per tick (shared, inst < 0) into shared_ptr[t + 1] and per (tick,
    instance) into inst_ptr[t * n_inst + b + 1]. info (in/out): [kept shared, kept
    per-instance, 1 if the per-instance keys so far are non-decreasing, last key, dropped
    (tick outside 0..n_ticks-1), max instance seen]."""
    n_shared = info[0]
    n_own = info[1]
    ordered = info[2]
    last = info[3]
    dropped = info[4]
    max_b = info[5]
    run = 0
    for k in range(tick.shape[0]):
        t = tick[k]
        if t < 0 or t >= n_ticks:
            dropped += 1
            continue
        b = inst[k]
        if b < 0:
            shared_ptr[t + 1] += 1
            n_shared += 1
            continue
        if b > max_b:
            max_b = b
        if b >= n_inst:
            continue
        key = t * n_inst + b
        if key != last:
            if run:
                inst_ptr[last + 1] += run
            if key < last:
                ordered = 0
            last = key
            run = 0
        run += 1
        n_own += 1
    if run:
        inst_ptr[last + 1] += run
    info[0] = n_shared
    info[1] = n_own
    info[2] = ordered
    info[3] = last
    info[4] = dropped
    info[5] = max_b


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _fill_fire_events(tick, cell, inst, n_ticks, n_inst, shared_pos, shared_cell, inst_pos, inst_cell):
    for k in range(tick.shape[0]):
        t = tick[k]
        if t < 0 or t >= n_ticks:
            continue
        b = inst[k]
        if b < 0:
            shared_cell[shared_pos[t]] = cell[k]
            shared_pos[t] += 1
        elif b < n_inst:
            q = t * n_inst + b
            inst_cell[inst_pos[q]] = cell[k]
            inst_pos[q] += 1


def pack_fire_events(n_ticks, n_instances, events):
    """Same contract as electrodes.fire_csr, in two compiled passes (one when the events
    come as one array ordered by (tick, instance), as a closed loop makes them)."""
    shared_ptr = np.zeros(n_ticks + 1, np.int64)
    inst_ptr = np.zeros(n_ticks * n_instances + 1, np.int64) if events else np.zeros(1, np.int64)
    info = np.array([0, 0, 1, -1, 0, -1], np.int64)
    arrays = []
    for t, c, b in events:
        t = np.ascontiguousarray(t, np.int64)
        c = np.ascontiguousarray(c, np.int64)
        b = np.ascontiguousarray(b, np.int64)
        if not (t.shape == c.shape == b.shape):
            raise ConfigError("fire events: tick, cell and instance arrays must have the same length")
        arrays.append((t, c, b))
        _count_fire_events(t, b, n_ticks, n_instances, shared_ptr, inst_ptr, info)
    n_shared, n_own, ordered, _, dropped, max_b = (int(x) for x in info)
    if max_b >= n_instances:
        raise ConfigError(f"electrode instance {max_b} out of range (batch has {n_instances})")
    np.cumsum(shared_ptr, out=shared_ptr)
    if n_own == 0:
        inst_ptr = np.zeros(1, np.int64)
        inst_cell = np.zeros(0, np.int64)
    else:
        np.cumsum(inst_ptr, out=inst_ptr)
    if n_own and ordered and n_shared == 0 and dropped == 0 and len(arrays) == 1:
        return shared_ptr, np.zeros(0, np.int64), inst_ptr, arrays[0][1]
    shared_cell = np.empty(n_shared, np.int64)
    if n_own:
        inst_cell = np.empty(n_own, np.int64)
    shared_pos = shared_ptr[:-1].copy()
    inst_pos = inst_ptr[:-1].copy() if n_own else np.zeros(0, np.int64)
    for t, c, b in arrays:
        _fill_fire_events(t, c, b, n_ticks, n_instances, shared_pos, shared_cell, inst_pos,
                          inst_cell if n_own else np.zeros(0, np.int64))
    return shared_ptr, shared_cell, inst_ptr, inst_cell
