"""Busbice 2014's discrete integrate-and-fire, integer-exact.

The rule (``shared/reference/busbice2014/README.md``), per tick, for cell i with integer
accumulator a_i, the fired set F (cells with |a| > threshold that may fire) and the
electrode set S:

- fired i:     a'_i = sum of w_ji over j in F later than i in update order ("file" order:
  the original resets a firing cell while sweeping the cells in order, so what reached it
  earlier in the sweep, and from the electrodes, is lost), or over all j in F
  ("synchronous", the order-independent variant);
- otherwise:   a'_i = a_i + sum of w_si over s in S + sum of w_ji over j in F.

Muscles (names starting with MVU, MVL, MDL, MVR or MDR, as in the original) never fire.
The motor readout that follows the tick (sum over the left/right lists, then reset of both
lists) belongs to the network: see :func:`busbice_readout`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numba as nb
import numpy as np

from worminator.errors import ConfigError, SimulationError
from worminator.models.base import NeuronModel, per_cell, register_model

#: Name prefixes of the cells the original program never lets fire.
MUSCLE_PREFIXES = ("MVU", "MVL", "MDL", "MVR", "MDR")
ORDERS = ("file", "synchronous")
READOUTS = ("published", "corrected")


def _numbered(prefix: str, numbers) -> list[str]:
    return [f"{prefix}{n:02d}" for n in numbers]


def busbice_readout(variant: str = "published") -> tuple[list[str], list[str]]:
    """The (left, right) muscle lists of Busbice's motor readout.

    ``published``: as in the original program, whose right list holds MDL21 and MVL21 where
    MDR21 and MVR21 belong; since left is checked first they count as left, so MDR21 and
    MVR21 are never read (nor reset). ``corrected``: MDR21 and MVR21 on the right.
    """
    if variant not in READOUTS:
        raise ConfigError(f"unknown motor readout {variant!r}; expected one of {READOUTS}")
    left = _numbered("MDL", range(7, 24)) + _numbered("MVL", range(7, 24))
    right_numbers = [n for n in range(7, 24) if variant == "corrected" or n != 21]
    right = _numbered("MDR", right_numbers) + _numbered("MVR", right_numbers)
    return left, right


class BusbiceParams:
    """Defaults of the busbice model. ``threshold``: fire when |a| > threshold (strict)."""

    threshold = 30
    muscle_prefixes = MUSCLE_PREFIXES


class BusbiceModel(NeuronModel):
    """busbice: Busbice 2014's integer integrate-and-fire (|a| > 30 fires; order semantics)."""

    name: ClassVar[str] = "busbice"
    primary: ClassVar[str] = "acc"
    primary_dtype: ClassVar[Any] = np.int64

    def __init__(self, order: str = "file", dtype=np.int64) -> None:
        if order not in ORDERS:
            raise ConfigError(f"unknown update order {order!r}; expected one of {ORDERS}")
        self.order = order
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.int32), np.dtype(np.int64)):
            raise ConfigError(f"busbice accumulators must be int32 or int64, not {self.dtype}")

    def params(self, cells, overrides=None):
        overrides = dict(overrides or {})
        prefixes = tuple(overrides.pop("muscle_prefixes", MUSCLE_PREFIXES))
        can_fire = np.array([not c.startswith(prefixes) for c in cells], dtype=bool)
        if "can_fire" in overrides:
            can_fire = per_cell(overrides.pop("can_fire"), len(cells), bool, "can_fire")
        threshold = per_cell(overrides.pop("threshold", BusbiceParams.threshold), len(cells), np.int64, "threshold")
        if overrides:
            raise ConfigError(f"unknown busbice parameter(s): {', '.join(sorted(overrides))}")
        return {"threshold": threshold, "can_fire": can_fire}

    def init_state(self, params, n_instances):
        n = params["threshold"].size
        # Fortran order: instances innermost, as the lane-parallel kernel wants it.
        return {"acc": np.zeros((n_instances, n), dtype=self.dtype, order="F")}

    def randomize(self, params, state, rng):
        """Uniform integers in [-threshold, threshold] for cells that can fire, 0 for muscles."""
        acc = state["acc"]
        thr = params["threshold"]
        draw = rng.integers(-thr, thr + 1, size=acc.shape)
        acc[...] = np.where(params["can_fire"], draw, 0)

    def activity(self, params, state):
        """|acc| / threshold, clipped to [0, 1] (1: at or past the firing threshold)."""
        return np.minimum(np.abs(state["acc"]) / params["threshold"], 1.0).astype(np.float32)

    def fired(self, params, state):
        acc = state["acc"]
        return params["can_fire"] & (np.abs(acc) > params["threshold"])

    def update(self, params, state, fired, syn_total, syn_after, stim):
        acc = state["acc"]
        after = syn_after if self.order == "file" else syn_total
        new = np.where(fired, _as_int(after), acc + _as_int(stim) + _as_int(syn_total))
        check_headroom(new, self.dtype)
        acc[...] = new


