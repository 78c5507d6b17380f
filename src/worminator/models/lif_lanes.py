"""Lane-parallel kernel of the lif model for wide batches: SIMD across blocks of instances.

The same tick as :func:`worminator.models.lif.run_lif`, operation for operation, so results
are bit-identical: a block of LIF_LANES = 64 instances keeps each cell's v as one row of 64
doubles (instances innermost) and which lanes fired as a bit mask per cell.

1. integrate every cell (held where refractory) and set its fired mask; a fired lane is
   reset there and then (v = v_reset) and starts its refractory period;
2. each cell pulls its fired in-edges, pre cells ascending, one masked vector add per edge
   (``v += w where fired[pre] and not fired[i]``): the additions reach each target in the
   order the event-driven kernel makes them (fired cells ascending, out-edges in CSR
   order), and a lane whose pre did not fire is left untouched, so the floating-point sums
   are the same; a target's fired lane takes none (the event-driven kernel's reset after
   the deliveries discards them);
3. electrode-fired cells deliver per lane, in the order of the electrode set, skipping
   the targets' fired lanes likewise.

Only v is kept per lane (a row of doubles per cell); a lane's refractory count and spike
count are bit slices over the block's lanes (bit l of slice k of a cell: bit k of lane l's
value), counted down and up by scalar bit operations per cell, and decoded into
``refractory_left`` and ``spike_count`` at the end of the call (int64 rows of both
tripled the tick's traffic through L2 at 32 lanes).

The vector code is LLVM IR through numba intrinsics, as in the busbice lane kernel (whose
helpers it shares): plain numba loops over rows need run-time aliasing checks per row. It
works on 4-lane chunks (one AVX2 register of doubles), not whole 64-lane rows: without
AVX-512, LLVM turns <64 x i1> masks into per-bit inserts and extracts and a
load-select-store into a masked store (vmaskmovpd), which made the kernel ~2x slower on an
AVX2 AMD EPYC.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.cpython.unsafe.numbers import trailing_zeros
from numba.extending import intrinsic

from worminator.models.electrode_sets import electrode_set
from worminator.models.simd import row_ptr as _row_ptr
from worminator.models.simd import splat as _splat
from worminator.models.simd import thread_pool as _thread_pool
from worminator.models.simd import vload as _vload
from worminator.models.simd import vstore as _vstore

#: instances per block at most: one row of doubles per cell. A narrower block (a batch of 64
#: on two threads: two of 32, see lane_split) works on its 16-lane groups only; per
#: instance it costs ~1.25x a full block (per-edge and per-cell work over fewer lanes)
LIF_LANES = 64

_I32 = ir.IntType(32)
_I64 = ir.IntType(64)


@nb.njit(cache=True, inline="always")
def n_lif_blocks(n_instances):
    return (n_instances + LIF_LANES - 1) // LIF_LANES


def _lanes(context, dtype):
    return ir.VectorType(context.get_data_type(dtype), LIF_LANES)


#: lanes per SIMD chunk of the AVX2-friendly intrinsics: one ymm of doubles. Whole 64-lane
#: rows with <64 x i1> masks compile, without AVX-512, to per-bit inserts and extracts
#: (~200 instructions per row) and to masked stores (slow on AMD); 4-lane chunks turn a
#: mask into vpand + vpcmpeqq and back into one vmovmskpd
CHUNK = 4
#: chunks the pull keeps in registers per pass over a cell's in-edges (one accumulator each)
PULL_GROUP = 8
#: lanes of a group: a block's lanes are worked on in whole groups (a block of 32 instances
#: costs half the vector work of a full one)
GROUP_CHUNKS = 4
GROUP_LANES = GROUP_CHUNKS * CHUNK
#: the pull reads a cell's in-edges directly (no compaction of the dead ones) where at least
#: this many eighths of them were live in the previous tick, in rows of up to PULL_GROUP
#: chunks (32 lanes: a batch of 64 on two threads), which the pull covers in one pass: a dead
#: edge then costs its vector work, ~2.5x what compacting an edge costs. 5 eighths measured
#: best (lif_vs_brian2's network and input, one 32-lane block, one thread: 23.3 -> 22.3 ms
#: CPU; in one process, interleaved: 1.04x). Wider rows always compact (_lif_pull, as
#: before): over two passes a dead edge costs twice that and each pass reads the edges again
#: (7 eighths measured ~1% slower at 64 lanes)
DIRECT_EIGHTHS = 5


def _opaque(builder, value):
    """``value``, through an empty inline-asm register move LLVM cannot see into: stops it
    from turning ``store(select(m, load(p), x), p)`` into a masked store (vmaskmovpd, ~10x
    slower than a blend and a plain store on AMD Zen)."""
    if not _target_has_avx():  # no masked stores to avoid, and no 256-bit register for "x"
        return value
    fn = ir.FunctionType(value.type, [value.type])
    return builder.call(ir.InlineAsm(fn, "", "=x,0"), [value])


def _target_has_avx() -> bool:
    """Whether numba compiles for a CPU with AVX (NUMBA_CPU_FEATURES, else the host's)."""
    import llvmlite.binding as llb
    from numba.core import config

    features = config.CPU_FEATURES if config.CPU_FEATURES is not None else llb.get_host_cpu_features().flatten()
    return "+avx" in features.split(",")


def _chunk_ptr(builder, row, c, vty):
    """Chunk c of a row pointer (a <LIF_LANES x T>*) as a <4 x T>*."""
    return builder.gep(builder.bitcast(row, vty.as_pointer()), [ir.Constant(_I64, c)])


def _integrate_chunk(builder, rp, vp, vinf, decay, thr, on):
    """One CHUNK of the integrate and threshold step: refractory r (<4 x i64>* ``rp``) counts
    down and holds v (<4 x double>* ``vp``) where r > 0; elsewhere v = vinf + (v - vinf) *
    decay, fired where v > thr. ``on``: <4 x i64> of -1 (lane ticks) / 0 (lane held), or None
    for all lanes. Returns the fired lanes as i64 bits 0..3.

    Masks are kept as <4 x i64> of -1 / 0 and passed through :func:`_opaque` where they meet
    a blend or the bit extraction: as <4 x i1> LLVM narrowed them to 32-bit lanes and back
    (vpackssdw, vpslld, vpmovsxdq, vshufps; ~30 instructions a chunk instead of ~15)."""
    rv = rp.type.pointee
    zero = ir.Constant(rv, [0] * CHUNK)
    r = _vload(builder, rp)
    busy = builder.sext(builder.icmp_signed(">", r, zero), rv)  # -1 where refractory
    if on is None:
        step, act = busy, builder.not_(busy)
    else:
        step, act = builder.and_(busy, on), builder.and_(builder.not_(busy), on)
    _vstore(builder, builder.add(r, step), rp)  # r - 1 where refractory and ticking
    act = _opaque(builder, act)
    old = _vload(builder, vp)
    x = builder.fadd(vinf, builder.fmul(builder.fsub(old, vinf), decay))
    _vstore(builder, builder.select(builder.icmp_signed("<", act, zero), x, _opaque(builder, old)), vp)
    fire = builder.and_(act, builder.sext(builder.fcmp_ordered(">", x, thr), rv))
    nib = builder.bitcast(builder.icmp_signed("<", _opaque(builder, fire), zero), ir.IntType(CHUNK))
    return builder.zext(nib, _I64)


def _blend_sign(builder, a, b, sign):
    """``b`` where the sign bit of ``sign`` (<4 x i64>) is set, else ``a`` (<4 x double>):
    one vblendvpd with AVX, which reads only the sign bit; LLVM's select on "sign < 0"
    became a compare and an and (two operations) in the pull and integrate loops."""
    if not _target_has_avx():
        return builder.select(builder.icmp_signed("<", sign, ir.Constant(sign.type, [0] * CHUNK)), b, a)
    fv = a.type
    fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(fv, [fv, fv, fv]),
                                        "llvm.x86.avx.blendv.pd.256")
    return builder.call(fn, [a, b, builder.bitcast(sign, fv)])


