"""Differential-drive robot profiles as data (``body/data/robot_<name>.toml``).

A profile is what the kinematics, collision and motor maps need to know about a robot:
its footprint (a disc of ``radius_m``), wheel geometry, velocity and acceleration limits,
where its laser scanner sits, and how noisy its actuation is. Every number in the bundled
files cites its source in the file's comments and in ``docs/body.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from worminator.body.config import (
    Table,
    TomlData,
    bundled_names,
    check_float,
    load_config,
    parse_toml,
)
from worminator.errors import ConfigError

#: short names accepted by :func:`load_robot`.
ROBOT_ALIASES = {
    "burger": "turtlebot3_burger",
    "turtlebot3": "turtlebot3_burger",
    "waffle": "turtlebot3_waffle",
    "turtlebot2": "kobuki",
    "gopigo": "gopigo3",
}


@dataclass(frozen=True)
class RobotProfile(TomlData):
    """A differential-drive robot.

    Attributes:
        name, description: labels; sources: where the numbers come from.
        radius_m: footprint radius (the robot is a disc for collision).
        wheel_separation_m: distance between the wheel contact points.
        wheel_radius_m: drive wheel radius.
        max_linear_mps: |v| limit; max_angular_radps: |omega| limit (each clipped alone).
        max_linear_accel_mps2, max_angular_accel_radps2: |dv/dt|, |domega/dt| limits
            (``inf``: velocity changes instantly).
        scanner_mount_m: (x, y) of the laser scanner in the robot frame (x forward).
        linear_noise_fraction, angular_noise_fraction: actuation noise: every new motor
            command is executed as v (1 + f_v z1), omega (1 + f_w z2), z ~ N(0, 1).
    """

    name: str
    radius_m: float
    wheel_separation_m: float
    wheel_radius_m: float
    max_linear_mps: float
    max_angular_radps: float
    max_linear_accel_mps2: float = math.inf
    max_angular_accel_radps2: float = math.inf
    scanner_mount_m: tuple[float, float] = (0.0, 0.0)
    linear_noise_fraction: float = 0.0
    angular_noise_fraction: float = 0.0
    description: str = ""
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        w = f"robot {self.name!r}"
        for key in ("radius_m", "wheel_separation_m", "wheel_radius_m", "max_linear_mps", "max_angular_radps"):
            object.__setattr__(self, key, check_float(getattr(self, key), f"{w} {key}", positive=True))
        for key in ("max_linear_accel_mps2", "max_angular_accel_radps2"):
            object.__setattr__(self, key, check_float(getattr(self, key), f"{w} {key}", positive=True, allow_inf=True))
        for key in ("linear_noise_fraction", "angular_noise_fraction"):
            f = check_float(getattr(self, key), f"{w} {key}", minimum=0.0)
            if f >= 0.5:
                raise ConfigError(f"{w} {key} must be < 0.5 (a fraction of the command), got {f}")
            object.__setattr__(self, key, f)
        try:
            mx, my = self.scanner_mount_m
        except (TypeError, ValueError):
            raise ConfigError(f"{w} scanner_mount_m must be [x, y], got {self.scanner_mount_m!r}") from None
        object.__setattr__(self, "scanner_mount_m", (check_float(mx, f"{w} scanner_mount_m"),
                                                     check_float(my, f"{w} scanner_mount_m")))
        object.__setattr__(self, "sources", tuple(self.sources))

    @property
    def wheel_max_mps(self) -> float:
        """Top wheel surface speed, taken as the top linear speed (both wheels at full)."""
        return self.max_linear_mps

    def with_noise(self, linear_fraction: float = 0.0, angular_fraction: float = 0.0) -> RobotProfile:
        """A copy with other actuation noise (0, 0: a noise-free actuator)."""
        return replace(self, linear_noise_fraction=linear_fraction, angular_noise_fraction=angular_fraction)

    # -- data -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "sources": list(self.sources),
            "geometry": {
                "radius_m": self.radius_m,
                "wheel_separation_m": self.wheel_separation_m,
                "wheel_radius_m": self.wheel_radius_m,
                "scanner_mount_m": list(self.scanner_mount_m),
            },
            "limits": {
                "max_linear_mps": self.max_linear_mps,
                "max_angular_radps": self.max_angular_radps,
                "max_linear_accel_mps2": self.max_linear_accel_mps2,
                "max_angular_accel_radps2": self.max_angular_accel_radps2,
            },
            "noise": {
                "linear_fraction": self.linear_noise_fraction,
                "angular_fraction": self.angular_noise_fraction,
            },
        }



    @classmethod
    def from_dict(cls, data: dict, where: str = "robot") -> RobotProfile:
        t = Table(data, where)
        name = t.text("name")
        description = t.text("description", "")
        sources = t.texts("sources", ())
        g = t.table("geometry")
        lim = t.table("limits")
        n = t.table("noise", {})
        kwargs = dict(
            radius_m=g.number("radius_m", positive=True),
            wheel_separation_m=g.number("wheel_separation_m", positive=True),
            wheel_radius_m=g.number("wheel_radius_m", positive=True),
            scanner_mount_m=g.numbers("scanner_mount_m", (0.0, 0.0), length=2),
            max_linear_mps=lim.number("max_linear_mps", positive=True),
            max_angular_radps=lim.number("max_angular_radps", positive=True),
            max_linear_accel_mps2=lim.number("max_linear_accel_mps2", math.inf, positive=True, allow_inf=True),
            max_angular_accel_radps2=lim.number("max_angular_accel_radps2", math.inf, positive=True, allow_inf=True),
            linear_noise_fraction=n.number("linear_fraction", 0.0, minimum=0.0),
            angular_noise_fraction=n.number("angular_fraction", 0.0, minimum=0.0),
        )
        for tab in (g, lim, n, t):
            tab.done()
        try:
            return cls(name=name, description=description, sources=sources, **kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @classmethod
    def from_toml(cls, text: str, where: str = "<robot toml>") -> RobotProfile:
        return cls.from_dict(parse_toml(text, where), where)


def load_robot(name_or_path: str | Path = "turtlebot3_burger") -> RobotProfile:
    """A robot profile by bundled name (see :func:`robot_names`; aliases ``burger``,
    ``waffle``, ``turtlebot2``, ``gopigo``) or from a TOML file."""
    data, where = load_config("robot", name_or_path, ROBOT_ALIASES)
    return RobotProfile.from_dict(data, where)


def robot_names() -> tuple[str, ...]:
    """Names of the bundled robot profiles."""
    return bundled_names("robot")


__all__ = ["ROBOT_ALIASES", "RobotProfile", "load_robot", "robot_names"]
