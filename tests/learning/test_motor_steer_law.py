"""The ``steer`` motor law (body/motor_steer.py): constant forward speed, turn from the
left/right muscle difference, clipped; registered for task specs and TOML motor maps."""

from __future__ import annotations

import pytest

import worminator.learning.tasks  # noqa: F401  (importing the tasks registers 'steer')
from worminator.body import World, load_robot
from worminator.body.motor_map import LawMotorMap, get_motor_map, motor_map_from_toml
from worminator.errors import ConfigError

QUIET = load_robot("turtlebot3_burger").with_noise(0.0, 0.0)


def test_steer_is_a_motor_map_kind_with_its_defaults():
    m = get_motor_map("steer")
    assert isinstance(m, LawMotorMap)
    assert m.options == {"speed_mps": 0.1, "turn_radps_per_unit": 0.05, "offset_radps": 0.2, "max_turn_radps": 1.5}
    t = motor_map_from_toml('kind = "steer"\nname = "slow"\nspeed_mps = 0.05\n')
    assert t.options["speed_mps"] == 0.05 and t.options["offset_radps"] == 0.2


@pytest.mark.parametrize(("left", "right", "omega"), [
    (50.0, 50.0, 0.2),            # no difference: the constant curvature
    (60.0, 50.0, 0.2 + 0.5),      # left pulls harder: turn left (omega > 0)
    (0.0, 10.0, 0.2 - 0.5),
    (200.0, 0.0, 1.5),            # clipped at max_turn_radps
    (-100.0, 100.0, -1.5),
])
def test_the_world_runs_at_constant_speed_and_turns_by_the_difference(left, right, omega):
    world = World(1, robot=QUIET, motor_map="steer")
    for _ in range(20):  # past the robot's acceleration limits
        world.act([left], [right], None, dt_s=0.2)
    assert world.v_mps[0] == pytest.approx(0.1, abs=1e-12)
    assert world.omega_radps[0] == pytest.approx(omega, abs=1e-12)
    assert not world.busy.any()


def test_a_speed_past_the_robot_is_named():
    m = motor_map_from_toml('kind = "steer"\nname = "fast"\nspeed_mps = 0.5\n', "fast.toml")
    with pytest.raises(ConfigError, match="speed_mps 0.5 is outside 0..0.22 m/s.*turtlebot3_burger"):
        World(1, robot=QUIET, motor_map=m)
    with pytest.raises(ConfigError, match="'spin'"):
        motor_map_from_toml('kind = "steer"\nspin = 1.0\n', "m.toml")