@intrinsic
def _lif_integrate(typingctx, v, fired, v_inf, i, decay, threshold, v_reset, act, n_groups):
    """Row i: the lanes of ``act`` (int64 lane bits: ticking and not refractory) integrate
    exactly, v = v_inf + (v - v_inf) * decay, and fire where v > threshold; a fired lane
    is reset at once (v = v_reset: the deliveries after skip it, so it ends the tick at
    v_reset, as when the reset came after them). fired[i] = the fired lanes' bits; the other
    lanes keep v. ``v_inf``: (N, LIF_LANES) rows, or one value for every lane of row i. In
    CHUNK-lane chunks, only the first ``n_groups`` groups of GROUP_LANES lanes. The
    refractory counts and spike counts are the caller's, as bits (one v row is all the
    vector state: the int64 refractory and count rows tripled the tick's L2 traffic)."""
    sig = types.void(v, fired, v_inf, i, decay, threshold, v_reset, act, n_groups)

    def codegen(context, builder, sig, args):
        v_t, f_t, vinf_t = sig.args[:3]
        v_a, f_a = context.make_array(v_t)(context, builder, args[0]), context.make_array(f_t)(context, builder, args[1])
        i = args[3]
        fv = ir.VectorType(context.get_data_type(v_t.dtype), CHUNK)
        iv = ir.VectorType(_I64, CHUNK)
        vrow = _row_ptr(builder, v_a, i, _lanes(context, v_t.dtype))
        if isinstance(vinf_t, types.Array):
            vi_a = context.make_array(vinf_t)(context, builder, args[2])
            virow = _row_ptr(builder, vi_a, i, _lanes(context, vinf_t.dtype))
            vinf_splat = None
        else:  # one v_inf for every lane of the row: no row to stream through the cache
            vinf_splat = _splat(builder, context.cast(builder, args[2], vinf_t, v_t.dtype), fv)
        decay = _splat(builder, args[4], fv)
        thr = _splat(builder, args[5], fv)
        v_new = _splat(builder, context.cast(builder, args[6], sig.args[6], v_t.dtype), fv)
        act = _splat(builder, args[7], iv)
        bits_slot = cgutils.alloca_once_value(builder, ir.Constant(_I64, 0))
        for g in range(LIF_LANES // GROUP_LANES):
            # a runtime guard per group of chunks; the code inside stays unrolled
            with builder.if_then(builder.icmp_signed(">", args[8], ir.Constant(_I64, g))):
                for c in range(g * GROUP_CHUNKS, (g + 1) * GROUP_CHUNKS):
                    vp = _chunk_ptr(builder, vrow, c, fv)
                    vinf = vinf_splat if vinf_splat is not None else _vload(builder, _chunk_ptr(builder, virow, c, fv))
                    on = _opaque(builder, _chunk_sign_bits(builder, act, c))
                    old = _vload(builder, vp)
                    x = builder.fadd(vinf, builder.fmul(builder.fsub(old, vinf), decay))
                    # sign bit: ticking and above threshold (only sign bits are read below)
                    fire = _opaque(builder, builder.and_(on, builder.sext(builder.fcmp_ordered(">", x, thr), iv)))
                    _vstore(builder, _blend_sign(builder, _blend_sign(builder, old, x, on), v_new, fire), vp)
                    nib = builder.bitcast(builder.icmp_signed("<", fire, ir.Constant(iv, [0] * CHUNK)),
                                          ir.IntType(CHUNK))
                    bits = builder.or_(builder.load(bits_slot),
                                       builder.shl(builder.zext(nib, _I64), ir.Constant(_I64, CHUNK * c)))
                    builder.store(bits, bits_slot)
        builder.store(builder.load(bits_slot), builder.gep(f_a.data, [i]))
        return context.get_dummy_value()

    return sig, codegen


def _chunk_sign_bits(builder, bits_splat, c):
    """Lanes 4c..4c+3 of the lane bits (``bits_splat``: the int64 bits in every element of a
    <4 x i64>), each lane's bit moved to its element's sign bit (one vpsllvq): what
    :func:`_blend_sign` and vmovmskpd read."""
    vty = bits_splat.type
    return builder.shl(bits_splat, ir.Constant(vty, [63 - (CHUNK * c + k) for k in range(CHUNK)]))


@intrinsic
def _lif_pull(typingctx, v, fired, in_pre, in_neg_w, lo, hi, i, masks, weights, n_groups):
    """v[i] += w[k] in the lanes where in_pre[k] fired and cell i did not, for k in lo..hi-1
    in order (``in_neg_w``: -w), in the first ``n_groups`` groups of GROUP_LANES lanes (a
    fired lane of i was reset in this tick's integrate: a delivery to it would be lost).
    In-edges that add in no lane are dropped first (scratch ``masks``, ``weights``, at
    least hi - lo long). Then up to PULL_GROUP chunks of CHUNK lanes at a time, one
    accumulator register each, loop over the kept edges (in L1).

    Each edge's chunk is ``acc - select(lane, -w, +0.0)``: exactly ``acc + w`` in a lane
    whose pre fired (a - (-w) is a + w in IEEE arithmetic) and exactly ``acc`` elsewhere
    (a - (+0.0) is a for every a, -0.0 included), so the sums are the event-driven
    kernel's; unlike ``select(lane, acc + w, acc)`` the accumulator's chain is one
    subtraction an edge, not a subtraction and a blend, and the blend is one vblendvpd."""
    sig = types.void(v, fired, in_pre, in_neg_w, lo, hi, i, masks, weights, n_groups)

    def codegen(context, builder, sig, args):
        v_a = context.make_array(sig.args[0])(context, builder, args[0])
        f_a = context.make_array(sig.args[1])(context, builder, args[1])
        pre_a = context.make_array(sig.args[2])(context, builder, args[2])
        w_a = context.make_array(sig.args[3])(context, builder, args[3])
        m_a = context.make_array(sig.args[7])(context, builder, args[7])
        ws_a = context.make_array(sig.args[8])(context, builder, args[8])
        lo, hi, i = args[4], args[5], args[6]
        fv = ir.VectorType(context.get_data_type(sig.args[0].dtype), CHUNK)
        iv = ir.VectorType(_I64, CHUNK)
        keep = builder.not_(builder.load(builder.gep(f_a.data, [i])))  # lanes of i that did not fire
        count = cgutils.alloca_once_value(builder, ir.Constant(_I64, 0))
        with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
            k = builder.add(lo, loop.index)
            bits = builder.and_(builder.load(builder.gep(f_a.data, [builder.load(builder.gep(pre_a.data, [k]))])),
                                keep)
            n = builder.load(count)
            builder.store(bits, builder.gep(m_a.data, [n]))
            builder.store(builder.load(builder.gep(w_a.data, [k])), builder.gep(ws_a.data, [n]))
            live = builder.zext(builder.icmp_unsigned("!=", bits, ir.Constant(_I64, 0)), _I64)
            builder.store(builder.add(n, live), count)
        lo = ir.Constant(_I64, 0)
        n_live = builder.load(count)
        n_chunks = builder.mul(args[9], ir.Constant(_I64, GROUP_CHUNKS))
        vrow = _row_ptr(builder, v_a, i, _lanes(context, sig.args[0].dtype))
        zero = ir.Constant(fv, [0.0] * CHUNK)
        def one_pass(chunks):
            ptrs = [_chunk_ptr(builder, vrow, c, fv) for c in chunks]
            slots = [cgutils.alloca_once(builder, fv) for _ in chunks]
            for slot, vp in zip(slots, ptrs, strict=True):
                builder.store(_vload(builder, vp), slot)
            # +0.0 through a register LLVM cannot see into: knowing it, LLVM turns the blend into
            # a compare and an and (two operations, not one vblendvpd)
            zero_reg = _opaque(builder, zero)
            with cgutils.for_range(builder, n_live) as loop:
                q = builder.add(lo, loop.index)
                bits = _splat(builder, builder.load(builder.gep(m_a.data, [q])), iv)
                w = _splat(builder, builder.load(builder.gep(ws_a.data, [q])), fv)
                for slot, c in zip(slots, chunks, strict=True):
                    # opaque: LLVM would fold "a - select(m, y, 0.0)" back into
                    # "select(m, a - y, a)", the blend on the chain again
                    add = _opaque(builder, _blend_sign(builder, zero_reg, w, _chunk_sign_bits(builder, bits, c)))
                    builder.store(builder.fsub(builder.load(slot), add), slot)
            for slot, vp in zip(slots, ptrs, strict=True):
                _vstore(builder, builder.load(slot), vp)

        # up to PULL_GROUP chunks per pass over the edges (independent accumulators hide the
        # subtraction's latency), whole groups only: a row holds n_chunks chunks
        with builder.if_then(builder.icmp_signed(">", n_live, ir.Constant(_I64, 0))):
            for start in range(0, LIF_LANES // CHUNK, PULL_GROUP):
                full = builder.icmp_signed(">=", n_chunks, ir.Constant(_I64, start + PULL_GROUP))
                with builder.if_else(full) as (then, otherwise):
                    with then:
                        one_pass(range(start, start + PULL_GROUP))
                    with otherwise:
                        for g0 in range(start, start + PULL_GROUP, GROUP_CHUNKS):  # the last groups
                            with builder.if_then(builder.icmp_signed(">", n_chunks, ir.Constant(_I64, g0))):
                                one_pass(range(g0, g0 + GROUP_CHUNKS))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lif_pull_adaptive(typingctx, v, fired, in_pre, in_neg_w, lo, hi, i, masks, weights, n_groups,
                       compact):
    """:func:`_lif_pull`, the same sums, and returns how many of the in-edges add in some lane
    (the live ones).

    With ``compact``, in-edges that add in no lane are dropped first (scratch ``masks``,
    ``weights``, at least hi - lo long), and the passes below loop over the kept ones (in
    L1). Without, the passes loop over every in-edge, reading in_pre, fired and in_neg_w
    directly: a dead edge then costs its vector work (it adds +0.0 in every lane, exact),
    but no edge is written out and read back. The caller picks per cell (from the cell's
    live count in the previous tick): without compaction where most in-edges are live.
    Then up to PULL_GROUP chunks of CHUNK lanes at a time, one accumulator register each.

    Each edge's chunk is ``acc - select(lane, -w, +0.0)``: exactly ``acc + w`` in a lane
    whose pre fired (a - (-w) is a + w in IEEE arithmetic) and exactly ``acc`` elsewhere
    (a - (+0.0) is a for every a, -0.0 included), so the sums are the event-driven
    kernel's whichever way the edges come; unlike ``select(lane, acc + w, acc)`` the
    accumulator's chain is one subtraction an edge, not a subtraction and a blend, and the
    blend is one vblendvpd."""
    sig = types.int64(v, fired, in_pre, in_neg_w, lo, hi, i, masks, weights, n_groups, compact)

    def codegen(context, builder, sig, args):
        v_a = context.make_array(sig.args[0])(context, builder, args[0])
        f_a = context.make_array(sig.args[1])(context, builder, args[1])
        pre_a = context.make_array(sig.args[2])(context, builder, args[2])
        w_a = context.make_array(sig.args[3])(context, builder, args[3])
        m_a = context.make_array(sig.args[7])(context, builder, args[7])
        ws_a = context.make_array(sig.args[8])(context, builder, args[8])
        lo, hi, i = args[4], args[5], args[6]
        compact = context.cast(builder, args[10], sig.args[10], types.boolean)
        fv = ir.VectorType(context.get_data_type(sig.args[0].dtype), CHUNK)
        iv = ir.VectorType(_I64, CHUNK)
        keep = builder.not_(builder.load(builder.gep(f_a.data, [i])))  # lanes of i that did not fire
        count = cgutils.alloca_once_value(builder, ir.Constant(_I64, 0))
        n_chunks = builder.mul(args[9], ir.Constant(_I64, GROUP_CHUNKS))
        vrow = _row_ptr(builder, v_a, i, _lanes(context, sig.args[0].dtype))
        zero = ir.Constant(fv, [0.0] * CHUNK)

        def edge_bits(k):
            return builder.and_(builder.load(builder.gep(f_a.data, [builder.load(builder.gep(pre_a.data, [k]))])),
                                keep)

        def one_pass(chunks, n_edges, edge, counting):
            """The chunks' accumulators over n_edges edges; edge(q) -> (lane bits, -w); with
            ``counting``, the live edges counted into ``count`` (each pass counts them anew)."""
            ptrs = [_chunk_ptr(builder, vrow, c, fv) for c in chunks]
            slots = [cgutils.alloca_once(builder, fv) for _ in chunks]
            for slot, vp in zip(slots, ptrs, strict=True):
                builder.store(_vload(builder, vp), slot)
            # +0.0 through a register LLVM cannot see into: knowing it, LLVM turns the blend into
            # a compare and an and (two operations, not one vblendvpd)
            zero_reg = _opaque(builder, zero)
            if counting:
                builder.store(ir.Constant(_I64, 0), count)
            with cgutils.for_range(builder, n_edges) as loop:
                b, negw = edge(loop.index)
                if counting:
                    live = builder.zext(builder.icmp_unsigned("!=", b, ir.Constant(_I64, 0)), _I64)
                    builder.store(builder.add(builder.load(count), live), count)
                bits = _splat(builder, b, iv)
                w = _splat(builder, negw, fv)
                for slot, c in zip(slots, chunks, strict=True):
                    # opaque: LLVM would fold "a - select(m, y, 0.0)" back into
                    # "select(m, a - y, a)", the blend on the chain again
                    add = _opaque(builder, _blend_sign(builder, zero_reg, w, _chunk_sign_bits(builder, bits, c)))
                    builder.store(builder.fsub(builder.load(slot), add), slot)
            for slot, vp in zip(slots, ptrs, strict=True):
                _vstore(builder, builder.load(slot), vp)

        def passes(n_edges, edge, counting):
            # up to PULL_GROUP chunks per pass over the edges (independent accumulators hide the
            # subtraction's latency), whole groups only: a row holds n_chunks chunks
            with builder.if_then(builder.icmp_signed(">", n_edges, ir.Constant(_I64, 0))):
                for start in range(0, LIF_LANES // CHUNK, PULL_GROUP):
                    full = builder.icmp_signed(">=", n_chunks, ir.Constant(_I64, start + PULL_GROUP))
                    with builder.if_else(full) as (then, otherwise):
                        with then:
                            one_pass(range(start, start + PULL_GROUP), n_edges, edge, counting)
                        with otherwise:
                            for g0 in range(start, start + PULL_GROUP, GROUP_CHUNKS):  # the last groups
                                with builder.if_then(builder.icmp_signed(">", n_chunks, ir.Constant(_I64, g0))):
                                    one_pass(range(g0, g0 + GROUP_CHUNKS), n_edges, edge, counting)

        with builder.if_else(compact) as (then, otherwise):
            with then:
                with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
                    k = builder.add(lo, loop.index)
                    bits = edge_bits(k)
                    n = builder.load(count)
                    builder.store(bits, builder.gep(m_a.data, [n]))
                    builder.store(builder.load(builder.gep(w_a.data, [k])), builder.gep(ws_a.data, [n]))
                    live = builder.zext(builder.icmp_unsigned("!=", bits, ir.Constant(_I64, 0)), _I64)
                    builder.store(builder.add(n, live), count)
                passes(builder.load(count), lambda q: (builder.load(builder.gep(m_a.data, [q])),
                                                        builder.load(builder.gep(ws_a.data, [q]))), False)
            with otherwise:
                def direct(q):
                    k = builder.add(lo, q)
                    return edge_bits(k), builder.load(builder.gep(w_a.data, [k]))

                passes(builder.sub(hi, lo), direct, True)
        return builder.load(count)

    return sig, codegen


@intrinsic
def _lane_scatter_add(typingctx, v, fired, lane, post, amount, lo, hi):
    """v[post[k], lane] += amount[k] for k in lo..hi-1, in order, except where post[k] fired
    in ``lane`` (fired: lane bits per cell; such a lane was reset in this tick's integrate,
    and a reset after the delivery would have undone it) (v: a 2D C-contiguous block; post:
    valid, non-negative cell numbers). An electrode-fired cell's delivery in one lane:
    numba's ``v[post[e], l] += amount[e]`` adds negative-index wraparound on both indices."""
    sig = types.void(v, fired, lane, post, amount, lo, hi)

    def codegen(context, builder, sig, args):
        v_a, f_a, p_a, a_a = (context.make_array(sig.args[k])(context, builder, args[k]) for k in (0, 1, 3, 4))
        el = context.get_data_type(sig.args[0].dtype)
        row = cgutils.unpack_tuple(builder, v_a.strides)[0]
        lane = args[2]
        base = builder.gep(builder.bitcast(v_a.data, ir.IntType(8).as_pointer()),
                           [builder.mul(lane, ir.Constant(_I64, context.get_abi_sizeof(el)))])
        with cgutils.for_range(builder, builder.sub(args[6], args[5])) as loop:
            k = builder.add(args[5], loop.index)
            cell = builder.load(builder.gep(p_a.data, [k]))
            reset = builder.trunc(builder.lshr(builder.load(builder.gep(f_a.data, [cell])), lane), ir.IntType(1))
            ptr = builder.bitcast(builder.gep(base, [builder.mul(cell, row)]), el.as_pointer())
            old = builder.load(ptr)
            builder.store(builder.select(reset, old, builder.fadd(old, builder.load(builder.gep(a_a.data, [k])))), ptr)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def lif_integrate_cells(typingctx, v, refractory, v_inf, decay, threshold, i0):
    """The row kernel's integrate and threshold for cells i0..i0+CHUNK-1 of one instance
    (1D contiguous arrays, at least i0 + CHUNK long): refractory cells count down and hold
    v; the others integrate exactly, v = v_inf + (v - v_inf) * decay. Returns the fired
    cells as int64 bits (bit k: cell i0 + k). Branch-free: ~11% of the cells fire at random,
    so per-cell branches mispredict; and numba's plain loop over six arrays is not
    vectorised (aliasing)."""
    sig = types.int64(v, refractory, v_inf, decay, threshold, i0)

    def codegen(context, builder, sig, args):
        arrays = [context.make_array(sig.args[k])(context, builder, args[k]) for k in range(5)]
        vecs = [ir.VectorType(context.get_data_type(sig.args[k].dtype), CHUNK) for k in range(5)]
        ptrs = [builder.bitcast(builder.gep(a.data, [args[5]]), vt.as_pointer()) for a, vt in zip(arrays, vecs,
                                                                                                   strict=True)]
        return _integrate_chunk(builder, ptrs[1], ptrs[0], _vload(builder, ptrs[2]), _vload(builder, ptrs[3]),
                                _vload(builder, ptrs[4]), None)

    return sig, codegen


@intrinsic
def scatter_add(typingctx, v, post, amount, lo, hi):
    """v[post[k]] += amount[k] for k in lo..hi-1, in order (1D contiguous arrays; post holds
    valid, non-negative indices). The row kernel's delivery: numba's ``v[post[e]] +=
    amount[e]`` spends ~10 of its ~14 instructions an event on negative-index wraparound for
    the three signed indices."""
    sig = types.void(v, post, amount, lo, hi)

    def codegen(context, builder, sig, args):
        v_a, p_a, a_a = (context.make_array(sig.args[k])(context, builder, args[k]) for k in range(3))
        with cgutils.for_range(builder, builder.sub(args[4], args[3])) as loop:
            k = builder.add(args[3], loop.index)
            ptr = builder.gep(v_a.data, [builder.load(builder.gep(p_a.data, [k]))])
            builder.store(builder.fadd(builder.load(ptr), builder.load(builder.gep(a_a.data, [k]))), ptr)
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(cache=True, boundscheck=False, nogil=True, inline="always")
def _add_counts(count_bits, ones, twos):
    """count_bits[:, i] += (twos[i], ones[i]) in every lane (vertical binary numbers, one bit
    slice a row; at most count_bits' width), branch-free; ones and twos are left zero."""
    for i in range(ones.shape[0]):
        a, b = ones[i], twos[i]
        w = count_bits[0, i]
        count_bits[0, i] = w ^ a
        carry = w & a
        w = count_bits[1, i]
        count_bits[1, i] = w ^ b ^ carry
        carry = (w & b) | (carry & (w ^ b))
        for k in range(2, count_bits.shape[0]):
            w = count_bits[k, i]
            count_bits[k, i] = w ^ carry
            carry &= w
        ones[i] = 0
        twos[i] = 0


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_lif_lanes_range(inst_lo, inst_hi, v, i_ext, refractory_left, decay, v_rest, r_m, v_threshold, v_reset,
                         refractory_ticks, weight_scale, indptr, post, weight, shared_ptr, shared_cell, inst_ptr,
                         inst_cell, rec_cells, rec_v, rec_spikes, spike_count, left, right, motor, active):
    """Instances inst_lo..inst_hi-1 in blocks of up to LIF_LANES (the last may be narrower),
    all ticks; arguments as run_lif."""
    n_ticks = shared_ptr.shape[0] - 1
    n_inst, n_cells = v.shape
    n_edges = post.shape[0]
    # delivered amounts, the same products the event-driven kernel forms; in-edges by post,
    # pre ascending (a stable counting sort of the CSR, which is ordered by pre)
    out_w = np.empty(n_edges, dtype=np.float64)
    in_ptr = np.zeros(n_cells + 1, dtype=np.int64)
    for e in range(n_edges):
        out_w[e] = weight_scale[post[e]] * weight[e]
        in_ptr[post[e] + 1] += 1
    max_in = 1
    for i in range(n_cells):
        max_in = max(max_in, in_ptr[i + 1])
        in_ptr[i + 1] += in_ptr[i]
    fill = in_ptr[:-1].copy()
    in_pre = np.empty(n_edges, dtype=np.int64)
    in_neg_w = np.empty(n_edges, dtype=np.float64)
    for j in range(n_cells):
        for e in range(indptr[j], indptr[j + 1]):
            q = fill[post[e]]
            in_pre[q] = j
            in_neg_w[q] = -out_w[e]  # exact: the pull subtracts it
            fill[post[e]] = q + 1
    # block buffers, allocated once per call (a closed loop calls with one tick), rows as
    # wide as the widest block in whole groups: a share of 32 lanes keeps 32-lane rows, half
    # the cache lines and pages of 64-lane ones (the state is ~100 KB a row set at 32 lanes,
    # so the tick's rows live in L2, not L1)
    width = min(LIF_LANES, (inst_hi - inst_lo + GROUP_LANES - 1) // GROUP_LANES * GROUP_LANES)
    vb = np.empty((n_cells, width), dtype=np.float64)
    v_inf = np.empty((n_cells, width), dtype=np.float64)
    v_inf_cell = np.empty(n_cells, dtype=np.float64)
    fired = np.zeros(n_cells, dtype=np.int64)
    ever = np.zeros(n_cells, dtype=np.int64)  # lanes that fired at least once in this call
    # spike counts as bit slices: bit l of count_bits[k, i] is bit k of cell i's count in lane
    # l (a count is at most n_ticks); a tick adds to a 2-bit counter (ones, twos), which
    # goes into count_bits every third tick (it holds at most 3): branch-free, where a
    # carry loop per fired cell mispredicted its exit
    n_count_bits = 2
    while (n_ticks >> n_count_bits) != 0:
        n_count_bits += 1
    count_bits = np.zeros((n_count_bits, n_cells), dtype=np.int64)
    ones = np.zeros(n_cells, dtype=np.int64)
    twos = np.zeros(n_cells, dtype=np.int64)
    # a refractory lane's remaining count (> 0) as bit slices too, r_bits[k, i]; a fired
    # lane starts at refractory_ticks - 1 (none if <= 0: its r is then that value, never > 0)
    r_max = np.int64(0)
    for i in range(n_cells):
        r_max = max(r_max, refractory_ticks[i] - 1)
    for b in range(inst_lo, inst_hi):
        for i in range(n_cells):
            r_max = max(r_max, refractory_left[b, i])
    n_r_bits = 1
    while n_r_bits < 63 and (r_max >> n_r_bits) != 0:
        n_r_bits += 1
    r_bits = np.zeros((n_r_bits, n_cells), dtype=np.int64)
    r_new_bits = np.zeros((n_r_bits, n_cells), dtype=np.int64)  # -1 where bit k of refractory_ticks - 1 is set
    for i in range(n_cells):
        for k in range(n_r_bits):
            if refractory_ticks[i] - 1 > 0 and ((refractory_ticks[i] - 1) >> k) & 1:
                r_new_bits[k, i] = -1
    masks = np.empty(max_in, dtype=np.int64)
    # each cell's live in-edges in the previous tick (the pull's choice: compact or not)
    live = np.zeros(n_cells, dtype=np.int64)
    one_pass = width <= PULL_GROUP * CHUNK  # rows the pull covers in one pass: it may read edges directly
    weights = np.empty(max_in, dtype=np.float64)
    mark = np.zeros(n_cells, dtype=np.bool_)
    stim_list = np.empty(n_cells, dtype=np.int64)
    total_l = np.zeros(LIF_LANES, dtype=np.int64)
    total_r = np.zeros(LIF_LANES, dtype=np.int64)
    for b0 in range(inst_lo, inst_hi, LIF_LANES):
        n_lanes = min(inst_hi, b0 + LIF_LANES) - b0
        valid = np.int64(-1) if n_lanes == LIF_LANES else (np.int64(1) << n_lanes) - 1  # padding lanes never tick
        n_groups = (n_lanes + GROUP_LANES - 1) // GROUP_LANES
        # the block's state, transposed to cells x lanes (read along the (B, N) rows);
        # padding lanes: zeros. For one-tick calls (a closed loop) this copy in and out
        # costs more than the tick itself (~2 cycles per value, strided writes).
        for i in range(n_cells):
            v_inf_cell[i] = v_rest[i] + r_m[i] * i_ext[b0, i]
            fired[i] = 0
            ever[i] = 0
            live[i] = 0
            ones[i] = 0
            twos[i] = 0
        count_bits[:] = 0
        r_bits[:] = 0
        uniform = True  # every lane's v_inf the cell's: one value a row, no row to stream
        for l in range(width):
            if l < n_lanes:
                b = b0 + l
                for i in range(n_cells):
                    vb[i, l] = v[b, i]
                    v_inf[i, l] = v_rest[i] + r_m[i] * i_ext[b, i]
                    uniform &= v_inf[i, l] == v_inf_cell[i]
                    r = refractory_left[b, i]
                    if r > 0:
                        for k in range(n_r_bits):
                            r_bits[k, i] |= ((r >> k) & 1) << l
            else:
                for i in range(n_cells):
                    vb[i, l] = 0.0
                    v_inf[i, l] = 0.0
        for t in range(n_ticks):
            on = valid
            if active.shape[0] > 0:
                on = np.int64(0)
                for l in range(n_lanes):
                    if active[t, b0 + l]:
                        on |= np.int64(1) << l
            # integrate, threshold, and reset the fired lanes (the deliveries below skip
            # them); refractory lanes count down, fired ones start their period
            for i in range(n_cells):
                busy = np.int64(0)
                for k in range(n_r_bits):
                    busy |= r_bits[k, i]
                if uniform:  # (a NaN v_inf is never equal: such a block takes the rows)
                    _lif_integrate(vb, fired, v_inf_cell[i], i, decay[i], v_threshold[i], v_reset[i], ~busy & on,
                                   n_groups)
                else:
                    _lif_integrate(vb, fired, v_inf, i, decay[i], v_threshold[i], v_reset[i], ~busy & on, n_groups)
                # r - 1 in the ticking refractory lanes (each r > 0: the borrow stops by the top
                # bit), r = refractory_ticks - 1 in the fired ones; the fired lanes counted
                f = fired[i]
                borrow = busy & on
                for k in range(n_r_bits):
                    bit = r_bits[k, i]
                    r_bits[k, i] = ((bit ^ borrow) & ~f) | (f & r_new_bits[k, i])
                    borrow &= ~bit
                ever[i] |= f
                twos[i] |= ones[i] & f
                ones[i] ^= f
            if t % 3 == 2 or t == n_ticks - 1:
                _add_counts(count_bits, ones, twos)
            if one_pass:
                for i in range(n_cells):
                    # compaction where fewer than DIRECT_EIGHTHS / 8 of the in-edges were live last tick
                    lo, hi = in_ptr[i], in_ptr[i + 1]
                    live[i] = _lif_pull_adaptive(vb, fired, in_pre, in_neg_w, lo, hi, i, masks, weights, n_groups,
                                                 live[i] * 8 < (hi - lo) * DIRECT_EIGHTHS)
            else:  # always compact
                for i in range(n_cells):
                    _lif_pull(vb, fired, in_pre, in_neg_w, in_ptr[i], in_ptr[i + 1], i, masks, weights, n_groups)
            # electrode-fired cells deliver, per instance, in the order of its set
            for l in range(n_lanes):
                if (on >> l) & 1 == 0:
                    continue
                n_stim = electrode_set(t, b0 + l, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, mark,
                                       stim_list)
                for k in range(n_stim):
                    s = stim_list[k]
                    _lane_scatter_add(vb, fired, l, post, out_w, indptr[s], indptr[s + 1])
            if rec_spikes.shape[0] > 0:
                for i in range(n_cells):
                    rest = fired[i]
                    while rest != 0:
                        rec_spikes[t, b0 + trailing_zeros(rest), i] = True
                        rest &= rest - 1
            if motor.shape[0] > 0:
                # per set bit (~11% of the lanes): a 64-lane mask per listed cell costs more
                total_l[:] = 0
                total_r[:] = 0
                for k in range(left.shape[0]):
                    rest = fired[left[k]]
                    while rest != 0:
                        total_l[trailing_zeros(rest)] += 1
                        rest &= rest - 1
                for k in range(right.shape[0]):
                    rest = fired[right[k]]
                    while rest != 0:
                        total_r[trailing_zeros(rest)] += 1
                        rest &= rest - 1
                for l in range(n_lanes):
                    motor[t, b0 + l, 0] = total_l[l]
                    motor[t, b0 + l, 1] = total_r[l]
            if rec_v.shape[0] > 0:
                for l in range(n_lanes):
                    for r in range(rec_cells.shape[0]):
                        rec_v[t, b0 + l, r] = vb[rec_cells[r], l]
        for l in range(n_lanes):
            b = b0 + l
            for i in range(n_cells):
                v[b, i] = vb[i, l]
                r = np.int64(0)
                for k in range(n_r_bits):
                    r |= ((r_bits[k, i] >> l) & 1) << k
                if (ever[i] >> l) & 1:  # its last spike set it (a period of <= 0 ticks: to that value)
                    if refractory_ticks[i] - 1 <= 0:
                        r = refractory_ticks[i] - 1
                elif refractory_left[b, i] <= 0:  # never refractory in this call: as it was
                    r = refractory_left[b, i]
                refractory_left[b, i] = r
        for i in range(n_cells):
            for k in range(n_count_bits):
                rest = count_bits[k, i]
                while rest != 0:
                    spike_count[b0 + trailing_zeros(rest), i] += np.int64(1) << k
                    rest &= rest - 1


def lane_split(n_instances, n_threads):
    """Instance boundaries (k + 1,) of k = min(n_threads, ...) contiguous shares, cut at
    multiples of GROUP_LANES and as even as that allows: a batch of 64 on two threads is two
    blocks of 32 lanes (the kernel works on whole groups only, so half the vector work each)
    rather than one block of 64 on one thread."""
    k = max(1, min(n_threads, (n_instances + GROUP_LANES - 1) // GROUP_LANES))
    cuts = [0]
    for c in range(1, k):
        cut = round(c * n_instances / k / GROUP_LANES) * GROUP_LANES
        cuts.append(min(max(cut, cuts[-1] + GROUP_LANES), n_instances))
    cuts.append(n_instances)
    return [c for n, c in enumerate(cuts) if n == 0 or c > cuts[n - 1]]


def run_lif_lanes(v, *args):
    """:func:`worminator.models.lif.run_lif` (same arguments and results) for wide batches:
    the instances split over threads (:func:`lane_split`; GIL-free kernels), each share in
    blocks of up to LIF_LANES instances."""
    n_ticks = args[12].shape[0] - 1  # args[12]: shared_ptr (T+1,)
    # a short call of one block (a closed loop's one tick at batch <= 64) is not worth a
    # hand-off to another thread; several blocks were always split over threads
    wide = v.shape[0] > LIF_LANES or v.shape[0] * n_ticks >= 4096
    cuts = lane_split(v.shape[0], nb.get_num_threads() if wide else 1)
    if len(cuts) <= 2:
        _run_lif_lanes_range(0, v.shape[0], v, *args)
        return
    pool = _thread_pool()
    futures = [pool.submit(_run_lif_lanes_range, cuts[c], cuts[c + 1], v, *args) for c in range(1, len(cuts) - 1)]
    _run_lif_lanes_range(cuts[0], cuts[1], v, *args)  # the calling thread's share: one hand-off fewer
    for f in futures:
        f.result()


def _guard_kernel_cache() -> None:
    # the kernel compiles in electrode_sets' helper and emits simd's vector code, but numba's
    # cache keys on this file only (see worminator.kernel_cache)
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("models.lif_lanes", "models.electrode_sets", "models.simd")]
    kernel_cache.refresh([_run_lif_lanes_range], sources, ("lif_lanes",), "lif_lanes")


_guard_kernel_cache()
