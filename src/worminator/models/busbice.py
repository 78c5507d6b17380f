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
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from worminator.errors import ConfigError, SimulationError
from worminator.models.base import NeuronModel, per_cell, register_model
from worminator.models.electrode_sets import electrode_set
from worminator.models.simd import row_ptr as _row_ptr
from worminator.models.simd import splat as _splat
from worminator.models.simd import thread_pool as _thread_pool
from worminator.models.simd import vload as _vload
from worminator.models.simd import vstore as _vstore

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
    #: the compiled closed loop ticks it in loop.fused from Simulation.busbice_plan
    period_loop: ClassVar[str | None] = "fused"
    readout_state: ClassVar[bool] = True  # muscles accumulate, never fire: the readout reads and resets them
    #: Simulation.step runs busbice's own kernels (declared, not inferred from period_loop)
    step_kernels: ClassVar[str | None] = "busbice"
    #: one update per engine tick, no time constant: one tick per closed-loop period
    time_step: ClassVar[str] = "tick"
    state_unit: ClassVar[tuple[str, str] | None] = (
        "a.u.", "Busbice accumulator: dimensionless integer sum of the connectome weights delivered since "
                "the cell last fired (arbitrary units)")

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

    def silenced(self, params, local_index):
        out = dict(params)
        out["can_fire"] = params["can_fire"].copy()
        out["can_fire"][local_index] = False
        return out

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
            n_stim = electrode_set(t, b, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, stim_mark, stim_list)
            for k in range(n_stim):
                s = stim_list[k]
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
# Simulation exposes it as an (B, N) view). A block of LANE_BLOCK = 64 instances is one
# SIMD row per cell; which lanes fired is one 64-bit mask per cell. Each cell pulls from its
# in-edges (CSC by post, pre sorted so in-edges from earlier and later cells form two runs):
# per in-edge, one masked vector add of the weight (``acc += w where fired[pre]``: AVX-512
# ``vpaddw {k}``), the accumulators held in registers, in 16-bit lanes when the network's
# in-weights allow (|sum of in-weights| + |electrode input| < 2**15, checked per call), so
# a 64-lane row is two 512-bit registers. The vector code is emitted directly as LLVM IR
# (numba intrinsics below): written as numba loops, every row access needs a run-time
# aliasing check, which cost more than the arithmetic. Blocks are independent.
# ----------------------------------------------------------------------------------------

LANE_BLOCK = 64  # lanes per block: the width of the fired bit masks (int64)

_I1 = ir.IntType(1)
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_MASK = ir.VectorType(_I1, LANE_BLOCK)


@nb.njit(cache=True, inline="always")
def n_lane_instances(accT, lanes):
    """How many instances a lane-kernel call runs: the mapped ``lanes``, or (none given)
    every column of accT (N, B)."""
    return lanes.shape[0] if lanes.shape[0] else accT.shape[1]


@nb.njit(cache=True, inline="always")
def n_lane_blocks(n_instances):
    """Blocks of LANE_BLOCK instances covering ``n_instances``."""
    return (n_instances + LANE_BLOCK - 1) // LANE_BLOCK


def _lanes(context, dtype):
    """The LLVM vector type of one block row of ``dtype``."""
    return ir.VectorType(context.get_data_type(dtype), LANE_BLOCK)










def _zeros(vty):
    return ir.Constant(vty, [0] * LANE_BLOCK)


