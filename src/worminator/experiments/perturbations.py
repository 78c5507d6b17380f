"""Perturbations as values: frozen, comparable, printable, serialisable, composable.

    from worminator.experiments.perturbations import Ablate, Lesion, ScaleWeights, WeightNoise

    p = Ablate("table1-gaba") + WeightNoise(std=0.5, relative=True, seed=3)
    perturbed = p.apply(network)            # a new Network; ``network`` is unchanged
    p == Compose.from_dict(p.to_dict())     # True
    str(p)                                   # "ablate(table1-gaba) + weight_noise(std=0.5, relative, seed=3)"

Each perturbation acts on a compiled :class:`~worminator.engine.Network` (no file is
re-read; cell indices stay, so electrodes, recordings and the motor readout keep their
meaning) and returns a new one. A composition applies its steps in order, left to right:
``Ablate(x) + WeightNoise(...)`` draws noise for the edges that survive the ablation.

Serialised form (a dict; in an experiment spec a TOML inline table)::

    { type = "ablate", cells = ["table1-gaba"] }
    { type = "lesion", pre = ["AVA*"], post = ["VA*"], synapse_class = "chemical" }
    { type = "scale_weights", factor = 0.5, synapse_class = "electrical" }
    { type = "weight_noise", std = 2.0, seed = 7 }

Cell selections are those of :meth:`Connectome.select` (names, globs, ``@group`` or group
names such as ``table1-gaba`` and ``gaba``, ``-name`` to exclude); a selection is kept as
its sorted comma-separated tokens, so ``Ablate("DD*,VD*") == Ablate(["VD*", "DD*"])``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from worminator.connectome.types import SYNAPSE_CLASSES
from worminator.errors import ConfigError

__all__ = [
    "Ablate",
    "Compose",
    "Lesion",
    "Perturbation",
    "ScaleWeights",
    "WeightNoise",
    "compose",
    "from_dict",
    "from_toml",
    "parse_list",
    "to_toml",
]

_TYPES: dict[str, type[Perturbation]] = {}


# -- normalisation ----------------------------------------------------------------------
def _selection(spec, what: str) -> tuple[str, ...] | None:
    """Canonical form of a cell selection: sorted unique tokens, or None (every cell)."""
    if spec is None:
        return None
    if isinstance(spec, str):
        parts: Iterable = [spec]
    elif isinstance(spec, Iterable):
        parts = list(spec)
    else:
        raise ConfigError(f"{what}: a cell selection is a string or a list of strings, not {type(spec).__name__}")
    tokens = set()
    for part in parts:
        if not isinstance(part, str):
            raise ConfigError(f"{what}: a cell selection holds strings, not {type(part).__name__} {part!r}")
        tokens.update(t.strip() for t in part.split(",") if t.strip())
    if not tokens:
        raise ConfigError(f"{what}: empty cell selection")
    return tuple(sorted(tokens))


def _classes(spec, what: str) -> tuple[str, ...] | None:
    if spec is None:
        return None
    items = [spec] if isinstance(spec, str) else list(spec)
    bad = [c for c in items if c not in SYNAPSE_CLASSES]
    if bad or not items:
        raise ConfigError(f"{what}: synapse_class must be one of {', '.join(SYNAPSE_CLASSES)} (or a list), got {spec!r}")
    return tuple(sorted(set(items)))


def _number(v, what: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ConfigError(f"{what} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{what} must be finite, got {v!r}")
    if positive and not v > 0:
        raise ConfigError(f"{what} must be positive, got {v!r}")
    if nonnegative and not v >= 0:
        raise ConfigError(f"{what} must be >= 0, got {v!r}")
    return v


def _seed(v, what: str) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
        raise ConfigError(f"{what} must be a non-negative integer, got {v!r}")
    return int(v)


def _sel_str(sel: tuple[str, ...] | None) -> str:
    return "all" if sel is None else ",".join(sel)


def _net_sel(sel):
    """A selection as Network methods take it (None stays None)."""
    return None if sel is None else list(sel)


# -- the values -------------------------------------------------------------------------
class Perturbation:
    """Base of every perturbation: ``apply``, ``to_dict``, ``+`` (compose), ``str``."""

    type: ClassVar[str] = ""
    #: whether ``apply`` draws random numbers (needs a seed, its own or the run's).
    stochastic: ClassVar[bool] = False

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        if cls.type:
            _TYPES[cls.type] = cls

    def apply(self, network, *, seed: int | None = None):
        """A new Network with this perturbation applied. ``seed``: the run's seed, used by
        stochastic perturbations that carry no seed of their own."""
        raise NotImplementedError

    @property
    def steps(self) -> tuple[Perturbation, ...]:
        return (self,)

    def __add__(self, other: Perturbation) -> Compose:
        if not isinstance(other, Perturbation):
            return NotImplemented
        return Compose(self.steps + other.steps)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if v is None or (f.default is not None and v == f.default and f.name not in self._always):
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    _always: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Perturbation:
        return from_dict(data)


@dataclass(frozen=True)
class Ablate(Perturbation):
    """Remove cells: their edges go and they never fire (cell indices stay).

    cells: names, globs, groups (``"table1-gaba"``, ``"gaba"``, ``"@serotonin"``), or a list.
    """

    cells: tuple[str, ...]
    type: ClassVar[str] = "ablate"
    _always: ClassVar[tuple[str, ...]] = ("cells",)

    def __init__(self, cells) -> None:
        sel = _selection(cells, "ablate.cells")
        if sel is None:
            raise ConfigError("ablate needs cells (names, patterns or groups)")
        object.__setattr__(self, "cells", sel)

    def apply(self, network, *, seed: int | None = None):
        return network.remove_cells(list(self.cells))

    def __str__(self) -> str:
        return f"ablate({_sel_str(self.cells)})"


@dataclass(frozen=True)
class Lesion(Perturbation):
    """Remove the edges from ``pre`` cells to ``post`` cells of the given synapse class(es).

    None means every cell (every class); ``Lesion(synapse_class="electrical")`` removes
    all gap junctions. At least one of the three must be given.
    """

    pre: tuple[str, ...] | None = None
    post: tuple[str, ...] | None = None
    synapse_class: tuple[str, ...] | None = None
    type: ClassVar[str] = "lesion"

    def __init__(self, pre=None, post=None, synapse_class=None) -> None:
        if pre is None and post is None and synapse_class is None:
            raise ConfigError("lesion needs pre, post or synapse_class (removing every edge is not a lesion)")
        object.__setattr__(self, "pre", _selection(pre, "lesion.pre"))
        object.__setattr__(self, "post", _selection(post, "lesion.post"))
        object.__setattr__(self, "synapse_class", _classes(synapse_class, "lesion.synapse_class"))

    def apply(self, network, *, seed: int | None = None):
        return network.remove_edges(pre=_net_sel(self.pre), post=_net_sel(self.post),
                                    synapse_class=_net_sel(self.synapse_class))

    def __str__(self) -> str:
        parts = [f"{_sel_str(self.pre)}->{_sel_str(self.post)}"]
        if self.synapse_class:
            parts.append(",".join(self.synapse_class))
        return f"lesion({', '.join(parts)})"


@dataclass(frozen=True)
class ScaleWeights(Perturbation):
    """Multiply the weights of the selected edges (as :class:`Lesion` selects) by ``factor``.

    For integer models (busbice) the scaled weights are rounded half to even
    (``integer="auto"``, see :class:`WeightNoise`).
    """

    factor: float
    pre: tuple[str, ...] | None = None
    post: tuple[str, ...] | None = None
    synapse_class: tuple[str, ...] | None = None
    integer: str | bool = "auto"
    type: ClassVar[str] = "scale_weights"
    _always: ClassVar[tuple[str, ...]] = ("factor",)

    def __init__(self, factor, pre=None, post=None, synapse_class=None, integer="auto") -> None:
        object.__setattr__(self, "factor", _number(factor, "scale_weights.factor"))
        object.__setattr__(self, "pre", _selection(pre, "scale_weights.pre"))
        object.__setattr__(self, "post", _selection(post, "scale_weights.post"))
        object.__setattr__(self, "synapse_class", _classes(synapse_class, "scale_weights.synapse_class"))
        object.__setattr__(self, "integer", _integer_option(integer, "scale_weights.integer"))

    def apply(self, network, *, seed: int | None = None):
        mask = network.edge_mask(_net_sel(self.pre), _net_sel(self.post), _net_sel(self.synapse_class))
        w = network.weight.copy()
        w[mask] *= self.factor
        w = _maybe_round(network, w, self.integer)
        return network.replace_weights(w, label=str(self))

    def __str__(self) -> str:
        return f"scale_weights({self.factor:g}, {_edges_str(self)})"


@dataclass(frozen=True)
class WeightNoise(Perturbation):
    """Redraw each selected weight from a normal around the original: w' ~ N(w, sigma).

    std: sigma in weight units (``relative=False``) or as a fraction of |w| (``relative=True``,
        sigma_i = std * |w_i|; zero weights then stay zero).
    seed: seeds the draws (one standard normal per edge, in the network's edge order, so the
        same seed scales the same draws: N(w, 2) is w + 2 z where N(w, 1) is w + z). None:
        the seed of the run that applies it (each condition x seed run draws its own network).
    keep_sign: False (default): draws stay as they fall, so an excitatory weight may turn
        inhibitory and the other way round (the paper's "normally distributed around the
        original weights"). True: each weight is drawn from the normal truncated to its
        original sign (a synapse stays excitatory or inhibitory; zero weights are drawn
        as they fall).
    integer: "auto" (default) rounds, half to even, the new weights of edges onto cells whose
        model is integer (busbice accumulates whole numbers: the draws are rounded, so a
        draw may become 0, which silences the edge); True rounds every weight; False none.
    pre, post, synapse_class: which edges get noise (default: all), as :class:`Lesion`.
    """

    std: float
    relative: bool = False
    seed: int | None = None
    keep_sign: bool = False
    integer: str | bool = "auto"
    pre: tuple[str, ...] | None = None
    post: tuple[str, ...] | None = None
    synapse_class: tuple[str, ...] | None = None
    type: ClassVar[str] = "weight_noise"
    stochastic: ClassVar[bool] = True
    _always: ClassVar[tuple[str, ...]] = ("std",)

    def __init__(self, std, relative=False, seed=None, keep_sign=False, integer="auto",
                 pre=None, post=None, synapse_class=None) -> None:
        object.__setattr__(self, "std", _number(std, "weight_noise.std", nonnegative=True))
        for name, v in (("relative", relative), ("keep_sign", keep_sign)):
            if not isinstance(v, bool):
                raise ConfigError(f"weight_noise.{name} must be true or false, got {v!r}")
        object.__setattr__(self, "relative", relative)
        object.__setattr__(self, "seed", _seed(seed, "weight_noise.seed"))
        object.__setattr__(self, "keep_sign", keep_sign)
        object.__setattr__(self, "integer", _integer_option(integer, "weight_noise.integer"))
        object.__setattr__(self, "pre", _selection(pre, "weight_noise.pre"))
        object.__setattr__(self, "post", _selection(post, "weight_noise.post"))
        object.__setattr__(self, "synapse_class", _classes(synapse_class, "weight_noise.synapse_class"))

    def draw(self, weight: np.ndarray, seed: int | None = None) -> np.ndarray:
        """The redrawn weights for ``weight`` (float64, before any rounding)."""
        s = self.seed if self.seed is not None else seed
        if s is None:
            raise ConfigError(f"{self}: needs a seed (its own, or the run's)")
        rng = np.random.default_rng(np.random.SeedSequence([int(s), 0x5EED]))
        w = np.asarray(weight, np.float64)
        z = rng.standard_normal(w.size)
        sigma = self.std * np.abs(w) if self.relative else np.full(w.size, self.std)
        out = w + sigma * z
        if self.keep_sign:
            from scipy.special import ndtr, ndtri

            pos, neg = (w > 0) & (sigma > 0), (w < 0) & (sigma > 0)
            u = ndtr(z)  # the same draw, mapped into the truncated normal by its quantile
            # N(w, s) truncated to (0, inf): quantile F(0) + u (1 - F(0)), F(0) = Phi(-w/s)
            lo = ndtr(-w[pos] / sigma[pos])
            out[pos] = w[pos] + sigma[pos] * ndtri(lo + u[pos] * (1.0 - lo))
            hi = ndtr(-w[neg] / sigma[neg])
            out[neg] = w[neg] + sigma[neg] * ndtri(u[neg] * hi)
            # quantiles at the very edge of double precision: clamp onto the right side
            out[pos] = np.maximum(out[pos], np.nextafter(0.0, 1.0))
            out[neg] = np.minimum(out[neg], -np.nextafter(0.0, 1.0))
            out = np.where(np.isfinite(out), out, w)
        return out

    def apply(self, network, *, seed: int | None = None):
        mask = network.edge_mask(_net_sel(self.pre), _net_sel(self.post), _net_sel(self.synapse_class))
        w = network.weight.copy()
        w[mask] = self.draw(network.weight[mask], seed)
        w = _maybe_round(network, w, self.integer, changed=mask)
        label = str(self) if self.seed is not None or seed is None else f"{self} [run seed {seed}]"
        return network.replace_weights(w, label=label)

    def __str__(self) -> str:
        parts = [f"std={self.std:g}"]
        if self.relative:
            parts.append("relative")
        if self.keep_sign:
            parts.append("keep_sign")
        if self.integer != "auto":
            parts.append(f"integer={str(self.integer).lower()}")
        if self.seed is not None:
            parts.append(f"seed={self.seed}")
        edges = _edges_str(self)
        if edges != "all edges":
            parts.append(edges)
        return f"weight_noise({', '.join(parts)})"


@dataclass(frozen=True)
class Compose(Perturbation):
    """Perturbations applied in order (left to right); empty: the unmodified network."""

    steps_: tuple[Perturbation, ...] = field(default=())
    type: ClassVar[str] = "compose"

    def __init__(self, steps: Iterable[Perturbation] = ()) -> None:
        flat: list[Perturbation] = []
        for s in steps:
            if not isinstance(s, Perturbation):
                raise ConfigError(f"compose: not a perturbation: {s!r}")
            flat.extend(s.steps)
        object.__setattr__(self, "steps_", tuple(flat))

    @property
    def steps(self) -> tuple[Perturbation, ...]:
        return self.steps_

    @property
    def stochastic(self) -> bool:  # type: ignore[override]
        return any(s.stochastic for s in self.steps_)

    def __len__(self) -> int:
        return len(self.steps_)

    def __iter__(self):
        return iter(self.steps_)

    def apply(self, network, *, seed: int | None = None):
        # Each stochastic step without its own seed gets a distinct stream from the run seed.
        # The first step sees the run seed itself, so [WeightNoise(std)] and WeightNoise(std)
        # give the same network.
        for k, step in enumerate(self.steps_):
            step_seed = seed
            if seed is not None and k > 0:
                step_seed = int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0])
            network = step.apply(network, seed=step_seed)
        return network

    def to_dict(self) -> dict[str, Any]:
        return {"type": "compose", "steps": [s.to_dict() for s in self.steps_]}

    def to_list(self) -> list[dict[str, Any]]:
        return [s.to_dict() for s in self.steps_]

    def __repr__(self) -> str:
        return f"Compose({', '.join(repr(s) for s in self.steps_)})"

    def __str__(self) -> str:
        return " + ".join(str(s) for s in self.steps_) if self.steps_ else "unmodified"


def _edges_str(p) -> str:
    if p.pre is None and p.post is None and p.synapse_class is None:
        return "all edges"
    s = f"{_sel_str(p.pre)}->{_sel_str(p.post)}"
    if p.synapse_class:
        s += f" {','.join(p.synapse_class)}"
    return s


def _integer_option(v, what: str) -> str | bool:
    if v == "auto" or isinstance(v, bool):
        return v
    raise ConfigError(f"{what} must be \"auto\", true or false, got {v!r}")


def integer_cells(network) -> np.ndarray:
    """(n_cells,) bool: cells whose model keeps an integer primary state (busbice)."""
    out = np.zeros(network.n_cells, bool)
    for pop in network.populations:
        if np.dtype(pop.model.primary_dtype).kind in "iu":
            out[pop.cells] = True
    return out


def _maybe_round(network, w: np.ndarray, integer, changed: np.ndarray | None = None) -> np.ndarray:
    if integer is False:
        return w
    if integer is True:
        return np.rint(w)
    onto_int = integer_cells(network)[network.post]
    if changed is not None:
        onto_int &= changed
    w = w.copy()
    w[onto_int] = np.rint(w[onto_int])
    return w


# -- construction and serialisation -----------------------------------------------------
def compose(*perturbations: Perturbation) -> Compose:
    """``compose(a, b)`` == ``a + b``; ``compose()`` is the unmodified network."""
    return Compose(perturbations)


def from_dict(data: Mapping[str, Any], where: str = "perturbation") -> Perturbation:
    """A perturbation from its dict form (``{"type": "ablate", "cells": [...]}``)."""
    if isinstance(data, Perturbation):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: a perturbation is a table with a 'type', got {data!r}")
    d = dict(data)
    kind = d.pop("type", None)
    if kind is None:
        raise ConfigError(f"{where}: missing 'type' (one of {', '.join(sorted(_TYPES))})")
    cls = _TYPES.get(kind)
    if cls is None:
        raise ConfigError(f"{where}: unknown perturbation type {kind!r}; known: {', '.join(sorted(_TYPES))}")
    if cls is Compose:
        steps = d.pop("steps", [])
        if d:
            raise ConfigError(f"{where}: compose takes only 'steps', got {', '.join(sorted(d))}")
        return Compose(parse_list(steps, where))
    known = [f.name for f in fields(cls) if not f.name.endswith("_")]
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ConfigError(f"{where}: {kind} has no setting {', '.join(map(repr, unknown))}; known: {', '.join(known)}")
    try:
        return cls(**d)
    except TypeError as exc:
        raise ConfigError(f"{where}: {kind}: {exc}") from None


def parse_list(items: Sequence[Mapping[str, Any]] | Mapping[str, Any] | None, where: str = "perturbations") -> Compose:
    """A list of perturbation dicts (or one dict) as a Compose."""
    if items is None:
        return Compose()
    if isinstance(items, Mapping | Perturbation):
        items = [items]
    if isinstance(items, str) or not isinstance(items, Sequence):
        raise ConfigError(f"{where}: expected a list of perturbation tables, got {items!r}")
    return Compose(from_dict(x, f"{where}[{k}]") for k, x in enumerate(items))


def to_toml(p: Perturbation) -> str:
    """``perturbations = [ {...}, ... ]`` (the form an experiment spec's condition holds)."""
    from worminator.tomlio import dumps

    steps = p.steps
    return dumps({"perturbations": [s.to_dict() for s in steps]}, inline_arrays=True)


def from_toml(text: str) -> Compose:
    """Inverse of :func:`to_toml`."""
    import tomllib

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"perturbations: invalid TOML ({exc})") from None
    return parse_list(data.get("perturbations", []))
