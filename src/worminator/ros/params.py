"""The ROS parameters of the brain and simulator nodes, shared by ROS 2 and ROS 1.

ROS 2 declares each as a node parameter (``--ros-args -p scan_topic:=/base_scan``); ROS 1
reads each as a private parameter (``_scan_topic:=/base_scan`` or ``~scan_topic`` on the
parameter server). ``worminator ros2|ros1 brain|sim -p NAME:=VALUE`` works for both.
Values are checked here, so both front ends give the same one-line errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from worminator.connectome.readouts import READOUTS
from worminator.errors import ConfigError


@dataclass(frozen=True)
class Param:
    """One node parameter: name, default (its type is the parameter's type), help text."""

    name: str
    default: Any
    description: str
    choices: tuple[str, ...] | None = None
    minimum: float | None = None
    positive: bool = False
    maximum: float | None = None

    @property
    def type(self) -> type:
        return type(self.default)

    def coerce(self, value: Any) -> Any:
        """``value`` converted to this parameter's type, or ConfigError (one line)."""
        where = f"parameter {self.name!r}"
        t = self.type
        if t is bool:
            if isinstance(value, bool):
                out = value
            elif isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
                out = value.strip().lower() in ("true", "1", "yes")
            elif isinstance(value, int) and value in (0, 1):
                out = bool(value)
            else:
                raise ConfigError(f"{where} must be true or false, got {value!r}")
        elif t is float or t is int:
            if isinstance(value, bool):
                raise ConfigError(f"{where} must be a number, got {value!r}")
            try:
                out = float(value) if t is float else _to_int(value)
            except (TypeError, ValueError):
                kind = "a number" if t is float else "an integer"
                raise ConfigError(f"{where} must be {kind}, got {value!r}") from None
            if t is float and not math.isfinite(out):
                raise ConfigError(f"{where} must be finite, got {value!r}")
            if self.positive and not out > 0:
                raise ConfigError(f"{where} must be > 0, got {value!r}")
            if self.minimum is not None and out < self.minimum:
                raise ConfigError(f"{where} must be >= {self.minimum:g}, got {value!r}")
            if self.maximum is not None and out > self.maximum:
                raise ConfigError(f"{where} must be <= {self.maximum:g}, got {value!r}")
        else:
            if isinstance(value, int | float) and not isinstance(value, bool):
                value = str(value)  # e.g. ``-p ablate:=1`` parsed as a number by YAML
            if not isinstance(value, str):
                raise ConfigError(f"{where} must be a string, got {value!r}")
            out = value
            if self.choices is not None and out not in self.choices:
                raise ConfigError(f"{where} must be one of {', '.join(self.choices)}; got {value!r}")
        return out


def _to_int(value: Any) -> int:
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError(value)
        return int(value)
    return int(value)


_COMMON = (
    Param("cmd_vel_topic", "/cmd_vel", "velocity commands (geometry_msgs/Twist or TwistStamped)"),
    Param("cmd_vel_stamped", False,
          "use geometry_msgs/TwistStamped on cmd_vel_topic (TurtleBot3 on Jazzy and later)"),
    Param("scan_topic", "/scan", "laser scans (sensor_msgs/LaserScan)"),
    Param("odom_topic", "/odom", "odometry (nav_msgs/Odometry)"),
    Param("robot", "turtlebot3_burger",
          "robot profile: bundled name (turtlebot3_burger, turtlebot3_waffle, kobuki, gopigo3) or TOML file"),
)

BRAIN_PARAMS: tuple[Param, ...] = (
    *_COMMON,
    Param("activity_topic", "/worminator/activity",
          "network activity per tick (std_msgs/Float32MultiArray, rows state, fired, stimulated)"),
    Param("cells_topic", "/worminator/cells",
          "cell names and the activity layout once, latched (std_msgs/String, JSON)"),
    Param("status_topic", "/worminator/status",
          "per tick: outcome, motor sums, command, latency (std_msgs/String, JSON); empty: off"),
    Param("publish_activity", True, "publish activity_topic"),
    Param("cmd_vel_frame_id", "base_link", "header.frame_id of TwistStamped commands"),
    Param("connectome", "celegans", "dataset name (see `worminator datasets`) or connectome file"),
    Param("model", "busbice", "neuron model of every cell (see worminator.models)"),
    Param("order", "file", "update order of a model with an order option (NeuronModel.options: busbice's; "
          "file: the original's sweep, synchronous: the order-independent variant); others ignore it",
          choices=("file", "synchronous")),
    Param("readout", "auto", "motor readout (the cells whose left/right sums drive the wheels; `worminator run "
          "--readout`): auto picks by what the connectome has (Busbice's muscles, else every body-wall muscle, "
          "else the head motor neurons)", choices=READOUTS),
    Param("ablate", "", "cells to remove before running (a selection, e.g. 'GABA' or 'AVA*'); empty: none"),
    Param("scan_period_s", 0.2, "the laser's scan period (s; LDS-01: 5 Hz): the brain time one scan holds, "
          "round(scan_period_s / dt_s) engine steps of a continuous-time model (lif), one tick of a tick model "
          "(busbice)",
          positive=True),
    Param("sensor_map", "paper", "sensor map: bundled name or TOML file (which neurons a scan fires)"),
    Param("motor_map", "busbice", "motor map: busbice, differential, or TOML file (muscles -> velocity)"),
    Param("laser_yaw_deg", 0.0,
          "yaw of the laser frame's x axis from the robot's forward axis (deg, counter-clockwise)"),
    Param("laser_upside_down", False, "laser mounted upside down (its angles are mirrored)"),
    Param("scan_frame", "", "expected header.frame_id of scans; others are warned about (empty: any)"),
    Param("watchdog_timeout_s", 0.5, "no scan for this long: publish zero velocity", positive=True),
    Param("watchdog_repeat_s", 0.5, "while stopped by the watchdog, re-publish zero this often (0: once)",
          minimum=0.0),
    Param("cmd_rate_hz", 10.0, "re-publish the current command at this rate (0: only on change)", minimum=0.0),
    Param("seed", 0, "seed of the brain's random state", minimum=0),
    Param("realtime_priority", 0, "ROS 2, Linux: run the scan callback's thread under SCHED_FIFO at this priority "
          "(1-99; needs CAP_SYS_NICE or an rtprio limit); 0: the normal scheduler", minimum=0, maximum=99),
)

SIM_PARAMS: tuple[Param, ...] = (
    *_COMMON,
    Param("arena", "paper", "arena: bundled name (paper, obstacles) or TOML file"),
    Param("scanner", "lds01", "laser scanner: bundled name or TOML file"),
    Param("sensor_map", "paper", "sensor map: its bound sensors (chemical, touch, thermal) are published on their "
                                 "declared topics each scan period (the laser rules need only the scan)"),
    Param("start_x_m", math.nan, "start x (m); NaN: the arena's start"),
    Param("start_y_m", math.nan, "start y (m); NaN: the arena's start"),
    Param("start_heading_deg", math.nan, "start heading (deg); NaN: the arena's start"),
    Param("physics_rate_hz", 50.0, "physics steps per second", positive=True),
    Param("odom_rate_hz", 20.0, "odometry messages per second", positive=True),
    Param("scan_noise", True, "add the scanner's range noise"),
    Param("cmd_timeout_s", 0.0, "stop when no command came for this long (0: hold the last command)",
          minimum=0.0),
    Param("odom_frame", "odom", "odometry frame"),
    Param("base_frame", "base_footprint", "robot frame (odometry child frame)"),
    Param("scan_frame_id", "base_scan", "header.frame_id of published scans"),
    Param("publish_tf", True, "publish odom -> base_frame on /tf when tf2_msgs is available"),
    Param("seed", 0, "seed of the scan noise", minimum=0),
)


def _allow_nan(p: Param) -> bool:
    return isinstance(p.default, float) and math.isnan(p.default)


def resolve(params: tuple[Param, ...], given: dict[str, Any]) -> dict[str, Any]:
    """All parameter values: ``given`` (checked) over the defaults; unknown names are errors."""
    by_name = {p.name: p for p in params}
    unknown = sorted(set(given) - set(by_name))
    if unknown:
        raise ConfigError(f"unknown parameter {unknown[0]!r} (known: {', '.join(sorted(by_name))})")
    out = {}
    for p in params:
        if p.name not in given:
            out[p.name] = p.default
            continue
        v = given[p.name]
        if _allow_nan(p) and (v is None or (isinstance(v, float) and math.isnan(v))
                              or (isinstance(v, str) and v.strip().lower() == "nan")):
            out[p.name] = math.nan
            continue
        out[p.name] = p.coerce(v)
    return out


def parse_assignments(items: list[str] | None) -> dict[str, str]:
    """``["name:=value", ...]`` (``-p`` options) into a dict; ``=`` also accepted."""
    out: dict[str, str] = {}
    for item in items or ():
        sep = ":=" if ":=" in item else "="
        name, found, value = item.partition(sep)
        name = name.strip().lstrip("_~")
        if not found or not name:
            raise ConfigError(f"parameter assignment must be NAME:=VALUE, got {item!r}")
        out[name] = value
    return out


def describe(params: tuple[Param, ...]) -> str:
    """A table of the parameters (``--list-params``)."""
    width = max(len(p.name) for p in params)
    lines = []
    for p in params:
        d = "nan" if _allow_nan(p) else repr(p.default) if isinstance(p.default, str) else str(p.default).lower() \
            if isinstance(p.default, bool) else str(p.default)
        choices = f" (one of: {', '.join(p.choices)})" if p.choices else ""
        lines.append(f"  {p.name:<{width}}  {p.type.__name__:<5} default {d}{choices}\n"
                     f"  {'':<{width}}  {p.description}")
    return "\n".join(lines)


__all__ = ["BRAIN_PARAMS", "SIM_PARAMS", "Param", "describe", "parse_assignments", "resolve"]
