"""The closed loop's configuration: plain data, serialisable, the run's full record."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from worminator.errors import ConfigError

#: the physics a closed loop can run on: the kinematic World (exact arcs, the fast default)
#: or worminator.body.mujoco_world.MujocoWorld
PHYSICS = ("kinematic", "mujoco")
#: the kinematic World's contact models (worminator.body.kinematics.CONTACTS): a wall
#: stops the robot, or it slides along the wall against Coulomb friction
CONTACTS = ("stop", "slide")


class _DefaultOrder(str):
    """LoopConfig's ``order`` when none was given (it equals "file"): a ``model_params``
    order is then what runs, and the record's ``order`` says so (:func:`_settle_order`)."""


#: the default update order, told apart from an explicit ``order="file"`` by identity
DEFAULT_ORDER = _DefaultOrder("file")


@dataclass(frozen=True)
class LoopConfig:
    """Everything that determines a closed-loop run (with the network's perturbations).

    source: connectome dataset name or file (None: the bundled ``celegans``).
    model: neuron model of every cell; model_params: overrides per model name.
    populations: ((model, cells), ...): cells (names, globs, groups) that run another
        model, first match wins (``compile_network(populations=...)``; docs/models.md
        "Mixed fidelity").
    order / readout: the update order of every model with an ``order`` option (busbice's;
        ``model_params`` may set it per model) and the motor readout (see ``compile_network``;
        ``auto`` picks the readout the connectome has cells for and is recorded as the
        one it picked). An order other than "file" for a run none of whose models has one
        (lif), or one that a run model's ``model_params`` order contradicts, is a
        ConfigError; with no order given, the run models' model_params order (when they
        agree) is recorded as ``order``.
    arena, robot, scanner, sensor_map, motor_map: names of bundled TOML data or paths.
    brain_dt_s: the brain's tick (None: the scanner period, 0.2 s for the LDS-01: a robot
        brain ticks when a fresh scan arrives and its motor program is done).
    physics_dt_s: physics step (None: = brain_dt_s; motion is integrated exactly along
        each constant-command piece, so a smaller step only changes when contacts and
        commands are sampled, never the accuracy of the arcs).
    duration_s: simulated seconds. seed: one integer seeds everything (brains, sensor and
        actuation noise). random_initial_state: start each brain from a random
        sub-threshold state (a source of variation between robots).
    record_cells: cells whose state is recorded every tick (names, globs, groups; None: none).
    physics: ``kinematic`` (exact arcs, the fast default) or ``mujoco`` (MuJoCo rigid-body
        dynamics and ray casts, :mod:`worminator.body.mujoco_world`; needs worminator[mujoco]).
    contact: the kinematic body's contact model, ``stop`` (a wall stops translation until
        the end of the physics step) or ``slide`` (the robot scrapes along the wall;
        docs/body.md "Contact"). MuJoCo resolves contacts physically and ignores it.
    """

    n_robots: int = 10
    duration_s: float = 600.0
    seed: int = 0
    source: str | None = None
    model: str = "busbice"
    model_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    populations: tuple[tuple[str, str], ...] = ()
    order: str = DEFAULT_ORDER
    readout: str = "published"
    arena: str = "paper"
    robot: str = "turtlebot3_burger"
    scanner: str = "lds01"
    sensor_map: str = "paper"
    motor_map: str = "busbice"
    brain_dt_s: float | None = None
    physics_dt_s: float | None = None
    random_initial_state: bool = False
    record_cells: str | None = None
    physics: str = "kinematic"
    contact: str = "stop"

    def __post_init__(self) -> None:
        # a stored run's config comes back from JSON with lists: one form, tuples
        object.__setattr__(self, "populations", tuple((str(m), str(c)) for m, c in self.populations))
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, int) or self.n_robots < 1:
            raise ConfigError(f"n_robots must be a positive integer, got {self.n_robots!r}")
        if not (self.duration_s >= 0):
            raise ConfigError(f"duration_s must be >= 0, got {self.duration_s!r}")
        for name in ("brain_dt_s", "physics_dt_s"):
            v = getattr(self, name)
            if v is not None and not (v > 0):
                raise ConfigError(f"{name} must be positive, got {v!r}")
        if self.physics not in PHYSICS:
            raise ConfigError(f"physics must be one of {', '.join(PHYSICS)}, got {self.physics!r}")
        if self.contact not in CONTACTS:
            raise ConfigError(f"contact must be one of {', '.join(CONTACTS)}, got {self.contact!r}")
        check_model_params(self.model_params)
        object.__setattr__(self, "order", _settle_order(self))

    def replace(self, **changes) -> LoopConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "loop config") -> LoopConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        data = dict(data)
        if data.get("order") == "file" and any(
                isinstance(v, Mapping) and "order" in v for v in (data.get("model_params") or {}).values()):
            # a record written before order and model_params were reconciled held the
            # default "file" beside a model_params order, which is what ran
            data.pop("order")
        try:
            return cls(**data)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def _settle_order(config: LoopConfig) -> str:
    """The run's ``order``, checked against its models and ``model_params`` (one-line
    ConfigError): an order other than "file" where no model of the run has an ``order``
    option (lif: it would do nothing) is refused; so is an explicit ``order`` that a run
    model's ``model_params`` order contradicts. With no ``order`` given, the model_params
    order of the run's models with one (when they all give the same) is the order."""
    from worminator.models.base import get_model

    run_models = [config.model, *(m for m, _ in config.populations)]
    taking, given = [], {}
    for name in dict.fromkeys(run_models):
        try:
            model = get_model(name)
        except ConfigError:
            return config.order  # an unknown model is told where the network is compiled
        if "order" in model.options():
            taking.append(name)
            params = config.model_params.get(name) or config.model_params.get(model.name) or {}
            if "order" in params:
                given[name] = params["order"]
    order = config.order
    if order is DEFAULT_ORDER:
        values = set(given.values())
        if len(given) == len(taking) and len(values) == 1:
            return str(values.pop())
        return order
    for name, value in given.items():
        if value != order:
            raise ConfigError(f"order {order!r} and model_params {name} order {value!r} disagree: give the update "
                              f"order once (order for every model with one, model_params.{name}.order for {name} alone)")
    if not taking and order != "file":
        models = ", ".join(dict.fromkeys(run_models))
        raise ConfigError(f"order {order!r}: no model of this run has an update order ({models}; busbice has one); "
                          f"leave order out, or set model_params.busbice.order to apply it only where busbice runs")
    return order


