"""Motor maps: from the brain's left/right muscle sums (L, R) to robot motion, as data.

Two maps, each a TOML file in ``body/data`` (``motor_<name>.toml``):

``busbice`` -- Busbice's (2014) timed motor programs, exactly as his GoPiGo program runs them
(see ``shared/reference/busbice2014/README.md``). After each brain tick, with speed
``|L| + |R|`` clamped to [75, 150] GoPiGo speed units, the first condition that holds acts:

    1. L == 0 and R == 0:  stop
    2. R <= 0 and L < 0:   speed 150; ratio R/L <= 0.6: rotate left 0.8 s, ratio >= 2: rotate
                           right 0.8 s; then backward 0.5 s
    3. R <= 0 and L >= 0:  rotate right 0.8 s
    4. R >= 0 and L <= 0:  rotate left 0.8 s
    5. R >= 0 and L > 0:   ratio R/L <= 0.6: rotate left 0.8 s, >= 2: rotate right 0.8 s;
                           then forward 0.5 s
    (none: NaN input) stop

then, after a food tick, a 0.5 s pause. The brain does not tick while a program runs
(``busy``). GoPiGo motors keep running the last command until the next one, so by default
(``motors_latch = true``) the pause and any idle time until the next brain tick continue the
last motion; ``motors_latch = false`` stops the motors when a timed segment ends.

Speed units map onto the bound robot's specs, with no tuning (derivation in docs/body.md):
a wheel at ``u`` units runs at ``u / 255 * max_linear_mps`` (the GoPiGo's ``set_speed`` is a
PWM duty cycle out of 255, so ``u / 255`` is the fraction of full wheel speed); forward and
backward drive at that wheel speed; rotating in place turns both wheels at it in opposite
directions, ``omega = 2 v_wheel / wheel_separation_m``, clipped to ``max_angular_radps``.

``differential`` -- a continuous map, never busy: each muscle sum drives one wheel,
``v_wheel = clip(sum / full_scale_units * max_linear_mps, +-max_linear_mps)``; with the
default ``wiring = "crossed"`` the left sum drives the right wheel (so the side whose muscles
pull harder is the side the robot turns to, as in Busbice's table); ``"direct"`` drives the
same-side wheel. Then ``v = (v_left_wheel + v_right_wheel) / 2`` and
``omega = clip((v_right_wheel - v_left_wheel) / wheel_separation_m, +-max_angular_radps)``.

Any other ``kind`` is a registered command law (:class:`MotorLaw`, :func:`register_motor_law`):
one file declares its compiled ``command(left, right, params) -> (v_mps, omega_radps)``, its
options and how they bind to a robot; :mod:`worminator.body.motor_compose` composes the act
kernels (kinematic, MuJoCo, the executor's start) around it, so the compiled closed loop, the
step loop and every front end drive it without an edit elsewhere (docs/body.md, "Writing a
motor law"). A law is continuous, like ``differential``: one command per brain tick, never busy.

Actuation noise (``RobotProfile.linear_noise_fraction`` / ``angular_noise_fraction``) is
drawn once per motor command: each motion segment of a program, each differential command.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from worminator.body.config import (
    Table,
    TomlData,
    bundled_names,
    load_config,
    parse_toml,
)
from worminator.body.inputs import bool_mask
from worminator.body.robots import RobotProfile
from worminator.body.streams import normal
from worminator.errors import ConfigError

#: segment kinds (``MotorExecutor.seg_kind`` values).
STOP, ROTATE_LEFT, ROTATE_RIGHT, FORWARD, BACKWARD, PAUSE = range(6)
SEGMENT_KINDS = ("stop", "rotate_left", "rotate_right", "forward", "backward", "pause")
#: the most segments one program holds (rotate, translate, pause).
MAX_SEGMENTS = 3
#: a segment with at most this much time left (s) is finished (absorbs float sums of dt).
DONE_S = 1e-12

KIND_BUSBICE = 0
KIND_DIFFERENTIAL = 1
#: a registered command law (MotorLaw): which one is the composed kernel's, not this number
KIND_LAW = 2


@dataclass(frozen=True)
class BusbiceMotorMap(TomlData):
    """Busbice's timed motor programs (module docstring). Speeds in GoPiGo units."""

    name: str = "busbice"
    speed_min_units: float = 75.0
    speed_max_units: float = 150.0
    backward_speed_units: float = 150.0
    full_scale_units: float = 255.0
    ratio_left_max: float = 0.6
    ratio_right_min: float = 2.0
    rotate_s: float = 0.8
    translate_s: float = 0.5
    pause_s: float = 0.5
    pause_after: str = "food"
    motors_latch: bool = True
    description: str = ""

    kind = "busbice"

    def __post_init__(self) -> None:
        w = f"motor map {self.name!r}"
        for key in ("speed_min_units", "speed_max_units", "backward_speed_units", "full_scale_units",
                    "ratio_left_max", "ratio_right_min", "rotate_s", "translate_s", "pause_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"{w}: {key} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, key, float(v))
        if not self.full_scale_units > 0:
            raise ConfigError(f"{w}: full_scale_units must be > 0")
        if self.speed_min_units > self.speed_max_units:
            raise ConfigError(f"{w}: speed_min_units {self.speed_min_units} > speed_max_units {self.speed_max_units}")

    def wheel_mps(self, units: float, robot: RobotProfile) -> float:
        """Wheel speed (m/s) of ``units`` GoPiGo speed units on ``robot``."""
        return units / self.full_scale_units * robot.max_linear_mps

    def rotate_radps(self, units: float, robot: RobotProfile) -> float:
        """Rotate-in-place rate (rad/s) at ``units``: both wheels opposite at that speed."""
        return min(2.0 * self.wheel_mps(units, robot) / robot.wheel_separation_m, robot.max_angular_radps)

    def derived(self, robot: RobotProfile) -> dict[str, float]:
        """The constants this map drives ``robot`` with (what docs/body.md tabulates)."""
        lo, hi, back = self.speed_min_units, self.speed_max_units, self.backward_speed_units
        return {
            "wheel_mps_at_min": self.wheel_mps(lo, robot),
            "wheel_mps_at_max": self.wheel_mps(hi, robot),
            "wheel_mps_backward": self.wheel_mps(back, robot),
            "rotate_radps_at_min": self.rotate_radps(lo, robot),
            "rotate_radps_at_max": self.rotate_radps(hi, robot),
            "rotate_rad_at_max": self.rotate_radps(hi, robot) * self.rotate_s,
            "forward_m_at_max": self.wheel_mps(hi, robot) * self.translate_s,
        }

    def params(self, robot: RobotProfile) -> np.ndarray:
        return np.array([self.speed_min_units, self.speed_max_units, self.backward_speed_units,
                         self.full_scale_units, self.ratio_left_max, self.ratio_right_min, self.rotate_s,
                         self.translate_s, self.pause_s, 1.0 if self.motors_latch else 0.0,
                         robot.max_linear_mps, robot.wheel_separation_m, robot.max_angular_radps], np.float64)

    def executor(self, robot: RobotProfile, n_robots: int = 1) -> MotorExecutor:
        return MotorExecutor(self, robot, n_robots)

    def to_dict(self) -> dict:
        return {
            "kind": "busbice", "name": self.name, "description": self.description,
            "speed_min_units": self.speed_min_units, "speed_max_units": self.speed_max_units,
            "backward_speed_units": self.backward_speed_units, "full_scale_units": self.full_scale_units,
            "ratio_left_max": self.ratio_left_max, "ratio_right_min": self.ratio_right_min,
            "rotate_s": self.rotate_s, "translate_s": self.translate_s,
            "pause_s": self.pause_s, "pause_after": self.pause_after, "motors_latch": self.motors_latch,
        }