def _as_int(x: np.ndarray) -> np.ndarray:
    if x.dtype.kind in "iu":
        return x.astype(np.int64, copy=False)
    r = np.rint(x)
    if not np.array_equal(r, x):
        raise SimulationError("busbice cells need integer weights and inputs; got a fractional value")
    return r.astype(np.int64)


def check_headroom(values: np.ndarray, dtype) -> None:
    """Raise if ``values`` do not fit ``dtype`` (int64 intermediates catch int32 overflow)."""
    info = np.iinfo(dtype)
    if values.size and (values.max() > info.max or values.min() < info.min):
        raise SimulationError(
            f"busbice accumulator overflow: a value left the {dtype} range; use dtype int64 or fewer ticks"
        )


# ----------------------------------------------------------------------------------------
# Fused multi-tick kernel for networks that are entirely busbice.
#
# Layout: state (n_instances, n_cells), one row per instance, each row processed by one
# thread (prange). Edges in CSR by presynaptic cell (indptr, post, weight), so a fired cell
# delivers its row of weights: per tick only fired cells cost work (event-driven).
# ----------------------------------------------------------------------------------------


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_busbice_range(
    b_lo,
    b_hi,

    acc,  # (B, N) int32/int64, updated in place
    threshold,  # (N,) int64
    can_fire,  # (N,) bool
    indptr,  # (N+1,) int64 CSR by pre
    post,  # (E,) int64
    weight,  # (E,) int64
    synchronous,  # bool
    left,  # (nl,) int64 cells summed into L, then reset
    right,  # (nr,) int64
    reset_cells,  # (nreset,) int64 union of left and right
    active,  # (T, B) bool: instances that tick (inactive ones keep their state)
    shared_ptr,  # (T+1,) int64 CSR of electrode-fired cells per tick, all instances
    shared_cell,  # (K,) int64
    inst_ptr,  # (T*B+1,) int64 CSR per (tick, instance) or length 1 when unused
    inst_cell,  # (K2,) int64
    inject_ptr,  # (T+1,) int64 CSR of injections per tick (all instances)
    inject_cell,  # (K3,) int64
    inject_value,  # (K3,) int64
    clamp_cell,  # (C,) int64 clamped cells (state held at clamp_value)
    clamp_value,  # (C,) int64
    headroom,  # int64: |a| above this before a tick could overflow within the tick
    rec_cells,  # (R,) int64 cells whose state is recorded
    rec_state,  # (T, B, R) or (0, 0, 0): recorded state after each tick
    rec_fired,  # (T, B, N) bool or (0, 0, 0)
    motor,  # (T, B, 2) int64 or (0, 0, 0): L and R after each tick
    overflow,  # (B, 3) int64 out: tick, cell, value of a detected overflow (tick -1 if none)
):
    n_ticks = active.shape[0]
    n_inst, n_cells = acc.shape
    use_inst = inst_ptr.shape[0] > 1
    for b in range(b_lo, b_hi):
        a = acc[b]
        fired = np.zeros(n_cells, dtype=np.bool_)
        fired_list = np.empty(n_cells, dtype=np.int64)
        stim_mark = np.zeros(n_cells, dtype=np.bool_)
        stim_list = np.empty(n_cells, dtype=np.int64)
        overflow[b, 0] = -1
        for t in range(n_ticks):
            if not active[t, b]:
                if rec_state.shape[0] > 0:
                    for r in range(rec_cells.shape[0]):
                        rec_state[t, b, r] = a[rec_cells[r]]
                if motor.shape[0] > 0:
                    motor[t, b, 0] = 0
                    motor[t, b, 1] = 0
                continue
            for k in range(inject_ptr[t], inject_ptr[t + 1]):
                a[inject_cell[k]] += inject_value[k]
            for k in range(clamp_cell.shape[0]):
                a[clamp_cell[k]] = clamp_value[k]
            # 1. who fires; and the overflow guard (one tick adds at most the headroom).
            n_fired = 0
            for i in range(n_cells):
                v = a[i]
                av = v if v >= 0 else -v
                if av > headroom and overflow[b, 0] < 0:
                    overflow[b, 0] = t
                    overflow[b, 1] = i
                    overflow[b, 2] = b
                f = can_fire[i] and av > threshold[i]
                fired[i] = f
                if f:
                    fired_list[n_fired] = i
                    n_fired += 1
            if overflow[b, 0] >= 0:
                break
            # 2. electrode-fired cells deliver to cells that did not fire (S is a set: a cell
            #    named twice in one tick counts once).
            n_stim = 0
            for k in range(shared_ptr[t], shared_ptr[t + 1]):
                s = shared_cell[k]
                if not stim_mark[s]:
                    stim_mark[s] = True
                    stim_list[n_stim] = s
                    n_stim += 1
            if use_inst:
                q = t * n_inst + b
                for k in range(inst_ptr[q], inst_ptr[q + 1]):
                    s = inst_cell[k]
                    if not stim_mark[s]:
                        stim_mark[s] = True
                        stim_list[n_stim] = s
                        n_stim += 1
            for k in range(n_stim):
                s = stim_list[k]
                stim_mark[s] = False
                for e in range(indptr[s], indptr[s + 1]):
                    i = post[e]
                    if not fired[i]:
                        a[i] += weight[e]
            # 3. fired cells restart from zero, then every fired cell delivers its weights;
            #    a fired target keeps only input from cells later in the sweep (file order).
            for k in range(n_fired):
                a[fired_list[k]] = 0
            for k in range(n_fired):
                j = fired_list[k]
                for e in range(indptr[j], indptr[j + 1]):
                    i = post[e]
                    if synchronous or (not fired[i]) or j > i:
                        a[i] += weight[e]
            for k in range(clamp_cell.shape[0]):
                a[clamp_cell[k]] = clamp_value[k]
            # 4. motor readout, then reset of both lists.
            total_l = 0
            total_r = 0
            for k in range(left.shape[0]):
                total_l += a[left[k]]
            for k in range(right.shape[0]):
                total_r += a[right[k]]
            for k in range(reset_cells.shape[0]):
                a[reset_cells[k]] = 0
            if motor.shape[0] > 0:
                motor[t, b, 0] = total_l
                motor[t, b, 1] = total_r
            if rec_state.shape[0] > 0:
                for r in range(rec_cells.shape[0]):
                    rec_state[t, b, r] = a[rec_cells[r]]
            if rec_fired.shape[0] > 0:
                for i in range(n_cells):
                    rec_fired[t, b, i] = fired[i]


