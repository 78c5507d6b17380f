"""The embodied world: arenas, robots, laser scanner, kinematics, sensor and motor maps.

Everything here is data loaded from TOML (bundled files in ``body/data``, or a user's own)
plus batched numba kernels over ``n_robots``:

* :class:`Arena` -- walls and obstacles (circles, boxes, polygons, segments); exact ray
  casting ``cast_rays`` and clearance queries. ``Arena.paper()``: the 9.5 m barrier ring.
* :class:`RobotProfile` -- differential-drive specs (``load_robot``: TurtleBot3 Burger
  (default) and Waffle, Kobuki, GoPiGo3).
* :func:`integrate` / :func:`unicycle_step` -- exact unicycle arcs under velocity and
  acceleration limits, stopped exactly at walls.
* :class:`ScannerSpec` -- planar laser (default LDS-01), REP 117 ranges, seeded noise.
* :class:`SensorMap` -- scan sectors and thresholds to the neurons to fire (paper default).
* :class:`BusbiceMotorMap` / :class:`DifferentialMotorMap` and :class:`MotorExecutor` --
  muscle sums to motor programs or continuous commands.
* :class:`World` -- all of it for a batch of robots, one fused kernel per ``sense`` / ``act``.

See ``docs/body.md`` for the conventions, the sources of every number and the derivations.
"""

from worminator.body import motor_steer  # noqa: F401  (registers motor map kind 'steer', issue 13)
from worminator.body.arena import Arena, Box, Circle, Polygon, Segment, arena_names, load_arena
from worminator.body.kinematics import CONTACT_GAP_M, integrate, unicycle_step
from worminator.body.motor_map import (
    SEGMENT_KINDS,
    BusbiceMotorMap,
    DifferentialMotorMap,
    MotorExecutor,
    load_motor_map,
    motor_map_names,
)
from worminator.body.robots import RobotProfile, load_robot, robot_names
from worminator.body.scanner import ScannerSpec, load_scanner, scanner_names
from worminator.body.sensor_map import SensorMap, SensorRule, load_sensor_map, sensor_map_names
from worminator.body.streams import make_streams
from worminator.body.world import World, act_kernel

#: the body modules whose njit functions compile into one another.
KERNEL_MODULES = ("arena", "kinematics", "motor_map", "records", "scanner", "sensor_map", "streams", "world")


def _refresh_kernel_cache() -> None:
    from worminator import kernel_cache

    here = kernel_cache.PACKAGE / "body"
    kernel_cache.refresh([act_kernel], [here / f"{m}.py" for m in KERNEL_MODULES], KERNEL_MODULES, "body")


_refresh_kernel_cache()

__all__ = [
    "CONTACT_GAP_M",
    "SEGMENT_KINDS",
    "Arena",
    "Box",
    "BusbiceMotorMap",
    "Circle",
    "DifferentialMotorMap",
    "MotorExecutor",
    "Polygon",
    "RobotProfile",
    "ScannerSpec",
    "Segment",
    "SensorMap",
    "SensorRule",
    "World",
    "arena_names",
    "integrate",
    "load_arena",
    "load_motor_map",
    "load_robot",
    "load_scanner",
    "load_sensor_map",
    "make_streams",
    "motor_map_names",
    "robot_names",
    "scanner_names",
    "sensor_map_names",
    "unicycle_step",
]
