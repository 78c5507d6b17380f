"""Compile a Connectome into arrays: the Network the engine runs.

A Network is immutable data: the edges in CSR by presynaptic cell (so a fired cell delivers
one contiguous row of weights), the populations (which cells run which neuron model with
which per-cell parameters) and the motor readout. Perturbations (remove cells, remove or
scale edges, replace weights) return a new Network over the same cells, without re-reading
any file: cell indices stay stable so recordings, electrodes and readouts keep meaning.

Electrical edges: when every population runs a contract model with gap junctions
(``ModelSpec.gap``; ``gap_junctions=True`` asks for it, and fails otherwise), they leave the
delivery CSR and form a symmetric CSR of gap conductances (``gap_*``, by postsynaptic cell)
from which the composed kernels form ``g * (V_pre - V_post)`` every tick. Otherwise (busbice,
lif, izhikevich, mixed networks) they stay summed with the chemical ones, as published.
A gap junction listed in one direction, or both, is one symmetric coupling of the larger
weight. Graded transmission (``ModelSpec.graded``) reads the delivery CSR's edges of its
classes (a CSR by postsynaptic cell of its own): they still deliver electrode-fired cells'
weights too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from worminator.connectome.readouts import choose_readout, readout_cells
from worminator.connectome.types import SYNAPSE_CLASSES, Connectome
from worminator.engine.graded_links import SCALE_PARAM as GRADED_SCALE
from worminator.engine.population_time import fmt_dt, split_selection_dt, whole_ticks
from worminator.errors import ConfigError
from worminator.models.base import NeuronModel, get_model, is_model_file, per_cell
from worminator.models.contract import spec_of


@dataclass(frozen=True)
class Population:
    """Cells (global indices, sorted) that run one model with per-cell ``params``.

    dt_s: the population's own time step (s); ``every``: engine ticks per step of it (the
    network ticks at the finest population's step; docs/models.md "Time"). A population
    with ``every`` k steps on every k-th engine tick and then receives what was delivered
    to it over its k ticks. busbice, without a time constant, steps every tick unless given
    its own step.
    """

    model: NeuronModel
    cells: np.ndarray  # (n_pop,) int64
    params: dict[str, np.ndarray]
    dt_s: float | None = None
    every: int = 1


@dataclass(frozen=True)
class MotorReadout:
    """Left/right motor readout after each tick.

    variable: "state" sums the primary state variable of the listed cells, then (if
    ``reset``) sets it to zero (Busbice's muscles); "fired" counts the listed cells that fired;
    "graded" sums the listed cells' spike equivalents (a non-spiking model's
    ``ModelSpec.readout``; a spiking cell's spike counts 1).
    name: the readout's name (:data:`worminator.connectome.readouts.READOUTS`, ``auto``
    resolved), or "custom" for lists given by hand.
    """

    left: np.ndarray  # (n_left,) int64
    right: np.ndarray  # (n_right,) int64
    variable: str = "state"
    reset: bool = True
    name: str = "custom"

    @property
    def reset_cells(self) -> np.ndarray:
        return np.union1d(self.left, self.right).astype(np.int64)


@dataclass(frozen=True)
class Network:
    """A compiled network over ``cells`` (update order = index order).

    Edge arrays are (n_edges,) and sorted by (pre, post); ``indptr`` is (n_cells + 1,) so the
    out-edges of cell j are ``post[indptr[j]:indptr[j+1]]``.
    """

    cells: tuple[str, ...]
    kinds: np.ndarray  # (n_cells,) str
    pre: np.ndarray  # (n_edges,) int64
    post: np.ndarray  # (n_edges,) int64
    weight: np.ndarray  # (n_edges,) float64
    synapse_class: np.ndarray  # (n_edges,) str
    indptr: np.ndarray  # (n_cells + 1,) int64
    populations: tuple[Population, ...]
    readout: MotorReadout | None
    dt_s: float
    removed: np.ndarray  # (n_cells,) bool: ablated cells (no edges, never fire)
    connectome: Connectome = field(repr=False)
    perturbations: tuple[str, ...] = ()
    #: gap junctions apart (see the module docstring): (n_gap,) symmetric couplings sorted
    #: by (post, pre), each junction in both directions; empty when electrical edges are summed
    gap_pre: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    gap_post: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    gap_weight: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gap_junctions: bool = False

    # -- queries --------------------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        return len(self.cells)

    @property
    def n_edges(self) -> int:
        return int(self.pre.size)

    @property
    def index(self) -> dict[str, int]:
        return self.connectome.index

    def select(self, spec) -> np.ndarray:
        """Cell indices for a selection spec (names, globs, groups; see Connectome.select)."""
        if isinstance(spec, np.ndarray) and spec.dtype.kind in "iu":
            return np.unique(spec.astype(np.int64))
        return self.connectome.select(spec)

    def population_of(self) -> np.ndarray:
        """(n_cells,) int: index of the population each cell belongs to."""
        out = np.empty(self.n_cells, dtype=np.int64)
        for k, pop in enumerate(self.populations):
            out[pop.cells] = k
        return out

    @property
    def single_model(self) -> NeuronModel | None:
        """The model when one population covers every cell, else None."""
        if len(self.populations) == 1:
            return self.populations[0].model
        return None

    @property
    def gap_indptr(self) -> np.ndarray:
        """(n_cells + 1,) int64: the gap couplings onto cell i are ``gap_pre[p[i]:p[i+1]]``."""
        out = np.zeros(self.n_cells + 1, np.int64)
        np.cumsum(np.bincount(self.gap_post, minlength=self.n_cells), out=out[1:])
        return out

    def integer_weights(self) -> bool:
        return bool(np.all(self.weight == np.rint(self.weight)))

    # -- time -----------------------------------------------------------------------------
    @property
    def continuous_time(self) -> bool:
        """Whether some population integrates over ``dt_s`` (its model's
        :attr:`~worminator.models.base.NeuronModel.time_step` is ``"dt_s"``, as lif's and the
        contract models' are); a ``"tick"`` model (busbice) has no time constant: a tick is
        its unit of time."""
        return any(p.model.time_step == "dt_s" for p in self.populations)

    def steps_per_period(self, period_s: float) -> int:
        """Engine ticks in one closed-loop period of ``period_s`` seconds.

        1 for a network of discrete-time populations only (busbice ticks once per period,
        by its definition); otherwise round(period_s / dt_s), and ConfigError when the
        period is not a whole number of the engine's ticks or of some population's steps
        (each population steps every ``Population.every`` ticks: docs/models.md "Time").
        """
        if not self.continuous_time:
            return 1
        steps = whole_ticks(float(period_s), self.dt_s)
        if steps is None:
            raise ConfigError(f"a period of {period_s:g} s is not a whole number of the network's {self.dt_s:g} s "
                              f"steps ({float(period_s) / self.dt_s:.6g} steps)")
        for pop in self.populations:
            if steps % pop.every:
                raise ConfigError(
                    f"a period of {period_s:g} s is not a whole number of the {pop.model.name} population's "
                    f"{fmt_dt(pop.dt_s or self.dt_s)} steps ({steps / pop.every:.6g} steps; its cells "
                    f"{self.cells[int(pop.cells[0])]}...): give it a step that divides the period")
        return int(steps)

    def population_steps_per_period(self, period_s: float) -> tuple[int, ...]:
        """Each population's own steps in one period (its ``dt_s`` x these = the period)."""
        steps = self.steps_per_period(period_s)
        if not self.continuous_time:
            return tuple(1 for _ in self.populations)
        return tuple(steps // p.every for p in self.populations)

    def brain_time(self, period_s: float) -> dict:
        """The brain's time in one closed-loop period as the run records it:
        ``shared_clock`` (every population steps at the engine's tick), ``engine_dt_s`` and
        per population ``model``, ``cells``, ``brain_dt_s`` (its own step) and
        ``steps_per_period`` (brain_dt_s x steps_per_period = period_s; busbice alone: one
        tick of the whole period)."""
        per = self.population_steps_per_period(period_s)
        continuous = self.continuous_time
        pops = [{"model": p.model.name, "cells": int(p.cells.size),
                 "brain_dt_s": (p.dt_s or self.dt_s) if continuous else float(period_s), "steps_per_period": k}
                for p, k in zip(self.populations, per, strict=True)]
        return {"shared_clock": all(p.every == 1 for p in self.populations),
                "engine_dt_s": self.dt_s if continuous else float(period_s), "populations": pops}

    # -- perturbations --------------------------------------------------------------------
    def remove_cells(self, spec) -> Network:
        """Ablate cells: their edges go and they never fire; indices stay."""
        idx = self.select(spec)
        removed = self.removed.copy()
        removed[idx] = True
        keep = ~(removed[self.pre] | removed[self.post])
        net = self._with_edges(self.pre[keep], self.post[keep], self.weight[keep], self.synapse_class[keep])
        pops = []
        for pop in self.populations:
            local = np.flatnonzero(removed[pop.cells])
            pops.append(replace(pop, params=pop.model.silenced(pop.params, local)) if local.size else pop)
        names = ",".join(self.cells[i] for i in idx)
        g_keep = ~(removed[self.gap_pre] | removed[self.gap_post])
        net = replace(net, removed=removed, populations=tuple(pops), gap_pre=self.gap_pre[g_keep],
                      gap_post=self.gap_post[g_keep], gap_weight=self.gap_weight[g_keep],
                      perturbations=self.perturbations + (f"remove_cells({names})",))
        return _attach_couplings(net)

    def _gap_mask(self, pre, post, synapse_class) -> np.ndarray:
        """(n_gap,) bool: couplings selected as in :meth:`edge_mask`, symmetric (a junction
        goes, or scales, in both directions when either is selected)."""
        if synapse_class is not None:
            classes = [synapse_class] if isinstance(synapse_class, str) else list(synapse_class)
            if "electrical" not in classes:
                return np.zeros(self.gap_pre.size, bool)
        def pick(a, b):
            m = np.ones(a.size, bool)
            if pre is not None:
                m &= np.isin(a, self.select(pre))
            if post is not None:
                m &= np.isin(b, self.select(post))
            return m
        return pick(self.gap_pre, self.gap_post) | pick(self.gap_post, self.gap_pre)

    def edge_mask(self, pre=None, post=None, synapse_class: str | Sequence[str] | None = None) -> np.ndarray:
        """(n_edges,) bool: edges from ``pre`` cells to ``post`` cells of the given classes."""
        mask = np.ones(self.n_edges, dtype=bool)
        if pre is not None:
            mask &= np.isin(self.pre, self.select(pre))
        if post is not None:
            mask &= np.isin(self.post, self.select(post))
        if synapse_class is not None:
            classes = [synapse_class] if isinstance(synapse_class, str) else list(synapse_class)
            bad = set(classes) - set(SYNAPSE_CLASSES)
            if bad:
                raise ConfigError(f"unknown synapse class {sorted(bad)[0]!r}; expected one of {SYNAPSE_CLASSES}")
            mask &= np.isin(self.synapse_class, classes)
        return mask

    def remove_edges(self, pre=None, post=None, synapse_class=None) -> Network:
        """Lesion the edges selected as in :meth:`edge_mask`."""
        keep = ~self.edge_mask(pre, post, synapse_class)
        net = self._with_edges(self.pre[keep], self.post[keep], self.weight[keep], self.synapse_class[keep])
        g_keep = ~self._gap_mask(pre, post, synapse_class)
        net = replace(net, gap_pre=self.gap_pre[g_keep], gap_post=self.gap_post[g_keep],
                      gap_weight=self.gap_weight[g_keep])
        return _attach_couplings(replace(net, perturbations=self.perturbations + (f"remove_edges(pre={pre}, post={post}, class={synapse_class})",)))

    def scale_edges(self, factor: float, pre=None, post=None, synapse_class=None) -> Network:
        """Multiply the selected edges' weights by ``factor``."""
        w = self.weight.copy()
        m = self.edge_mask(pre, post, synapse_class)
        w[m] *= float(factor)
        g = self.gap_weight.copy()
        g[self._gap_mask(pre, post, synapse_class)] *= float(factor)
        return replace(self, gap_weight=g).replace_weights(w, label=f"scale_edges({factor}, pre={pre}, post={post}, class={synapse_class})")

    def replace_weights(self, weight: np.ndarray, label: str = "replace_weights") -> Network:
        """A Network with the same edges (this Network's order) and new weights (n_edges,)."""
        w = np.asarray(weight, dtype=np.float64)
        if w.shape != self.weight.shape:
            raise ConfigError(f"replace_weights: expected {self.n_edges} weights, got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ConfigError("replace_weights: weights must be finite")
        return _attach_couplings(replace(self, weight=w, perturbations=self.perturbations + (label,)))

    def _with_edges(self, pre, post, weight, syn) -> Network:
        pre, post, weight, syn, indptr = _csr(self.n_cells, pre, post, weight, syn)
        return _attach_couplings(replace(self, pre=pre, post=post, weight=weight, synapse_class=syn, indptr=indptr))


def _csr(n_cells, pre, post, weight, syn):
    order = np.lexsort((post, pre))
    pre, post, weight, syn = pre[order], post[order], weight[order], syn[order]
    indptr = np.zeros(n_cells + 1, dtype=np.int64)
    np.cumsum(np.bincount(pre, minlength=n_cells), out=indptr[1:])
    return pre.astype(np.int64), post.astype(np.int64), weight.astype(np.float64), syn, indptr


def compile_network(
    connectome: Connectome,
    model: str | NeuronModel = "busbice",
    *,
    populations: Sequence[tuple] | None = None,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    order: str = "file",
    readout: str | tuple[Sequence[str], Sequence[str]] | None = "published",
    dt_s: float | None = None,
    synapse_classes: Sequence[str] | None = None,
    gap_junctions: bool | None = None,
) -> Network:
    """Compile ``connectome`` into a Network.

    model: the model of every cell not claimed by ``populations``.
    populations: [(model, selection), ...]: cells matching each selection (first match wins)
        run that model; e.g. ``[("lif", "AVA*,AVB*")]`` with ``model="busbice"`` mixes both.
        A population's own time step: ``(model, selection, dt_s)`` or a selection ending in
        ``@dt=0.01ms``; the others step at ``dt_s`` (docs/models.md "Time").
    params: per model name, parameter overrides (scalars or per-population arrays), and
        the model's constructor options (:meth:`NeuronModel.options`: busbice's ``order``,
        ``dtype``), which configure the population's model instance.
    order: the update order, "file" (the original's sweep) or "synchronous", of every model
        with an ``order`` option (busbice's; ``params`` may set it per model instead).
    readout: a named readout (``auto``, ``published`` / ``corrected`` Busbice muscle lists,
        ``muscles``, ``motor-neurons``: :mod:`worminator.connectome.readouts`), (left names,
        right names), or None. Cells of a named readout absent from the connectome are left
        out (``readout=None`` when none is present, or ``auto`` finds no readout).
    dt_s: the step of every population without its own (lif and contract models integrate
        over it; None: as given in ``params``, else the finest ``default_dt_s`` of their models,
        else 1 ms). The network's ``dt_s``, its engine tick (recordings' time), is the finest
        population step.
    synapse_classes: which edge classes to keep (default both chemical and electrical).
    gap_junctions: electrical edges as gap-junction currents (module docstring); None: when
        every population's model has them (``ModelSpec.gap``), else summed as published.
    """
    c = connectome
    # a model file's parameters may be keyed by its path (run --model FILE.py --model-param)
    params = {(get_model(k).name if is_model_file(k) else k): dict(v) for k, v in (params or {}).items()}
    entries = [_population_entry(e) for e in populations or []] + [(model, None, None)]
    resolved = [_model_instance(m, order, params) for m, _, _ in entries]
    if dt_s is None:
        # the step of populations without their own: a dt_s given among the parameters of a
        # model that integrates over one (time_step "dt_s"), the --model's first
        given = [params[m.name]["dt_s"] for m in reversed(resolved)
                 if m.time_step == "dt_s" and "dt_s" in params.get(m.name, {})]
        given += [v["dt_s"] for k, v in params.items() if "dt_s" in v and _takes_dt_s(k)]
        # else the finest step a contract model declares (hh: 0.025 ms) among them, else 1 ms
        declared = [s.default_dt_s for m, (_, _, own) in zip(resolved, entries, strict=True)
                    if own is None and (s := spec_of(m)) is not None and s.default_dt_s]
        fallback = min(declared) if declared else 1e-3
        dt_s = float(given[0] if given else fallback)
    if dt_s <= 0:
        raise ConfigError(f"dt_s must be positive, got {dt_s}")

    owner = np.full(c.n_cells, -1, dtype=np.int64)
    for k, (_, selection, _) in enumerate(entries):
        idx = np.arange(c.n_cells) if selection is None else c.select(selection)
        idx = idx[owner[idx] < 0]
        owner[idx] = k
    present = [k for k in range(len(entries)) if np.any(owner == k)]
    # the engine ticks at the finest step; every population's step is a whole number of ticks
    step_s = {k: float(entries[k][2] or dt_s) for k in present}
    tick_s = min(step_s.values(), default=dt_s)
    if any(entries[k][2] is not None for k in present) and all(resolved[k].time_step == "tick" for k in present):
        names = ", ".join(sorted({resolved[k].name for k in present}))
        raise ConfigError(f"a {names} population's own @dt= needs a continuous-time population beside it: "
                          f"{names} alone ticks once per closed-loop period (its time step is one tick)")
    # graded cells drive the other populations' cells: each takes its graded_in_scale
    graded_sources = any((s := spec_of(resolved[k])) is not None and s.graded is not None for k in present)
    pops = []
    for k in present:
        inst = resolved[k]
        every = whole_ticks(step_s[k], tick_s)
        if every is None:
            raise ConfigError(
                f"population {_label(inst, entries[k][1])}: its step {fmt_dt(step_s[k])} is not a whole number of "
                f"the network's finest step {fmt_dt(tick_s)} (every population's step must be a multiple of it)")
        cells_k = np.flatnonzero(owner == k).astype(np.int64)
        names = tuple(c.cells[i] for i in cells_k)
        overrides = _without_options(inst, params.get(inst.name))
        scale = None
        if overrides and GRADED_SCALE in overrides:  # the engine's parameter, not the model's
            overrides = dict(overrides)
            scale = overrides.pop(GRADED_SCALE)
        if inst.time_step == "dt_s":  # the model integrates over its population's step
            overrides = {**(overrides or {}), "dt_s": step_s[k]}
        p = inst.params(names, overrides)
        if graded_sources:
            _graded_input_scale(inst, p, scale, len(names))
        elif scale is not None:
            raise ConfigError(f"{inst.name} {GRADED_SCALE}: no population of this network is graded")
        pops.append(Population(inst, cells_k, p, dt_s=step_s[k], every=every))
    dt_s = tick_s

    keep = np.ones(c.n_edges, dtype=bool)
    if synapse_classes is not None:
        keep = np.isin(c.synapse_class, list(synapse_classes))
    gap_capable = all((s := spec_of(p.model)) is not None and s.gap is not None for p in pops)
    if gap_junctions and not gap_capable:
        plain = sorted({p.model.name for p in pops if (s := spec_of(p.model)) is None or s.gap is None})
        raise ConfigError(f"gap_junctions: model(s) {', '.join(plain)} have no gap-junction current")
    gaps = gap_capable if gap_junctions is None else bool(gap_junctions)
    electrical = keep & (c.synapse_class == "electrical") if gaps else np.zeros(c.n_edges, bool)
    gap_pre, gap_post, gap_w = _symmetric(c.n_cells, c.pre[electrical], c.post[electrical], c.weight[electrical])
    keep &= ~electrical
    pre, post, weight, syn, indptr = _csr(c.n_cells, c.pre[keep], c.post[keep], c.weight[keep], c.synapse_class[keep])
    net = Network(
        cells=c.cells,
        kinds=c.kinds(),
        pre=pre,
        post=post,
        weight=weight,
        synapse_class=syn,
        indptr=indptr,
        populations=tuple(pops),
        readout=None,
        dt_s=float(dt_s),
        removed=np.zeros(c.n_cells, dtype=bool),
        connectome=c,
        gap_pre=gap_pre, gap_post=gap_post, gap_weight=gap_w, gap_junctions=gaps,
    )
    return _attach_couplings(replace(net, readout=_resolve_readout(net, readout)))


def _symmetric(n_cells, pre, post, weight):
    """Gap couplings in both directions, sorted by (post, pre): G = max(W, W^T) elementwise
    (a junction listed once or twice is one coupling; parallel entries are summed first)."""
    from scipy import sparse

    w = sparse.coo_matrix((weight.astype(np.float64), (pre, post)), shape=(n_cells, n_cells)).tocsr()
    w.setdiag(0)  # a junction of a cell with itself carries no current
    g = w.maximum(w.T).tocoo()
    m = g.data != 0
    b, a, val = g.row[m].astype(np.int64), g.col[m].astype(np.int64), g.data[m]  # b pre, a post
    order = np.lexsort((b, a))
    return b[order], a[order], val[order]


def _by_post(n: int, pre_l, post_l, w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    order = np.lexsort((pre_l, post_l))
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(post_l, minlength=n), out=ptr[1:])
    return ptr, pre_l[order].astype(np.int64), w[order].astype(np.float64)


def _attach_couplings(net: Network) -> Network:
    """Give each contract population with gap junctions or graded synapses its CSRs by
    postsynaptic cell (population-local indices; couplings across populations are left out)."""
    pops = []
    for pop in net.populations:
        spec = spec_of(pop.model)
        if spec is None or (spec.gap is None and spec.graded is None):
            pops.append(pop)
            continue
        local = np.full(net.n_cells, -1, np.int64)
        local[pop.cells] = np.arange(pop.cells.size)
        params = dict(pop.params)
        n = pop.cells.size
        if spec.gap is not None:
            m = (local[net.gap_pre] >= 0) & (local[net.gap_post] >= 0)
            params["gap_ptr"], params["gap_pre"], params["gap_w"] = _by_post(
                n, local[net.gap_pre[m]], local[net.gap_post[m]], net.gap_weight[m])
        if spec.graded is not None:
            m = (local[net.pre] >= 0) & (local[net.post] >= 0) & np.isin(net.synapse_class, list(spec.graded.classes))
            params["grd_ptr"], params["grd_pre"], params["grd_w"] = _by_post(
                n, local[net.pre[m]], local[net.post[m]], net.weight[m])
        pops.append(replace(pop, params=params))
    return replace(net, populations=tuple(pops))


def _graded_input_scale(model: NeuronModel, params: dict, given, n: int) -> None:
    """Put the population's per-cell ``graded_in_scale`` into ``params`` (the current per
    unit weight its cells take from graded cells of other populations;
    :mod:`worminator.engine.graded_links`): ``given``, else a graded model's own
    ``graded_scale``, else the model's ``graded_input_scale``; none for a model without."""
    spec = spec_of(model)
    default = params["graded_scale"] if spec is not None and spec.graded is not None else model.graded_input_scale
    if given is None and default is None:
        return
    if default is None:
        raise ConfigError(f"{model.name} {GRADED_SCALE}: {model.name} cells take no graded input "
                          "(their tick takes spike sums only)")
    params[GRADED_SCALE] = per_cell(default if given is None else given, n, np.float64, f"{model.name} {GRADED_SCALE}")
    if not np.all(np.isfinite(params[GRADED_SCALE])):
        raise ConfigError(f"{model.name}: parameter {GRADED_SCALE!r} must be finite")


def _label(model: NeuronModel, selection) -> str:
    return f"{model.name}:{selection}" if selection is not None else f"{model.name} (the cells no population claims)"


def _population_entry(entry) -> tuple[Any, Any, float | None]:
    """(model, selection) or (model, selection, dt_s) -> (model, selection, dt_s or None); a
    selection string may end in ``@dt=<step>`` (:mod:`worminator.engine.population_time`)."""
    if len(entry) not in (2, 3):
        raise ConfigError(f"population {entry!r}: expected (model, cells) or (model, cells, dt_s)")
    m, selection = entry[0], entry[1]
    own = entry[2] if len(entry) == 3 else None
    if isinstance(selection, str):
        selection, written = split_selection_dt(selection, f"population {getattr(m, 'name', m)}:")
        own = written if own is None else own
    if own is not None and not float(own) > 0:
        raise ConfigError(f"population {getattr(m, 'name', m)}:{selection}: dt_s must be positive, got {own}")
    return m, selection, None if own is None else float(own)


def _takes_dt_s(name: str) -> bool:
    """Whether the registered model ``name`` integrates over a ``dt_s`` parameter."""
    try:
        return get_model(name).time_step == "dt_s"
    except ConfigError:
        return False


def _model_instance(m, order: str, params: Mapping[str, Mapping[str, Any]]) -> NeuronModel:
    """The model instance of a population: ``m`` itself when given as one, else the
    registered model (or a model file's: :func:`~worminator.models.base.get_model`),
    configured by its constructor options among its ``params``, and ``order`` where it
    takes one and was named (:meth:`~worminator.models.base.NeuronModel.with_options`)."""
    inst = get_model(m)
    opts = inst.options()
    given = {k: v for k, v in params.get(inst.name, {}).items() if k in opts}
    if "order" in opts and not isinstance(m, NeuronModel):  # an instance given keeps its own
        given.setdefault("order", order)
    return inst.with_options(**given) if given else inst


def _without_options(model: NeuronModel, overrides):
    """``overrides`` less the model's constructor options (they configured the instance)."""
    if not overrides:
        return overrides
    opts = model.options()
    return {k: v for k, v in overrides.items() if k not in opts} if opts else overrides


def _resolve_readout(net: Network, readout) -> MotorReadout | None:
    if readout is None:
        return None
    name = "custom"
    if isinstance(readout, str):
        name = choose_readout(net.cells) if readout == "auto" else readout
        if name is None:
            return None
        left_names, right_names = readout_cells(name, net.cells)
        left = np.array([net.index[n] for n in left_names], dtype=np.int64)
        right = np.array([net.index[n] for n in right_names], dtype=np.int64)
        if left.size == 0 and right.size == 0:
            return None
    else:
        left_spec, right_spec = readout
        left, right = net.select(left_spec), net.select(right_spec)
    owner = net.population_of()
    readout_models = [net.populations[k].model for k in np.unique(owner[np.union1d(left, right)])]
    if readout_models and all(m.readout_state for m in readout_models) and name != "motor-neurons":
        # Muscles never fire: Busbice reads their accumulators and resets them (the model
        # declares it: NeuronModel.readout_state).
        return MotorReadout(left, right, variable="state", reset=True, name=name)
    if any((s := spec_of(net.populations[k].model)) is not None and s.readout is not None
           for k in np.unique(owner[np.union1d(left, right)])):
        # non-spiking cells are read by their spike equivalents per tick (ModelSpec.readout;
        # a spiking cell in the lists still counts its spikes)
        return MotorReadout(left, right, variable="graded", reset=False, name=name)
    # Motor neurons are read by what they send the muscles: Busbice's muscle sum is the
    # count of the motor neurons that fired, weighted by their junctions, so without the
    # muscles the count of each side's listed motor neurons that fired stands in for it.
    # (Their accumulators would not do: with only the junctions onto muscles signed they
    # stay positive and near equal on both sides, and the robot would only go forward.)
    return MotorReadout(left, right, variable="fired", reset=False, name=name)
