"""The turn-when-falling reference controller (learning/klinotaxis.py): the strategy the
``steer`` motor law lets a network express reaches and stays at the food."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.body.world import World
from worminator.errors import ConfigError
from worminator.learning.klinotaxis import TurnWhenFalling, drive

FOOD_M = np.array([2.0, 0.0])  # the food-patch world's source


def _final_distance_m(controller: TurnWhenFalling, n: int = 12) -> np.ndarray:
    """n robots 4 m from the food across the far side of the plate, random headings, 150 s
    (the chemotaxis tasks' episode), actuation noise on."""
    world = World(n, arena="food-patch", sensor_map="chemotaxis", motor_map="differential", seed=0)
    theta = np.radians(np.linspace(100.0, 260.0, n))
    heading = np.random.default_rng(1).uniform(-np.pi, np.pi, n)
    world.reset(FOOD_M[0] + 4.0 * np.cos(theta), FOOD_M[1] + 4.0 * np.sin(theta), heading)
    run = drive(world, 150.0, controller)
    return np.hypot(run.x_m[-1] - FOOD_M[0], run.y_m[-1] - FOOD_M[1])


def test_turning_while_the_food_falls_reaches_and_circles_the_source():
    final = _final_distance_m(TurnWhenFalling())
    # every robot ends inside the chemotaxis index's 1 m attractant region (it circles the
    # source at radius speed / turn rate, 0.08 m)
    assert (final < 1.0).all(), np.round(final, 2)


def test_without_the_falling_turn_it_only_circles_where_it_started():
    final = _final_distance_m(TurnWhenFalling(turn_radps=0.0))
    assert (final > 2.0).all(), np.round(final, 2)


def test_bad_settings_are_named():
    with pytest.raises(ConfigError, match="turn-when-falling: speed_mps"):
        TurnWhenFalling(speed_mps=-0.1)
    with pytest.raises(ConfigError, match="turn_radps must be a finite number"):
        TurnWhenFalling(turn_radps=float("nan"))
