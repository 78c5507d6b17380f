"""Experiment specs: conditions x seeds on one network and body, as TOML.

A spec names the connectome and neuron model, the body (robot, arena, scanner, sensor and
motor maps), the conditions (each a name and a list of perturbations, or a sweep that
expands into conditions), how many robots each condition runs per seed, the duration,
the seeds, and what to write (figures, the comparison with reference values)::

    name = "gaba"
    seed = 0                 # replicate r of every condition runs with seed + r (see run_seed)
    robots = 10              # robots per condition and seed (one batched run)
    seeds = 3                # replicate runs per condition: 0, 1, 2 (or a list: [0, 5])
    duration_s = 600
    control = "unmodified"   # the condition every other is compared with

    [network]                # source, model, model_params, order, readout
    source = "celegans"
    model = "busbice"

    [body]                   # arena, robot, scanner, sensor_map, motor_map, brain_dt_s, physics, contact, ...
    arena = "paper"

    [[conditions]]
    name = "unmodified"

    [[conditions]]
    name = "no-gaba"
    label = "No GABAergic neurons (Table 1)"
    perturbations = [{ type = "ablate", cells = ["table1-gaba"] }]

    [[sweeps]]               # one condition per point of the grid
    name = "noise-{std}"
    label = "Weight noise, sd {std}"
    grid = { std = [0.5, 1, 2] }
    perturbations = [{ type = "weight_noise", std = "${std}", seed = 1 }]

    [[figures]]              # kind: trajectories (panels), speed, radial, coverage
    name = "figure2"
    conditions = ["unmodified", "no-gaba"]

A condition may also override loop settings (``overrides = { robot = "kobuki" }``, any
:class:`~worminator.loop.LoopConfig` field but n_robots, duration_s and seed). In a sweep,
a value that is exactly ``"${p}"`` becomes the grid value itself (a number stays a number);
``{p}`` in names and labels, and ``${p}`` inside longer strings, are formatted.

Relative file paths (a connectome file, an arena TOML...) are taken relative to the spec
file's folder when such a file exists there.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from worminator.errors import ConfigError
from worminator.experiments.perturbations import Compose, parse_list

NETWORK_KEYS = ("source", "model", "model_params", "order", "readout")
BODY_KEYS = ("arena", "robot", "scanner", "sensor_map", "motor_map", "brain_dt_s", "physics_dt_s",
             "random_initial_state", "physics", "contact")
OVERRIDE_KEYS = NETWORK_KEYS + BODY_KEYS + ("record_cells",)
FIGURE_KINDS = ("trajectories", "speed", "radial", "coverage")
CLAIM_TESTS = ("zero", "nonzero", "less", "greater", "increasing", "decreasing")

_TOP_KEYS = {"name", "description", "seed", "robots", "seeds", "duration_s", "control", "network", "body",
             "conditions", "sweeps", "figures", "analysis", "reference", "claims", "report", "variants",
             "populations"}
_SLUG = re.compile(r"[^a-z0-9._-]+")


def slug(name: str) -> str:
    """A file-name-safe form of a condition name (lower case, [a-z0-9._-])."""
    s = _SLUG.sub("-", name.strip().lower()).strip("-.")
    return s or "condition"


def _check_contact(value, where: str) -> None:
    """ConfigError naming ``where`` unless ``value`` is a contact model (stop, slide)."""
    from worminator.loop.config import CONTACTS

    if value not in CONTACTS:
        raise ConfigError(f"{where}: must be one of {', '.join(CONTACTS)}, got {value!r}")


def _check_keys(data: Mapping, known: Sequence[str], where: str) -> None:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, got {data!r}")
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; known: {', '.join(sorted(known))}")


def _int(v, where: str, minimum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{where} must be an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise ConfigError(f"{where} must be >= {minimum}, got {v}")
    return v


def _float(v, where: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{where} must be a number, got {v!r}")
    v = float(v)
    if not np.isfinite(v) or (positive and v <= 0) or v < 0:
        raise ConfigError(f"{where} must be {'positive' if positive else '>= 0'}, got {v!r}")
    return v


def _str(v, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ConfigError(f"{where} must be a non-empty string, got {v!r}")
    return v


def run_seed(spec_seed: int, replicate: int) -> int:
    """The seed of replicate ``replicate`` of every condition: ``spec_seed + replicate``.

    Robot i of the run draws from the body's stream (run seed, i), so a robot's rollout
    is fixed by (spec seed + replicate, i) and the perturbations. Two consequences, both
    wanted: the conditions of a replicate share their noise streams (common random
    numbers: a difference between conditions comes from their perturbations, not from
    another noise draw), and ``worminator run --seed S`` with the same network and body
    reproduces replicate S - spec seed of a condition exactly (the paper preset's
    unmodified condition is ``worminator run --seed 0``; tested).
    """
    return int(spec_seed) + int(replicate)


@dataclass(frozen=True)
class Condition:
    """One condition: a name (ids, file names), a label (figures), perturbations, overrides."""

    name: str
    perturbation: Compose = field(default_factory=Compose)
    label: str = ""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    params: Mapping[str, Any] = field(default_factory=dict)  # sweep grid point
    sweep: str | None = None

    @property
    def title(self) -> str:
        return self.label or self.name

    @property
    def slug(self) -> str:
        return slug(self.name)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name}
        if self.label:
            d["label"] = self.label
        d["perturbations"] = self.perturbation.to_list()
        if self.overrides:
            d["overrides"] = dict(self.overrides)
        if self.params:
            d["params"] = dict(self.params)
        if self.sweep:
            d["sweep"] = self.sweep
        return d


@dataclass(frozen=True)
class FigureSpec:
    name: str
    kind: str = "trajectories"
    conditions: tuple[str, ...] = ()
    title: str = ""
    columns: int = 2

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "kind": self.kind, "conditions": list(self.conditions), "columns": self.columns}
        if self.title:
            d["title"] = self.title
        return d


@dataclass(frozen=True)
class Analysis:
    """How behaviour is measured (see worminator.experiments.metrics.behaviour)."""

    reversal_window_s: float = 2.0
    grid_m: float = 0.5
    moving_mps: float = 0.01
    radial_bin_m: float = 0.5
    bootstrap: int = 10000
    confidence: float = 0.95
    alpha: float = 0.05
    #: TOST margin for the reference values, a fraction of each reference value (a
    #: reference row's own ``margin``, in the metric's units, takes precedence); stated
    #: before any run (worminator.experiments.equivalence)
    equivalence_margin: float = 0.2

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ExperimentSpec:
    name: str
    conditions: tuple[Condition, ...]
    robots: int = 10
    seeds: tuple[int, ...] = (0,)
    duration_s: float = 600.0
    seed: int = 0
    control: str | None = None
    description: str = ""
    network: Mapping[str, Any] = field(default_factory=dict)
    body: Mapping[str, Any] = field(default_factory=dict)
    figures: tuple[FigureSpec, ...] = ()
    analysis: Analysis = field(default_factory=Analysis)
    reference: tuple[Mapping[str, Any], ...] = ()
    claims: tuple[Mapping[str, Any], ...] = ()
    report: Mapping[str, Any] = field(default_factory=dict)
    #: [variants] and [populations]: read by worminator.experiments.variants (the
    #: paper-variants preset); kept as data here so every spec tool reads such a spec
    variants: Mapping[str, Any] = field(default_factory=dict)
    populations: Mapping[str, Any] = field(default_factory=dict)
    path: str | None = field(default=None, compare=False)

    # -- queries --------------------------------------------------------------------------
    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise ConfigError(f"experiment {self.name!r}: no condition {name!r}; conditions: "
                          + ", ".join(c.name for c in self.conditions))

    @property
    def control_condition(self) -> Condition:
        return self.condition(self.control) if self.control else self.conditions[0]

    def loop_config(self, condition: Condition, replicate: int):
        """The LoopConfig of one run (condition x replicate)."""
        from worminator.loop import LoopConfig

        settings = {**self.network, **self.body, **dict(condition.overrides)}
        try:
            return LoopConfig(n_robots=self.robots, duration_s=self.duration_s,
                              seed=run_seed(self.seed, replicate), **settings)
        except ConfigError as exc:  # a setting's conflict with another (order, model_params): where
            raise ConfigError(f"{self.path or self.name} condition {condition.name!r}: {exc}") from None

    def runs(self) -> list[RunSpec]:
        """Every run, condition-major, in a fixed order."""
        return [RunSpec(k, c.name, r, run_seed(self.seed, r))
                for k, c in enumerate(self.conditions) for r in self.seeds]

    def with_network(self, **changes) -> ExperimentSpec:
        """The same spec on another network (``source=``, ``model=``...); None keeps a value."""
        bad = sorted(set(changes) - set(NETWORK_KEYS))
        if bad:
            raise ConfigError(f"with_network: unknown setting(s) {', '.join(bad)}")
        net = dict(self.network)
        net.update({k: v for k, v in changes.items() if v is not None})
        return dataclasses.replace(self, network=net)

    def replace(self, **changes) -> ExperimentSpec:
        return dataclasses.replace(self, **changes)

    # -- serialisation --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The expanded spec (sweeps as their conditions); from_dict(to_dict()) == self."""
        d: dict[str, Any] = {"name": self.name}
        if self.description:
            d["description"] = self.description
        d.update(seed=self.seed, robots=self.robots, seeds=list(self.seeds), duration_s=self.duration_s)
        if self.control:
            d["control"] = self.control
        d["network"] = dict(self.network)
        d["body"] = dict(self.body)
        d["analysis"] = self.analysis.to_dict()
        if self.report:
            d["report"] = dict(self.report)
        d["conditions"] = [c.to_dict() for c in self.conditions]
        d["figures"] = [f.to_dict() for f in self.figures]
        if self.reference:
            d["reference"] = [dict(r) for r in self.reference]
        if self.claims:
            d["claims"] = [dict(c) for c in self.claims]
        if self.variants:
            d["variants"] = dict(self.variants)
        if self.populations:
            d["populations"] = dict(self.populations)
        return d

    def to_toml(self) -> str:
        from worminator.tomlio import dumps

        return dumps(self.to_dict())

    def runs_dict(self) -> dict[str, Any]:
        """What determines the runs' results (not figures, analysis or report)."""
        return {
            "seed": self.seed, "robots": self.robots, "duration_s": self.duration_s,
            "network": dict(self.network), "body": dict(self.body),
            "conditions": [{"name": c.name, "perturbations": c.perturbation.to_list(),
                            "overrides": dict(c.overrides)} for c in self.conditions],
        }

    def fingerprint(self) -> str:
        """SHA-256 (hex, 16 chars) of :meth:`runs_dict`: equal fingerprints, equal runs."""
        text = json.dumps(self.runs_dict(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "experiment", base_dir: Path | None = None) -> ExperimentSpec:
        _check_keys(data, sorted(_TOP_KEYS), where)
        name = _str(data.get("name", "experiment"), f"{where}: name")
        robots = _int(data.get("robots", 10), f"{where}: robots", 1)
        seeds_v = data.get("seeds", 1)
        if isinstance(seeds_v, list):
            seeds = tuple(_int(s, f"{where}: seeds[{k}]", 0) for k, s in enumerate(seeds_v))
            if not seeds or len(set(seeds)) != len(seeds):
                raise ConfigError(f"{where}: seeds must be a non-empty list of distinct integers, got {seeds_v!r}")
        else:
            seeds = tuple(range(_int(seeds_v, f"{where}: seeds", 1)))
        duration_s = _float(data.get("duration_s", 600.0), f"{where}: duration_s", positive=True)
        seed = _int(data.get("seed", 0), f"{where}: seed", 0)

        network = dict(data.get("network", {}))
        _check_keys(network, NETWORK_KEYS, f"{where} [network]")
        body = dict(data.get("body", {}))
        _check_keys(body, BODY_KEYS, f"{where} [body]")
        _check_contact(body.get("contact", "stop"), f"{where} [body] contact")
        network = _resolve_paths(network, ("source",), base_dir)
        body = _resolve_paths(body, ("arena", "robot", "scanner", "sensor_map", "motor_map"), base_dir)

        conditions: list[Condition] = []
        for k, c in enumerate(data.get("conditions", [])):
            conditions.append(_condition(c, f"{where} conditions[{k}]", base_dir))
        for k, s in enumerate(data.get("sweeps", [])):
            conditions.extend(_sweep(s, f"{where} sweeps[{k}]", base_dir))
        if not conditions:
            raise ConfigError(f"{where}: no conditions (add [[conditions]] or [[sweeps]])")
        seen: dict[str, str] = {}
        for c in conditions:
            if c.slug in seen:
                raise ConfigError(f"{where}: conditions {seen[c.slug]!r} and {c.name!r} have the same file name {c.slug!r}")
            seen[c.slug] = c.name
        names = [c.name for c in conditions]

        control = data.get("control")
        if control is not None and control not in names:
            raise ConfigError(f"{where}: control {control!r} is not a condition; conditions: {', '.join(names)}")

        analysis_d = data.get("analysis", {})
        _check_keys(analysis_d, [f.name for f in dataclasses.fields(Analysis)], f"{where} [analysis]")
        analysis = _analysis(analysis_d, f"{where} [analysis]")

        figures = []
        for k, f in enumerate(data.get("figures", [])):
            figures.append(_figure(f, f"{where} figures[{k}]", names, conditions))
        ref = tuple(_reference(r, f"{where} reference[{k}]", names) for k, r in enumerate(data.get("reference", [])))
        claims = tuple(_claim(c, f"{where} claims[{k}]", names) for k, c in enumerate(data.get("claims", [])))
        report = dict(data.get("report", {}))
        _check_keys(report, ("title", "notes", "reference_setup"), f"{where} [report]")
        variants, populations = dict(data.get("variants", {})), dict(data.get("populations", {}))
        if variants or populations:
            from worminator.experiments.variants import check_tables

            check_tables(variants, populations, where, names)

        return cls(name=name, conditions=tuple(conditions), robots=robots, seeds=seeds, duration_s=duration_s,
                   seed=seed, control=control, description=str(data.get("description", "")),
                   network=network, body=body, figures=tuple(figures), analysis=analysis, reference=ref,
                   claims=claims, report=report, variants=variants, populations=populations)

    @classmethod
    def from_toml(cls, text: str, where: str = "<string>", base_dir: Path | None = None) -> ExperimentSpec:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where}: invalid TOML ({exc})") from None
        return cls.from_dict(data, where, base_dir)

    @classmethod
    def load(cls, path: str | Path) -> ExperimentSpec:
        """A spec from a TOML file (relative paths inside resolve against its folder)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such spec file") from None
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
        spec = cls.from_toml(text, str(p), base_dir=p.resolve().parent)
        return dataclasses.replace(spec, path=str(p))


@dataclass(frozen=True)
class RunSpec:
    """One run: a batch of ``robots`` robots of one condition with one seed."""

    condition_index: int
    condition: str
    replicate: int
    seed: int

    def relpath(self, spec: ExperimentSpec) -> str:
        return f"runs/{spec.conditions[self.condition_index].slug}/seed-{self.replicate:03d}.parquet"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# -- presets ------------------------------------------------------------------------------
def preset_names() -> list[str]:
    folder = resources.files("worminator.experiments") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_preset(name: str) -> ExperimentSpec:
    """A bundled spec by name (``paper``)."""
    folder = resources.files("worminator.experiments") / "presets"
    f = folder / f"{name}.toml"
    if not f.is_file():
        raise ConfigError(f"no experiment preset {name!r}; presets: {', '.join(preset_names())}")
    spec = ExperimentSpec.from_toml(f.read_text(encoding="utf-8"), where=f"preset {name}")
    return dataclasses.replace(spec, path=f"preset:{name}")


def load_spec(name_or_path: str | Path) -> ExperimentSpec:
    """A spec file path, or the name of a preset."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return ExperimentSpec.load(p)
    return load_preset(str(name_or_path))