def check_model_params(model_params: Mapping[str, Any], where: str = "model_params") -> None:
    """ConfigError naming ``where`` and the model for a model that is not registered, a
    parameter it does not have or a value it refuses (:func:`check_model_param`): the one
    check of LoopConfig's ``model_params``, a TOML experiment's and ``run --model-param``'s."""
    if not isinstance(model_params, Mapping):
        raise ConfigError(f"{where}: expected a table of model name -> parameters, got {model_params!r}")
    if not model_params:
        return
    from worminator.models.base import get_model

    for model, overrides in model_params.items():
        try:
            get_model(model)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if not isinstance(overrides, Mapping):
            raise ConfigError(f"{where} {model}: expected a table of NAME = VALUE, got {overrides!r}")
        for name, value in overrides.items():
            try:
                check_model_param(model, name, value)
            except ConfigError as exc:
                raise ConfigError(f"{where} {model}: {exc}") from None


def check_model_param(model: str, name: str, value: Any) -> None:
    """ConfigError unless the registered model ``model`` takes the override ``name`` =
    ``value``: one of its parameters, or one of its constructor options
    (:meth:`~worminator.models.base.NeuronModel.options`: busbice's ``order``, ``dtype``),
    which compile_network takes among the same ``params``. The message names the parameter
    and lists the model's parameters and options (the names ``worminator models`` shows).
    An option's value is checked by the model's own ``with_options``, a parameter's by its
    ``params`` (the checks compile_network makes) where it is one value; a per-population
    array's length is the network's, so it is checked when the network is compiled."""
    from worminator.engine.graded_links import SCALE_PARAM
    from worminator.models.base import get_model, param_names
    from worminator.models.contract import spec_of

    m = get_model(model)
    known = param_names(m)
    spec = spec_of(m)
    if m.graded_input_scale is not None or spec is not None and spec.graded is not None:
        # the engine's graded_in_scale: what the model's cells take from graded cells
        known = (*known, SCALE_PARAM)
    options = m.options()
    listed = f"{m.name}'s parameters: {', '.join(known)}"
    if options:
        listed += f"; its options: {', '.join(options)}"
    if name in options:
        try:
            m.with_options(**{name: value})
        except ConfigError as exc:
            raise ConfigError(f"{exc} ({listed})") from None
        except (TypeError, ValueError) as exc:  # the constructor's own conversion (np.dtype)
            raise ConfigError(f"{m.name} option {name!r}: {value!r} is refused: {exc} ({listed})") from None
        return
    if name not in known:
        raise ConfigError(f"{m.name} has no parameter {name!r}; {listed}")
    if name == SCALE_PARAM or np.ndim(value) != 0:
        return
    try:
        m.params(("cell",), {name: value})
    except ConfigError as exc:
        raise ConfigError(f"{exc} ({listed})") from None
