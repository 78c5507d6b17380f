"""The ``steer`` motor law: a constant forward speed, the left/right muscle difference as the turn.

What the hand-written klinotaxis controller (:mod:`worminator.learning.klinotaxis`) commands,
made a motor map a connectome can drive: a crawling worm does not stop and start, it keeps
moving forward and steers by the dorsal/ventral (here left/right) imbalance of its head
muscles. With the ``differential`` map the forward speed is the muscle sums' mean, which in
the connectome swings between backward and full speed within a few ticks, so the nose's
concentration change flips sign with the direction of travel, not with the heading
(docs/learning.md, "Why it stays short"). This law takes the forward speed out of the
network's hands:

    v_mps      = speed_mps
    omega_radps = clip(offset_radps + turn_radps_per_unit * (left - right),
                       -max_turn_radps, +max_turn_radps)

``left - right`` with the crossed convention of ``differential`` (the side whose muscles pull
harder is the side the robot turns to: a larger left sum turns left, omega > 0).
``offset_radps``: a constant curvature (a worm's runs are curved; a robot that only turns on
a signal would drive straight into a wall when it senses nothing). The robot's own limits
clip the result in the physics.

Registered on import as motor map kind ``steer`` (:func:`worminator.body.motor_map.register_motor_law`);
a motor map TOML ``kind = "steer"`` with any of the options sets them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from worminator.body.motor_map import MotorLaw, register_motor_law

#: the law's options and defaults (a motor map TOML's keys)
OPTIONS = {"speed_mps": 0.1, "turn_radps_per_unit": 0.05, "offset_radps": 0.2, "max_turn_radps": 1.5}
UNITS = {"speed_mps": "m/s", "turn_radps_per_unit": "rad/s per muscle-sum unit", "offset_radps": "rad/s",
         "max_turn_radps": "rad/s"}


@njit(cache=True)
def steer_command(left, right, p):
    """(v_mps, omega_radps) for one robot's muscle sums; p = (speed_mps, turn_radps_per_unit,
    offset_radps, max_turn_radps)."""
    w = p[2] + p[1] * (left - right)
    if w > p[3]:
        w = p[3]
    elif w < -p[3]:
        w = -p[3]
    return p[0], w


def _bind(options, robot) -> np.ndarray:
    """(4,) params; the speed is kept within the robot's top speed (a command past it would
    be clipped by the physics anyway, so say so here rather than silently)."""
    from worminator.errors import ConfigError

    speed = options["speed_mps"]
    if not 0.0 <= speed <= robot.max_linear_mps:
        raise ConfigError(f"motor law 'steer': speed_mps {speed:g} is outside 0..{robot.max_linear_mps:g} m/s, "
                          f"the top speed of robot {robot.name!r}")
    if options["max_turn_radps"] < 0 or options["turn_radps_per_unit"] < 0:
        raise ConfigError("motor law 'steer': turn_radps_per_unit and max_turn_radps must be >= 0")
    return np.array([speed, options["turn_radps_per_unit"], options["offset_radps"], options["max_turn_radps"]],
                    np.float64)


STEER = register_motor_law(MotorLaw(
    name="steer",
    description="constant forward speed; turn rate = offset + gain x (left - right muscle sum), clipped",
    command=steer_command,
    bind=_bind,
    options=OPTIONS,
    option_units=UNITS,
), replace=True)

__all__ = ["OPTIONS", "STEER", "steer_command"]