# -- parsing helpers ----------------------------------------------------------------------
def _resolve_paths(d: dict[str, Any], keys: Sequence[str], base_dir: Path | None) -> dict[str, Any]:
    if base_dir is None:
        return d
    out = dict(d)
    for k in keys:
        v = out.get(k)
        if isinstance(v, str) and not Path(v).is_absolute() and (base_dir / v).is_file():
            out[k] = str((base_dir / v).resolve())
    return out


def _overrides(d, where: str, base_dir: Path | None) -> dict[str, Any]:
    d = dict(d or {})
    _check_keys(d, OVERRIDE_KEYS, where)
    return _resolve_paths(d, ("source", "arena", "robot", "scanner", "sensor_map", "motor_map"), base_dir)


def _condition(c, where: str, base_dir: Path | None) -> Condition:
    # params and sweep: written by to_dict() for the conditions a sweep expanded into
    _check_keys(c, ("name", "label", "perturbations", "overrides", "params", "sweep"), where)
    name = _str(c.get("name"), f"{where}: name")
    params = c.get("params", {})
    if not isinstance(params, Mapping):
        raise ConfigError(f"{where}: params must be a table")
    return Condition(name=name, perturbation=parse_list(c.get("perturbations", []), f"{where} ({name}) perturbations"),
                     label=str(c.get("label", "")), overrides=_overrides(c.get("overrides"), f"{where} overrides", base_dir),
                     params=dict(params), sweep=str(c["sweep"]) if "sweep" in c else None)


