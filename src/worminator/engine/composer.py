"""Compose a contract model's batched kernels from its parts (generated source, cached).

For a :class:`~worminator.models.contract.ModelSpec` the composer writes the source of three
numba kernels, as Brian2 generates code per device, with the model's own ``@njit``
functions (``step``, ``threshold``, ``reset``) called per cell:

- ``run_range``: the fused multi-tick kernel, instances ``b_lo..b_hi-1`` one at a time (a
  GIL-free loop, split over threads for wide batches): integrate and threshold every cell,
  deliver the fired cells' and the electrode-fired cells' weights along the CSR, the input
  kind's arrival, reset and refractoriness, electrode injections and clamps per tick, an
  active mask (idle instances hold their state), spike counts, the motor readout (fired
  cells of each side) and recordings;
- ``phase_fire`` and ``phase_update``: the general engine path's phases 1 and 3
  (:mod:`worminator.models.base`) over (n_instances, n_pop) arrays.

The three share the per-cell text, so the fused kernel and the general path give the same
numbers bit for bit (a tick's electrode set is delivered in ascending cell order, as the
general path's delivery sums it).

The per-cell text is branch-free (a refractory cell steps and keeps its old state by a
select, every reset is computed and a fired cell's kept, the fired list is compacted in a
loop of its own, ``error_model="numpy"`` drops the check per division), so LLVM vectorises
the loops over a row of cells (state is (B, N), a row contiguous): packed double arithmetic,
each element's operations unchanged, hence the same numbers as scalar code. Two details keep
those loops free of masked loads and stores (``vmaskmovpd``: microcoded, slow on AMD Zen),
which LLVM otherwise makes of a kept value: the selects are :func:`select` (one LLVM
``select``), not Python conditionals (branches, which the vectoriser if-converts into masked
memory operations), and ``run_range`` keeps instance b's own state in two row buffers (the
integrate loop reads ``c_`` and writes ``n_``, the arrival loop reads ``n_`` and writes
``c_``), so that no kept value is stored where it was just loaded from. A model whose step
calls ``math.exp`` stays scalar there (numba calls libm per element; this llvmlite has no
SVML); :func:`worminator.models.vector_exp.vexp` packs (hh's step uses it). The cell loops
read and write a few dozen arrays numba cannot prove distinct, so LLVM versions them with
runtime overlap checks: the kernels compile with LLVM's limit on those raised
(:data:`VECTORIZE_MEMORY_CHECK_THRESHOLD`; at the default 128 hh's loop stayed scalar), and
with the model's ``vector_interleave`` vectors in flight where it sets one (hh: 2, its step
is a latency-bound chain of three vexp). Graded
transmission computes ``1 + exp(...)`` once per presynaptic cell per tick; each edge divides
its weight by it (the same numbers as per edge, a tenth of the exps on the C. elegans graph).

``run_range`` has each cell loop twice: when every per-cell parameter array holds the same
bits in every cell (checked once per call; -0.0 against 0.0 or a NaN counts as different),
the loops read each parameter as one scalar, broadcast once, instead of a packed load per
four cells (izhikevich on the C. elegans graph, one thread: ~1.3x the kernel at batch 64,
~1.4x at batch 1); otherwise per cell. The same values go into the same operations, so the
numbers are the same. The fired flags are bytes over whole 64-bit words, and the fired list
is gathered a word at a time, skipping the words of cells that did not fire (about 1.5% of
the cells fire per tick there). The cost: run_range's first compile takes about 4 s more CPU
(5.3 -> 9.3 s with an empty cache, at load ~8). A loop doing a tick's arrival and the next
tick's integrate in one pass (where no clamp, injection or idle tick comes between) was
tried: vectorised, no masked stores, but slower (54 against 48 ms), so not kept.

The source goes to a file named by a digest of everything that makes its machine code (the
generated text, this file, the contract, the electrode helper and the model's source file),
under :func:`cache_dir`, and is imported from there with numba's ``cache=True``: numba
caches beside it, and an edit to any of those sources names a new file (the idea of
:mod:`worminator.kernel_cache`'s guards, by construction). A user compiles only the models
they run, once.
"""

from __future__ import annotations

import hashlib
import textwrap
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import llvmlite.binding as llvm
import numba as nb
import numpy as np
from numba.core import types
from numba.extending import intrinsic

from worminator.kernel_codegen import import_source, kernel_dir
from worminator.models.contract import ModelSpec

#: below this many instances x ticks of work the fused kernel runs on the calling thread
PARALLEL_MIN_WORK = 4096

_MEMO: dict[str, ComposedKernels] = {}

#: LLVM's cap on the runtime overlap checks a vectorised loop may carry (its default: 128).
#: A cell loop reads and writes a dozen or two arrays numba cannot prove distinct: hh's
#: integrate needs ~260 pairwise checks (9 written arrays x ~28 read), so at the default it
#: stayed scalar. The checks run once per loop entry (a tick of an instance, ~1000 compares
#: against ~400 cells x ~150 packed operations); raised only while composed kernels compile.
VECTORIZE_MEMORY_CHECK_THRESHOLD = 1024
_LLVM_DEFAULT_CHECK_THRESHOLD = 128


