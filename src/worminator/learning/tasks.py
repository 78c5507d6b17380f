"""Learning tasks as values: the world, senses, motors, episode, starts and fitness, from TOML.

A task file (a *learn spec*) holds everything ``worminator learn`` needs::

    name = "chemotaxis"
    description = "reach the food source of the food-patch plate"
    seed = 0                      # seeds the optimiser (the body's noise is seeded per start)

    [body]                        # world, sensor_map, motor_map, robot, scanner, contact, brain_dt_s
    world = "food-patch"
    sensor_map = "paper,chemotaxis"

    [network]                     # source (dataset or file), order, readout
    source = "celegans"

    [episode]
    duration_s = 150.0

    [[train]]                     # the starting poses trained on (any number)
    x_m = -2.0
    y_m = 0.0
    heading_deg = 90.0
    seed = 0                      # the body's noise stream of this episode
    # food_m = [2.0, 0.0]         # move the world's one food source for this episode

    [[heldout]]                   # evaluated after training only: never trained on
    x_m = -1.5
    y_m = -1.0
    heading_deg = 200.0
    seed = 101

    [fitness]                     # fitness = sum of weight x measure (worminator.learning.evaluate.MEASURES)
    name = "chemotaxis"
    weights = { approach = 1.0, chemotaxis_index = 0.5 }
    radius_m = 1.0                # attractant and control regions (the chemotaxis index)
    # control_m = [-2.0, 0.0]     # default: the source mirrored through the arena's centre

    [parameters]                  # what may change: worminator.learning.params.ParameterSpace
    kind = "neuron-class"

    [optimiser]                   # worminator.learning.optimise
    method = "cma"
    generations = 40
    population = 16

Presets live in ``worminator/learning/presets/<name>.toml``; :func:`load_task` takes a preset
name or a path. Every bad value is a :class:`~worminator.errors.ConfigError` naming the file,
the table and the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from worminator.body import motor_steer  # noqa: F401  (registers motor map kind 'steer' for task specs)
from worminator.body.config import Table, parse_toml, read_toml
from worminator.errors import ConfigError

#: the fitness names a task may give (each a default weighting of the measures; see presets)
FITNESS_NAMES = ("chemotaxis", "foraging", "obstacle-avoidance", "barrier-reversal", "custom")
#: what ParameterSpace can change (worminator.learning.params)
PARAMETER_KINDS = ("edge", "synapse-class", "neuron", "neuron-class", "threshold")
OPTIMISERS = ("cma", "es")


@dataclass(frozen=True)
class Start:
    """One episode's initial conditions: pose, the body's noise seed, and optionally where
    the world's (one) food source sits in this episode."""

    x_m: float
    y_m: float
    heading_deg: float = 0.0
    seed: int = 0
    food_m: tuple[float, float] | None = None

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if self.food_m is None:
            d.pop("food_m")
        else:
            d["food_m"] = list(self.food_m)
        return d


@dataclass(frozen=True)
class ParameterSpec:
    """What may change (:class:`worminator.learning.params.ParameterSpace` binds it to a
    connectome). kind: edge | synapse-class | neuron | neuron-class | threshold. cells: restrict
    the changed edges to those from (edge/synapse-class/neuron/neuron-class) or into (threshold) these
    cells (a selection; None: all). lower/upper: bounds of each gain; regularisation: weight
    of the penalty mean((gain - 1)^2) subtracted from the fitness."""

    kind: str = "neuron-class"
    cells: str | None = None
    lower: float = 0.25
    upper: float = 4.0
    regularisation: float = 0.0


@dataclass(frozen=True)
class OptimiserSpec:
    """method: cma (CMA-ES, the ``cma`` package) or es (antithetic evolution strategy).
    population: candidates per generation (es: an even number). sigma: initial step size
    in gain units. learning_rate: es only."""

    method: str = "cma"
    generations: int = 40
    population: int = 16
    sigma: float = 0.5
    learning_rate: float = 0.1


