"""A population of busbice brains: B instances, each with its candidate's own weights.

The engine's :class:`~worminator.engine.Simulation` runs B instances of one Network (one
weight set); a generation of learning needs C weight sets at once. :class:`PopulationBrain`
holds (C, E) integer weights in the engine's CSR edge order and ticks all B = sum of
robots instances at once, instance b reading the weights of candidate ``cand[b]``. The
instances of a candidate run as SIMD lanes (:func:`tick_lanes`: one weight read for all
its starts); a readout_only brain whose sums fit int16 runs two candidates per 16-lane
block, each edge's two weights read as one packed pair. The rule is busbice's for one closed-loop tick: fired cells (|a| > threshold,
muscles never), the electrode set delivering to cells that did not fire, fired cells
restarting from zero and delivering their weights (in file order a fired target keeps only
input from later cells), then the motor readout and reset. tests/learning checks the lane
kernel tick by tick against busbice's own per-instance kernel (:func:`tick_population`
calls :func:`worminator.models.busbice._run_busbice_range`), and whole episodes against
ClosedLoop runs of each candidate's learned network, robot pose for robot pose.

Why this and not the alternatives: per-instance weights inside the engine's lane kernel
would touch the hand-tuned SIMD kernels that the golden traces guard, for a path a
closed loop never takes; a block-diagonal network of C copies would make every instance
C times wider and couple C robots to one brain row. The lane kernel costs only what
fires (busbice is event-driven), and the body stays the body's batched World.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from worminator.connectome.types import Connectome
from worminator.engine import compile_network
from worminator.engine.kernels import chosen_sets_csr
from worminator.errors import ConfigError
from worminator.models.busbice import BusbiceModel, _run_busbice_range
from worminator.models.simd import row_ptr, splat, vload, vstore

#: below this many active instances a tick runs on the calling thread: starting threads
#: costs more than it saves (and much more on a loaded machine)
PARALLEL_MIN_ACTIVE = 512


def tick_population(acc, cand, weight, threshold, can_fire, indptr, post, synchronous, left, right, reset_cells,
                    active, set_ptr, set_cells, choice) -> np.ndarray:
    """The reference the lane kernel is tested against: one tick of every active instance by
    busbice's own per-instance kernel (:func:`worminator.models.busbice._run_busbice_range`,
    the engine's), instance b with the weights of candidate cand[b]; inactive ones keep
    their state and read 0, 0. Slow (one kernel call per instance): for tests.

    acc (B, N) int64 in place; cand (B,); weight (C, E) int64 in CSR order (indptr (N+1,),
    post (E,)); threshold (N,), can_fire (N,); left/right/reset_cells: the motor readout;
    active (B,) bool; set_ptr/set_cells: electrode sets (CSR), choice (B,) the set each
    instance fires (-1 none; a cell named twice in a set counts once). Returns motor (B, 2)
    int64: L and R.
    """
    B = acc.shape[0]
    chosen = np.where(active, choice, -1).astype(np.int64)
    inst_ptr = np.zeros(B + 1, np.int64)
    inst_cell = np.zeros(max(int(np.diff(set_ptr)[chosen[chosen >= 0]].sum()), 1), np.int64)
    chosen_sets_csr(set_ptr, set_cells, chosen, inst_ptr, inst_cell)  # this tick's sets per instance
    none, none2 = np.zeros(0, np.int64), np.zeros(2, np.int64)
    motor = np.zeros((1, B, 2), np.int64)
    overflow = np.zeros((B, 3), np.int64)
    for b in range(B):
        _run_busbice_range(b, b + 1, acc, threshold, can_fire, indptr, post, np.ascontiguousarray(weight[cand[b]]),
                           synchronous, left, right, reset_cells, active[None, :], none2, none, inst_ptr, inst_cell,
                           none2, none, none, none, none, np.iinfo(np.int64).max, none, np.zeros((0, 0, 0), np.int64),
                           np.zeros((0, 0, 0), np.bool_), motor, overflow)
    return motor[0]


#: instances of one candidate ticked together as SIMD lanes: they share every weight read
#: (a generation's S starts of a candidate are S lanes). 8 int64 lanes are two AVX2
#: registers; a compile-time constant so numba unrolls and vectorises the lane loops.
LANES = 8
#: lanes of an int16 state: two candidates' 8-lane blocks interleaved in one AVX2 register
#: (lane 2k the first's lane k, 2k+1 the second's). Only ~40% of a block's lanes fire with
#: a fired cell, and two candidates' 16 lanes push 39% fewer rows than their two 8-lane
#: blocks (64 x 8 chemotaxis generation: 2,878 edges a tick against 2 x 2,363)
WIDE_LANES = 2 * LANES


# The lane rows are spelled as LLVM vectors: numba's loops over LANES stay scalar (LLVM
# cannot prove the state and the fired masks do not alias, so it does not vectorise them).


def _row_type(context, dtype):
    """A lane row: LANES elements, WIDE_LANES for an int16 state."""
    el = context.get_data_type(dtype)
    return ir.VectorType(el, WIDE_LANES if getattr(el, "width", 0) == 16 else LANES)


def _weight_row(context, builder, w_a, e, wtype, atype, vt):
    """Edge e's weight in every lane: w[e] broadcast, or for an int16 state with int32
    weights, the (first, second) int16 pair packed in w[e] broadcast as 32-bit lanes, so the
    even lanes read the first candidate's weight and the odd lanes the second's."""
    raw = builder.load(builder.gep(w_a.data, [e]))
    if vt.element.width == 16 and wtype.bitwidth == 32:
        pairs = ir.VectorType(ir.IntType(32), vt.count // 2)
        return builder.bitcast(splat(builder, raw, pairs), vt)
    return splat(builder, context.cast(builder, raw, wtype, atype), vt)


def _index(builder, value):
    """A loaded cell index (int16, int32 or int64) as i64."""
    return value if value.type.width == 64 else builder.sext(value, ir.IntType(64))


@intrinsic
def _row_threshold(typingctx, a, fm, i, on, thr):
    """fm[i] = -1 in the lanes of on[0] (-1/0) where |a[i]| > thr, else 0; returns 1 if
    some lane fired, else 0. a, fm (N, LANES) and on (rows, LANES) int64."""
    sig = types.int64(a, fm, i, on, thr)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[1])(context, builder, args[1])
        o_a = context.make_array(sig.args[3])(context, builder, args[3])
        i = args[2]
        vt = _row_type(context, sig.args[0].dtype)
        zero = ir.Constant(vt, [0] * vt.count)
        thr = context.cast(builder, args[4], sig.args[4], sig.args[0].dtype)
        v = vload(builder, row_ptr(builder, a_a, i, vt))
        av = builder.select(builder.icmp_signed("<", v, zero), builder.sub(zero, v), v)
        m = builder.and_(builder.sext(builder.icmp_signed(">", av, splat(builder, thr, vt)), vt),
                         vload(builder, builder.bitcast(o_a.data, vt.as_pointer())))
        vstore(builder, m, row_ptr(builder, m_a, i, vt))
        bits = builder.bitcast(builder.icmp_signed("!=", m, zero), ir.IntType(vt.count))
        return builder.zext(builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(vt.count), 0)),
                            ir.IntType(64))

    return sig, codegen


@intrinsic
def _row_push(typingctx, a, fm, j, lo, hi, post, w, synchronous):
    """Cell j delivers in the lanes where it fired: a[post[e]] += w[e] & fm[j] for e in
    lo..hi-1, and, in file order (synchronous False), not into lanes where the target
    fired too unless j is later in the sweep (j > post[e])."""
    sig = types.void(a, fm, j, lo, hi, post, w, synchronous)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[1])(context, builder, args[1])
        post_a = context.make_array(sig.args[5])(context, builder, args[5])
        w_a = context.make_array(sig.args[6])(context, builder, args[6])
        j, lo, hi, sync = args[2], args[3], args[4], args[7]
        vt = _row_type(context, sig.args[0].dtype)
        fj = vload(builder, row_ptr(builder, m_a, j, vt))
        ones = ir.Constant(vt, [-1] * vt.count)

        def deliver(file_order):
            with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
                e = builder.add(lo, loop.index)
                i = _index(builder, builder.load(builder.gep(post_a.data, [e])))
                wv = _weight_row(context, builder, w_a, e, sig.args[6].dtype, sig.args[0].dtype, vt)
                mask = fj
                if file_order:  # the target's fired lanes only when j is later than it
                    not_fi = builder.xor(vload(builder, row_ptr(builder, m_a, i, vt)), ones)
                    mask = builder.and_(fj, builder.select(builder.icmp_signed(">", j, i), ones, not_fi))
                p = row_ptr(builder, a_a, i, vt)
                vstore(builder, builder.add(vload(builder, p), builder.and_(wv, mask)), p)

        # two loops, so the synchronous one reads no target masks
        with builder.if_else(sync) as (then, otherwise):
            with then:
                deliver(False)
            with otherwise:
                deliver(True)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _row_stim(typingctx, a, fm, sm, s, lo, hi, post, w):
    """Electrode-fired cell s delivers in the lanes set in sm[s] (-1/0) to targets that did
    not fire there: a[post[e]] += w[e] & sm[s] & ~fm[post[e]] for e in lo..hi-1."""
    sig = types.void(a, fm, sm, s, lo, hi, post, w)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[1])(context, builder, args[1])
        s_a = context.make_array(sig.args[2])(context, builder, args[2])
        post_a = context.make_array(sig.args[6])(context, builder, args[6])
        w_a = context.make_array(sig.args[7])(context, builder, args[7])
        s, lo, hi = args[3], args[4], args[5]
        vt = _row_type(context, sig.args[0].dtype)
        ss = vload(builder, row_ptr(builder, s_a, s, vt))
        ones = ir.Constant(vt, [-1] * vt.count)
        with cgutils.for_range(builder, builder.sub(hi, lo)) as loop:
            e = builder.add(lo, loop.index)
            i = _index(builder, builder.load(builder.gep(post_a.data, [e])))
            wv = _weight_row(context, builder, w_a, e, sig.args[7].dtype, sig.args[0].dtype, vt)
            mask = builder.and_(ss, builder.xor(vload(builder, row_ptr(builder, m_a, i, vt)), ones))
            p = row_ptr(builder, a_a, i, vt)
            vstore(builder, builder.add(vload(builder, p), builder.and_(wv, mask)), p)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _row_sum(typingctx, dst, row, a, cells):
    """dst[row] = the sum of a[c] over c in cells (each a row of LANES)."""
    sig = types.void(dst, row, a, cells)

    def codegen(context, builder, sig, args):
        d_a = context.make_array(sig.args[0])(context, builder, args[0])
        a_a = context.make_array(sig.args[2])(context, builder, args[2])
        c_a = context.make_array(sig.args[3])(context, builder, args[3])
        vt = _row_type(context, sig.args[0].dtype)
        n = cgutils.unpack_tuple(builder, c_a.shape)[0]
        total = cgutils.alloca_once_value(builder, ir.Constant(vt, [0] * vt.count))
        with cgutils.for_range(builder, n) as loop:
            c = _index(builder, builder.load(builder.gep(c_a.data, [loop.index])))
            builder.store(builder.add(builder.load(total), vload(builder, row_ptr(builder, a_a, c, vt))), total)
        vstore(builder, builder.load(total), row_ptr(builder, d_a, args[1], vt))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _row_clear(typingctx, a, i, m, k):
    """a[i] = 0 in the lanes set in m[k] (-1/0): a[i] &= ~m[k]."""
    sig = types.void(a, i, m, k)

    def codegen(context, builder, sig, args):
        a_a = context.make_array(sig.args[0])(context, builder, args[0])
        m_a = context.make_array(sig.args[2])(context, builder, args[2])
        vt = _row_type(context, sig.args[0].dtype)
        p = row_ptr(builder, a_a, args[1], vt)
        mk = builder.xor(vload(builder, row_ptr(builder, m_a, args[3], vt)), ir.Constant(vt, [-1] * vt.count))
        vstore(builder, builder.and_(vload(builder, p), mk), p)
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(cache=True, boundscheck=False, inline="always")
def _tick_block(g, acc, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left,
                right, reset_cells, active, set_ptr, set_cells, choice, fmask, smask, union, mark, stim_list, scratch,
                motor):
    """Block g's tick: its lanes' instances (one candidate, or two interleaved) at once
    (see :func:`tick_lanes`)."""
    a = acc[g]
    fm = fmask[g]
    w = weight[block_cand[g]]
    on = scratch[g, 0]  # -1 in the lanes that tick, else 0
    tl = scratch[g, 1]  # motor sums, in the state's dtype (PopulationBrain keeps them in range)
    tr = scratch[g, 2]
    n_on = 0
    for lane in range(lane_inst.shape[1]):
        b = lane_inst[g, lane]
        on[lane] = 0
        if b >= 0:
            motor[b, 0] = 0
            motor[b, 1] = 0
            if active[b]:
                on[lane] = -1
                n_on += 1
    if n_on == 0:
        return
    # who fires: |a| > threshold in a ticking lane (fireable cells only: a muscle's mask row
    # stays zero); ``union`` lists the cells that fired in some lane, the only ones with work
    sc = scratch[g]
    n_union = 0
    for q in range(fireable.shape[0]):
        i = fireable[q]
        # branch-free: which cells fire is a coin toss to the branch predictor (about half
        # of the fireable cells fire in some lane per tick; the branch cost 13% of a tick)
        fired = _row_threshold(a, fm, i, sc, threshold[i])
        union[g, n_union] = i
        n_union += fired
    # each lane's electrode set (each cell once) delivers to cells that did not fire there:
    # sm[s] marks the lanes whose set holds s, and each stimulated cell delivers once for
    # all its lanes
    mk = mark[g]
    sl = stim_list[g]
    sm = smask[g]
    n_stim = 0
    for lane in range(lane_inst.shape[1]):
        if on[lane] == 0:
            continue
        k = choice[lane_inst[g, lane]]
        if k < 0:
            continue
        for q in range(set_ptr[k], set_ptr[k + 1]):
            c = set_cells[q]
            if not mk[c]:
                mk[c] = True
                sl[n_stim] = c
                n_stim += 1
            sm[c, lane] = -1
    for q in range(n_stim):
        c = sl[q]
        mk[c] = False
        _row_stim(a, fm, sm, c, indptr[c], indptr[c + 1], post, w)
        for lane in range(lane_inst.shape[1]):
            sm[c, lane] = 0
    # fired cells restart from zero, then deliver, each weight read once for all lanes;
    # in file order a fired target keeps only what comes from cells later in the sweep
    for q in range(n_union):
        j = union[g, q]
        _row_clear(a, j, fm, j)
    for q in range(n_union):
        j = union[g, q]
        _row_push(a, fm, j, indptr[j], indptr[j + 1], post, w, synchronous)
    # motor readout, then its reset, in the ticking lanes
    _row_sum(sc, 1, a, left)
    _row_sum(sc, 2, a, right)
    for q in range(reset_cells.shape[0]):
        _row_clear(a, reset_cells[q], sc, 0)
    for lane in range(lane_inst.shape[1]):
        if on[lane]:
            b = lane_inst[g, lane]
            motor[b, 0] = tl[lane]
            motor[b, 1] = tr[lane]


@nb.njit(cache=True, boundscheck=False, nogil=True)
def tick_lanes(acc, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left, right,
               reset_cells, active, set_ptr, set_cells, choice, fmask, smask, union, mark, stim_list, scratch, motor):
    """One tick of every active instance, :func:`tick_population`'s rule with the instances
    of a candidate as lanes; inactive instances keep their state and read 0, 0.

    acc (G, N, L) int16, int32 or int64 in place: block g's instances (all of candidate block_cand[g]),
    lane_inst (G, L) the instance in each lane (-1: an empty lane), L = LANES, or WIDE_LANES
    for int16 (two candidates interleaved); weight (C, E) (for int16: (G, E) int32, block g's
    two candidates' int16 weights packed per edge), indptr,
    post, threshold, left/right/reset_cells, set_ptr/set_cells, active (B,),
    choice (B,), motor (B, 2) out as :func:`tick_population`; fireable (F,) int64 the cells
    that can fire (ascending); scratch: fmask (G, N, L)
    and scratch (G, 3, L) of acc's dtype, smask (G, N, L) of acc's dtype (all 0),
    union/stim_list (G, N) int64, mark (G, N) bool (all False). The caller keeps every
    accumulator and motor sum inside acc's dtype.
    """
    for g in range(acc.shape[0]):
        _tick_block(g, acc, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left,
                    right, reset_cells, active, set_ptr, set_cells, choice, fmask, smask, union, mark, stim_list,
                    scratch, motor)


@nb.njit(cache=True, boundscheck=False, parallel=True)
def tick_lanes_parallel(acc, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left,
                        right, reset_cells, active, set_ptr, set_cells, choice, fmask, smask, union, mark, stim_list,
                        scratch, motor):
    """:func:`tick_lanes` with the blocks spread over numba's threads."""
    for g in nb.prange(acc.shape[0]):
        _tick_block(g, acc, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left,
                    right, reset_cells, active, set_ptr, set_cells, choice, fmask, smask, union, mark, stim_list,
                    scratch, motor)


def lane_blocks(cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Instances grouped into blocks of LANES by candidate: (block_cand (G,), lane_inst
    (G, LANES), -1 in empty lanes), each candidate's instances in instance order."""
    cand = np.asarray(cand, np.int64)
    blocks_c, blocks_i = [], []
    order = np.argsort(cand, kind="stable")
    bounds = np.flatnonzero(np.diff(cand[order])) + 1
    for group in np.split(order, bounds) if cand.size else []:
        for lo in range(0, group.size, LANES):
            row = np.full(LANES, -1, np.int64)
            part = group[lo:lo + LANES]
            row[:part.size] = part
            blocks_c.append(cand[part[0]])
            blocks_i.append(row)
    return (np.array(blocks_c, np.int64).reshape(-1),
            np.array(blocks_i, np.int64).reshape(-1, LANES))


def brain_network(connectome: Connectome, *, order: str = "file", readout: str = "auto"):
    """The busbice Network a :class:`PopulationBrain` over ``connectome`` ticks (its wiring,
    thresholds and readout; the weights are the candidates'): compile it once and pass it
    as ``network=`` to brains over the same connectome, order and readout."""
    return compile_network(connectome, BusbiceModel(order=order), order=order, readout=readout)


class PopulationBrain:
    """B busbice brains over one connectome's wiring, instance b with weights of candidate cand[b].

    connectome: the wiring (its weights are replaced per candidate); weights (C, n_edges):
    each candidate's connectome-order edge weights (integers); cand (B,): each instance's
    candidate; order / readout: as ``compile_network`` takes them (the readout must be
    busbice's muscle accumulators, read then reset); network: :func:`brain_network` of the
    same connectome, order and readout, when already compiled.

    readout_only: only what the motor readout can see is kept: cells that cannot fire and
    are not read (muscles outside the readout) get no input, so their accumulators stay as
    they were (``acc`` shows them so), while every other cell and the motor output are the
    rule's, bit for bit. Their inputs were the only unbounded sums (a read muscle is reset
    after each read), so every accumulator then has a bound that holds for ever
    (:attr:`cap`), and the state runs in int16 where that bound fits: half the memory a
    tick moves, and ~5% fewer pushes. What a learning rollout uses; the full rule is kept
    for callers that read every cell.
    """

    def __init__(self, connectome: Connectome, weights: np.ndarray, cand: np.ndarray, *, order: str = "file",
                 readout: str = "auto", network=None, readout_only: bool = False) -> None:
        net = brain_network(connectome, order=order, readout=readout) if network is None else network
        ro = net.readout
        if ro is None:
            raise ConfigError(f"learning: connectome {connectome.name or connectome.source!r} has no motor readout "
                              f"{readout!r} (the robot could not move)")
        if ro.variable != "state" or not ro.reset:
            raise ConfigError(f"learning: readout {ro.name!r} reads {ro.variable}; learning drives the robot from "
                              "busbice's muscle accumulators (readout published, corrected, muscles or auto)")
        weights = np.asarray(weights, np.float64)
        if weights.ndim != 2 or weights.shape[1] != connectome.n_edges:
            raise ConfigError(f"learning: weights must be (candidates, {connectome.n_edges}), got {weights.shape}")
        if not np.all(weights == np.round(weights)):
            raise ConfigError("learning: busbice brains need integer weights (the connectome's are fractional)")
        # the engine's CSR is the connectome's edges sorted by (pre, post): the same order here
        csr = np.lexsort((connectome.post, connectome.pre))
        if not (np.array_equal(net.post, connectome.post[csr]) and np.array_equal(net.weight, connectome.weight[csr])):
            raise ConfigError("learning: the compiled network's edges are not the connectome's (unexpected edge order)")
        self.network = net
        self.n_cells = net.n_cells
        self.cand = np.ascontiguousarray(cand, np.int64)
        if self.cand.size and (self.cand.min() < 0 or self.cand.max() >= weights.shape[0]):
            raise ConfigError("learning: an instance names a candidate outside the weights")
        self.weight = np.ascontiguousarray(np.rint(weights[:, csr]).astype(np.int64))
        pop = net.populations[0]
        self.threshold = np.ascontiguousarray(pop.params["threshold"], np.int64)
        self.can_fire = np.ascontiguousarray(pop.params["can_fire"], np.bool_)
        self._fireable = np.flatnonzero(self.can_fire).astype(np.int64)
        self.synchronous = order == "synchronous"
        self.left, self.right, self.reset_cells = ro.left, ro.right, ro.reset_cells
        B, N = self.cand.size, net.n_cells
        self.motor = np.zeros((B, 2), np.int64)
        # int32 state halves the memory each tick moves. It is exact while no accumulator
        # (nor a motor sum of them) can pass int32: one tick adds at most twice a cell's
        # sum of |in-weights| (its sources firing and stimulated), so ``_bound`` (a bound
        # on every |accumulator|) grows by that per tick, and the state widens to int64
        # before a tick that could pass the headroom.
        abs_w = np.abs(self.weight)
        # (C, N) each candidate's sums of |in-weights| per cell: one sparse product (a
        # bincount per candidate cost ~0.3 ms each, in every chunk's brain)
        into = scipy.sparse.csr_matrix((np.ones(net.post.size), (np.arange(net.post.size), net.post)),
                                       shape=(net.post.size, N))
        self._in_sum = np.asarray((into.T @ abs_w.T).T) if abs_w.size else np.zeros((abs_w.shape[0], N))
        self._per_tick = 2 * int(self._in_sum.max(initial=0))
        self._headroom = np.iinfo(np.int32).max // max(self.left.size, self.right.size, 1)
        self._bound = 0
        # the edges the lane kernel pushes: all, or (readout_only) those into cells that can
        # fire or are read
        keep = np.ones(net.post.size, np.bool_)
        #: readout_only: a bound on every accumulator and motor sum after any tick from a
        #: state within it (None: no such bound, or not readout_only)
        self.cap = None
        if readout_only:
            read = np.zeros(N, np.bool_)
            read[self.left] = read[self.right] = True
            keep = self.can_fire[net.post] | read[net.post]
            self.cap = self._static_cap(read)
        self._lane_indptr = np.zeros(N + 1, np.int64)
        np.cumsum(np.bincount(np.repeat(np.arange(N), np.diff(net.indptr))[keep], minlength=N),
                  out=self._lane_indptr[1:])
        self._keep = keep
        small = self.cap is not None and self.cap <= np.iinfo(np.int16).max
        self._allocate(np.int16 if small else np.int32 if self._per_tick <= self._headroom else np.int64)

    def _static_cap(self, read: np.ndarray) -> int | None:
        """A bound on every |accumulator| and |motor sum| after any tick that starts from
        states within it, pushing only the edges into cells that can fire or are ``read``
        (None where a read cell has no bound: one that cannot fire and is not reset after
        the read).

        Per tick a cell receives at most twice the sum of its |in-weights| (its sources
        firing and stimulated): in_i. A cell that fires restarts from zero, so it ends
        within in_i; one that does not started within max(threshold_i, 0), so it ends
        within that + in_i; a read muscle starts each tick from zero (the reset after the
        read), so it is read within in_i, and the motor sums within the sum of their cells'.
        """
        N = self.n_cells
        reset = np.zeros(N, np.bool_)
        reset[self.reset_cells] = True
        if np.any(read & ~self.can_fire & ~reset):
            return None
        # the kept edges' sums: the full sums less the dropped edges' (whose targets are
        # exactly the dropped cells, so theirs are the full sums' columns there, zeroed)
        per_tick = 2 * self._in_sum
        per_tick[:, ~(self.can_fire | read)] = 0.0
        cell = per_tick + np.where(self.can_fire, np.maximum(self.threshold, 0), 0)[None, :]
        motor = max(cell[:, self.left].sum(axis=1).max(initial=0), cell[:, self.right].sum(axis=1).max(initial=0))
        return int(max(cell.max(initial=0), motor, np.abs(self.threshold).max(initial=0)))

    def _layout(self, lanes: int) -> np.ndarray:
        """The lane blocks: LANES lanes, each block one candidate's instances
        (:func:`lane_blocks`), or WIDE_LANES, each block two of those interleaved (lane 2k
        the first's lane k, 2k+1 the second's; an odd last one paired with an empty block).
        Sets block_cand (G,), lane_inst (G, lanes) and where each instance lives; returns
        (G, 1 or 2) the candidates whose weights each block reads."""
        block_cand, lane_inst = lane_blocks(self.cand)
        pairs = block_cand[:, None]
        if lanes == WIDE_LANES:
            G = (block_cand.size + 1) // 2
            one = np.full((2 * G, LANES), -1, np.int64)
            one[:block_cand.size] = lane_inst
            pairs = np.zeros(2 * G, np.int64)
            pairs[:block_cand.size] = block_cand  # an empty block's lanes never tick
            pairs = pairs.reshape(G, 2)
            lane_inst = np.empty((G, WIDE_LANES), np.int64)
            lane_inst[:, 0::2], lane_inst[:, 1::2] = one[0::2], one[1::2]
            block_cand = np.arange(G, dtype=np.int64)  # block g reads weight row g (its pair's)
        self.block_cand, self.lane_inst = block_cand, lane_inst
        G, N = block_cand.size, self.n_cells
        inst = lane_inst.ravel()
        on = np.flatnonzero(inst >= 0)
        self._block_of = np.zeros(self.cand.size, np.int64)
        self._lane_of = np.zeros(self.cand.size, np.int64)
        self._block_of[inst[on]] = on // lanes
        self._lane_of[inst[on]] = on % lanes
        self._union = np.zeros((G, N), np.int64)
        self._mark = np.zeros((G, N), np.bool_)
        self._stim_list = np.zeros((G, N), np.int64)
        return pairs

    def _allocate(self, dtype, values: np.ndarray | None = None) -> None:
        """The lane state (and its masks) in ``dtype``, holding ``values`` (B, N) (else
        zeros): WIDE_LANES lanes for int16, LANES otherwise."""
        lanes = WIDE_LANES if dtype == np.int16 else LANES
        pairs = self._layout(lanes)
        G, N = self.block_cand.size, self.n_cells
        self.state = np.zeros((G, N, lanes), dtype)
        if values is not None:
            self.state[self._block_of, :, self._lane_of] = values
        self._fmask = np.zeros((G, N, lanes), dtype)
        # the lane kernel reads weights and targets as narrow as they fit (int16 where they
        # can, else the state's width: a weight is at most a tick's input, so it fits where
        # the state does): a block's working set stays in L1
        narrow = np.int16 if dtype in (np.int16, np.int32) else np.int64
        fits = np.abs(self.weight).max(initial=0) <= np.iinfo(np.int16).max
        weight = self.weight[:, self._keep].astype(narrow if fits else dtype)
        if lanes == WIDE_LANES:
            # each block's (first, second) candidates' int16 weights packed in one int32 an
            # edge (little-endian: the first in the low half, the even lanes)
            weight = np.stack([weight[pairs[:, 0]], weight[pairs[:, 1]]], axis=-1).view(np.int32)[..., 0]
        self._lane_weight = np.ascontiguousarray(weight)
        self._lane_post = self.network.post[self._keep].astype(narrow if self.n_cells <= np.iinfo(np.int16).max
                                                               else dtype)
        self._smask = np.zeros((G, N, lanes), dtype)
        self._scratch = np.zeros((G, 3, lanes), dtype)

    @property
    def acc(self) -> np.ndarray:
        """(B, N) int64 copy of every instance's accumulators."""
        return self.state[self._block_of, :, self._lane_of].astype(np.int64)

    @acc.setter
    def acc(self, value: np.ndarray) -> None:
        value = np.asarray(value, np.int64)
        self._bound = int(np.abs(value).max(initial=0))
        # the next tick's sums from such a state: cells within it plus their inputs, the
        # motor sums within each read cell's (and after that tick, ``cap`` again)
        if self.state.dtype == np.int16 and (self._bound * max(self.left.size, self.right.size, 1) + self.cap
                                             > np.iinfo(np.int16).max):
            # outside the int16 bound: the int32 rule from here on (its bound grows per tick)
            self._allocate(np.int32, self.acc)
        if self.state.dtype != np.int64 and self._bound + self._per_tick > self._headroom:
            self._allocate(np.int64, self.acc)
        self.state[self._block_of, :, self._lane_of] = value

    def reserve(self, n_ticks: int) -> int:
        """Count the next ticks into the accumulators' bound and return how many of n_ticks
        (at least 1) may run in the state's dtype before it must widen; widens to int64
        first where not even one could run in int32. A caller ticking the brain itself
        (:func:`worminator.learning.episode_kernel.run_episode`) runs that many, then asks again."""
        if self.state.dtype == np.int16:
            return int(n_ticks)  # every tick stays within ``cap`` (the state started within it)
        if self.state.dtype != np.int64 and self._bound + self._per_tick > self._headroom:
            self._allocate(np.int64, self.acc)
        n = int(n_ticks)
        if self.state.dtype != np.int64 and self._per_tick:
            n = min(n, (self._headroom - self._bound) // self._per_tick)
        self._bound += n * self._per_tick
        return n

    def lane_args(self, fire_sets: tuple[np.ndarray, np.ndarray]) -> tuple:
        """:func:`tick_lanes`' arguments but ``active`` and ``choice`` (which follow
        ``reset_cells`` and ``set_cells``), the current state and scratch: what
        :func:`~worminator.learning.episode_kernel.run_episode` takes as ``brain``. Ask
        again after :meth:`reserve` (the state may have widened)."""
        ptr, cells = fire_sets
        return (self.state, self.block_cand, self.lane_inst, self._lane_weight, self.threshold, self._fireable,
                self._lane_indptr, self._lane_post, self.synchronous, self.left, self.right, self.reset_cells,
                ptr, cells, self._fmask, self._smask, self._union, self._mark, self._stim_list, self._scratch,
                self.motor)

    @property
    def n_instances(self) -> int:
        return int(self.cand.size)

    def fire_sets(self, sensor_map) -> tuple[np.ndarray, np.ndarray]:
        """The sensor map's electrode sets as (ptr, cells), as the closed loop resolves them."""
        index = self.network.index
        sets = [np.array([index[n] for n in sensor_map.fire_set_neurons(k) if n in index], np.int64)
                for k in range(sensor_map.n_fire_sets)]
        ptr = np.zeros(len(sets) + 1, np.int64)
        np.cumsum([s.size for s in sets], out=ptr[1:])
        return ptr, (np.concatenate(sets) if sets else np.zeros(0, np.int64))

    def tick(self, active: np.ndarray, fire_sets: tuple[np.ndarray, np.ndarray], choice: np.ndarray, *,
             parallel: bool | None = None) -> np.ndarray:
        """One tick; returns motor (B, 2) int64 [L, R] (0 where not active). parallel: spread
        the blocks over numba's threads (None: when PARALLEL_MIN_ACTIVE instances tick; False
        where the caller runs brains on threads of its own: the kernel releases the GIL)."""
        ptr, cells = fire_sets
        active = np.ascontiguousarray(active, np.bool_)
        many = (nb.get_num_threads() > 1 and np.count_nonzero(active) >= PARALLEL_MIN_ACTIVE if parallel is None
                else parallel)
        kernel = tick_lanes_parallel if many else tick_lanes
        self.reserve(1)
        kernel(self.state, self.block_cand, self.lane_inst, self._lane_weight, self.threshold, self._fireable,
               self._lane_indptr, self._lane_post, self.synchronous, self.left, self.right, self.reset_cells,
               active, ptr, cells, np.ascontiguousarray(choice, np.int64), self._fmask, self._smask,
               self._union, self._mark, self._stim_list, self._scratch, self.motor)
        return self.motor


def _guard_kernel_cache() -> None:
    # the lane kernels emit models.simd's vector code, but numba's cache keys on this file
    # only: an edit to simd.py must drop these kernels' cache too (see worminator.kernel_cache)
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("learning.brains", "models.simd")]
    kernel_cache.refresh([tick_lanes], sources, ("brains",), "learning-brains")


_guard_kernel_cache()

__all__ = ["LANES", "PopulationBrain", "brain_network", "lane_blocks", "tick_lanes", "tick_lanes_parallel", "tick_population"]