register_model(BusbiceModel())


# ----------------------------------------------------------------------------------------
# Lane-parallel kernel for large batches: the same rule, SIMD across instances.
#
# State is stored cells-major, instances innermost (``accT``: (N, B) C-contiguous; the
# Simulation exposes it as an (B, N) view). Each cell pulls from its in-edges (CSC by post,
# pre sorted so in-edges from earlier and later cells form two runs) with a 0/-1 fired mask:
# ``sum += w & mask`` vectorises over a block of instances, which beats event-driven scatter
# once a block is wide enough for SIMD (many more edges per instance, but 16 lanes at once
# and no unpredictable branches). Blocks of instances are independent and run in parallel.
# ----------------------------------------------------------------------------------------

LANE_BLOCK = 64


@nb.njit(cache=True, inline="always")
def n_lane_blocks(n_instances):
    """Blocks of LANE_BLOCK instances covering ``n_instances``."""
    return (n_instances + LANE_BLOCK - 1) // LANE_BLOCK


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_busbice_lanes_range(
    blk_lo,
    blk_hi,

    accT,  # (N, B) int32/int64, updated in place
    threshold,  # (N,) int64
    can_fire,  # (N,) bool
    in_ptr,  # (N+1,) int64 CSC by post
    in_pre,  # (E,) int64, sorted within each cell
    in_w,  # (E,) same dtype as accT
    in_split,  # (N,) int64: first in-edge whose pre > cell (later in update order)
    out_ptr,  # (N+1,) CSR by pre (for electrode pushes)
    out_post,  # (E,) int64
    out_w,  # (E,) same dtype as accT
    synchronous,
    left,
    right,
    reset_cells,
    active,  # (T, B) bool
    shared_ptr,
    shared_cell,
    inst_ptr,  # (T*B+1,) or length 1
    inst_cell,
    inject_ptr,
    inject_cell,
    inject_value,
    clamp_cell,
    clamp_value,
    headroom,
    rec_cells,
    rec_state,  # (T, B, R) or (0,0,0)
    rec_fired,  # (T, B, N) or (0,0,0)
    motor,  # (T, B, 2) int64
    overflow,  # (n_blocks, 3) out: tick, cell, instance (tick -1 if none)
):
    n_cells, n_inst = accT.shape
    n_ticks = active.shape[0]
    n_blocks = (n_inst + LANE_BLOCK - 1) // LANE_BLOCK
    use_inst = inst_ptr.shape[0] > 1
    zero = accT.dtype.type(0)
    for blk in range(blk_lo, blk_hi):
        b0 = blk * LANE_BLOCK
        b1 = min(n_inst, b0 + LANE_BLOCK)
        L = b1 - b0
        a = np.ascontiguousarray(accT[:, b0:b1])  # contiguous lanes vectorise; written back below
        f = np.zeros((n_cells, L), dtype=accT.dtype)  # 0 or -1 (all bits set)
        e = np.zeros((n_cells, L), dtype=accT.dtype)  # electrode-fired mask
        stim = np.zeros((n_cells, L), dtype=accT.dtype)
        early = np.zeros(L, dtype=accT.dtype)
        late = np.zeros(L, dtype=accT.dtype)
        act = np.zeros(L, dtype=accT.dtype)
        marked = np.zeros(n_cells, dtype=np.bool_)
        any_fired = np.zeros(n_cells, dtype=np.bool_)
        union = np.empty(n_cells, dtype=np.int64)
        overflow[blk, 0] = -1
        for t in range(n_ticks):
            for l in range(L):
                act[l] = -1 if active[t, b0 + l] else 0
            for k in range(inject_ptr[t], inject_ptr[t + 1]):
                c = inject_cell[k]
                for l in range(L):
                    a[c, l] += inject_value[k] & act[l]
            for k in range(clamp_cell.shape[0]):
                for l in range(L):
                    a[clamp_cell[k], l] = clamp_value[k]
            # 1. fired masks and the overflow guard
            bad = False
            for i in range(n_cells):
                thr = threshold[i]
                cf = can_fire[i]
                anyf = zero
                for l in range(L):
                    v = a[i, l]
                    av = v if v >= 0 else -v
                    bad |= av > headroom
                    fl = -1 if (cf and av > thr) else 0
                    f[i, l] = fl
                    anyf |= fl
                any_fired[i] = anyf != 0
            if bad:
                for i in range(n_cells):
                    for l in range(L):
                        v = a[i, l]
                        if (v if v >= 0 else -v) > headroom and overflow[blk, 0] < 0:
                            overflow[blk, 0] = t
                            overflow[blk, 1] = i
                            overflow[blk, 2] = b0 + l
                break
            # 2. electrode input: push from the union of electrode-fired cells of the block
            n_union = 0
            for k in range(shared_ptr[t], shared_ptr[t + 1]):
                s = shared_cell[k]
                for l in range(L):
                    e[s, l] = -1
                if not marked[s]:
                    marked[s] = True
                    union[n_union] = s
                    n_union += 1
            if use_inst:
                for l in range(L):
                    q = t * n_inst + b0 + l
                    for k in range(inst_ptr[q], inst_ptr[q + 1]):
                        s = inst_cell[k]
                        e[s, l] = -1
                        if not marked[s]:
                            marked[s] = True
                            union[n_union] = s
                            n_union += 1
            for u in range(n_union):
                s = union[u]
                for k in range(out_ptr[s], out_ptr[s + 1]):
                    i = out_post[k]
                    w = out_w[k]
                    for l in range(L):
                        stim[i, l] += w & e[s, l]
            # 3. each cell pulls from its in-edges (earlier cells, then later cells)
            for i in range(n_cells):
                for l in range(L):
                    early[l] = zero
                    late[l] = zero
                # (an in-edge whose pre fired in no lane of the block adds nothing: skip it)
                for k in range(in_ptr[i], in_split[i]):
                    j = in_pre[k]
                    if any_fired[j]:
                        w = in_w[k]
                        for l in range(L):
                            early[l] += w & f[j, l]
                for k in range(in_split[i], in_ptr[i + 1]):
                    j = in_pre[k]
                    if any_fired[j]:
                        w = in_w[k]
                        for l in range(L):
                            late[l] += w & f[j, l]
                for l in range(L):
                    fi = f[i, l]
                    old = a[i, l]
                    kept = (late[l] + (early[l] & fi)) if synchronous else late[l]
                    new = (kept & fi) | ((old + early[l] + late[l] + stim[i, l]) & ~fi)
                    a[i, l] = (new & act[l]) | (old & ~act[l])
            for u in range(n_union):
                s = union[u]
                marked[s] = False
                for l in range(L):
                    e[s, l] = zero
                for k in range(out_ptr[s], out_ptr[s + 1]):
                    i = out_post[k]
                    for l in range(L):
                        stim[i, l] = zero
            for k in range(clamp_cell.shape[0]):
                for l in range(L):
                    a[clamp_cell[k], l] = clamp_value[k]
            # 4. motor readout and reset
            for l in range(L):
                total_l = 0
                total_r = 0
                for k in range(left.shape[0]):
                    total_l += a[left[k], l]
                for k in range(right.shape[0]):
                    total_r += a[right[k], l]
                motor[t, b0 + l, 0] = total_l & act[l]
                motor[t, b0 + l, 1] = total_r & act[l]
            for k in range(reset_cells.shape[0]):
                for l in range(L):
                    a[reset_cells[k], l] = a[reset_cells[k], l] & ~act[l]
            if rec_state.shape[0] > 0:
                for l in range(L):
                    for r in range(rec_cells.shape[0]):
                        rec_state[t, b0 + l, r] = a[rec_cells[r], l]
            if rec_fired.shape[0] > 0:
                for l in range(L):
                    for i in range(n_cells):
                        rec_fired[t, b0 + l, i] = f[i, l] != 0 and act[l] != 0
        accT[:, b0:b1] = a