_I16 = ir.IntType(16)
_CHUNKS = ir.VectorType(_I16, LANE_BLOCK // 16)
_CHUNK_OF_LANE = ir.Constant(ir.VectorType(_I32, LANE_BLOCK), [lane // 16 for lane in range(LANE_BLOCK)])
# bit (lane % 16) of a 16-bit chunk, as signed i16 constants (1 << 15 is -32768)
_BIT_OF_LANE = ir.Constant(ir.VectorType(_I16, LANE_BLOCK),
                           [(1 << (lane % 16)) - (1 << 16) * (lane % 16 == 15) for lane in range(LANE_BLOCK)])


def _bits(builder, mask):
    """int64 lane bits -> <64 x i1> (bit l is lane l).

    Spelled as broadcast of each 16-bit chunk, AND with the lane's bit and compare, rather
    than a bitcast: without AVX-512 mask registers LLVM lowers that bitcast lane by lane
    (some 200 instructions, spilled), which dominated the per-cell update."""
    chunks = builder.bitcast(mask, _CHUNKS)
    lanes = builder.shuffle_vector(chunks, ir.Constant(_CHUNKS, ir.Undefined), _CHUNK_OF_LANE)
    return builder.icmp_unsigned("!=", builder.and_(lanes, _BIT_OF_LANE), ir.Constant(lanes.type, [0] * LANE_BLOCK))


def _pull(builder, start, fmask_a, mty, pre_a, w_a, lo, hi):
    """start + sum over k in lo..hi-1 of w[k] in the lanes where pre[k] fired.

    fmask_a (N, LANE_BLOCK) holds each cell's fired lanes as all-ones/zero int8 elements
    (mty), sign-extended to the sum dtype: one AND per edge. Expanding the 64-bit masks per
    edge instead costs a broadcast, AND and compare per register on AVX2 (no mask
    registers), which was most of the kernel's time. int8 rather than the sum dtype: the
    rows a pull reads (64 B per in-edge, not 128 B in int16) then stay in L1 (397 cells:
    25 KiB, not 50 KiB), and the widening costs less than the L2 traffic did.

    Summed in int8 (start of that type), the row is used as loaded and each weight cut to
    its low byte: no widening at all (see _lanes_update on when int8 sums are exact)."""
    vty = start.type
    slot = cgutils.alloca_once(builder, vty)  # promoted to registers by LLVM
    builder.store(start, slot)
    with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
        k = builder.add(lo, loop.index)
        j = builder.load(builder.gep(pre_a.data, [k]))
        w = builder.load(builder.gep(w_a.data, [k]))
        if w.type.width > vty.element.width:  # int8 sums: the weight's low byte (it fits)
            w = builder.trunc(w, vty.element)
        m = _vload(builder, _row_ptr(builder, fmask_a, j, mty))
        if mty != vty:
            m = builder.sext(m, vty)
        add = builder.and_(m, _splat(builder, w, vty))
        builder.store(builder.add(builder.load(slot), add), slot)
    return builder.load(slot)


@intrinsic
def _lanes_threshold(typingctx, a, fired, fmask, active, thr, headroom):
    """The threshold pass over every cell i of the block: fired[i] = bits of the active
    lanes with |a[i]| > thr[i], fmask[i] the same lanes as all-ones elements (see _pull).
    thr (N,) in a's dtype; a cell that may not fire has thr = a's max (|a| never exceeds it).
    Returns 1 if some lane of some cell has |a| > headroom, else 0; the lanes are not
    told apart (an idle lane does not tick and so cannot overflow: on 1 the caller looks
    for an active one itself). |min| wraps to min and does not count, as in the row
    kernel (the guard keeps |a| <= max, so min is never reached by ticking).

    One loop in LLVM rather than a call per cell: the overflow guard is then a running
    signed max of |a|, kept in one register (the row's registers folded into it: a
    running max per lane took as many registers as the row, and the pass spilled them
    every cell) and compared once per tick, where a compare, pack and test per cell cost
    about as much as the threshold itself (signed, not unsigned: AVX2 has no unsigned
    64-bit max, and its emulation doubled the cost)."""
    sig = types.int64(a, fired, fmask, active, thr, headroom)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        f_a = context.make_array(sig.args[1])(context, builder, args[1])
        m_a = context.make_array(sig.args[2])(context, builder, args[2])
        t_a = context.make_array(sig.args[4])(context, builder, args[4])
        sv = _lanes(context, sig.args[0].dtype)
        mv = _lanes(context, sig.args[2].dtype)
        hr = context.cast(builder, args[5], sig.args[5], sig.args[0].dtype)
        on = _bits(builder, args[3])
        per, n_pieces = _pieces(sv)
        pty = ir.VectorType(sv.element, per)
        widest = cgutils.alloca_once(builder, pty)  # running max of |a|, promoted to a register
        builder.store(ir.Constant(pty, [0] * per), widest)
        n = cgutils.unpack_tuple(builder, a_a.shape)[0]
        with cgutils.for_range(builder, n) as loop:
            i = loop.index
            v = _vload(builder, _row_ptr(builder, a_a, i, sv))
            av = builder.select(builder.icmp_signed("<", v, _zeros(sv)), builder.sub(_zeros(sv), v), v)
            thr = _splat(builder, builder.load(builder.gep(t_a.data, [i])), sv)
            fl = builder.and_(builder.icmp_signed(">", av, thr), on)
            builder.store(builder.bitcast(fl, _I64), builder.gep(f_a.data, [i]))
            _vstore(builder, builder.sext(fl, mv), _row_ptr(builder, m_a, i, mv))
            # pairwise (a tree, not a chain through the pieces: at int64 each max is an
            # emulated compare and blend, and 16 in a row per cell were a latency chain)
            pieces = [builder.shuffle_vector(av, ir.Constant(sv, ir.Undefined),
                                             ir.Constant(ir.VectorType(_I32, per), list(range(p * per, p * per + per))))
                      for p in range(n_pieces)]
            pieces.append(builder.load(widest))
            while len(pieces) > 1:
                x, y = pieces.pop(0), pieces.pop(0)
                pieces.append(builder.select(builder.icmp_signed(">", x, y), x, y))
            builder.store(pieces[0], widest)
        bad = builder.icmp_signed(">", builder.load(widest), _splat(builder, hr, pty))
        bad = builder.zext(builder.bitcast(bad, ir.IntType(per)), _I64)
        return builder.zext(builder.icmp_unsigned("!=", bad, ir.Constant(_I64, 0)), _I64)

    return sig, codegen


_PIECE_BITS = 256  # one AVX2 register: the update and push work on the state in pieces this wide


def _pieces(sv):
    """(lanes per piece, pieces per row) of the state row type ``sv``."""
    per = max(1, _PIECE_BITS // sv.element.width)
    return per, LANE_BLOCK // per


def _narrow_piece(builder, base, p, per, to):
    """Lanes p*per..(p+1)*per-1 of the narrow row at ``base`` (a pointer to a LANE_BLOCK
    vector), sign-extended to ``to`` elements: one sign-extending load (vpmovsx with a
    memory operand), where widening a whole row held in registers costs a shuffle per
    half-register on top."""
    el = base.type.pointee.element
    pty = ir.VectorType(el, per).as_pointer()
    ptr = builder.bitcast(builder.gep(builder.bitcast(base, el.as_pointer()), [ir.Constant(_I64, p * per)]), pty)
    v = _vload(builder, ptr)
    return builder.sext(v, ir.VectorType(to, per)) if to.width > el.width else v


def _state_piece_ptr(builder, row, p, per):
    el = row.type.pointee.element
    ptr = builder.gep(builder.bitcast(row, el.as_pointer()), [ir.Constant(_I64, p * per)])
    return builder.bitcast(ptr, ir.VectorType(el, per).as_pointer())


@intrinsic
def _lanes_update(typingctx, a, fmask, in_pre, in_w, narrow, lo, split, hi, i, synchronous):
    """a[i] += the pull of its fired in-edges, fired lanes first reset to zero: a fired
    lane keeps the input from later cells (in-edges split..hi; all in-edges when
    synchronous), the others add every fired in-edge. The electrode input is already in
    a[i]'s unfired lanes (see _lanes_push). Idle lanes add nothing: no pre fires in them.

    So a[i] = (a[i] & ~fired) + c with c = late + (early & ~fired) (file order) or late +
    early (synchronous), c summed in in_w's dtype, or in int8 where narrow[i] (the
    |in-weights| of cell i add up to at most 127: no partial sum can leave int8, and the
    pull then ANDs and adds the fired-lane rows as loaded), and c and the fired lanes
    widened to a's dtype piece by piece from memory (a sign-extending load each): the
    select between kept and summed input runs once, at the narrow width, where it ran on
    both widened rows (and the electrode input and the active mask with them)."""
    sig = types.void(a, fmask, in_pre, in_w, narrow, lo, split, hi, i, synchronous)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[1])(context, builder, args[1])
        pre_a = context.make_array(sig.args[2])(context, builder, args[2])
        w_a = context.make_array(sig.args[3])(context, builder, args[3])
        n_a = context.make_array(sig.args[4])(context, builder, args[4])
        lo, split, hi, i, sync = args[5:10]
        sv = _lanes(context, sig.args[0].dtype)
        pv = _lanes(context, sig.args[3].dtype)
        mty = _lanes(context, sig.args[1].dtype)
        per, n_pieces = _pieces(sv)
        frow = _row_ptr(builder, m_a, i, mty)
        f8 = _vload(builder, frow)
        arow = _row_ptr(builder, a_a, i, sv)

        def finish(sum_ty):
            # c = late + (early & ~fired), or late + early; then the row, piece by piece
            late = _pull(builder, _zeros(sum_ty), m_a, mty, pre_a, w_a, split, hi)
            early = _pull(builder, _zeros(sum_ty), m_a, mty, pre_a, w_a, lo, split)
            f = f8 if sum_ty == mty else builder.sext(f8, sum_ty)
            unfired = builder.xor(f, ir.Constant(sum_ty, [-1] * LANE_BLOCK))
            c = builder.add(late, builder.select(sync, early, builder.and_(early, unfired)))
            buf = cgutils.alloca_once(builder, sum_ty)
            _vstore(builder, c, buf)
            for p in range(n_pieces):
                ptr = _state_piece_ptr(builder, arow, p, per)
                old = _vload(builder, ptr)
                fp = _narrow_piece(builder, frow, p, per, sv.element)
                cp = _narrow_piece(builder, buf, p, per, sv.element)
                keep = builder.xor(fp, ir.Constant(fp.type, [-1] * per))
                _vstore(builder, builder.add(builder.and_(old, keep), cp), ptr)

        flag = builder.load(builder.gep(n_a.data, [i]))
        is_narrow = builder.icmp_unsigned("!=", flag, ir.Constant(flag.type, 0))
        with builder.if_else(is_narrow, likely=True) as (then, otherwise):
            with then:
                finish(mty)
            with otherwise:
                finish(pv)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lanes_push(typingctx, a, fmask, lanes, out_post, out_w, lo, hi):
    """a[out_post[k]] += out_w[k] in the lanes set in ``lanes`` where out_post[k] did not
    fire (fmask), k in lo..hi-1: the electrode input, added to the state itself (a fired
    cell loses it, see _lanes_update), so the update reads no electrode-input row and
    nothing is cleared after the tick."""
    sig = types.void(a, fmask, lanes, out_post, out_w, lo, hi)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[1])(context, builder, args[1])
        post_a = context.make_array(sig.args[3])(context, builder, args[3])
        w_a = context.make_array(sig.args[4])(context, builder, args[4])
        sv = _lanes(context, sig.args[0].dtype)
        mty = _lanes(context, sig.args[1].dtype)
        per, n_pieces = _pieces(sv)
        on = builder.sext(_bits(builder, args[2]), mty)
        buf = cgutils.alloca_once(builder, mty)
        lo, hi = args[5], args[6]
        with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
            k = builder.add(lo, loop.index)
            w = context.cast(builder, builder.load(builder.gep(w_a.data, [k])), sig.args[4].dtype, sig.args[0].dtype)
            r = builder.load(builder.gep(post_a.data, [k]))
            f8 = _vload(builder, _row_ptr(builder, m_a, r, mty))
            _vstore(builder, builder.and_(on, builder.xor(f8, ir.Constant(mty, [-1] * LANE_BLOCK))), buf)
            arow = _row_ptr(builder, a_a, r, sv)
            ws = _splat(builder, w, ir.VectorType(sv.element, per))
            for p in range(n_pieces):
                ptr = _state_piece_ptr(builder, arow, p, per)
                mp = _narrow_piece(builder, buf, p, per, sv.element)
                _vstore(builder, builder.add(_vload(builder, ptr), builder.and_(mp, ws)), ptr)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lanes_sum(typingctx, a, rows, out):
    """out[:] = sum over r in rows of a[r] (per lane, in out's dtype)."""
    sig = types.void(a, rows, out)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        r_a = context.make_array(sig.args[1])(context, builder, args[1])
        o_a = context.make_array(sig.args[2])(context, builder, args[2])
        sv = _lanes(context, sig.args[0].dtype)
        ov = _lanes(context, sig.args[2].dtype)
        slot = cgutils.alloca_once(builder, ov)
        builder.store(_zeros(ov), slot)
        with cgutils.for_range(builder, cgutils.unpack_tuple(builder, r_a.shape)[0]) as loop:
            v = _vload(builder, _row_ptr(builder, a_a, builder.load(builder.gep(r_a.data, [loop.index])), sv))
            if ov.element.width > sv.element.width:
                v = builder.sext(v, ov)
            builder.store(builder.add(builder.load(slot), v), slot)
        _vstore(builder, builder.load(slot), builder.bitcast(o_a.data, ov.as_pointer()))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lanes_reset(typingctx, a, rows, idle):
    """a[r] = 0 in the active lanes, for r in rows. idle: (LANE_BLOCK,) of a's dtype,
    all-ones in the idle lanes, zero in the active ones (an AND and a plain store: see
    _lanes_update on masked stores)."""
    sig = types.void(a, rows, idle)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        r_a = context.make_array(sig.args[1])(context, builder, args[1])
        i_a = context.make_array(sig.args[2])(context, builder, args[2])
        sv = _lanes(context, sig.args[0].dtype)
        keep = _vload(builder, builder.bitcast(i_a.data, sv.as_pointer()))
        with cgutils.for_range(builder, cgutils.unpack_tuple(builder, r_a.shape)[0]) as loop:
            p = _row_ptr(builder, a_a, builder.load(builder.gep(r_a.data, [loop.index])), sv)
            _vstore(builder, builder.and_(keep, _vload(builder, p)), p)
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(cache=True, boundscheck=False, nogil=True)
def sums_fit_int16(in_ptr, in_w):
    """Whether the lane kernel may sum in 16 bits: every cell's |in-weights| add up to
    less than 2**14 (network input plus electrode input then stays below 2**15)."""
    widest = 0
    for i in range(in_ptr.shape[0] - 1):
        s = 0
        for k in range(in_ptr[i], in_ptr[i + 1]):
            w = in_w[k]
            s += w if w >= 0 else -w
        widest = max(widest, s)
    return 2 * widest < 32768


# inline="always": a thin wrapper; as a function of its own, LLVM would re-optimise and
# emit the whole lane kernel linked into it once more before the closed loop does.
@nb.njit(cache=True, boundscheck=False, nogil=True, inline="always")
def tick_lanes(accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous,
               left, right, reset_cells, headroom, inst_ptr, inst_cell, active, motor, overflow):
    """One tick of the instances ``lanes`` (columns of accT (N, B); empty: all B, in
    place, where ``active`` masks the idle ones), lane k firing the
    electrode cells inst_cell[inst_ptr[k]:inst_ptr[k+1]]; the closed loop's brain tick.

    in_w, out_w: already in the sum dtype (int16 where :func:`sums_fit_int16`, else the
    state's). active: (1, n) bool, the lanes that tick; motor: (1, n, 2) out; overflow:
    (blocks, 3) out, as for ``_run_busbice_lanes_range`` (instance = position in ``lanes``).
    """
    z1 = np.zeros(2, np.int64)
    e = np.zeros(0, np.int64)
    ev = np.zeros(0, accT.dtype)
    _lanes_blocks(0, n_lane_blocks(n_lane_instances(accT, lanes)), accT, lanes, threshold, can_fire, in_ptr, in_pre,
                  in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, z1, e,
                  inst_ptr, inst_cell, z1, e, ev, e, ev, headroom, e, np.zeros((0, 0, 0), accT.dtype),
                  np.zeros((0, 0, 0), np.bool_), motor, overflow)


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_busbice_lanes_range(
    blk_lo,
    blk_hi,
    accT,  # (N, B) int32/int64, updated in place
    lanes,  # (n,) int64: the instances (columns of accT) to run, or empty for all B
    threshold,  # (N,) int64
    can_fire,  # (N,) bool
    in_ptr,  # (N+1,) int64 CSC by post
    in_pre,  # (E,) int64, sorted within each cell
    in_w,  # (E,) integer weights
    in_split,  # (N,) int64: first in-edge whose pre > cell (later in update order)
    out_ptr,  # (N+1,) CSR by pre (for electrode pushes)
    out_post,  # (E,) int64
    out_w,  # (E,) integer weights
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
    """Blocks blk_lo..blk_hi-1 of LANE_BLOCK instances, all ticks (see the section comment).

    With ``lanes``, instance k of every per-instance array (active, inst_ptr, motor, ...)
    is column ``lanes[k]`` of accT: the closed loop ticks only the robots not busy with a
    motor program, without gathering their state into a batch of its own first.

    Sums run in 16 bits when every cell's |in-weights| sum to less than 2**14 (so that
    network input plus electrode input stays below 2**15), else in the weights' dtype.
    """
    _lanes_range(np.zeros(0, np.int64), blk_lo, blk_hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_busbice_lanes_claimed(claim, n_blocks, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """_run_busbice_lanes_range over blocks 0..n_blocks-1 claimed one at a time from the
    shared counter claim (1,) (zero before the call's first thread starts): the threads of
    one call share the blocks as they go, so a thread the host holds back runs fewer of
    them, where a fixed half each left the other thread idle until the slow one finished."""
    _lanes_range(claim, 0, n_blocks, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _lanes_range(claim, blk_lo, blk_hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """The dispatch of _run_busbice_lanes_range: blocks blk_lo..blk_hi-1, or (claim (1,))
    each block claimed from claim[0] up to blk_hi."""
    if sums_fit_int16(in_ptr, in_w) and accT.itemsize > 2 and active.shape[0] > 1:
        # several ticks: each block on an int16 copy while its values allow (the copy is
        # made anyway, see _lanes_blocks)
        _lanes_blocks_narrow(blk_lo, blk_hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w.astype(np.int16),
                             in_split, out_ptr, out_post, out_w.astype(np.int16), synchronous, left, right, reset_cells,
                             active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell,
                             inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor,
                             overflow, claim)
        return
    blk = _claim(claim) if claim.shape[0] else blk_lo
    hi = blk + 1 if claim.shape[0] else blk_hi
    while blk < blk_hi:
        if sums_fit_int16(in_ptr, in_w):
            _lanes_blocks(blk, hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w.astype(np.int16), in_split,
                          out_ptr, out_post, out_w.astype(np.int16), synchronous, left, right, reset_cells, active,
                          shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value,
                          clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)
        else:
            _lanes_blocks(blk, hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w.astype(accT.dtype),
                          in_split, out_ptr, out_post, out_w.astype(accT.dtype), synchronous, left, right,
                          reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell,
                          inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor,
                          overflow)
        if not claim.shape[0]:
            break
        blk = _claim(claim)
        hi = blk + 1


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _stable_by(keys, idx, out, count):
    """out = idx stably sorted by keys[idx] (a counting sort; keys in 0..count.size-2,
    count (K+1,) scratch)."""
    count[:] = 0
    for r in range(idx.shape[0]):
        count[keys[idx[r]] + 1] += 1
    for k in range(1, count.shape[0]):
        count[k] += count[k - 1]
    for r in range(idx.shape[0]):
        c = idx[r]
        out[count[keys[c]]] = c
        count[keys[c]] += 1


@nb.njit(cache=True, boundscheck=False, nogil=True)
def update_order(in_ptr, in_split):
    """The order the lane kernel updates cells in: by (later, earlier) in-degree, stably
    (cell index breaking ties), so (N,) int64.

    Not by index: the update reads only fmask and its own row, so the order
    cannot change a result, and runs of equal trip counts let the branch predictor learn
    the two pull loops' exits (mispredicted at nearly every cell in index order). Two
    counting-sort passes (earlier, then later in-degree: O(N + in-degree)) rather than an
    argsort: this runs once per call, and the closed loop calls once per period per thread."""
    n = in_split.shape[0]
    late = in_ptr[1:] - in_split
    early = in_split - in_ptr[:-1]
    widest = 0
    for i in range(n):
        widest = max(widest, late[i], early[i])
    count = np.empty(widest + 2, dtype=np.int64)
    by_early = np.empty(n, dtype=np.int64)
    _stable_by(early, np.arange(n), by_early, count)
    order = np.empty(n, dtype=np.int64)
    _stable_by(late, by_early, order, count)
    return order


@nb.njit(cache=True, boundscheck=False, nogil=True, inline="always")
def int8_sum_cells(in_ptr, in_w):
    """(N,) bool: the cells whose |in-weights| sum to at most 127, whose pull may sum in
    int8 (see _lanes_update). Each cell's sum is a loop over a view from 0, which LLVM
    vectorises (a loop over in_ptr's range wrapped every index)."""
    n_cells = in_ptr.shape[0] - 1
    narrow = np.empty(n_cells, dtype=np.bool_)
    for i in range(n_cells):
        seg = in_w[in_ptr[i]:in_ptr[i + 1]]
        widest = 0
        for k in range(seg.shape[0]):
            w = np.int64(seg[k])
            widest += max(w, -w)
        narrow[i] = widest <= 127
    return narrow


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _lanes_blocks(blk_lo, blk_hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w,
                  synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell,
                  inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state,
                  rec_fired, motor, overflow):
    n_cells = accT.shape[0]
    mapped = lanes.shape[0] > 0
    n_inst = n_lane_instances(accT, lanes)
    # thresholds and headroom clipped into the state's range (same comparisons on |a|)
    top = np.iinfo(accT.dtype).max
    # (a cell that may not fire gets the top: |a| <= top, or negative for |min|, never exceeds it)
    thr = np.empty(n_cells, dtype=accT.dtype)
    for i in range(n_cells):
        x = min(threshold[i], top)
        thr[i] = max(x, -top) if can_fire[i] else top
    room = max(min(headroom, top), 0)
    # Scratch allocated once per call, not per block: a one-tick call (the closed loop)
    # would otherwise spend more on allocating and zeroing than on the tick. The closed
    # loop pays this set-up once per period per thread, so only what is read before it is
    # written is zeroed: every tick leaves electrode as it found it (zero); fired and
    # fmask are written for every cell by the threshold pass before the pull reads them,
    # totals by _lanes_sum, padded and cols by the block copy.
    fired = np.empty(n_cells, dtype=np.int64)  # lane bits
    fmask = np.empty((n_cells, LANE_BLOCK), dtype=np.int8)  # the same lanes, all-ones elements (see _pull)
    order = update_order(in_ptr, in_split)
    electrode = np.zeros(n_cells, dtype=np.int64)  # lane bits of electrode-fired cells
    totals = np.empty((2, LANE_BLOCK), dtype=np.int64)
    union = np.empty(n_cells + 1, dtype=np.int64)  # see _join
    # cells whose pull may sum in int8 (see _lanes_update). This runs once per call, and
    # the closed loop calls once per period per thread: each cell's sum is a loop over a
    # view from 0, which LLVM vectorises (a loop over in_ptr's range wrapped every index,
    # and an int8 copy of the weights with it cost ~6 us a call)
    narrow = int8_sum_cells(in_ptr, in_w)
    # One tick runs on the state in place (rows of the view are strided); several ticks run
    # on a contiguous copy of the block, which stays in cache from tick to tick (the
    # strided rows, 8 B x n_inst apart, would collide in the cache's sets).
    in_place = active.shape[0] == 1 and not mapped
    padded = np.empty((n_cells if n_inst % LANE_BLOCK or not in_place else 0, LANE_BLOCK), dtype=accT.dtype)
    cols = np.empty(LANE_BLOCK, dtype=np.int64)
    for blk in range(blk_lo, blk_hi):
        b0 = blk * LANE_BLOCK
        n_lanes = min(n_inst, b0 + LANE_BLOCK) - b0
        overflow[blk, 0] = -1
        if n_lanes == LANE_BLOCK and in_place:
            _block_ticks(accT[:, b0:b0 + LANE_BLOCK], blk, b0, n_lanes, n_inst, thr, room, can_fire, in_ptr, in_pre,
                         in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active,
                         shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value,
                         clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow, fired,
                         electrode, totals, union, fmask, order, narrow, 0, False, False)
        else:
            # the block's state columns; padding lanes (of a last, partial block) stay
            # inactive and zero
            for l in range(n_lanes):
                cols[l] = lanes[b0 + l] if mapped else b0 + l
            for i in range(n_cells):
                for l in range(LANE_BLOCK):
                    padded[i, l] = accT[i, cols[l]] if l < n_lanes else 0
            # padded[:, :] is typed as a strided view like the in-place one above: one
            # compiled _block_ticks, not one per layout
            _block_ticks(padded[:, :], blk, b0, n_lanes, n_inst, thr, room, can_fire, in_ptr, in_pre, in_w, in_split,
                         out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr,
                         shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell,
                         clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow, fired, electrode,
                         totals, union, fmask, order, narrow, 0, False, False)
            for i in range(n_cells):
                for l in range(n_lanes):
                    accT[i, cols[l]] = padded[i, l]


@intrinsic
def _claim(typingctx, counter):
    """counter[0] += 1, atomically; the value before (the next block for the calling thread)."""
    sig = types.int64(counter)

    def codegen(context, builder, sig, args):
        c_a = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", c_a.data, ir.Constant(_I64, 1), "monotonic")

    return sig, codegen


@nb.njit(cache=True, inline="always")
def _next_block(claim, blk):
    """The block to run after ``blk``: the next one claimed from claim[0] (shared by the
    threads of one call: a thread the host holds back takes fewer blocks), or blk + 1 where
    claim is empty (a fixed range)."""
    return _claim(claim) if claim.shape[0] else blk + 1


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _lanes_blocks_narrow(blk_lo, blk_hi, accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr,
                         out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell,
                         inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom,
                         rec_cells, rec_state, rec_fired, motor, overflow, claim):
    """_lanes_blocks (always on a copy of each block) for int16 sums (in_w, out_w int16) and a
    wider state: a block whose every value v has |v| <= room16 ticks on an int16 copy, half
    the vector width of an int32 row in the threshold pass, the update and the pushes
    (the closed loop's narrow layout, loop/fused.py, does the same per period).

    room16 = 32767 less what one tick may add (top - headroom: the network's and electrode
    input, with the largest injection, as Simulation computes headroom) and less the
    largest sum of |injections| of one tick: while the threshold pass finds every |a| <=
    room16 (its overflow guard, run with room16), the tick's pushes and pulls and the next
    tick's injections and clamps stay inside int16, so every int16 value is the wide
    state's. When the guard trips (tick t), the block is widened and goes on from tick t's
    threshold pass in the state's dtype, where the real headroom guards it, as in
    _lanes_blocks: the same results, overflow reports included. A block that does not fit
    at the start runs wide throughout; clamp values past room16 turn the narrow copy off."""
    n_cells = accT.shape[0]
    n_inst = n_lane_instances(accT, lanes)
    mapped = lanes.shape[0] > 0
    top = np.iinfo(accT.dtype).max
    thr = np.empty(n_cells, dtype=accT.dtype)
    thr16 = np.empty(n_cells, dtype=np.int16)
    for i in range(n_cells):
        x = min(threshold[i], top)
        thr[i] = max(x, -top) if can_fire[i] else top
        y = min(threshold[i], np.int64(32767))
        thr16[i] = max(y, np.int64(-32767)) if can_fire[i] else np.int16(32767)
    room = max(min(headroom, top), 0)
    injected = np.int64(0)
    for t in range(inject_ptr.shape[0] - 1):
        tick_sum = np.int64(0)
        for k in range(inject_ptr[t], inject_ptr[t + 1]):
            v = np.int64(inject_value[k])
            tick_sum += max(v, -v)
        injected = max(injected, tick_sum)
    room16 = np.int64(32767) - (np.int64(top) - np.int64(headroom)) - injected
    for k in range(clamp_value.shape[0]):
        v = np.int64(clamp_value[k])
        if v > room16 or v < -room16:
            room16 = np.int64(-1)
    fired = np.empty(n_cells, dtype=np.int64)
    fmask = np.empty((n_cells, LANE_BLOCK), dtype=np.int8)
    order = update_order(in_ptr, in_split)
    electrode = np.zeros(n_cells, dtype=np.int64)
    totals = np.empty((2, LANE_BLOCK), dtype=np.int64)
    union = np.empty(n_cells + 1, dtype=np.int64)
    narrow = int8_sum_cells(in_ptr, in_w)
    padded = np.empty((n_cells, LANE_BLOCK), dtype=accT.dtype)
    pad16 = np.empty((n_cells, LANE_BLOCK), dtype=np.int16)
    cols = np.empty(LANE_BLOCK, dtype=np.int64)
    blk = _claim(claim) if claim.shape[0] else blk_lo
    while blk < blk_hi:
        b0 = blk * LANE_BLOCK
        n_lanes = min(n_inst, b0 + LANE_BLOCK) - b0
        overflow[blk, 0] = -1
        for l in range(n_lanes):
            cols[l] = lanes[b0 + l] if mapped else b0 + l
        fits = room16 >= 0
        for i in range(n_cells):
            for l in range(LANE_BLOCK):
                v = np.int64(accT[i, cols[l]]) if l < n_lanes else np.int64(0)
                fits &= (v <= room16) & (v >= -room16)
                pad16[i, l] = np.int16(v)
        t_stop = np.int64(0)
        if fits:
            t_stop = _block_ticks(pad16[:, :], blk, b0, n_lanes, n_inst, thr16, room16, can_fire, in_ptr, in_pre, in_w,
                                  in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active,
                                  shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value,
                                  clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow,
                                  fired, electrode, totals, union, fmask, order, narrow, 0, False, True)
            if t_stop < 0:
                for i in range(n_cells):
                    for l in range(n_lanes):
                        accT[i, cols[l]] = pad16[i, l]
                blk = _next_block(claim, blk)
                continue
            for i in range(n_cells):
                for l in range(LANE_BLOCK):
                    padded[i, l] = pad16[i, l]
        else:
            for i in range(n_cells):
                for l in range(LANE_BLOCK):
                    padded[i, l] = accT[i, cols[l]] if l < n_lanes else 0
        _block_ticks(padded[:, :], blk, b0, n_lanes, n_inst, thr, room, can_fire, in_ptr, in_pre, in_w, in_split,
                     out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell,
                     inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom,
                     rec_cells, rec_state, rec_fired, motor, overflow, fired, electrode, totals, union, fmask, order,
                     narrow, t_stop, fits, False)
        for i in range(n_cells):
            for l in range(n_lanes):
                accT[i, cols[l]] = padded[i, l]
        blk = _next_block(claim, blk)


@nb.njit(cache=True, inline="always")
def _join(bits, cells, n, s, lanes):
    """bits[s] |= lanes; s appended to cells[:n] if that made bits[s] non-zero (cells
    needs a slot past the last member: written always, kept only then); the new length."""
    old = bits[s]
    new = old | lanes
    bits[s] = new
    cells[n] = s
    return n + ((old == 0) & (new != 0))


@intrinsic
def _join_lanes(typingctx, bits, cells, n, inst_ptr, inst_cell, q0, n_lanes, act):
    """_join of every per-instance electrode event of the block's lanes: lane l (active in
    act) contributes inst_cell[inst_ptr[q0 + l]:inst_ptr[q0 + l + 1]]; the union's new
    length. One LLVM loop nest: written in numba, the two loops kept every pointer and
    length of the tick spilled on the stack and wrapped each index for negative values,
    some 30 instructions per event."""
    sig = types.int64(bits, cells, n, inst_ptr, inst_cell, q0, n_lanes, act)

    def codegen(context, builder, sig, args):
        b_a = context.make_array(sig.args[0])(context, builder, args[0])
        c_a = context.make_array(sig.args[1])(context, builder, args[1])
        p_a = context.make_array(sig.args[3])(context, builder, args[3])
        e_a = context.make_array(sig.args[4])(context, builder, args[4])
        q0, n_lanes, act = args[5], args[6], args[7]
        size = cgutils.alloca_once(builder, _I64)
        builder.store(args[2], size)
        one = ir.Constant(_I64, 1)
        with cgutils.for_range(builder, n_lanes) as lane:
            l = lane.index
            bit = builder.shl(builder.and_(builder.lshr(act, l), one), l)
            q = builder.add(q0, l)
            lo = builder.load(builder.gep(p_a.data, [q]))
            hi = builder.load(builder.gep(p_a.data, [builder.add(q, one)]))
            with cgutils.for_range(builder, builder.sub(hi, lo)) as event:
                cell = builder.load(builder.gep(e_a.data, [builder.add(lo, event.index)]))
                slot = builder.gep(b_a.data, [cell])
                old = builder.load(slot)
                new = builder.or_(old, bit)
                builder.store(new, slot)
                n = builder.load(size)
                builder.store(cell, builder.gep(c_a.data, [n]))
                first = builder.and_(builder.icmp_signed("==", old, ir.Constant(_I64, 0)),
                                     builder.icmp_signed("!=", new, ir.Constant(_I64, 0)))
                builder.store(builder.add(n, builder.zext(first, _I64)), size)
        return builder.load(size)

    return sig, codegen


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _block_ticks(a, blk, b0, n_lanes, n_inst, thr, room, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post,
                 out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell,
                 inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state,
                 rec_fired, motor, overflow, fired, electrode, totals, union, fmask, order, narrow, t_first=0,
                 resume=False, narrow_state=False):
    """Ticks t_first.. of one block: ``a`` (N, LANE_BLOCK) is its state (a view of the batch's
    or a padded copy); lanes n_lanes.. are padding. Returns -1, or with ``narrow_state``
    (``a`` an int16 copy of a wider state, ``room`` its guard: see _lanes_blocks_narrow) the
    tick at whose threshold pass some |a| passed the guard, its injections and clamps
    already applied: the caller widens the block and goes on from there with ``resume``
    (tick t_first's injections are then not added again; a clamp is idempotent)."""
    n_cells = a.shape[0]
    n_ticks = active.shape[0]
    use_inst = inst_ptr.shape[0] > 1
    one = np.int64(1)
    total_l = totals[0]
    total_r = totals[1]
    idle_lanes = np.zeros(LANE_BLOCK, dtype=a.dtype)  # all-ones in the idle lanes
    for t in range(t_first, n_ticks):
        act = np.int64(0)
        for l in range(LANE_BLOCK):
            on = l < n_lanes and active[t, b0 + l]
            if on:
                act |= one << l
            idle_lanes[l] = 0 if on else -1
        for k in range(inject_ptr[t], inject_ptr[t + 1] if not (resume and t == t_first) else inject_ptr[t]):
            c = inject_cell[k]
            for l in range(n_lanes):
                if (act >> l) & 1:
                    a[c, l] += inject_value[k]
        # clamps hold the active lanes only: an idle instance keeps its whole state, as in
        # the row kernel (else results with clamps would depend on which kernel runs)
        for k in range(clamp_cell.shape[0]):
            for l in range(n_lanes):
                if (act >> l) & 1:
                    a[clamp_cell[k], l] = clamp_value[k]
        # 1. fired lanes of every cell, and the overflow guard
        if (_lanes_threshold(a, fired, fmask, act, thr, room) != 0) | (headroom < 0):
            if narrow_state:
                return t
            # some lane may be past the headroom: an active one stops the block here (an
            # idle one, which does not tick, does not)
            for i in range(n_cells):
                for l in range(n_lanes):
                    v = a[i, l]
                    if (act >> l) & 1 and (v if v >= 0 else -v) > headroom and overflow[blk, 0] < 0:
                        overflow[blk, 0] = t
                        overflow[blk, 1] = i
                        overflow[blk, 2] = b0 + l
            if overflow[blk, 0] >= 0 or headroom < 0:
                return -1
        # 2. electrode input: the lanes of each electrode-fired cell (a set per lane),
        #    then one masked push of its out-weights into the targets' unfired lanes
        # Per event an OR of its lanes into the cell's bits; a cell joins the union when its
        # bits first become non-zero, appended without a branch (a membership test and
        # branch per event cost ~19 ns per event; a scan of every cell after, the next
        # version, ~10% of the tick). Each cell joins at most once: union has room for
        # every cell and the one slot written past the last.
        n_union = 0
        for k in range(shared_ptr[t], shared_ptr[t + 1]):
            n_union = _join(electrode, union, n_union, shared_cell[k], act)
        if use_inst:
            n_union = _join_lanes(electrode, union, n_union, inst_ptr, inst_cell, t * n_inst + b0, n_lanes, act)
        for u in range(n_union):
            s = union[u]
            _lanes_push(a, fmask, electrode[s], out_post, out_w, out_ptr[s], out_ptr[s + 1])
        # 3. every cell pulls from its fired in-edges and updates
        for r in range(n_cells):
            i = order[r]
            _lanes_update(a, fmask, in_pre, in_w, narrow, in_ptr[i], in_split[i], in_ptr[i + 1], i, synchronous)
        for u in range(n_union):
            s = union[u]
            electrode[s] = 0
        for k in range(clamp_cell.shape[0]):
            for l in range(n_lanes):
                if (act >> l) & 1:
                    a[clamp_cell[k], l] = clamp_value[k]
        # 4. motor readout and reset
        _lanes_sum(a, left, total_l)
        _lanes_sum(a, right, total_r)
        for l in range(n_lanes):
            on = (act >> l) & 1
            motor[t, b0 + l, 0] = total_l[l] if on else 0
            motor[t, b0 + l, 1] = total_r[l] if on else 0
        _lanes_reset(a, reset_cells, idle_lanes)
        if rec_state.shape[0] > 0:
            for l in range(n_lanes):
                for r in range(rec_cells.shape[0]):
                    rec_state[t, b0 + l, r] = a[rec_cells[r], l]
        if rec_fired.shape[0] > 0:
            for l in range(n_lanes):
                for i in range(n_cells):
                    rec_fired[t, b0 + l, i] = (fired[i] >> l) & 1
    return -1


def run_busbice(acc, *args):
    """Event-driven busbice over instance rows, split over threads (see run_busbice_lanes)."""
    n = acc.shape[0]
    k = min(n, nb.get_num_threads())
    if k <= 1:
        _run_busbice_range(0, n, acc, *args)
        return
    pool = _thread_pool()
    futures = [pool.submit(_run_busbice_range, c * n // k, (c + 1) * n // k, acc, *args) for c in range(1, k)]
    _run_busbice_range(0, n // k, acc, *args)
    for f in futures:
        f.result()


@nb.njit(cache=True)
def run_busbice_serial(acc, threshold, can_fire, indptr, post, weight, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """Event-driven busbice over instance rows. On the calling thread (no thread start-up cost: small batches, one tick)."""
    _run_busbice_range(0, acc.shape[0], acc, threshold, can_fire, indptr, post, weight, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)


def run_busbice_lanes(accT, lanes, *args):
    """Lane-parallel busbice over blocks of LANE_BLOCK instances, blocks split over threads
    (``lanes``: see ``_run_busbice_lanes_range``).

    Python threads over the GIL-free block kernel rather than numba's ``parallel=True``:
    numba cannot cache a parallel function that calls this kernel ("dynamic globals"), and
    recompiling it costs 10-20 s in every new process.
    """
    n = int(n_lane_blocks(n_lane_instances(accT, lanes)))
    k = min(n, nb.get_num_threads())
    if k <= 1:
        _run_busbice_lanes_range(0, n, accT, lanes, *args)
        return
    # the calling thread runs blocks itself too: one thread hand-off fewer. The blocks are
    # claimed one at a time from a shared counter (see _run_busbice_lanes_claimed)
    pool = _thread_pool()
    claim = np.zeros(1, np.int64)
    futures = [pool.submit(_run_busbice_lanes_claimed, claim, n, accT, lanes, *args) for _ in range(1, k)]
    _run_busbice_lanes_claimed(claim, n, accT, lanes, *args)
    for f in futures:
        f.result()




@nb.njit(cache=True)
def run_busbice_lanes_serial(accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow):
    """Lane-parallel busbice over blocks of LANE_BLOCK instances. On the calling thread (no thread start-up cost: small batches, one tick)."""
    _run_busbice_lanes_range(0, n_lane_blocks(n_lane_instances(accT, lanes)), accT, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left, right, reset_cells, active, shared_ptr, shared_cell, inst_ptr, inst_cell, inject_ptr, inject_cell, inject_value, clamp_cell, clamp_value, headroom, rec_cells, rec_state, rec_fired, motor, overflow)


def _guard_kernel_cache() -> None:
    # the kernels compile in electrode_sets' helper and emit simd's vector code, but numba's
    # cache keys on this file only (see worminator.kernel_cache)
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("models.busbice", "models.electrode_sets", "models.simd")]
    kernel_cache.refresh([_run_busbice_range], sources, ("busbice",), "busbice")


_guard_kernel_cache()
