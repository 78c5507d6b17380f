"""What learning may change: gains on the connectome's weights, with the wiring kept.

A :class:`ParameterSpace` turns a parameter vector x (dim,) -- or a population X (C, dim) --
into edge weights. Every parameter is a non-negative *gain*; 1 everywhere is the unmodified
connectome. Kinds:

- ``edge``: one gain per edge (of the edges leaving ``cells``, default all);
- ``synapse-class``: one gain per synapse class present (chemical, electrical);
- ``neuron``: one gain per presynaptic cell that can fire and sends edges (ASEL apart
  from ASER, left apart from right): the cell's outgoing weights scale;
- ``neuron-class``: one gain per presynaptic neuron class (AVA, RIM, ...; cells that never
  fire, the muscles, send nothing and get none): the class's outgoing weights scale;
- ``threshold``: one firing-threshold multiplier per postsynaptic neuron class: busbice fires
  when |a| > threshold and a cell's accumulator is linear in its incoming weights, so
  multiplying a cell's threshold by t is the same as dividing its incoming weights by t.
  The learned network stays a plain weighted graph that every reader and ``worminator run``
  take, with no per-cell threshold attribute to carry.

Signs never change (a gain is >= 0) and no edge is added or removed: on integer (busbice)
weights a scaled weight is rounded and kept at magnitude >= 1, so an edge never vanishes.
Bounds clip every gain; the regularisation penalty is ``regularisation * mean((g - 1)^2)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from worminator.connectome.types import SYNAPSE_CLASSES, Connectome
from worminator.errors import ConfigError
from worminator.learning.tasks import PARAMETER_KINDS, ParameterSpec
from worminator.models.busbice import MUSCLE_PREFIXES


@dataclass(frozen=True)
class ParameterSpace:
    """The parameters of one task on one connectome (its cells and edges fix ``dim``).

    connectome: the reference network (``dim`` and the parameter names come from it);
    :meth:`apply` takes any connectome over the same cells (a shuffle of it, say) and maps
    each of its edges to a parameter the same way. kind, cells, lower, upper,
    regularisation: as :class:`~worminator.learning.tasks.ParameterSpec`.
    """

    connectome: Connectome
    kind: str = "neuron-class"
    cells: str | None = None
    lower: float = 0.25
    upper: float = 4.0
    regularisation: float = 0.0
    names: tuple[str, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in PARAMETER_KINDS:
            raise ConfigError(f"parameters kind {self.kind!r}; expected one of {', '.join(PARAMETER_KINDS)}")
        if not (0.0 <= self.lower <= 1.0 <= self.upper) or self.lower == self.upper:
            raise ConfigError(f"parameters bounds [{self.lower:g}, {self.upper:g}] must be >= 0 and contain 1")
        object.__setattr__(self, "names", self._names(self.connectome))
        if not self.names:
            raise ConfigError(f"parameters kind {self.kind!r}, cells {self.cells!r}: nothing to change "
                              f"in {self.connectome.name or self.connectome.source!r}")

    @classmethod
    def from_spec(cls, spec: ParameterSpec, connectome: Connectome) -> ParameterSpace:
        return cls(connectome, kind=spec.kind, cells=spec.cells, lower=spec.lower, upper=spec.upper,
                   regularisation=spec.regularisation)

    # -- structure ------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return len(self.names)

    def x0(self) -> np.ndarray:
        """(dim,) ones: the unmodified connectome."""
        return np.ones(self.dim)

    def _chosen(self, c: Connectome) -> np.ndarray:
        """(n_cells,) bool: the cells named by ``cells`` (all when None)."""
        m = np.zeros(c.n_cells, bool)
        m[c.select(self.cells) if self.cells else slice(None)] = True
        return m

    def _can_fire(self, c: Connectome) -> np.ndarray:
        return np.array([not n.startswith(MUSCLE_PREFIXES) for n in c.cells], bool)

    def _names(self, c: Connectome) -> tuple[str, ...]:
        chosen = self._chosen(c)
        if self.kind == "edge":
            m = chosen[c.pre]
            return tuple(f"{c.cells[a]}->{c.cells[b]}:{k}" for a, b, k, keep in
                         zip(c.pre, c.post, c.synapse_class, m, strict=True) if keep)
        if self.kind == "synapse-class":
            present = set(c.synapse_class[chosen[c.pre]].tolist())
            return tuple(k for k in SYNAPSE_CLASSES if k in present)
        return tuple(self._class_groups(c))

    def _neuron_cells(self, c: Connectome) -> np.ndarray:
        """Indices of the cells a ``neuron`` space has a gain for."""
        sends = np.bincount(c.pre, minlength=c.n_cells) > 0
        return np.flatnonzero(self._chosen(c) & self._can_fire(c) & sends)

    def _class_groups(self, c: Connectome) -> dict[str, np.ndarray]:
        """neuron class -> member cell indices, for classes whose cells can fire and (for
        neuron-class) send or (for threshold) receive edges, among ``cells``."""
        from worminator.connectome.annotations import classes

        if self.kind == "neuron":
            return {c.cells[i]: np.array([i], np.int64) for i in self._neuron_cells(c)}
        ends = c.pre if self.kind == "neuron-class" else c.post
        has_edge = np.bincount(ends, minlength=c.n_cells) > 0
        ok = self._chosen(c) & self._can_fire(c) & has_edge
        out = {}
        for cls, members in classes(c).items():
            idx = np.array([c.index[n] for n in members], np.int64)
            idx = idx[ok[idx]]
            if idx.size:
                out[cls] = idx
        return out

    def edge_index(self, connectome: Connectome) -> np.ndarray:
        """(n_edges,) int64: the parameter scaling each edge of ``connectome``, -1 for
        edges that keep their weight."""
        c = connectome
        if c.cells != self.connectome.cells:
            raise ConfigError("parameter space: the connectome must have the reference's cells in the same order")
        out = np.full(c.n_edges, -1, np.int64)
        chosen = self._chosen(c)
        if self.kind == "edge":
            m = chosen[c.pre]
            if int(m.sum()) != self.dim:
                raise ConfigError(f"parameter space kind edge: the connectome has {int(m.sum())} changeable edges, "
                                  f"the space {self.dim}")
            out[m] = np.arange(self.dim)
        elif self.kind == "synapse-class":
            for k, cls in enumerate(self.names):
                out[(c.synapse_class == cls) & chosen[c.pre]] = k
        else:
            cell_param = np.full(c.n_cells, -1, np.int64)
            groups = self._class_groups(c)
            for k, cls in enumerate(self.names):
                if cls in groups:
                    cell_param[groups[cls]] = k
            out = cell_param[c.post if self.kind == "threshold" else c.pre]
        return out

    # -- values ---------------------------------------------------------------------------
    def clip(self, X: np.ndarray) -> np.ndarray:
        """X (..., dim) clipped to the bounds."""
        X = np.asarray(X, np.float64)
        if X.shape[-1] != self.dim:
            raise ConfigError(f"parameter vector has {X.shape[-1]} values; the space has dim {self.dim}")
        return np.clip(X, self.lower, self.upper)

    def penalty(self, X: np.ndarray) -> np.ndarray:
        """(C,) regularisation penalty of X (C, dim): regularisation * mean((g - 1)^2)."""
        G = self.clip(np.atleast_2d(X))
        return self.regularisation * np.mean((G - 1.0) ** 2, axis=1)

    def edge_gains(self, connectome: Connectome, X: np.ndarray) -> np.ndarray:
        """(C, n_edges) the multiplier of every edge weight for each candidate of X (C, dim)."""
        G = self.clip(np.atleast_2d(X))
        idx = self.edge_index(connectome)
        ext = np.concatenate([G, np.ones((G.shape[0], 1))], axis=1)  # column dim: gain 1
        g = ext[:, np.where(idx < 0, self.dim, idx)]
        return 1.0 / g if self.kind == "threshold" else g

    def weights(self, connectome: Connectome, X: np.ndarray) -> np.ndarray:
        """(C, n_edges) float64 weights of each candidate: scaled, and on integer weights
        rounded (half away from zero) with magnitude >= 1, so signs and wiring stay."""
        w = connectome.weight
        scaled = w[None, :] * self.edge_gains(connectome, X)
        if _integral(w):
            # in place (a generation's (C, E) passes are a tenth of its set-up): |w g| + 0.5,
            # floored, at least 1, with w's sign; sign(0) = 0 keeps a zero weight zero
            np.abs(scaled, out=scaled)
            scaled += 0.5
            np.floor(scaled, out=scaled)
            np.maximum(scaled, 1.0, out=scaled)
            scaled *= np.sign(w)[None, :]
        return scaled

    def apply(self, connectome: Connectome, x: np.ndarray, *, name: str | None = None) -> Connectome:
        """The learned network: ``connectome`` with the weights of parameter vector x (dim,)."""
        x = np.asarray(x, np.float64)
        if x.ndim != 1:
            raise ConfigError(f"apply: x must be one vector (dim,), got shape {x.shape}")
        w = self.weights(connectome, x[None, :])[0]
        return connectome.replace(weight=w, name=name if name is not None else connectome.name)

    def describe(self) -> dict:
        return {"kind": self.kind, "cells": self.cells, "dim": self.dim, "lower": self.lower, "upper": self.upper,
                "regularisation": self.regularisation}


def _integral(w: np.ndarray) -> bool:
    return bool(np.all(w == np.round(w)))


__all__ = ["ParameterSpace"]