@dataclass(frozen=True)
class DifferentialMotorMap(TomlData):
    """Continuous wheel-speed map (module docstring); never busy."""

    name: str = "differential"
    full_scale_units: float = 255.0
    wiring: str = "crossed"
    description: str = ""

    kind = "differential"

    def __post_init__(self) -> None:
        w = f"motor map {self.name!r}"
        v = self.full_scale_units
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{w}: full_scale_units must be a positive number, got {v!r}")
        object.__setattr__(self, "full_scale_units", float(v))
        if self.wiring not in ("crossed", "direct"):
            raise ConfigError(f"{w}: wiring must be 'crossed' or 'direct', got {self.wiring!r}")

    def command(self, left, right, robot: RobotProfile) -> tuple[np.ndarray, np.ndarray]:
        """(v_mps, omega_radps) (n,) for muscle sums ``left``, ``right`` (n,), noise-free."""
        lf = np.asarray(left, np.float64)
        rt = np.asarray(right, np.float64)
        gain = robot.max_linear_mps / self.full_scale_units
        vmax = robot.max_linear_mps
        a, b = (rt, lf) if self.wiring == "crossed" else (lf, rt)
        v_lw = np.clip(gain * a, -vmax, vmax)
        v_rw = np.clip(gain * b, -vmax, vmax)
        w = np.clip((v_rw - v_lw) / robot.wheel_separation_m, -robot.max_angular_radps, robot.max_angular_radps)
        return 0.5 * (v_lw + v_rw), w

    def params(self, robot: RobotProfile) -> np.ndarray:
        return np.array([self.full_scale_units, 1.0 if self.wiring == "crossed" else 0.0, robot.max_linear_mps,
                         robot.wheel_separation_m, robot.max_angular_radps], np.float64)

    def executor(self, robot: RobotProfile, n_robots: int = 1) -> MotorExecutor:
        return MotorExecutor(self, robot, n_robots)

    def to_dict(self) -> dict:
        return {"kind": "differential", "name": self.name, "description": self.description,
                "full_scale_units": self.full_scale_units, "wiring": self.wiring}