class FireCSR(NamedTuple):
    """Electrode fire events of a run (:func:`worminator.engine.fire_pack.pack_fire_events`):
    shared (all instances) per tick, and per (tick, instance)."""

    shared_ptr: np.ndarray  # (T+1,) int64
    shared_cell: np.ndarray
    inst_ptr: np.ndarray  # (T*B+1,) int64, or length 1 when none
    inst_cell: np.ndarray


class TickValues(NamedTuple):
    """Per-tick (cell, value) pairs in CSR over ticks: injections or clamps of every instance."""

    ptr: np.ndarray  # (T+1,) int64
    cell: np.ndarray  # (K,) int64
    value: np.ndarray  # (K,) float64

    @classmethod
    def empty(cls, n_ticks: int) -> TickValues:
        return cls(np.zeros(n_ticks + 1, np.int64), np.zeros(0, np.int64), np.zeros(0))


class Outputs(NamedTuple):
    """What the fused kernel writes. A (0, 0, 0) array records nothing."""

    rec_cells: np.ndarray  # (R,) int64 cells whose primary variable is recorded
    rec_state: np.ndarray  # (T, B, R) float64 or (0, 0, 0)
    rec_spikes: np.ndarray  # (T, B, N) bool or (0, 0, 0)
    spike_count: np.ndarray  # (B, N) int64, added to
    left: np.ndarray  # (nl,) int64 motor readout cells
    right: np.ndarray  # (nr,) int64
    motor: np.ndarray  # (T, B, 2) float64 (fired cells of each side per tick) or (0, 0, 0)


