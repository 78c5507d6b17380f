"""A hand-written klinotaxis controller: the worm's own chemotaxis strategy, as a reference.

*C. elegans* steers up a gradient by klinotaxis (weathervaning; Iino & Yoshida 2009): its
head sweeps from side to side as it crawls, the amphid neurons at the nose sense the
concentration change during each sweep (ASEL is an ON cell, ASER an OFF cell: they report
the temporal derivative, and adapt to its mean), and the worm curves toward the side on
which the concentration rose. This module drives the robot the same way, with no neurons:

* forward speed constant, ``speed_mps``;
* a head sweep: the turn rate alternates ``+sweep_radps`` / ``-sweep_radps`` every half
  ``sweep_period_s`` (left first), so the nose (the chemical sensor, ahead of the axle)
  swings across the path;
* the sensed change: dC/dt of the food reading at the nose over one period, less its own
  running mean (time constant ``adaptation_s``, the sensory adaptation): what is left is
  the part the sweep makes, whose sign says on which side the food is;
* the steer: the turn rate gains ``steer_radps * sign(adapted dC/dt) * sign(sweep)``:
  a sweep toward rising concentration is made stronger, one toward falling weaker, so over
  a sweep cycle the robot turns toward the food (a heading straight down the gradient is
  an unstable equilibrium: any offset is turned toward the food).

It drives the body the learned networks drive (:class:`~worminator.body.world.World`, one
batch, the task's arena, robot, chemical sensor and actuation noise) through the
``differential`` motor map (the wheel speeds it needs, as the map's left/right sums), one
command per brain period, so its fitness on a task is computed like a network's
(:func:`evaluate_klinotaxis`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from worminator.body.motor_map import DifferentialMotorMap
from worminator.body.world import World
from worminator.errors import ConfigError

#: the food reading at the nose: the chemical sensor's observable (body/sensors/chemical.py)
FOOD_COLUMN = "chemical_food"


@dataclass(frozen=True)
class Klinotaxis:
    """The controller's settings (module docstring); the defaults climb the food-patch plate
    (chosen among a handful tried on the chemotaxis preset's train starts; the fastest
    sweep plus steer, 1.6 rad/s, keeps both wheels within the Burger's 0.22 m/s).

    speed_mps: forward speed. sweep_period_s: one full head sweep (left then right).
    sweep_radps: the sweep's turn rate. steer_radps: the turn added toward rising
    concentration (below ``sweep_radps``, so a sweep never reverses). adaptation_s: time
    constant of the running mean taken off dC/dt.
    """

    speed_mps: float = 0.08
    sweep_period_s: float = 2.0
    sweep_radps: float = 1.0
    steer_radps: float = 0.6
    adaptation_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("speed_mps", "sweep_period_s", "sweep_radps", "steer_radps", "adaptation_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"klinotaxis: {name} must be a finite number >= 0, got {v!r}")
        if self.sweep_period_s <= 0 or self.adaptation_s <= 0:
            raise ConfigError("klinotaxis: sweep_period_s and adaptation_s must be > 0")

    def sweep_sign(self, t_s: float) -> float:
        """+1 in the first (left) half of each sweep, -1 in the second."""
        return 1.0 if (t_s % self.sweep_period_s) < 0.5 * self.sweep_period_s else -1.0


@dataclass(frozen=True)
class TurnWhenFalling:
    """The pirouette strategy as a steady turn (klinokinesis; Pierce-Shimomura et al. 1999):
    constant forward speed ``speed_mps``, a constant curvature ``offset_radps`` and
    ``turn_radps`` more while the food at the nose falls (dC/dt < 0 over the last period).
    A heading down the gradient is turned away from until the concentration rises, a heading
    up it is kept; at the source the robot circles it (radius speed / turn rate). It is what
    the ``steer`` motor law (body/motor_steer.py) lets a network command: the turn rate is
    ``offset + gain x (left - right)``, so a network that adds ``turn_radps / gain`` units of
    left-minus-right while the food falls does the same.

    The defaults: the steer law's speed and offset, and the turn rate below its 1.5 rad/s
    clip; measured in docs/learning.md ("An upper reference").
    """

    speed_mps: float = 0.1
    turn_radps: float = 1.0
    offset_radps: float = 0.2

    def __post_init__(self) -> None:
        for name in ("speed_mps", "turn_radps", "offset_radps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"turn-when-falling: {name} must be a finite number, got {v!r}")
        if self.speed_mps < 0:
            raise ConfigError(f"turn-when-falling: speed_mps must be >= 0, got {self.speed_mps!r}")


@dataclass
class KlinotaxisRun:
    """What :func:`drive` records: poses at every period boundary.

    x_m, y_m, heading_rad: (n_ticks + 1, n_robots), row 0 the start. contact: (n_ticks,
    n_robots) bool, a wall stopped the robot during that period. food: (n_ticks, n_robots),
    the food reading at the nose at each period's sense. dt_s: the period.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    contact: np.ndarray
    food: np.ndarray
    dt_s: float

    @property
    def n_ticks(self) -> int:
        return int(self.contact.shape[0])


def wheel_sums(motor_map: DifferentialMotorMap, robot, v_mps, omega_radps) -> tuple[np.ndarray, np.ndarray]:
    """The differential map's (left, right) sums that command (v_mps, omega_radps), each (n,):
    the inverse of :meth:`DifferentialMotorMap.command` (within the robot's limits)."""
    half = 0.5 * robot.wheel_separation_m * np.asarray(omega_radps, np.float64)
    v = np.asarray(v_mps, np.float64)
    scale = motor_map.full_scale_units / robot.max_linear_mps
    v_left_wheel, v_right_wheel = (v - half) * scale, (v + half) * scale
    # crossed wiring: the left sum drives the right wheel
    if motor_map.wiring == "crossed":
        return v_right_wheel, v_left_wheel
    return v_left_wheel, v_right_wheel


def drive(world: World, duration_s: float, controller: Klinotaxis | TurnWhenFalling | None = None,
          dt_s: float | None = None) -> KlinotaxisRun:
    """Run ``controller`` on every robot of ``world`` (from its current poses) for
    ``duration_s``, one command per ``dt_s`` (default: the scanner period, the brain's).

    ``world`` must use a ``differential`` motor map (the controller sets wheel speeds; a
    timed motor program would take them over) and a sensor map that reads the chemical
    sensor (e.g. ``chemotaxis``); a ConfigError names what is missing.
    """
    ctl = controller or Klinotaxis()
    if not isinstance(world.motor_map, DifferentialMotorMap):
        raise ConfigError(f"klinotaxis drives wheel speeds: the world's motor map {world.motor_map.name!r} is not "
                          "a differential map (use motor_map='differential')")
    if FOOD_COLUMN not in world.observable_columns:
        raise ConfigError(f"klinotaxis reads {FOOD_COLUMN!r}: the sensor map {world.sensor_map.name!r} does not read "
                          "the chemical sensor (use sensor_map='chemotaxis')")
    dt = float(dt_s or world.scanner.period_s)
    if not (dt > 0 and math.isfinite(duration_s) and duration_s >= 0):
        raise ConfigError(f"klinotaxis: need dt_s > 0 and a finite duration_s >= 0, got {dt_s!r}, {duration_s!r}")
    world.sense_period_s = dt
    n, n_ticks = world.n_robots, int(round(duration_s / dt))
    col = world.observable_columns.index(FOOD_COLUMN)
    xs, ys, hs = (np.empty((n_ticks + 1, n)) for _ in range(3))
    contact = np.zeros((n_ticks, n), bool)
    food = np.empty((n_ticks, n))
    xs[0], ys[0], hs[0] = world.x_m, world.y_m, world.heading_rad
    previous = np.full(n, np.nan)
    mean_rate = np.zeros(n)  # the adapting baseline of dC/dt
    ticked = np.ones(n, bool)
    v = np.full(n, ctl.speed_mps)
    # the running mean as an exponential filter sampled once per period
    alpha = 1.0 - math.exp(-dt / ctl.adaptation_s) if isinstance(ctl, Klinotaxis) else 0.0
    for k in range(n_ticks):
        world.sense()
        c = world.observed[:, col].copy()
        rate = np.zeros(n) if k == 0 else (c - previous) / dt
        if k == 0:
            mean_rate[:] = rate
        adapted = rate - mean_rate
        mean_rate += alpha * (rate - mean_rate)
        if isinstance(ctl, TurnWhenFalling):
            omega = np.where(rate < 0.0, ctl.offset_radps + ctl.turn_radps, ctl.offset_radps)
        else:
            s = ctl.sweep_sign(k * dt)
            omega = s * (ctl.sweep_radps + ctl.steer_radps * np.sign(adapted))
        left, right = wheel_sums(world.motor_map, world.robot, v, omega)
        world.act(left, right, ticked, dt_s=dt)
        previous = c
        food[k] = c
        xs[k + 1], ys[k + 1], hs[k + 1] = world.x_m, world.y_m, world.heading_rad
        contact[k] = world.contact
    return KlinotaxisRun(xs, ys, hs, contact, food, dt)


def evaluate_klinotaxis(task, starts=None, controller: Klinotaxis | TurnWhenFalling | None = None):
    """The controller's :class:`~worminator.learning.evaluate.Fitness` on ``task`` from
    ``starts`` (default: the task's train starts): one candidate (C = 1), S episodes.

    The same episodes a network's evaluation runs (:func:`worminator.learning.evaluate.rollout`):
    the task's world (with a start's ``food_m`` moving the source), robot, scanner, contact
    model, period and episode length, each robot's noise the stream of its start's seed,
    and the same measures and fitness weights; what differs is the controller in place of
    the brain and the ``differential`` motor map in place of the task's (a hand-written
    controller commands wheel speeds). The sensor map is the task's where it reads the
    chemical sensor, else ``chemotaxis``.
    """
    from worminator.body.streams import make_streams
    from worminator.learning.evaluate import Fitness, _measures, world_arena

    starts = tuple(task.train_starts if starts is None else starts)
    if not starts:
        raise ConfigError(f"task {task.name!r}: no starts to evaluate the klinotaxis controller on")
    groups: dict[tuple | None, list[int]] = {}
    for s, st in enumerate(starts):
        groups.setdefault(None if st.food_m is None else tuple(st.food_m), []).append(s)
    worlds, spans, runs, order = [], [], [], []
    lo = 0
    for food, ss in groups.items():
        sel = [starts[s] for s in ss]
        kw = dict(arena=world_arena(task, food), robot=task.robot, scanner=task.scanner,
                  motor_map="differential", contact=task.contact,
                  x_m=np.array([st.x_m for st in sel]), y_m=np.array([st.y_m for st in sel]),
                  heading_rad=np.array([st.heading_rad for st in sel]))
        try:
            world = World(len(sel), sensor_map=task.sensor_map, **kw)
            if FOOD_COLUMN not in world.observable_columns:
                world = World(len(sel), sensor_map="chemotaxis", **kw)
        except ConfigError as exc:
            raise ConfigError(f"task {task.name!r} ({task.path or 'spec'}) starts: {exc}") from None
        # each robot's noise is its start's own stream, as rollout gives a network's robot
        world.streams[:] = np.stack([make_streams(st.seed, 1)[0] for st in sel])
        dt_s = float(task.brain_dt_s or world.scanner.period_s)
        n_ticks = int(math.floor(task.episode_s / dt_s + 1e-9))
        runs.append(drive(world, n_ticks * dt_s, controller, dt_s=dt_s))
        worlds.append(world)
        spans.append((lo, lo + len(sel)))
        order += ss
        lo += len(sel)
    xs = np.concatenate([r.x_m for r in runs], axis=1)
    ys = np.concatenate([r.y_m for r in runs], axis=1)
    contact = np.concatenate([r.contact for r in runs], axis=1)
    never = np.zeros_like(contact)  # no touch reflex, no reversal programs
    m = _measures(task, worlds, spans, xs, ys, contact, never, never, runs[0].dt_s)
    back = np.argsort(np.array(order), kind="stable")
    measures = {k: np.asarray(v, np.float64)[back][None, :] for k, v in m.items()}
    fit = np.zeros((1, len(starts)))
    for k, wk in task.fitness_weights.items():
        fit += wk * measures[k]
    return Fitness(fit, measures, np.zeros(1))


__all__ = ["FOOD_COLUMN", "Klinotaxis", "KlinotaxisRun", "TurnWhenFalling", "drive", "evaluate_klinotaxis", "wheel_sums"]
