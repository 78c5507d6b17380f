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


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _split_point(tick, inst, n_ticks, n_inst, mid, reach):
    """The first k in mid..mid+reach-1 where events k-1 and k are both kept per-instance
    events and k's (tick, instance) key is past k-1's, or -1: where two threads can count
    the halves of an ordered array without sharing a key."""
    for k in range(max(mid, 1), min(mid + reach, tick.shape[0])):
        t0, b0, t1, b1 = tick[k - 1], inst[k - 1], tick[k], inst[k]
        if 0 <= t0 < n_ticks and 0 <= t1 < n_ticks and 0 <= b0 < n_inst and 0 <= b1 < n_inst:
            if t1 * n_inst + b1 > t0 * n_inst + b0:
                return k
    return -1


#: events of one array from which pack_fire_events counts its two halves on two threads
PARALLEL_COUNT_MIN = 1 << 19


def _count_halves(t, b, n_ticks, n_instances, shared_ptr, inst_ptr, info):
    """_count_fire_events of one large array as two halves on two threads, split where the
    (tick, instance) key steps up; whether that gave the serial count. Only an ordered
    array of per-instance events (a closed loop's or a time-major schedule: the case with
    no fill pass) is counted this way: the halves then write disjoint inst_ptr slots. If
    either half is unordered or holds shared events (its writes may have raced the other
    half's), the counts are zeroed and False is returned, for a serial count."""
    import numba

    from worminator.models.simd import thread_pool

    if t.size < PARALLEL_COUNT_MIN or numba.get_num_threads() < 2:
        return False
    mid = _split_point(t, b, n_ticks, n_instances, t.size // 2, 4096)
    if mid < 0:
        return False
    second = info.copy()
    second[3] = t[mid - 1] * n_instances + b[mid - 1]  # the first half's last key
    future = thread_pool().submit(_count_fire_events, t[mid:], b[mid:], n_ticks, n_instances, shared_ptr, inst_ptr,
                                  second)
    _count_fire_events(t[:mid], b[:mid], n_ticks, n_instances, shared_ptr, inst_ptr, info)
    future.result()
    if info[0] or second[0] or not (info[2] and second[2]):
        shared_ptr[:] = 0
        inst_ptr[:] = 0
        info[:] = (0, 0, 1, -1, 0, -1)
        return False
    info[1] += second[1]
    info[3] = second[3]
    info[4] += second[4]
    info[5] = max(info[5], second[5])
    return True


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
        if len(events) == 1 and _count_halves(t, b, n_ticks, n_instances, shared_ptr, inst_ptr, info):
            continue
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