def run_busbice(acc, *args):
    """Event-driven busbice over instance rows, split over threads (see run_busbice_lanes)."""
    n = acc.shape[0]
    k = min(n, nb.get_num_threads())
    if k <= 1:
        _run_busbice_range(0, n, acc, *args)
        return
    pool = _thread_pool()
    futures = [pool.submit(_run_busbice_range, c * n // k, (c + 1) * n // k, acc, *args) for c in range(k)]
    for f in futures:
        f.result()


@nb.njit(cache=True)
def run_busbice_serial(acc, threshold, can_fire, indptr, post, weight, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """Event-driven busbice over instance rows. On the calling thread (no thread start-up cost: small batches, one tick)."""
    _run_busbice_range(0, acc.shape[0], acc, threshold, can_fire, indptr, post, weight, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)


def run_busbice_lanes(accT, *args):
    """Lane-parallel busbice over blocks of LANE_BLOCK instances, blocks split over threads.

    Python threads over the GIL-free block kernel rather than numba's ``parallel=True``:
    numba cannot cache a parallel function that calls this kernel ("dynamic globals"), and
    recompiling it costs 10-20 s in every new process.
    """
    n = int(n_lane_blocks(accT.shape[1]))
    k = min(n, nb.get_num_threads())
    if k <= 1:
        _run_busbice_lanes_range(0, n, accT, *args)
        return
    pool = _thread_pool()
    futures = [pool.submit(_run_busbice_lanes_range, c * n // k, (c + 1) * n // k, accT, *args) for c in range(k)]
    for f in futures:
        f.result()


_POOL = None


def _thread_pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=max(1, nb.get_num_threads()), thread_name_prefix="busbice")
    return _POOL


@nb.njit(cache=True)
def run_busbice_lanes_serial(accT, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """Lane-parallel busbice over blocks of LANE_BLOCK instances. On the calling thread (no thread start-up cost: small batches, one tick)."""
    _run_busbice_lanes_range(0, n_lane_blocks(accT.shape[1]), accT, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)
