"""Lane-parallel kernel of the lif model for wide batches: SIMD across blocks of instances.

The same tick as :func:`worminator.models.lif.run_lif`, operation for operation, so results
are bit-identical: a block of LIF_LANES = 64 instances keeps each cell's v as one row of 64
doubles (instances innermost) and which lanes fired as a bit mask per cell.

1. integrate every cell (held where refractory) and set its fired mask;
2. each cell pulls its fired in-edges, pre cells ascending, one masked vector add per edge
   (``v += w where fired[pre]``): the additions reach each target in the order the
   event-driven kernel makes them (fired cells ascending, out-edges in CSR order), and a lane
   whose pre did not fire is left untouched, so the floating-point sums are the same;
3. electrode-fired cells deliver per lane, in the order of the electrode set;
4. fired cells reset and start their refractory period, lane by lane (about 11% of the
   lanes fire on the C. elegans benchmark).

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
#: a padding lane's refractory count: it counts down one a tick, so it never reaches 0
_HELD = np.int64(1) << 62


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
PULL_GROUP = 4
#: lanes of a group: a block's lanes are worked on in whole groups (a block of 32 instances
#: costs half the vector work of a full one)
GROUP_CHUNKS = 4
GROUP_LANES = GROUP_CHUNKS * CHUNK


def _chunk_bits(builder, bits, c):
    """Lanes 4c..4c+3 of the int64 lane bits ``bits`` -> <4 x i1> (broadcast, and, compare)."""
    vty = ir.VectorType(_I64, CHUNK)
    sel = ir.Constant(vty, [1 << (CHUNK * c + k) if CHUNK * c + k < 63 else -(1 << 63) for k in range(CHUNK)])
    return builder.icmp_unsigned("==", builder.and_(_splat(builder, bits, vty), sel), sel)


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


@intrinsic
def _lif_integrate(typingctx, v, refractory, fired, v_inf, i, decay, threshold, lanes, n_groups):
    """Row i in the lanes of ``lanes`` (the others hold v and refractory, and do not fire):
    refractory lanes count down and hold v; the others integrate exactly,
    v = v_inf + (v - v_inf) * decay, and fire where v > threshold (fired[i]: lane bits).
    ``v_inf``: (N, LIF_LANES) rows, or one value for every lane of row i. In CHUNK-lane
    chunks, only the first ``n_groups`` groups of GROUP_LANES lanes (a narrower block leaves
    the rest untouched: no work on lanes that hold no instance)."""
    sig = types.void(v, refractory, fired, v_inf, i, decay, threshold, lanes, n_groups)

    def codegen(context, builder, sig, args):
        v_a = context.make_array(sig.args[0])(context, builder, args[0])
        r_a = context.make_array(sig.args[1])(context, builder, args[1])
        f_a = context.make_array(sig.args[2])(context, builder, args[2])
        i = args[4]
        fv = ir.VectorType(context.get_data_type(sig.args[0].dtype), CHUNK)
        rv = ir.VectorType(context.get_data_type(sig.args[1].dtype), CHUNK)
        vrow = _row_ptr(builder, v_a, i, _lanes(context, sig.args[0].dtype))
        rrow = _row_ptr(builder, r_a, i, _lanes(context, sig.args[1].dtype))
        if isinstance(sig.args[3], types.Array):
            vi_a = context.make_array(sig.args[3])(context, builder, args[3])
            virow = _row_ptr(builder, vi_a, i, _lanes(context, sig.args[3].dtype))
            vinf_splat = None
        else:  # one v_inf for every lane of the row: no row to stream through the cache
            vinf_splat = _splat(builder, context.cast(builder, args[3], sig.args[3], sig.args[0].dtype), fv)
        decay = _splat(builder, args[5], fv)
        thr = _splat(builder, args[6], fv)
        bits_slot = cgutils.alloca_once_value(builder, ir.Constant(_I64, 0))
        lanes = args[7]
        all_on = builder.icmp_signed("==", lanes, ir.Constant(_I64, -1))
        with builder.if_else(all_on) as (then, otherwise):
            # every lane ticks (no ``active`` schedule; padding lanes are held by their
            # refractory count instead): no lane mask to form per chunk
            for on_path in (then, otherwise):
                with on_path:
                    lanes_splat = None if on_path is then else _splat(builder, lanes, rv)
                    for g in range(LIF_LANES // GROUP_LANES):
                        # a runtime guard per group of chunks; the code inside stays unrolled
                        with builder.if_then(builder.icmp_signed(">", args[8], ir.Constant(_I64, g))):
                            for c in range(g * GROUP_CHUNKS, (g + 1) * GROUP_CHUNKS):
                                on = None
                                if lanes_splat is not None:
                                    on = builder.sext(_chunk_sign_mask(builder, lanes_splat, c), rv)
                                vinf = vinf_splat
                                if vinf is None:
                                    vinf = _vload(builder, _chunk_ptr(builder, virow, c, fv))
                                nib = _integrate_chunk(builder, _chunk_ptr(builder, rrow, c, rv),
                                                       _chunk_ptr(builder, vrow, c, fv), vinf, decay, thr, on)
                                bits = builder.or_(builder.load(bits_slot),
                                                   builder.shl(nib, ir.Constant(_I64, CHUNK * c)))
                                builder.store(bits, bits_slot)
        builder.store(builder.load(bits_slot), builder.gep(f_a.data, [i]))
        return context.get_dummy_value()

    return sig, codegen


def _chunk_sign_mask(builder, bits_splat, c):
    """Lanes 4c..4c+3 of the lane bits (``bits_splat``: the int64 bits in every element of a
    <4 x i64>) -> <4 x i1>, by moving each lane's bit to the sign bit (one vpsllvq): a blend
    reads only the sign bit, so LLVM drops the compare. One vector operation fewer per chunk
    than :func:`_chunk_bits` (and + compare), in the pull's inner loop."""
    vty = bits_splat.type
    shifts = ir.Constant(vty, [63 - (CHUNK * c + k) for k in range(CHUNK)])
    return builder.icmp_signed("<", builder.shl(bits_splat, shifts), ir.Constant(vty, [0] * CHUNK))