_PLACEHOLDER = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _substitute(v, params: Mapping[str, Any], where: str):
    if isinstance(v, str):
        m = _PLACEHOLDER.fullmatch(v)
        if m:
            if m.group(1) not in params:
                raise ConfigError(f"{where}: {v!r} names no grid parameter; grid: {', '.join(params)}")
            return params[m.group(1)]

        def fmt(mm):
            if mm.group(1) not in params:
                raise ConfigError(f"{where}: {mm.group(0)!r} names no grid parameter; grid: {', '.join(params)}")
            return f"{params[mm.group(1)]:g}" if isinstance(params[mm.group(1)], float) else str(params[mm.group(1)])

        return _PLACEHOLDER.sub(fmt, v)
    if isinstance(v, Mapping):
        return {k: _substitute(x, params, where) for k, x in v.items()}
    if isinstance(v, list):
        return [_substitute(x, params, where) for x in v]
    return v


def _format(template: str, params: Mapping[str, Any], where: str) -> str:
    shown = {k: (f"{v:g}" if isinstance(v, float) else v) for k, v in params.items()}
    try:
        return template.format(**shown)
    except (KeyError, IndexError, ValueError) as exc:
        raise ConfigError(f"{where}: cannot format {template!r} with the grid ({exc})") from None


def _sweep(s, where: str, base_dir: Path | None) -> list[Condition]:
    _check_keys(s, ("id", "name", "label", "grid", "perturbations", "overrides"), where)
    template = _str(s.get("name"), f"{where}: name")
    grid = s.get("grid")
    if not isinstance(grid, Mapping) or not grid:
        raise ConfigError(f"{where}: grid must be a table of parameter = [values]")
    keys = list(grid)
    for k in keys:
        if not isinstance(grid[k], list) or not grid[k]:
            raise ConfigError(f"{where}: grid.{k} must be a non-empty list")
    sweep_id = str(s.get("id", template.split("{", 1)[0].strip("-_ ") or "sweep"))
    out = []
    for values in itertools.product(*(grid[k] for k in keys)):
        params = dict(zip(keys, values, strict=True))
        name = _format(template, params, where)
        label = _format(str(s.get("label", "")), params, where)
        perts = _substitute(s.get("perturbations", []), params, where)
        over = _substitute(s.get("overrides", {}), params, where)
        out.append(Condition(name=name, perturbation=parse_list(perts, f"{where} ({name}) perturbations"),
                             label=label, overrides=_overrides(over, f"{where} overrides", base_dir),
                             params=params, sweep=sweep_id))
    if len({c.name for c in out}) != len(out):
        raise ConfigError(f"{where}: the name {template!r} gives several conditions the same name; "
                          "put every grid parameter in it")
    return out