@dataclass(frozen=True)
class MotorLaw:
    """A registered command law: a motor map ``kind`` in one file (module docstring).

    ``command``: an ``@njit`` function ``(left, right, params) -> (v_mps, omega_radps)`` of
    one robot's muscle sums (float64) and ``params`` ((k,) float64 from ``bind``); the
    result is clipped to the robot's limits by the physics and NaN means stop.
    ``options``: its settings with defaults (a motor map's TOML keys); ``bind(options,
    robot) -> params``.
    """

    name: str
    description: str
    command: Any
    bind: Callable[[Mapping[str, float], RobotProfile], np.ndarray]
    options: Mapping[str, float] = field(default_factory=dict)
    option_units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or self.name in ("busbice", "differential"):
            raise ConfigError(f"motor law name must be an identifier other than busbice/differential, got {self.name!r}")
        if not hasattr(self.command, "py_func"):
            raise ConfigError(f"motor law {self.name!r}: command must be an @njit function")
        for k in self.options:
            if k in ("kind", "name", "description"):
                raise ConfigError(f"motor law {self.name!r}: option {k!r} is a reserved motor map key")

    def resolve_options(self, given: Mapping[str, Any] | None, where: str) -> dict[str, float]:
        """The defaults with ``given`` applied; unknown keys and non-numbers are errors."""
        out = {k: float(v) for k, v in self.options.items()}
        for k, v in (given or {}).items():
            if k not in out:
                raise ConfigError(f"{where}: motor law {self.name!r} has no option {k!r} "
                                  f"(options: {', '.join(sorted(out)) or 'none'})")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{where}: option {k!r} must be a finite number, got {v!r}")
            out[k] = float(v)
        return out

    def source_text(self) -> str:
        """The source the compiled command depends on (its module), for cache keys."""
        try:
            return Path(inspect.getsourcefile(self.command.py_func)).read_text()
        except (OSError, TypeError):
            return inspect.getsource(self.command.py_func)


_LAWS: dict[str, MotorLaw] = {}


def register_motor_law(law: MotorLaw, *, replace: bool = False) -> MotorLaw:
    """Add ``law`` as motor map kind ``law.name`` (a name taken is an error unless ``replace``);
    ``get_motor_map(law.name)`` is then its map with the default options."""
    if not isinstance(law, MotorLaw):
        raise ConfigError(f"register_motor_law: not a MotorLaw: {law!r}")
    if law.name in _LAWS and not replace and _LAWS[law.name] is not law:
        raise ConfigError(f"a motor law named {law.name!r} is already registered")
    _LAWS[law.name] = law
    return law


def get_motor_law(name: str, where: str = "motor map") -> MotorLaw:
    try:
        return _LAWS[name]
    except KeyError:
        known = ", ".join(("busbice", "differential", *sorted(_LAWS)))
        raise ConfigError(f"{where}: no motor map kind {name!r} (kinds: {known})") from None