@dataclass(frozen=True)
class Task:
    """A learning task (frozen; :func:`load_task` builds it from TOML).

    world, sensor_map, motor_map, robot, scanner: body components by bundled name or path
    (sensor maps may be combined, ``"paper,chemotaxis"``). source: the connectome (None:
    bundled celegans). order / readout: busbice's update order and motor readout, as
    ``worminator run`` takes them. episode_s: simulated seconds per episode. brain_dt_s:
    the brain period (None: the scanner's). train_starts / heldout_starts: episodes trained
    on / only evaluated. fitness: its name; fitness_weights: measure -> weight.
    radius_m / control_m: the chemotaxis index's regions. space / optimiser: what may
    change and how it is searched. seed: the optimiser's seed.
    """

    name: str
    world: str = "food-patch"
    sensor_map: str = "paper,chemotaxis"
    motor_map: str = "busbice"
    robot: str = "turtlebot3_burger"
    scanner: str = "lds01"
    contact: str = "stop"
    brain_dt_s: float | None = None
    source: str | None = None
    order: str = "file"
    readout: str = "auto"
    episode_s: float = 150.0
    train_starts: tuple[Start, ...] = ()
    heldout_starts: tuple[Start, ...] = ()
    fitness: str = "chemotaxis"
    fitness_weights: Mapping[str, float] = field(default_factory=lambda: {"approach": 1.0})
    radius_m: float = 1.0
    control_m: tuple[float, float] | None = None
    space: ParameterSpec = ParameterSpec()
    optimiser: OptimiserSpec = OptimiserSpec()
    seed: int = 0
    description: str = ""
    path: str = ""

    def __post_init__(self) -> None:
        from worminator.learning.evaluate import MEASURES

        where = self.path or f"task {self.name!r}"
        if not self.train_starts:
            raise ConfigError(f"{where}: no [[train]] starts (a task trains on at least one start)")
        if not self.episode_s > 0:
            raise ConfigError(f"{where} [episode]: duration_s must be positive, got {self.episode_s!r}")
        bad = [k for k in self.fitness_weights if k not in MEASURES]
        if bad:
            close = difflib.get_close_matches(bad[0], MEASURES, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(MEASURES)}"
            raise ConfigError(f"{where} [fitness] weights: unknown measure {bad[0]!r}{hint}")
        if not self.fitness_weights:
            raise ConfigError(f"{where} [fitness] weights: give at least one measure")
        object.__setattr__(self, "fitness_weights", dict(self.fitness_weights))

    def replace(self, **changes) -> Task:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The task as the TOML tables it was read from (round-trips through :func:`parse_task`)."""
        body = {"world": self.world, "sensor_map": self.sensor_map, "motor_map": self.motor_map,
                "robot": self.robot, "scanner": self.scanner, "contact": self.contact,
                "brain_dt_s": self.brain_dt_s}
        fitness = {"name": self.fitness, "weights": dict(self.fitness_weights), "radius_m": self.radius_m}
        if self.control_m is not None:
            fitness["control_m"] = list(self.control_m)
        return {
            "name": self.name, "description": self.description, "seed": self.seed,
            "body": body,
            "network": {"source": self.source, "order": self.order, "readout": self.readout},
            "episode": {"duration_s": self.episode_s},
            "train": [s.to_dict() for s in self.train_starts],
            "heldout": [s.to_dict() for s in self.heldout_starts],
            "fitness": fitness,
            "parameters": dataclasses.asdict(self.space),
            "optimiser": dataclasses.asdict(self.optimiser),
        }

    def to_toml(self) -> str:
        from worminator.tomlio import dumps

        return dumps(self.to_dict())


def preset_names() -> tuple[str, ...]:
    """Names of the bundled task presets."""
    root = resources.files("worminator.learning") / "presets"
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))


def load_task(name_or_path: str | Path) -> Task:
    """A Task from a preset name (``chemotaxis``, ``foraging``, ...) or a TOML file path."""
    text = str(name_or_path)
    p = Path(text)
    if text.endswith(".toml") or p.exists() or "/" in text:
        if not p.exists():
            raise ConfigError(f"{p}: no such task file")
        return parse_task(read_toml(p), where=str(p), base=p.parent)
    names = preset_names()
    if text not in names:
        close = difflib.get_close_matches(text, names, n=1)
        hint = f"; did you mean {close[0]}?" if close else f"; presets: {', '.join(names)}"
        raise ConfigError(f"{text}: no such task preset or file{hint}")
    res = resources.files("worminator.learning") / "presets" / f"{text}.toml"
    # a preset's own body files (presets/body/*.toml) are named relative to the presets folder
    return parse_task(parse_toml(res.read_text(encoding="utf-8"), f"preset {text}.toml"), where=f"preset {text}.toml",
                      base=Path(str(resources.files("worminator.learning") / "presets")))


def parse_task(data: Mapping[str, Any], where: str = "task", base: Path | None = None) -> Task:
    """A Task from parsed TOML (see the module docstring); ``base``: folder relative file
    paths (world, maps, connectome) are looked up in first."""
    t = Table(data, where)
    name = t.text("name")
    description = t.text("description", "")
    seed = t.integer("seed", 0, minimum=0)

    body = t.table("body", {})
    kw: dict[str, Any] = {}
    for key, default in (("world", "food-patch"), ("sensor_map", "paper,chemotaxis"), ("motor_map", "busbice"),
                         ("robot", "turtlebot3_burger"), ("scanner", "lds01")):
        kw[key] = _relative(body.text(key, default), base)
    kw["contact"] = body.text("contact", "stop", choices=("stop", "slide"))
    kw["brain_dt_s"] = body.number("brain_dt_s", None, positive=True) if body.has("brain_dt_s") else None
    body.done()

    net = t.table("network", {})
    source = net.text("source", "celegans")
    kw["source"] = _relative(source, base)
    kw["order"] = net.text("order", "file", choices=("file", "synchronous"))
    kw["readout"] = net.text("readout", "auto")
    net.done()

    ep = t.table("episode", {})
    kw["episode_s"] = ep.number("duration_s", positive=True)
    ep.done()

    kw["train_starts"] = tuple(_start(s) for s in t.tables("train"))
    kw["heldout_starts"] = tuple(_start(s) for s in t.tables("heldout", []))

    fit = t.table("fitness")
    kw["fitness"] = fit.text("name", choices=FITNESS_NAMES)
    weights = fit.table("weights")
    kw["fitness_weights"] = {k: weights.number(k) for k in list(weights.data)}
    weights.done()
    kw["radius_m"] = fit.number("radius_m", 1.0, positive=True)
    kw["control_m"] = tuple(fit.numbers("control_m", length=2)) if fit.has("control_m") else None
    fit.done()

    par = t.table("parameters", {})
    lower = par.number("lower", 0.25, minimum=0.0)
    upper = par.number("upper", 4.0, positive=True)
    if not upper > lower:
        raise ConfigError(f"{par.where}: upper ({upper:g}) must be above lower ({lower:g})")
    if not lower <= 1.0 <= upper:
        raise ConfigError(f"{par.where}: the bounds [{lower:g}, {upper:g}] must contain 1 (the unmodified gain)")
    kw["space"] = ParameterSpec(kind=par.text("kind", "neuron-class", choices=PARAMETER_KINDS),
                                cells=par.text("cells", None) if par.has("cells") else None,
                                lower=lower, upper=upper,
                                regularisation=par.number("regularisation", 0.0, minimum=0.0))
    par.done()

    opt = t.table("optimiser", {})
    method = opt.text("method", "cma", choices=OPTIMISERS)
    population = opt.integer("population", 16, minimum=2)
    if method == "es" and population % 2:
        raise ConfigError(f"{opt.where}: 'population' must be even for method es (antithetic pairs), got {population}")
    kw["optimiser"] = OptimiserSpec(method=method, generations=opt.integer("generations", 40, minimum=1),
                                    population=population, sigma=opt.number("sigma", 0.5, positive=True),
                                    learning_rate=opt.number("learning_rate", 0.1, positive=True))
    opt.done()
    t.done()
    return Task(name=name, description=description, seed=seed, path=where, **kw)


def _start(t: Table) -> Start:
    food = tuple(t.numbers("food_m", length=2)) if t.has("food_m") else None
    s = Start(x_m=t.number("x_m"), y_m=t.number("y_m"), heading_deg=t.number("heading_deg", 0.0),
              seed=t.integer("seed", 0, minimum=0), food_m=food)
    t.done()
    return s


def _relative(value: str, base: Path | None) -> str:
    """A file named relative to the task file's folder, where such a file exists there."""
    if base is None:
        return value
    parts = [v.strip() for v in value.split(",")]
    out = [str(base / v) if (base / v).is_file() else v for v in parts]
    return ",".join(out)


__all__ = ["FITNESS_NAMES", "OPTIMISERS", "PARAMETER_KINDS", "OptimiserSpec", "ParameterSpec", "Start", "Task",
           "load_task", "parse_task", "preset_names"]