def _analysis(d, where: str) -> Analysis:
    kw = {}
    for f in dataclasses.fields(Analysis):
        if f.name not in d:
            continue
        if f.name == "bootstrap":
            kw[f.name] = _int(d[f.name], f"{where}: bootstrap", 100)
        else:
            kw[f.name] = _float(d[f.name], f"{where}: {f.name}", positive=f.name != "moving_mps")
    a = Analysis(**kw)
    if not 0 < a.confidence < 1 or not 0 < a.alpha < 1:
        raise ConfigError(f"{where}: confidence and alpha must lie in (0, 1)")
    return a


def _figure(f, where: str, names: list[str], conditions: list[Condition]) -> FigureSpec:
    _check_keys(f, ("name", "kind", "conditions", "sweep", "title", "columns"), where)
    name = _str(f.get("name"), f"{where}: name")
    kind = f.get("kind", "trajectories")
    if kind not in FIGURE_KINDS:
        raise ConfigError(f"{where}: kind {kind!r}; expected one of {', '.join(FIGURE_KINDS)}")
    chosen = list(f.get("conditions", []))
    for c in chosen:
        if c not in names:
            raise ConfigError(f"{where}: no condition {c!r}; conditions: {', '.join(names)}")
    if "sweep" in f:
        members = [c.name for c in conditions if c.sweep == f["sweep"]]
        if not members:
            raise ConfigError(f"{where}: no sweep {f['sweep']!r}")
        chosen += [m for m in members if m not in chosen]
    if not chosen:
        chosen = list(names)
    return FigureSpec(name=name, kind=kind, conditions=tuple(chosen), title=str(f.get("title", "")),
                      columns=_int(f.get("columns", 2), f"{where}: columns", 1))