def motor_law_names() -> tuple[str, ...]:
    return tuple(sorted(_LAWS))


@dataclass(frozen=True)
class LawMotorMap(TomlData):
    """A motor map of a registered law ``kind`` with its ``options`` (the law's defaults
    with the map's values applied); never busy."""

    name: str
    kind: str
    options: dict = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        law = get_motor_law(self.kind, f"motor map {self.name!r}")
        object.__setattr__(self, "options", law.resolve_options(self.options, f"motor map {self.name!r}"))

    @property
    def law(self) -> MotorLaw:
        return get_motor_law(self.kind, f"motor map {self.name!r}")

    def params(self, robot: RobotProfile) -> np.ndarray:
        p = np.ascontiguousarray(self.law.bind(self.options, robot), np.float64)
        if p.ndim != 1:
            raise ConfigError(f"motor law {self.kind!r}: bind must return a 1-d array, got shape {p.shape}")
        return p

    def command(self, left, right, robot: RobotProfile) -> tuple[np.ndarray, np.ndarray]:
        """(v_mps, omega_radps) (n,) of the law for muscle sums ``left``, ``right`` (n,),
        noise-free, before the robot's limits."""
        lf = np.atleast_1d(np.asarray(left, np.float64))
        rt = np.atleast_1d(np.asarray(right, np.float64))
        p = self.params(robot)
        out = np.array([self.law.command(a, b, p) for a, b in zip(lf, rt, strict=True)], np.float64).reshape(-1, 2)
        return out[:, 0], out[:, 1]

    def executor(self, robot: RobotProfile, n_robots: int = 1) -> MotorExecutor:
        return MotorExecutor(self, robot, n_robots)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "description": self.description, **self.options}


MotorMap = BusbiceMotorMap | DifferentialMotorMap | LawMotorMap
#: the motor map classes (for isinstance)
MOTOR_MAP_TYPES = (BusbiceMotorMap, DifferentialMotorMap, LawMotorMap)