@dataclass(frozen=True)
class ComposedKernels:
    """A model's compiled kernels and the order of their array arguments."""

    spec: ModelSpec = field(repr=False)
    state_names: tuple[str, ...]  # state arrays, then "refractory_left"
    param_names: tuple[str, ...]  # per-cell arrays (dt_ms follows as a scalar)
    run_range: Any = field(repr=False)
    phase_fire: Any = field(repr=False)
    phase_update: Any = field(repr=False)
    path: Path
    phase_readout: Any = field(default=None, repr=False)

    def state_args(self, state: dict[str, np.ndarray]) -> tuple:
        return tuple(state[n] for n in self.state_names)

    def param_args(self, params: dict[str, np.ndarray]) -> tuple:
        return tuple(params[n] for n in self.param_names) + (float(params["dt_s"][0]) * 1e3,)

    def dispatchers(self) -> list:
        return [self.run_range, self.phase_fire, self.phase_update]

    def run(self, state, params, indptr, post, weight, fire: FireCSR, inject: TickValues, clamp: TickValues,
            out: Outputs, active: np.ndarray) -> None:
        """Advance ``state`` (dict of (B, N) arrays, in place) by T = len(fire.shared_ptr) - 1
        ticks; ``active`` (T, B) bool or (0, 0) (all tick)."""
        from worminator.models.simd import thread_pool

        args = (*self.state_args(state), *self.param_args(params), indptr, post, weight, *fire, *inject, *clamp,
                *out, active)
        n = state["refractory_left"].shape[0]
        n_ticks = fire.shared_ptr.shape[0] - 1
        k = min(n, nb.get_num_threads())
        if k <= 1 or n * n_ticks < PARALLEL_MIN_WORK:
            self.run_range(0, n, *args)
            return
        pool = thread_pool()
        futures = [pool.submit(self.run_range, c * n // k, (c + 1) * n // k, *args) for c in range(1, k)]
        self.run_range(0, n // k, *args)
        for f in futures:
            f.result()


@intrinsic
def select(typingctx, cond, if_true, if_false):
    """``if_true if cond else if_false`` as one LLVM ``select`` (both sides evaluated).

    Python's conditional expression compiles to branches; in a loop LLVM if-converts them
    into masked loads and stores (vmaskmovpd: microcoded, slow on AMD Zen) or keeps them
    scalar. A select of two computed values is a blend, and the loop's loads unconditional."""
    if not isinstance(cond, types.Boolean):
        return None
    ty = typingctx.unify_types(if_true, if_false)
    if ty is None:
        return None
    sig = ty(cond, if_true, if_false)

    def codegen(context, builder, sig, args):
        a = context.cast(builder, args[1], sig.args[1], sig.return_type)
        b = context.cast(builder, args[2], sig.args[2], sig.return_type)
        return builder.select(args[0], a, b)

    return sig, codegen


@nb.njit(cache=True, inline="always")
def _same_float(a):
    """Whether every element of ``a`` has a[0]'s bits (so -0.0 and 0.0 differ, NaN never
    matches): the float64 value read in its place is then the same number."""
    for k in range(1, a.shape[0]):
        if not (a[k] == a[0] and np.copysign(1.0, a[k]) == np.copysign(1.0, a[0])):
            return False
    return a.shape[0] > 0


@nb.njit(cache=True, inline="always")
def _same_exact(a):
    """Whether every element of the integer or bool array ``a`` equals a[0]."""
    for k in range(1, a.shape[0]):
        if a[k] != a[0]:
            return False
    return a.shape[0] > 0


@nb.njit(cache=True, inline="always")
def _first(a):
    """a[0], or a zero of a's type for an empty array."""
    z = np.zeros(1, dtype=a.dtype)
    if a.shape[0] > 0:
        z[0] = a[0]
    return z[0]


@contextmanager
def _many_alias_checks(interleave: int = 0):
    """LLVM's vectoriser allowed VECTORIZE_MEMORY_CHECK_THRESHOLD runtime overlap checks, and
    ``interleave`` vectors in flight per loop iteration where it is not 0 (the model's
    ``vector_interleave``); process-wide LLVM options, set back to LLVM's defaults after."""
    llvm.set_option("", f"-vectorize-memory-check-threshold={VECTORIZE_MEMORY_CHECK_THRESHOLD}")
    if interleave:
        llvm.set_option("", f"-force-vector-interleave={interleave}")
    try:
        yield
    finally:
        llvm.set_option("", f"-vectorize-memory-check-threshold={_LLVM_DEFAULT_CHECK_THRESHOLD}")
        if interleave:
            # 0 is the option's default: the vectoriser's cost model picks the count
            llvm.set_option("", "-force-vector-interleave=0")


def _compiles_with_many_alias_checks(dispatcher, interleave: int = 0) -> None:
    """Every compilation of ``dispatcher`` (a call with new types, ``address_of``, an explicit
    ``compile``: all go through ``Dispatcher.compile``) under :func:`_many_alias_checks`, so
    that other kernels compiled in the process keep LLVM's defaults."""
    plain = dispatcher.compile

    def compile(sig):
        with _many_alias_checks(interleave):
            return plain(sig)

    dispatcher.compile = compile


# -- code generation ------------------------------------------------------------------------
def _names(spec: ModelSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    state = tuple(s.name for s in spec.all_state) + ("refractory_left",)
    params = tuple(p.name for p in spec.all_params) + ("can_fire", "refractory_ticks")
    if spec.synapse.kind != "delta":
        params += ("syn_decay", "syn_gain")
    if spec.delays:
        state += ("delay_ring",)
        params += ("delay_ticks",)
    if spec.gap is not None:
        params += ("gap_ptr", "gap_pre", "gap_w")
    if spec.graded is not None:
        params += ("grd_ptr", "grd_pre", "grd_w")
    return state, params


def _in_state(name: str, cell: str) -> str:
    """The general path's access to a cell's own state: the (B, N) state array itself."""
    return f"S_{name}[b, {cell}]"


def _in_row(name: str, cell: str) -> str:
    """The fused kernel's access to the current state of instance b: its row buffer ``c_``."""
    return f"c_{name}[{cell}]"


def _in_next(name: str, cell: str) -> str:
    """The fused kernel's second row buffer ``n_`` (integrate writes it, the arrival reads it)."""
    return f"n_{name}[{cell}]"


def _couple(spec: ModelSpec, at=_in_state) -> str:
    """Per-instance pre-pass (b bound): ``cpl[i]``, the gap-junction and graded currents of
    every cell from the state before the tick (so the cells' update order does not matter);
    incoming edges summed in CSR order. ``at(name, cell)``: where a cell's own state is read."""
    v = spec.primary
    lines = []
    if spec.graded is not None:
        # the sigmoid's denominator once per presynaptic cell, not once per edge (an exp each):
        # every edge still divides its weight by it, the same numbers
        lines += ["for j in range(n_cells):",
                  f"    grd_den[j] = 1.0 + np.exp((P_graded_v_th_mv[j] - {at(v, 'j')}) / P_graded_delta_mv[j])"]
    lines += ["for i in range(n_cells):", "    c_sum = 0.0"]
    if spec.gap is not None:
        lines += [f"    v_i = {at(v, 'i')}", "    g_sum = 0.0",
                  "    for e in range(P_gap_ptr[i], P_gap_ptr[i + 1]):",
                  f"        g_sum += P_gap_w[e] * ({at(v, 'P_gap_pre[e]')} - v_i)",
                  "    c_sum += P_g_gap[i] * g_sum"]
    if spec.graded is not None:
        lines += ["    s_sum = 0.0", "    for e in range(P_grd_ptr[i], P_grd_ptr[i + 1]):",
                  "        s_sum += P_grd_w[e] / grd_den[P_grd_pre[e]]",
                  "    c_sum += P_graded_scale[i] * s_sum"]
    lines.append("    cpl[i] = c_sum")
    return "\n".join(lines) if spec.gap is not None or spec.graded is not None else "pass"


def _readout(spec: ModelSpec, at=_in_state) -> str:
    """Motor readout of one tick (b, t bound, after the tick's clamps)."""
    if spec.readout is None:
        return "\n".join(["if motor.shape[0] > 0:", "    motor[t, b, 0] = n_left", "    motor[t, b, 1] = n_right"])
    own = [s.name for s in spec.state]
    pm = [p.name for p in spec.params]
    args = ", ".join([at(n, "c") for n in own] + [f"P_{n}[c]" for n in pm] + ["dt_ms"])
    # a non-spiking cell's spike equivalents, summed in list order (as the general path sums)
    return "\n".join(["if motor.shape[0] > 0:", "    m_side = 0.0", "    for k in range(left.shape[0]):",
                      "        c = left[k]", f"        m_side += _readout({args})", "    motor[t, b, 0] = m_side",
                      "    m_side = 0.0", "    for k in range(right.shape[0]):", "        c = right[k]",
                      f"        m_side += _readout({args})", "    motor[t, b, 1] = m_side"])


def _integrate(spec: ModelSpec, src=_in_state, dst=_in_state) -> str:
    """Per-cell phase 1 (b, i bound): sets ``fire_i``. The cell's own state and refractory
    count are read at ``src`` and written at ``dst`` (the fused kernel: two row buffers, so
    that a kept value is never a store of what was loaded from the same place, which LLVM
    turns into a masked store: vmaskmovpd, microcoded and slow on AMD Zen)."""
    own = [s.name for s in spec.state]
    pm = [p.name for p in spec.params]
    lines = [f"x_{n} = {src(n, 'i')}" for n in own] + _inputs(spec)
    step_args = ", ".join([f"x_{n}" for n in own] + ["i_in"] + [f"P_{n}[i]" for n in pm] + ["dt_ms"])
    # branch-free, so that LLVM vectorises the loop over a row of cells: every cell steps and
    # a refractory one keeps its old state (a select: the same numbers as not stepping it)
    lines += [f"r_left = {src('refractory_left', 'i')}", "live = r_left <= 0", f"r_new = _step({step_args})"]
    lines += [f"{dst(n, 'i')} = _select(live, r_new[{k}], x_{n})" for k, n in enumerate(own)]
    lines.append(f"{dst('refractory_left', 'i')} = _select(live, r_left, r_left - 1)")
    if spec.spiking is not None:
        th_args = ", ".join([f"r_new[{k}]" for k in range(len(own))] + [f"P_{n}[i]" for n in pm])
        lines.append(f"fire_i = live & P_can_fire[i] & _threshold({th_args})")
    else:
        lines.append("fire_i = False")
    return "\n".join(lines)


def _free_written(spec: ModelSpec) -> frozenset[str]:
    """The own state variables that the free path's phase 1 leaves in the ``n_`` rows (the
    rest stay in ``c_``, unchanged by the step)."""
    own = [s.name for s in spec.state]
    if not spec.step_stages:
        return frozenset(own)
    return frozenset(n for g in spec.step_stages for n in g.writes)


def _integrate_free(spec: ModelSpec) -> list[str]:
    """The fused kernel's phase 1 where no cell of the instance can be refractory (see
    ``free`` in the template): the loop bodies (cell ``i``), one per stage of
    ``spec.step_stages`` (or one of ``step``), the last setting ``fires[i]``. A stage stores
    to ``n_`` only the variables it writes and reads each where it was last written
    (``c_`` before any stage wrote it). The input: recomputed per stage where computing it
    changes nothing (a delta input), else computed once and kept in ``i_row``. No selects:
    every cell steps (a live cell's select took the stepped values)."""
    own = [s.name for s in spec.state]
    pm = [p.name for p in spec.params]
    if spec.step_stages:
        stages = [(f"_stage{k}", tuple(g.writes)) for k, g in enumerate(spec.step_stages)]
    else:
        stages = [("_step", tuple(own))]
    pure_input = spec.synapse.kind == "delta"
    at = dict.fromkeys(own, _in_row)
    bodies = []
    for k, (fn, writes) in enumerate(stages):
        lines = [f"x_{n} = {at[n](n, 'i')}" for n in own]
        if k == 0 or pure_input:
            lines += _inputs(spec)
            if len(stages) > 1 and not pure_input:
                lines.append("i_row[i] = i_in")
        else:
            lines.append("i_in = i_row[i]")
        args = ", ".join([f"x_{n}" for n in own] + ["i_in"] + [f"P_{n}[i]" for n in pm] + ["dt_ms"])
        lines.append(f"r_new = {fn}({args})")
        lines += [f"{_in_next(n, 'i')} = r_new[{q}]" for q, n in enumerate(own) if n in writes]
        at.update(dict.fromkeys(writes, _in_next))
        if k == len(stages) - 1:
            if spec.spiking is not None:
                th_args = ", ".join([f"r_new[{q}]" for q in range(len(own))] + [f"P_{n}[i]" for n in pm])
                lines += [f"fire_i = P_can_fire[i] & _threshold({th_args})", "fires[i] = fire_i"]
            else:
                lines.append("fires[i] = False")
        bodies.append("\n".join(lines))
    return bodies


def _check_stages(spec: ModelSpec) -> None:
    """ConfigError where a stage, called as Python on the model's defaults, returns a
    variable it does not declare in ``writes`` as anything but the very object it got (so
    the composer would drop a change). A stage that cannot run as Python is not checked."""
    from worminator.errors import ConfigError

    if not spec.step_stages:
        return
    own = [s.name for s in spec.state]
    pvals = [float(p.default) if not callable(p.default) else 0.5 for p in spec.params]
    x = [float(s.rest) if not callable(s.rest) else -1.25 for s in spec.state]
    x = [v + 0.123456789 * (k + 1) for k, v in enumerate(x)]  # distinct float objects
    for k, g in enumerate(spec.step_stages):
        fn = getattr(g.fn, "py_func", g.fn)
        args = [*x, 0.75, *pvals, 0.1]
        try:
            out = fn(*args)
        except Exception:  # noqa: BLE001 - numba-only code: not checkable here
            return
        for q, n in enumerate(own):
            if n not in g.writes and out[q] is not args[q]:
                raise ConfigError(f"model {spec.name!r}: step stage {k} changes {n!r} but does not declare it "
                                  "in its writes")
        x = [float(v) for v in out]


def _fire_free(spec: ModelSpec) -> str:
    """The free path's arrival: ``fire_i`` recomputed from the stepped state (the threshold
    of the same values, so the flag phase 1 stored), a compare instead of widening a byte."""
    if spec.spiking is None:
        return "fire_i = False"
    src = _free_src(spec)
    args = ", ".join([src(s.name, "i") for s in spec.state] + [f"P_{p.name}[i]" for p in spec.params])
    return f"fire_i = P_can_fire[i] & _threshold({args})"


def _free_src(spec: ModelSpec):
    """Where the free path's arrival reads a cell's state after phase 1."""
    written = _free_written(spec)

    def src(name: str, cell: str) -> str:
        return (_in_next if name in written else _in_row)(name, cell)

    return src


def _inputs(spec: ModelSpec) -> list[str]:
    """Per-cell lines (b, i bound, the own state in ``x_name``) that set ``i_in``, the input
    current of the step, and advance the input kind's own state (decays)."""
    lines = []
    kind = spec.synapse.kind
    if kind == "delta":
        lines.append("i_in = S_i_ext[b, i]")
    elif kind == "exp":
        lines += ["i_in = S_i_ext[b, i] + S_i_syn[b, i]", "S_i_syn[b, i] = S_i_syn[b, i] * P_syn_decay[i]"]
    elif kind == "alpha":
        lines += ["h_now = S_h_syn[b, i]", "i_in = S_i_ext[b, i] + S_i_syn[b, i]",
                  "S_i_syn[b, i] = P_syn_decay[i] * (S_i_syn[b, i] + P_syn_gain[i] * h_now)",
                  "S_h_syn[b, i] = h_now * P_syn_decay[i]"]
    elif kind == "conductance":
        var = spec.synapse.var
        if spec.synapse.signed:
            lines += ["g_now = S_g_syn[b, i]", "g_inh_now = S_g_inh[b, i]",
                      f"i_in = S_i_ext[b, i] + g_now * (P_e_rev_mv[i] - x_{var}) + "
                      f"g_inh_now * (P_e_rev_inh_mv[i] - x_{var})",
                      "S_g_syn[b, i] = g_now * P_syn_decay[i]", "S_g_inh[b, i] = g_inh_now * P_syn_decay[i]"]
        else:
            lines += ["g_now = S_g_syn[b, i]", f"i_in = S_i_ext[b, i] + g_now * (P_e_rev_mv[i] - x_{var})",
                      "S_g_syn[b, i] = g_now * P_syn_decay[i]"]
    else:  # pragma: no cover - ModelSpec only holds known kinds
        raise NotImplementedError(kind)
    if spec.gap is not None or spec.graded is not None:
        lines.append("i_in = i_in + cpl[i]")
    return lines


def _apply(spec: ModelSpec, src=_in_state, dst=_in_state, free: bool = False) -> str:
    """Per-cell phase 3 (b, i, amt = arrived weight, fire_i bound): arrival, reset. The own
    state and refractory count are read at ``src`` and written at ``dst`` (as in
    :func:`_integrate`); the input kind's state stays in its (B, N) arrays. ``free``: no
    cell can be refractory (the fused kernel sets a fired cell's count with its spike)."""
    own = [s.name for s in spec.state]
    pm = [p.name for p in spec.params]
    kind = spec.synapse.kind
    target = {"delta": getattr(spec.synapse, "var", ""), "exp": "i_syn", "alpha": "h_syn",
              "conductance": "g_syn"}[kind]
    lines = []
    if spec.delays:
        # the ring of cell i: slot k arrives in k + 1 ticks; a delay of d ticks puts this
        # tick's amount in slot d - 1 and takes slot 0's
        lines = ["d_i = P_delay_ticks[i]", "if d_i > 0:", "    r0 = i * (S_delay_ring.shape[1] // n_cells)",
                 "    arrived = S_delay_ring[b, r0]", "    for q in range(d_i - 1):",
                 "        S_delay_ring[b, r0 + q] = S_delay_ring[b, r0 + q + 1]",
                 "    S_delay_ring[b, r0 + d_i - 1] = amt", "    amt = arrived"]
    if kind == "conductance" and spec.synapse.signed:
        # the sign picks the channel (conductances stay >= 0), branch-free: the other channel
        # gets 0.0 added, which leaves a conductance (never -0.0) as it was
        lines += ["amt_exc = _select(amt >= 0.0, amt, 0.0)", "S_g_syn[b, i] += P_weight_scale[i] * amt_exc",
                  "S_g_inh[b, i] -= P_weight_scale[i] * (amt - amt_exc)"]
    elif kind != "delta":
        lines.append(f"S_{target}[b, i] += P_weight_scale[i] * amt")
    lines += [f"y_{n} = {src(n, 'i')} + P_weight_scale[i] * amt" if kind == "delta" and n == target else
              f"y_{n} = {src(n, 'i')}" for n in own]
    if spec.spiking is not None:
        # every cell's reset computed, a fired cell's kept (a select, vectorisable as above)
        args = ", ".join([f"y_{n}" for n in own] + [f"P_{n}[i]" for n in pm])
        lines.append(f"r_new = _reset({args})")
        lines += [f"{dst(n, 'i')} = _select(fire_i, r_new[{k}], y_{n})" for k, n in enumerate(own)]
        if not free:
            lines.append(f"{dst('refractory_left', 'i')} = _select(fire_i, P_refractory_ticks[i] - 1, "
                         f"{src('refractory_left', 'i')})")
    else:
        lines += [f"{dst(n, 'i')} = y_{n}" for n in own]
        if src is not dst and not free:
            lines.append(f"{dst('refractory_left', 'i')} = {src('refractory_left', 'i')}")
    return "\n".join(lines)


_TEMPLATE = '''\
"""Generated by worminator.engine.composer for the model {name!r}; do not edit."""
import numpy as np
from numba import njit

# _select, _step, _threshold, _reset (the model's functions), _electrode_set, _same_float,
# _same_exact and _first are set by the composer on this module before it runs.

# error_model="numpy": a float division by zero gives inf / nan rather than a Python
# exception (the check per division would keep LLVM from vectorising the cell loops)
_JIT = dict(cache=True, nogil=True, boundscheck=False, error_model="numpy")
_U1 = np.uint64(1)  # uint64 + int64 would be float64 in numba



@njit(**_JIT)
def phase_fire({sig}, fires):
    n_inst, n_cells = S_i_ext.shape
    cpl = np.zeros(n_cells, dtype=np.float64)
    grd_den = np.zeros(n_cells, dtype=np.float64)
    for b in range(n_inst):
{couple8}
        for i in range(n_cells):
{integrate8}
            fires[b, i] = fire_i


@njit(**_JIT)
def phase_update({sig}, fired, syn_total, stim):
    n_inst, n_cells = S_i_ext.shape
    for b in range(n_inst):
        for i in range(n_cells):
            amt = syn_total[b, i] + stim[b, i]
            fire_i = fired[b, i]
{apply8}


@njit(**_JIT)
def phase_readout({sig}, out):
    n_inst, n_cells = S_i_ext.shape
    for b in range(n_inst):
        for c in range(n_cells):
{readout_cell12}


@njit(**_JIT)
def run_range(b_lo, b_hi, {sig}, indptr, post, weight, shared_ptr, shared_cell, inst_ptr, inst_cell,
              inj_ptr, inj_cell, inj_val, clamp_ptr, clamp_cell, clamp_val,
              rec_cells, rec_state, rec_spikes, spike_count, left, right, motor, active):
    n_ticks = shared_ptr.shape[0] - 1
    n_inst, n_cells = S_i_ext.shape
    side = np.zeros((n_cells, 2), dtype=np.int64)  # how often each cell is listed left / right
    for k in range(left.shape[0]):
        side[left[k], 0] += 1
    for k in range(right.shape[0]):
        side[right[k], 1] += 1
    # the fired flags as bytes over whole 64-bit words (the padding stays False): the fired
    # list is gathered a word at a time, skipping the words of cells that did not fire
    n_words = (n_cells + 7) // 8
    fires_w = np.zeros(n_words, dtype=np.uint64)
    fires = fires_w.view(np.bool_)
    # unsigned cell and edge indices: numba adds a negative-index wraparound (~10 instructions)
    # to every signed index, which was most of a synaptic event's delivery
    fired_list = np.empty(n_words * 8, dtype=np.uint64)
    syn = np.zeros(n_cells, dtype=np.float64)
    stim = np.zeros(n_cells, dtype=np.float64)
    mark = np.zeros(n_cells, dtype=np.bool_)
    stim_list = np.empty(n_cells, dtype=np.int64)
    cpl = np.zeros(n_cells, dtype=np.float64)
    grd_den = np.zeros(n_cells, dtype=np.float64)  # graded: 1 + exp(...) of each presynaptic cell
    # instance b's own state in two row buffers: c_ (the state between ticks) and n_ (after
    # integrating); see _integrate for why
{buffers4}
    # every per-cell parameter the same (bit for bit) in every cell: the cell loops read
    # each as one scalar (the same values, so the same numbers) instead of an array per cell
{uniform_check4}
    i_row = np.zeros(n_cells, dtype=np.float64)  # a tick's input current, between stages
    for b in range(b_lo, b_hi):
        for i in range(n_cells):
{load_rows12}
        # free: no cell of instance b can be refractory in this call (none is at its start,
        # and a reset leaves at most 0 ticks): every cell steps every tick, so the selects
        # on refractoriness keep nothing, and the loops drop them (and the count: a fired
        # cell's is set with its spike below, the value the reset's select gives it)
        free = uniform and p_refractory_ticks <= 1
        for i in range(n_cells):
            free = free and c_refractory_left[i] <= 0
        for t in range(n_ticks):
            if active.shape[0] > 0 and not active[t, b]:
                if motor.shape[0] > 0:
                    motor[t, b, 0] = 0.0
                    motor[t, b, 1] = 0.0
                if rec_state.shape[0] > 0:
                    for r in range(rec_cells.shape[0]):
                        rec_state[t, b, r] = c_{primary}[rec_cells[r]]
                continue
            for k in range(inj_ptr[t], inj_ptr[t + 1]):
                S_i_ext[b, inj_cell[k]] += inj_val[k]
            for k in range(clamp_ptr[t], clamp_ptr[t + 1]):
                c_{primary}[clamp_cell[k]] = clamp_val[k]
            # 1-2. couplings (gap junctions, graded), integrate, threshold
{couple12}
            if free:
{integrate_free16}
            elif uniform:
                for i in range(n_cells):
{integrate_u16}
                    fires[i] = fire_i
            else:
                for i in range(n_cells):
{integrate16}
                    fires[i] = fire_i
            n_fired = 0
            for w in range(n_words):  # the fired cells, ascending (branch-free within a word)
                if fires_w[w] != 0:
                    for i in range(w * 8, w * 8 + 8):
                        fired_list[n_fired] = i
                        n_fired += fires[i]
            # 3. fired cells deliver (ascending), then the electrode set (ascending)
            for k in range(n_fired):
                j = fired_list[k]
                for e in range(np.uint64(indptr[j]), np.uint64(indptr[j + _U1])):
                    syn[np.uint64(post[e])] += weight[e]
            n_stim = _electrode_set(t, b, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, mark, stim_list)
            for k in range(1, n_stim):  # insertion sort: a few cells
                s = stim_list[k]
                q = k - 1
                while q >= 0 and stim_list[q] > s:
                    stim_list[q + 1] = stim_list[q]
                    q -= 1
                stim_list[q + 1] = s
            for k in range(n_stim):
                s = np.uint64(stim_list[k])
                for e in range(np.uint64(indptr[s]), np.uint64(indptr[s + _U1])):
                    stim[np.uint64(post[e])] += weight[e]
            # 3-4. arrival, reset, refractory period
            if free and n_stim == 0:
                # no electrode set this tick: stim holds +0.0 in every cell (it was zeroed,
                # and nothing added), so syn[i] + 0.0 is syn[i] + stim[i], without reading it
                for i in range(n_cells):
                    amt = syn[i] + 0.0
                    syn[i] = 0.0
{fire_free20}
{apply_free20}
            elif free:
                for i in range(n_cells):
                    amt = syn[i] + stim[i]
                    syn[i] = 0.0
                    stim[i] = 0.0
{fire_free20}
{apply_free20}
            elif uniform:
                for i in range(n_cells):
                    amt = syn[i] + stim[i]
                    syn[i] = 0.0
                    stim[i] = 0.0
                    fire_i = fires[i]
{apply_u20}
            else:
                for i in range(n_cells):
                    amt = syn[i] + stim[i]
                    syn[i] = 0.0
                    stim[i] = 0.0
                    fire_i = fires[i]
{apply20}
            for k in range(clamp_ptr[t], clamp_ptr[t + 1]):
                c_{primary}[clamp_cell[k]] = clamp_val[k]
            n_left = 0
            n_right = 0
            for k in range(n_fired):
                j = fired_list[k]
                spike_count[b, j] += 1
                if free:
                    c_refractory_left[j] = p_refractory_ticks - 1
                n_left += side[j, 0]
                n_right += side[j, 1]
                if rec_spikes.shape[0] > 0:
                    rec_spikes[t, b, j] = True
{readout12}
            if rec_state.shape[0] > 0:
                for r in range(rec_cells.shape[0]):
                    rec_state[t, b, r] = c_{primary}[rec_cells[r]]
        for i in range(n_cells):
{store_rows12}
'''


#: per-cell parameters that are integer or bool arrays (the rest are float64)
_EXACT_PARAMS = frozenset({"can_fire", "refractory_ticks", "delay_ticks"})
#: the parameters that are CSR arrays over edges, not one value per cell
_EDGE_PARAMS = frozenset({"gap_ptr", "gap_pre", "gap_w", "grd_ptr", "grd_pre", "grd_w"})


def _cell_params(spec: ModelSpec) -> tuple[str, ...]:
    """The per-cell parameter arrays of the kernels' signature (one value per cell)."""
    return tuple(n for n in _names(spec)[1] if n not in _EDGE_PARAMS)


def _scalar_params(text: str, names: tuple[str, ...]) -> str:
    """``text`` (a cell loop's body, cell ``i``) with every ``P_name[i]`` of the per-cell
    parameters ``names`` read as the scalar ``p_name`` (the run's value of every cell)."""
    import re

    pattern = re.compile(r"\bP_(" + "|".join(map(re.escape, names)) + r")\[i\]")
    return pattern.sub(lambda m: "p_" + m.group(1), text)


def _uniform_check(spec: ModelSpec) -> str:
    """Kernel prologue: ``uniform`` (every per-cell parameter the same bits in every cell)
    and the scalars ``p_name`` the uniform loops read."""
    names = _cell_params(spec)
    lines = ["uniform = True"]
    for n in names:
        check = "_same_exact" if n in _EXACT_PARAMS else "_same_float"
        lines += [f"uniform = uniform and {check}(P_{n})", f"p_{n} = _first(P_{n})"]
    return "\n".join(lines)


def generate_source(spec: ModelSpec) -> str:
    """The kernels' Python source for ``spec`` (see the module docstring)."""
    state, params = _names(spec)
    sig = ", ".join([f"S_{n}" for n in state] + [f"P_{n}" for n in params] + ["dt_ms"])
    integrate, apply, couple = _integrate(spec), _apply(spec), _couple(spec)
    rows = [s.name for s in spec.state] + ["refractory_left"]
    buffers = "\n".join(f"{w}_{n} = np.empty(n_cells, dtype=S_{n}.dtype)" for n in rows for w in "cn")
    load_rows = "\n".join(f"c_{n}[i] = S_{n}[b, i]" for n in rows)
    store_rows = "\n".join(f"S_{n}[b, i] = c_{n}[i]" for n in rows)
    f_integrate, f_apply = _integrate(spec, _in_row, _in_next), _apply(spec, _in_next, _in_row)
    cells = _cell_params(spec)
    f_couple, readout = _couple(spec, _in_row), _readout(spec, _in_row)
    if spec.readout is None:
        readout_cell = "out[b, c] = 0.0"
    else:
        cargs = ", ".join([f"S_{s.name}[b, c]" for s in spec.state] + [f"P_{q.name}[c]" for q in spec.params] +
                          ["dt_ms"])
        readout_cell = f"out[b, c] = _readout({cargs})"

    def ind(text, n):
        return textwrap.indent(text, " " * n)

    return _TEMPLATE.format(
        couple8=ind(couple, 8), couple12=ind(f_couple, 12),
        readout12=ind(readout, 12), readout_cell12=ind(readout_cell, 12),
        name=spec.name, sig=sig, primary=spec.primary, buffers4=ind(buffers, 4),
        load_rows12=ind(load_rows, 12), store_rows12=ind(store_rows, 12),
        integrate8=ind(integrate, 12), apply8=ind(apply, 12),
        uniform_check4=ind(_uniform_check(spec), 4),
        integrate16=ind(f_integrate, 20), integrate_u16=ind(_scalar_params(f_integrate, cells), 20),
        apply20=ind(f_apply, 20), apply_u20=ind(_scalar_params(f_apply, cells), 20),
        integrate_free16=ind("\n".join("for i in range(n_cells):\n" + ind(_scalar_params(body, cells), 4)
                                        for body in _integrate_free(spec)), 16),
        apply_free20=ind(_scalar_params(_apply(spec, _free_src(spec), _in_row, free=True), cells), 20),
        fire_free20=ind(_scalar_params(_fire_free(spec), cells), 20),
    )


def cache_dir() -> Path:
    """Where generated kernels (and numba's cache of them) live: $WORMINATOR_KERNEL_DIR, else
    ~/.cache/worminator/composed, else a folder in the temporary directory."""
    return kernel_dir("composed")


def _digest(spec: ModelSpec, source: str) -> str:
    from worminator import kernel_cache

    h = hashlib.sha256(source.encode())
    # an LLVM option of the compile, not in the text: machine code differs with it
    h.update(f"vector_interleave={spec.vector_interleave}".encode())
    # models.vector_exp: compiled into the step of a model that calls vexp (hh)
    for dotted in ("engine.composer", "models.contract", "models.electrode_sets", "models.vector_exp"):
        h.update(kernel_cache.module_path(dotted).read_bytes())
    h.update(spec.source_text().encode())
    return h.hexdigest()[:20]


def compose(spec: ModelSpec) -> ComposedKernels:
    """The compiled kernels of ``spec`` (generated, written and imported once per process;
    numba compiles each on first call, or loads it from its cache)."""
    source = generate_source(spec)
    tag = f"{spec.name}_{_digest(spec, source)}"
    if tag in _MEMO:
        return _MEMO[tag]
    _check_stages(spec)
    safe = "".join(c if c.isalnum() else "_" for c in tag)
    from worminator.models.electrode_sets import electrode_set

    fns = spec.functions()
    attrs = {"_select": select, "_step": fns["step"], "_threshold": fns.get("threshold"), "_reset": fns.get("reset"),
             "_readout": fns.get("readout"), "_electrode_set": electrode_set, "_same_float": _same_float,
             "_same_exact": _same_exact, "_first": _first}
    attrs.update({f"_stage{k}": g.fn for k, g in enumerate(spec.step_stages)})
    path = cache_dir() / f"{safe}.py"
    module = import_source(path, source, f"_worminator_composed_{safe}", attrs)
    for name in ("run_range", "phase_fire", "phase_update", "phase_readout"):
        _compiles_with_many_alias_checks(getattr(module, name), spec.vector_interleave)
    state, params = _names(spec)
    kernels = ComposedKernels(spec, state, params, module.run_range, module.phase_fire, module.phase_update, path,
                              module.phase_readout)
    _MEMO[tag] = kernels
    return kernels