def _metric(v, where: str) -> str:
    from worminator.experiments.metrics import BEHAVIOUR_METRICS

    if v not in BEHAVIOUR_METRICS:
        raise ConfigError(f"{where}: unknown metric {v!r}; metrics: {', '.join(BEHAVIOUR_METRICS)}")
    return v


def _reference(r, where: str, names: list[str]) -> dict[str, Any]:
    _check_keys(r, ("condition", "metric", "value", "sem", "margin", "source", "note"), where)
    if r.get("condition") not in names:
        raise ConfigError(f"{where}: no condition {r.get('condition')!r}")
    _metric(r.get("metric"), f"{where}: metric")
    v = r.get("value")
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
        raise ConfigError(f"{where}: value must be a number, got {v!r}")
    if "sem" in r:
        _float(r["sem"], f"{where}: sem")
    if "margin" in r:
        _float(r["margin"], f"{where}: margin", positive=True)
    return dict(r)


def _claim(c, where: str, names: list[str]) -> dict[str, Any]:
    _check_keys(c, ("text", "test", "metric", "condition", "than", "conditions", "given", "source"), where)
    if "given" in c and c.get("test") not in ("zero", "nonzero"):
        raise ConfigError(f"{where}: given applies to the zero and nonzero tests only")
    _str(c.get("text"), f"{where}: text")
    _metric(c.get("metric"), f"{where}: metric")
    if "given" in c:
        _metric(c["given"], f"{where}: given")
    test = c.get("test")
    if test not in CLAIM_TESTS:
        raise ConfigError(f"{where}: test {test!r}; expected one of {', '.join(CLAIM_TESTS)}")
    if test in ("increasing", "decreasing"):
        cs = c.get("conditions")
        if not isinstance(cs, list) or len(cs) < 2:
            raise ConfigError(f"{where}: {test} needs conditions = [at least two, in order]")
        for n in cs:
            if n not in names:
                raise ConfigError(f"{where}: no condition {n!r}")
    else:
        if c.get("condition") not in names:
            raise ConfigError(f"{where}: no condition {c.get('condition')!r}")
        if test in ("less", "greater") and c.get("than") not in names:
            raise ConfigError(f"{where}: {test} needs than = a condition")
    return dict(c)