def motor_map_from_dict(data: dict, where: str = "motor map") -> MotorMap:
    t = Table(data, where)
    kind = t.text("kind", choices=("busbice", "differential", *motor_law_names()))
    name = t.text("name", kind)
    description = t.text("description", "")
    if kind == "busbice":
        d = BusbiceMotorMap()
        kwargs = {k: t.number(k, getattr(d, k), minimum=0.0) for k in (
            "speed_min_units", "speed_max_units", "backward_speed_units", "full_scale_units", "ratio_left_max",
            "ratio_right_min", "rotate_s", "translate_s", "pause_s")}
        kwargs["pause_after"] = t.text("pause_after", d.pause_after)
        kwargs["motors_latch"] = t.flag("motors_latch", d.motors_latch)
        cls = BusbiceMotorMap
    elif kind == "differential":
        kwargs = {"full_scale_units": t.number("full_scale_units", 255.0, positive=True),
                  "wiring": t.text("wiring", "crossed", choices=("crossed", "direct"))}
        cls = DifferentialMotorMap
    else:
        law = get_motor_law(kind, where)
        options = {k: t.number(k, v) for k, v in law.options.items()}
        t.done()
        try:
            return LawMotorMap(name=name, kind=kind, options=options, description=description)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    t.done()
    try:
        return cls(name=name, description=description, **kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def motor_map_from_toml(text: str, where: str = "<motor map toml>") -> MotorMap:
    return motor_map_from_dict(parse_toml(text, where), where)


#: actuator maps registered in code (:func:`register_motor_map`), beside the bundled files.
_REGISTRY: dict[str, MotorMap] = {}


def register_motor_map(motor_map: MotorMap, *, replace: bool = False) -> MotorMap:
    """Add ``motor_map`` (a :data:`MotorMap`: one of the executor's kinds with its own
    parameters) under its name, for ``--motor-map NAME`` and ``World(motor_map=NAME)``. A
    name already taken (bundled or registered) is an error unless ``replace``."""
    if not isinstance(motor_map, MOTOR_MAP_TYPES):
        raise ConfigError(f"register_motor_map: not a motor map: {motor_map!r}")
    taken = motor_map.name in bundled_names("motor") or (
        motor_map.name in _REGISTRY and _REGISTRY[motor_map.name] is not motor_map)
    if taken and not replace:
        raise ConfigError(f"a motor map named {motor_map.name!r} already exists")
    _REGISTRY[motor_map.name] = motor_map
    return motor_map


def get_motor_map(name: str) -> MotorMap:
    """The registered or bundled motor map ``name``; a ConfigError with the close names
    otherwise (callers prefix the flag or file)."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    if name in bundled_names("motor"):
        data, w = load_config("motor", name)
        return motor_map_from_dict(data, w)
    if name in _LAWS:
        return LawMotorMap(name=name, kind=name, description=_LAWS[name].description)
    import difflib

    close = difflib.get_close_matches(name, motor_map_names(), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ConfigError(f"unknown motor map {name!r}{hint} (known: {', '.join(motor_map_names())}; "
                      "or give a .toml path)")


def load_motor_map(name_or_path: str | Path = "busbice") -> MotorMap:
    """A motor map by name (bundled ``busbice``, ``differential``, or registered) or from a
    TOML file."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        data, where = load_config("motor", name_or_path)
        return motor_map_from_dict(data, where)
    return get_motor_map(s)


def motor_map_names() -> tuple[str, ...]:
    """Names of the motor maps: bundled, registered and the registered laws', sorted."""
    return tuple(sorted({*bundled_names("motor"), *_REGISTRY, *_LAWS}))


# -- the batched executor -----------------------------------------------------------------
#: layout of MotorExecutor.prog columns: then per segment slot k (0..MAX_SEGMENTS-1) the
#: columns SEG0 + 4k + (0: kind, 1: v_mps, 2: omega_radps, 3: seconds left).
P_NSEG, P_IDX, P_IDLE_V, P_IDLE_W, P_BRANCH, SEG0 = range(6)
PROG_COLUMNS = SEG0 + 4 * MAX_SEGMENTS


class MotorExecutor:
    """Per-robot motor programs for a batch, bound to one robot profile.

    All state lives in one array, ``prog``: (n_robots, PROG_COLUMNS) float64 (a single
    array keeps the per-robot kernels fast); the properties below are views of it.
    Segments are timed: a program's zero-length stop only sets the command.
    """

    def __init__(self, motor_map: MotorMap, robot: RobotProfile, n_robots: int = 1) -> None:
        if not isinstance(motor_map, MOTOR_MAP_TYPES):
            raise ConfigError(f"not a motor map: {motor_map!r}")
        if isinstance(n_robots, bool) or not isinstance(n_robots, int | np.integer) or n_robots < 1:
            raise ConfigError(f"n_robots must be a positive integer, got {n_robots!r}")
        self.motor_map = motor_map
        self.robot = robot
        self.n_robots = int(n_robots)
        self.kind = (KIND_BUSBICE if isinstance(motor_map, BusbiceMotorMap)
                     else KIND_DIFFERENTIAL if isinstance(motor_map, DifferentialMotorMap) else KIND_LAW)
        self.params = motor_map.params(robot)
        #: the start kernel: start_kernel's, or the one composed around the map's law
        self._start = start_kernel
        if self.kind == KIND_LAW:
            from worminator.body.motor_compose import compose_law

            self._start = compose_law(motor_map.law).start_kernel
        self.prog = np.zeros((self.n_robots, PROG_COLUMNS))
        self._no_z = np.zeros((0, 2 * MAX_SEGMENTS))
        self.reset()

    def reset(self) -> None:
        """No program, motors stopped."""
        self.prog[:] = 0.0
        self.prog[:, P_BRANCH] = -1.0

    @property
    def busy(self) -> np.ndarray:
        """(n_robots,) bool: a timed program is still running (its brain must not tick)."""
        return self.prog[:, P_IDX] < self.prog[:, P_NSEG]

    @property
    def branch(self) -> np.ndarray:
        """(n_robots,) int: the row of Busbice's table the last program came from (1..5;
        0: stop on NaN input; -1: no program yet or the differential map)."""
        return self.prog[:, P_BRANCH].astype(np.int64)

    @property
    def command(self) -> tuple[np.ndarray, np.ndarray]:
        """(v_mps, omega_radps) (n_robots,) commanded now: the running segment's, or the
        idle command (the latched last one, or stop) once the program is done."""
        n = self.n_robots
        idx = self.prog[:, P_IDX].astype(np.int64)
        running = self.busy
        col = SEG0 + 4 * np.minimum(idx, MAX_SEGMENTS - 1)
        rows = np.arange(n)
        v = np.where(running, self.prog[rows, col + 1], self.prog[:, P_IDLE_V])
        w = np.where(running, self.prog[rows, col + 2], self.prog[:, P_IDLE_W])
        return v, w

    def start(self, left, right, food_tick=None, mask=None, rng: np.random.Generator | None = None) -> None:
        """Begin a program for each robot in ``mask`` (default: all) from its muscle sums.

        left, right: (n_robots,) numbers (ints or floats). food_tick: (n_robots,) bool,
        robots whose tick was a food tick (a pause follows; default none). rng: draws the
        actuation noise (None: noise-free commands). A robot's running program is replaced.
        """
        n = self.n_robots
        lf = _vec(left, n, "left")
        rt = _vec(right, n, "right")
        food = _mask(food_tick, n, "food_tick", False)
        m = _mask(mask, n, "mask", True)
        z = self._no_z if rng is None else rng.standard_normal((n, 2 * MAX_SEGMENTS))
        self._start(self.kind, self.params, self.robot.linear_noise_fraction, self.robot.angular_noise_fraction,
                    lf, rt, food, m, z, self.prog)

    def step(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance every program by ``dt_s``; returns the commanded (v_mps, omega_radps)
        (n_robots,), each averaged over the tick (exact within a segment; where a segment
        ends inside the tick the mean keeps the tick's distance and turn, not the path
        shape: :class:`worminator.body.world.World` drives each segment exactly)."""
        dt = float(dt_s)
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError(f"dt_s must be a positive number of seconds, got {dt_s!r}")
        v = np.empty(self.n_robots)
        w = np.empty(self.n_robots)
        mean_kernel(dt, self.prog, v, w)
        return v, w

    def program(self, i: int) -> list[tuple[str, float, float, float]]:
        """Robot ``i``'s remaining segments: (kind, v_mps, omega_radps, seconds left)."""
        row = self.prog[int(i)]
        out = []
        for k in range(int(row[P_IDX]), int(row[P_NSEG])):
            c = SEG0 + 4 * k
            out.append((SEGMENT_KINDS[int(row[c])], float(row[c + 1]), float(row[c + 2]), float(row[c + 3])))
        return out


def _vec(a, n: int, what: str) -> np.ndarray:
    arr = np.asarray(a, np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    arr = np.ascontiguousarray(arr.reshape(-1))
    if arr.shape[0] != n:
        raise ConfigError(f"{what} must have shape ({n},), got {np.shape(a)}")
    return arr


def _mask(a, n: int, what: str, default: bool) -> np.ndarray:
    """(n,) bool: ``default`` everywhere for None, else :func:`~worminator.body.inputs.bool_mask`."""
    if a is None:
        return np.full(n, default, np.bool_)
    return bool_mask(a, n, what)


# -- kernels ------------------------------------------------------------------------------
# Hot helpers take and return scalars; the per-robot loops own every array access (numba
# optimises helpers that take arrays much worse once they hold loops or calls).
@njit(cache=True, inline="always")
def busbice_segments(left, right, p):
    """Busbice's table for one tick's muscle sums: (branch, ka, va, wa, da, kb, vb, wb, db),
    up to two segments (kind, v_mps, omega_radps, seconds); kind -1 marks an absent one.
    ``p``: BusbiceMotorMap.params(robot)."""
    speed = min(max(abs(left) + abs(right), p[0]), p[1])
    scale = p[10] / p[3]  # m/s of wheel speed per speed unit
    sep = p[11]
    wmax = p[12]
    rot_s = p[6]
    move_s = p[7]
    ka = -1
    va = 0.0
    wa = 0.0
    da = 0.0
    kb = -1
    vb = 0.0
    wb = 0.0
    db = 0.0
    if left == 0 and right == 0:
        branch = 1
        ka = STOP
    elif right <= 0 and left < 0:
        branch = 2
        vw = p[2] * scale
        wr = min(2.0 * vw / sep, wmax)
        ratio = right / left
        if ratio <= p[4]:
            ka, wa, da = ROTATE_LEFT, wr, rot_s
        elif ratio >= p[5]:
            ka, wa, da = ROTATE_RIGHT, -wr, rot_s
        kb, vb, db = BACKWARD, -vw, move_s
    elif right <= 0 and left >= 0:
        branch = 3
        ka, wa, da = ROTATE_RIGHT, -min(2.0 * speed * scale / sep, wmax), rot_s
    elif right >= 0 and left <= 0:
        branch = 4
        ka, wa, da = ROTATE_LEFT, min(2.0 * speed * scale / sep, wmax), rot_s
    elif right >= 0 and left > 0:
        branch = 5
        vw = speed * scale
        wr = min(2.0 * vw / sep, wmax)
        ratio = right / left
        if ratio <= p[4]:
            ka, wa, da = ROTATE_LEFT, wr, rot_s
        elif ratio >= p[5]:
            ka, wa, da = ROTATE_RIGHT, -wr, rot_s
        kb, vb, db = FORWARD, vw, move_s
    else:
        branch = 0  # only NaN gets here: the original program's final else (stop)
        ka = STOP
    return branch, ka, va, wa, da, kb, vb, wb, db


@njit(cache=True, inline="always")
def differential_command(left, right, p):
    """(v_mps, omega_radps) of the differential map; ``p``: DifferentialMotorMap.params."""
    gain = p[2] / p[0]
    vmax = p[2]
    a = right if p[1] != 0.0 else left  # what drives the left wheel
    b = left if p[1] != 0.0 else right
    vl = min(max(gain * a, -vmax), vmax)
    vr = min(max(gain * b, -vmax), vmax)
    v = 0.5 * (vl + vr)
    w = min(max((vr - vl) / p[3], -p[4]), p[4])
    if v != v or w != w:  # NaN muscle sums: stop
        return 0.0, 0.0
    return v, w


@njit(cache=True, inline="always")
def put_segment(i, prog, n, kind, v, w, duration_s):
    """Write segment slot ``n`` of robot i's program; returns n + 1."""
    c = SEG0 + 4 * n
    prog[i, c] = kind
    prog[i, c + 1] = v
    prog[i, c + 2] = w
    prog[i, c + 3] = duration_s
    return n + 1


@njit(cache=True, inline="always")
def write_program(i, prog, branch, ka, va, wa, da, kb, vb, wb, db, food, p):
    """Store robot i's program in ``prog``: the timed segments (a zero-length stop only
    sets the command), then the pause after a food tick. Motors latch (p[9] != 0): the
    pause and the idle time after the program continue the last command; otherwise they
    are stops."""
    n = 0
    last_v = 0.0
    last_w = 0.0
    if ka >= 0:
        last_v = va
        last_w = wa
        if da > DONE_S:
            n = put_segment(i, prog, n, ka, va, wa, da)
    if kb >= 0:
        last_v = vb
        last_w = wb
        if db > DONE_S:
            n = put_segment(i, prog, n, kb, vb, wb, db)
    if p[9] == 0.0:
        last_v = 0.0
        last_w = 0.0
    if food and p[8] > DONE_S:
        n = put_segment(i, prog, n, PAUSE, last_v, last_w, p[8])
    prog[i, P_NSEG] = n
    prog[i, P_IDX] = 0
    prog[i, P_IDLE_V] = last_v
    prog[i, P_IDLE_W] = last_w
    prog[i, P_BRANCH] = branch


@njit(cache=True, inline="always")
def set_command(i, prog, v, w):
    """A continuous command (the differential map): no timed segments, never busy."""
    prog[i, P_NSEG] = 0
    prog[i, P_IDX] = 0
    prog[i, P_IDLE_V] = v
    prog[i, P_IDLE_W] = w
    prog[i, P_BRANCH] = -1


@njit(cache=True, inline="always")
def next_piece(i, prog, t_left):
    """(v, w, seconds) of robot i's next constant-command piece within ``t_left``,
    consumed from its program (the idle command once the program is done)."""
    k = int(prog[i, P_IDX])
    if k >= prog[i, P_NSEG]:
        return prog[i, P_IDLE_V], prog[i, P_IDLE_W], t_left
    c = SEG0 + 4 * k
    d = min(prog[i, c + 3], t_left)
    left = prog[i, c + 3] - d
    if left <= DONE_S:
        left = 0.0
        prog[i, P_IDX] = k + 1
    prog[i, c + 3] = left
    return prog[i, c + 1], prog[i, c + 2], d


@njit(cache=True)
def start_kernel(kind, p, fv, fw, left, right, food, mask, z, prog):
    """Start a program for every robot in ``mask``; actuation noise from z (n, 2
    MAX_SEGMENTS) standard normals (an empty z: noise-free)."""
    noisy = z.shape[0] > 0
    for i in range(left.shape[0]):
        if not mask[i]:
            continue
        if kind == KIND_BUSBICE:
            b, ka, va, wa, da, kb, vb, wb, db = busbice_segments(left[i], right[i], p)
            if noisy:  # multiplicative: a rotation's v and a line's omega stay 0
                va *= 1.0 + fv * z[i, 0]
                wa *= 1.0 + fw * z[i, 1]
                vb *= 1.0 + fv * z[i, 2]
                wb *= 1.0 + fw * z[i, 3]
            write_program(i, prog, b, ka, va, wa, da, kb, vb, wb, db, food[i], p)
        else:
            v, w = differential_command(left[i], right[i], p)
            if noisy:
                v *= 1.0 + fv * z[i, 0]
                w *= 1.0 + fw * z[i, 1]
            set_command(i, prog, v, w)


@njit(cache=True, inline="always")
def start_noisy_program(i, left, right, kind, p, fv, fw, food, streams, prog):
    """Start robot i's program from its motor readout (left, right) with multiplicative
    actuation noise drawn from its stream ``streams`` (one draw per non-zero command
    component, in program order: a rotation's v and a line's omega stay 0 and draw
    nothing); ``food`` adds the busbice food pause. The start of both physics' act step
    (worminator.body.world.act_kernel and the MuJoCo world's), so both get the same
    commands from the same draws."""
    if kind == KIND_BUSBICE:
        b, ka, va, wa, da, kb, vb, wb, db = busbice_segments(left, right, p)
        if fv > 0.0 and va != 0.0:
            va *= 1.0 + fv * normal(streams, i)
        if fw > 0.0 and wa != 0.0:
            wa *= 1.0 + fw * normal(streams, i)
        if fv > 0.0 and vb != 0.0:
            vb *= 1.0 + fv * normal(streams, i)
        if fw > 0.0 and wb != 0.0:
            wb *= 1.0 + fw * normal(streams, i)
        write_program(i, prog, b, ka, va, wa, da, kb, vb, wb, db, food, p)
    else:
        vd, wd = differential_command(left, right, p)
        if fv > 0.0 and vd != 0.0:
            vd *= 1.0 + fv * normal(streams, i)
        if fw > 0.0 and wd != 0.0:
            wd *= 1.0 + fw * normal(streams, i)
        set_command(i, prog, vd, wd)


@njit(cache=True, inline="always")
def mean_command(i, prog, dt):
    """Advance robot i's program by dt: the (v, w) time-mean command over it."""
    t_left = dt
    sv = 0.0
    sw = 0.0
    while t_left > 0.0:
        v, w, d = next_piece(i, prog, t_left)
        sv += v * d
        sw += w * d
        t_left -= d
    return sv / dt, sw / dt


@njit(cache=True)
def mean_kernel(dt, prog, v_out, w_out):
    """Advance every program by dt; v_out, w_out = the tick's time-mean command."""
    for i in range(v_out.shape[0]):
        v_out[i], w_out[i] = mean_command(i, prog, dt)


__all__ = [
    "PROG_COLUMNS",
    "BACKWARD",
    "FORWARD",
    "MAX_SEGMENTS",
    "PAUSE",
    "ROTATE_LEFT",
    "ROTATE_RIGHT",
    "SEGMENT_KINDS",
    "STOP",
    "BusbiceMotorMap",
    "DifferentialMotorMap",
    "KIND_LAW",
    "LawMotorMap",
    "MOTOR_MAP_TYPES",
    "MotorExecutor",
    "MotorLaw",
    "MotorMap",
    "get_motor_law",
    "get_motor_map",
    "load_motor_map",
    "motor_map_from_dict",
    "motor_map_from_toml",
    "motor_law_names",
    "motor_map_names",
    "register_motor_law",
    "register_motor_map",
]
