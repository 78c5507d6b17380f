"""Wheel odometry is the body driven without walls, bit for bit, also after contacts.

The act kernel drives the odometry through the body's own sub-steps while the two share
their velocity (:func:`worminator.body.kinematics.drive_pair`) and
drives it on its own once a wall has separated them; either way it must be exactly what
the same robot, with the same commands and noise draws, does in an arena without walls.
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.body.arena import Arena
from worminator.body.world import World

N_ROBOTS = 24
RING_M = 9.5


def _start_poses(rng):
    """Robots spread over the ring, many close to its wall and heading out of it."""
    r = rng.uniform(RING_M - 1.0, RING_M - 0.3, N_ROBOTS)
    a = rng.uniform(-np.pi, np.pi, N_ROBOTS)
    heading = a + rng.uniform(-1.2, 1.2, N_ROBOTS)
    return r * np.cos(a), r * np.sin(a), heading


@pytest.mark.parametrize("contact", ["stop", "slide"])
@pytest.mark.parametrize("motor_map", ["busbice", "differential"])
def test_odometry_equals_the_wall_free_body(contact, motor_map):
    rng = np.random.default_rng(7)
    x, y, h = _start_poses(rng)
    walled = World(N_ROBOTS, motor_map=motor_map, contact=contact, seed=11, x_m=x, y_m=y, heading_rad=h)
    free = World(N_ROBOTS, arena=Arena(()), motor_map=motor_map, contact=contact, seed=11, x_m=x, y_m=y,
                 heading_rad=h)
    touched = np.zeros(N_ROBOTS, bool)
    for _ in range(150):
        ticked = ~walled.busy
        assert np.array_equal(ticked, ~free.busy)
        # muscle sums mostly forward (to reach the wall), some turning and backing
        left = rng.integers(-20, 120, N_ROBOTS).astype(float)
        right = left + rng.integers(-40, 40, N_ROBOTS)
        walled.act(left, right, ticked)
        free.act(left, right, ticked)
        touched |= walled.contact
        np.testing.assert_array_equal(walled.x_odom_m, free.x_m)
        np.testing.assert_array_equal(walled.y_odom_m, free.y_m)
        np.testing.assert_array_equal(walled.heading_odom_rad, free.heading_rad)
        np.testing.assert_array_equal(walled.v_odom_mps, free.v_mps)
        np.testing.assert_array_equal(walled.omega_odom_radps, free.omega_radps)
    # the walls were met, and the odometry then left the true pose
    assert touched.sum() >= N_ROBOTS // 3
    assert np.abs(walled.x_m - walled.x_odom_m).max() > 0.1