@intrinsic
def _lif_pull(typingctx, v, fired, in_pre, in_w, lo, hi, i, masks, weights, n_groups):
    """v[i] += in_w[k] in the lanes where in_pre[k] fired, for k in lo..hi-1 in order, in the
    first ``n_groups`` groups of GROUP_LANES lanes. In-edges whose pre fired in no lane are
    dropped first (scratch ``masks``, ``weights``, at least hi - lo long): they would add
    nothing. Then PULL_GROUP chunks of CHUNK lanes at a time, one accumulator register each,
    loop over the kept edges (in L1)."""
    sig = types.void(v, fired, in_pre, in_w, lo, hi, i, masks, weights, n_groups)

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
        count = cgutils.alloca_once_value(builder, ir.Constant(_I64, 0))
        with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
            k = builder.add(lo, loop.index)
            bits = builder.load(builder.gep(f_a.data, [builder.load(builder.gep(pre_a.data, [k]))]))
            n = builder.load(count)
            builder.store(bits, builder.gep(m_a.data, [n]))
            builder.store(builder.load(builder.gep(w_a.data, [k])), builder.gep(ws_a.data, [n]))
            live = builder.zext(builder.icmp_unsigned("!=", bits, ir.Constant(_I64, 0)), _I64)
            builder.store(builder.add(n, live), count)
        n_live = builder.load(count)
        n_chunks = builder.mul(args[9], ir.Constant(_I64, GROUP_CHUNKS))
        vrow = _row_ptr(builder, v_a, i, _lanes(context, sig.args[0].dtype))
        # PULL_GROUP chunks per pass over the edges: independent accumulators hide the
        # add + blend latency (one chunk alone is latency-bound, ~4 cycles per edge)
        slots = [cgutils.alloca_once(builder, fv) for _ in range(PULL_GROUP)]
        for g in range(LIF_LANES // CHUNK // PULL_GROUP):
            chunks = [g * PULL_GROUP + q for q in range(PULL_GROUP)]
            with builder.if_then(builder.icmp_signed(">", n_chunks, ir.Constant(_I64, chunks[0]))):
                ptrs = [_chunk_ptr(builder, vrow, c, fv) for c in chunks]
                for slot, vp in zip(slots, ptrs, strict=True):
                    builder.store(_vload(builder, vp), slot)
                with cgutils.for_range(builder, n_live) as loop:
                    bits = _splat(builder, builder.load(builder.gep(m_a.data, [loop.index])), iv)
                    w = _splat(builder, builder.load(builder.gep(ws_a.data, [loop.index])), fv)
                    for slot, c in zip(slots, chunks, strict=True):
                        m = _chunk_sign_mask(builder, bits, c)
                        cur = builder.load(slot)
                        builder.store(builder.select(m, builder.fadd(cur, w), cur), slot)
                for slot, vp in zip(slots, ptrs, strict=True):
                    _vstore(builder, builder.load(slot), vp)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lif_reset(typingctx, v, refractory, count, bits, i, v_reset, refractory_new, n_groups):
    """Row i in the lanes of ``bits`` (the cell's fired lanes): v = v_reset, refractory =
    refractory_new, count += 1; the other lanes are kept. Whole vectors, CHUNK lanes at a
    time in the first ``n_groups`` groups, each a load, a blend and a plain store (the
    kept values through :func:`_opaque`: no masked store). One call per fired cell,
    against a scalar store per fired lane (~8 cycles each, 40% of the tick's ~1400 at 32
    lanes on the C. elegans benchmark)."""
    sig = types.void(v, refractory, count, bits, i, v_reset, refractory_new, n_groups)

    def codegen(context, builder, sig, args):
        v_a, r_a, c_a = (context.make_array(sig.args[k])(context, builder, args[k]) for k in range(3))
        i = args[4]
        fv = ir.VectorType(context.get_data_type(sig.args[0].dtype), CHUNK)
        iv = ir.VectorType(_I64, CHUNK)
        vrow = _row_ptr(builder, v_a, i, _lanes(context, sig.args[0].dtype))
        rrow = _row_ptr(builder, r_a, i, _lanes(context, sig.args[1].dtype))
        crow = _row_ptr(builder, c_a, i, _lanes(context, sig.args[2].dtype))
        bits = _splat(builder, args[3], iv)
        v_new = _splat(builder, args[5], fv)
        r_new = _splat(builder, args[6], iv)
        for g in range(LIF_LANES // GROUP_LANES):
            with builder.if_then(builder.icmp_signed(">", args[7], ir.Constant(_I64, g))):
                for c in range(g * GROUP_CHUNKS, (g + 1) * GROUP_CHUNKS):
                    m = _chunk_sign_mask(builder, bits, c)
                    vp, rp, cp = (_chunk_ptr(builder, row, c, t) for row, t in ((vrow, fv), (rrow, iv), (crow, iv)))
                    _vstore(builder, builder.select(m, v_new, _opaque(builder, _vload(builder, vp))), vp)
                    _vstore(builder, builder.select(m, r_new, _opaque(builder, _vload(builder, rp))), rp)
                    # a fired lane's mask is -1: count - (-1)
                    _vstore(builder, builder.sub(_vload(builder, cp), builder.sext(m, iv)), cp)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _lane_scatter_add(typingctx, v, lane, post, amount, lo, hi):
    """v[post[k], lane] += amount[k] for k in lo..hi-1, in order (v: a 2D C-contiguous block;
    post: valid, non-negative cell numbers). An electrode-fired cell's delivery in one lane:
    numba's ``v[post[e], l] += amount[e]`` adds negative-index wraparound on both indices."""
    sig = types.void(v, lane, post, amount, lo, hi)

    def codegen(context, builder, sig, args):
        v_a, p_a, a_a = (context.make_array(sig.args[k])(context, builder, args[k]) for k in (0, 2, 3))
        el = context.get_data_type(sig.args[0].dtype)
        row = cgutils.unpack_tuple(builder, v_a.strides)[0]
        base = builder.gep(builder.bitcast(v_a.data, ir.IntType(8).as_pointer()),
                           [builder.mul(args[1], ir.Constant(_I64, context.get_abi_sizeof(el)))])
        with cgutils.for_range(builder, builder.sub(args[5], args[4])) as loop:
            k = builder.add(args[4], loop.index)
            off = builder.mul(builder.load(builder.gep(p_a.data, [k])), row)
            ptr = builder.bitcast(builder.gep(base, [off]), el.as_pointer())
            builder.store(builder.fadd(builder.load(ptr), builder.load(builder.gep(a_a.data, [k]))), ptr)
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
    in_w = np.empty(n_edges, dtype=np.float64)
    for j in range(n_cells):
        for e in range(indptr[j], indptr[j + 1]):
            q = fill[post[e]]
            in_pre[q] = j
            in_w[q] = out_w[e]
            fill[post[e]] = q + 1
    # block buffers, allocated once per call (a closed loop calls with one tick), rows as
    # wide as the widest block in whole groups: a share of 32 lanes keeps 32-lane rows, half
    # the cache lines and pages of 64-lane ones (the state is ~100 KB a row set at 32 lanes,
    # so the tick's rows live in L2, not L1)
    width = min(LIF_LANES, (inst_hi - inst_lo + GROUP_LANES - 1) // GROUP_LANES * GROUP_LANES)
    vb = np.empty((n_cells, width), dtype=np.float64)
    refr = np.empty((n_cells, width), dtype=np.int64)
    v_inf = np.empty((n_cells, width), dtype=np.float64)
    v_inf_cell = np.empty(n_cells, dtype=np.float64)
    count = np.empty((n_cells, width), dtype=np.int64)
    fired = np.zeros(n_cells, dtype=np.int64)
    masks = np.empty(max_in, dtype=np.int64)
    weights = np.empty(max_in, dtype=np.float64)
    mark = np.zeros(n_cells, dtype=np.bool_)
    stim_list = np.empty(n_cells, dtype=np.int64)
    total_l = np.zeros(LIF_LANES, dtype=np.int64)
    total_r = np.zeros(LIF_LANES, dtype=np.int64)
    for b0 in range(inst_lo, inst_hi, LIF_LANES):
        n_lanes = min(inst_hi, b0 + LIF_LANES) - b0
        lanes = np.int64(-1)  # padding lanes are held by their refractory count
        n_groups = (n_lanes + GROUP_LANES - 1) // GROUP_LANES
        # the block's state, transposed to cells x lanes (read along the (B, N) rows);
        # padding lanes: zeros, never active. For one-tick calls (a closed loop) this copy
        # in and out costs more than the tick itself (~2 cycles per value, strided writes).
        for i in range(n_cells):
            v_inf_cell[i] = v_rest[i] + r_m[i] * i_ext[b0, i]
        uniform = True  # every lane's v_inf the cell's: one value a row, no row to stream
        for l in range(width):
            if l < n_lanes:
                b = b0 + l
                for i in range(n_cells):
                    vb[i, l] = v[b, i]
                    refr[i, l] = refractory_left[b, i]
                    v_inf[i, l] = v_rest[i] + r_m[i] * i_ext[b, i]
                    count[i, l] = 0
                    uniform &= v_inf[i, l] == v_inf_cell[i]
            else:
                for i in range(n_cells):
                    vb[i, l] = 0.0
                    refr[i, l] = _HELD  # refractory for good: never integrates or fires
                    v_inf[i, l] = 0.0
                    count[i, l] = 0
        for t in range(n_ticks):
            on = lanes
            if active.shape[0] > 0:
                on = np.int64(0)
                for l in range(n_lanes):
                    if active[t, b0 + l]:
                        on |= np.int64(1) << l
            if uniform:  # (a NaN v_inf is never equal: such a block takes the rows)
                for i in range(n_cells):
                    _lif_integrate(vb, refr, fired, v_inf_cell[i], i, decay[i], v_threshold[i], on, n_groups)
            else:
                for i in range(n_cells):
                    _lif_integrate(vb, refr, fired, v_inf, i, decay[i], v_threshold[i], on, n_groups)
            for i in range(n_cells):
                _lif_pull(vb, fired, in_pre, in_w, in_ptr[i], in_ptr[i + 1], i, masks, weights, n_groups)
            # electrode-fired cells deliver, per instance, in the order of its set
            for l in range(n_lanes):
                if (on >> l) & 1 == 0:
                    continue
                n_stim = electrode_set(t, b0 + l, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, mark,
                                       stim_list)
                for k in range(n_stim):
                    s = stim_list[k]
                    _lane_scatter_add(vb, l, post, out_w, indptr[s], indptr[s + 1])
            # reset: whole chunks of the rows of each fired cell (about half the cells fire in
            # some lane of 32, and the same cells tick after tick: the branch predicts)
            for i in range(n_cells):
                if fired[i] != 0:
                    _lif_reset(vb, refr, count, fired[i], i, v_reset[i], refractory_ticks[i] - 1, n_groups)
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
            for i in range(n_cells):
                v[b0 + l, i] = vb[i, l]
                refractory_left[b0 + l, i] = refr[i, l]
                spike_count[b0 + l, i] += count[i, l]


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
