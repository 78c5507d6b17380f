"""The compiled measures (learning.episode_measures.measure_world, what the compiled rollout
computes) against the numpy reference (learning.evaluate._measures): equal, bit for bit, on
random records with contacts, touches and backward programs, with one, two or no food
sources, and on the records of real episodes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from worminator.body.world import World
from worminator.connectome import load
from worminator.learning import evaluate as ev
from worminator.learning.params import ParameterSpace
from worminator.learning.tasks import load_task


@pytest.fixture(scope="module")
def task():
    return load_task("chemotaxis")


def _arena(task, n_food: int):
    arena = ev.world_arena(task)
    food = [f for f in arena.fields if f.kind == "food"]
    others = [f for f in arena.fields if f.kind != "food"]
    extra = [dataclasses.replace(food[0], center_m=(-1.0 - k, 1.5)) for k in range(max(n_food - 1, 0))]
    return dataclasses.replace(arena, fields=tuple(others + food[:n_food] + extra))


def _records(rng, T: int, b: int):
    """A random walk inside the arena, with runs of contact, touch and backward ticks."""
    steps = rng.normal(0.0, 0.08, (T, b, 2)) * (rng.random((T, b, 1)) < 0.8)  # some ticks stand still
    start = rng.uniform(-3.0, 3.0, (1, b, 2))
    pos = np.clip(np.concatenate([start, start + np.cumsum(steps, axis=0)]), -4.0, 4.0)
    xs, ys = np.ascontiguousarray(pos[..., 0]), np.ascontiguousarray(pos[..., 1])

    def runs(p_on: float) -> np.ndarray:
        on = rng.random((T, b)) < p_on
        return np.ascontiguousarray(on | np.vstack([np.zeros((1, b), bool), on[:-1]]))  # runs of 2+

    contact, touch, backward = runs(0.03), runs(0.04), runs(0.05)
    contact[:, 0] = False  # a robot that never touches a wall
    touch[:, 1] = False  # and one never touched
    return xs, ys, contact, touch, backward


def _compiled(task, world, records, dt_s):
    return ev._compiled_measures(task, world, records, dt_s)


def _assert_equal(a: dict, b: dict) -> None:
    assert list(a) == list(b) == list(ev.MEASURES)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        assert a[k].dtype == b[k].dtype == np.float64, k


@pytest.mark.parametrize("n_food", [1, 2, 0])
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_measures_equal_numpy_on_random_records(task, n_food, seed):
    rng = np.random.default_rng(seed)
    T, b, dt_s = 300, 17, 0.2
    records = _records(rng, T, b)
    world = World(b, arena=_arena(task, n_food))
    # a robot that reaches the source and one that ends at the control point
    if n_food:
        food = ev._food_m(world.arena)
        records[0][-40:, 2], records[1][-40:, 2] = food[0]
        cx, cy = ev.control_point(task, world.arena, food[0])
        records[0][-5:, 3], records[1][-5:, 3] = cx, cy
    fast = _compiled(task, world, records, dt_s)
    slow = ev._measures(task, [world], [(0, b)], *records, dt_s)
    _assert_equal(fast, slow)
    if n_food:
        assert fast["chemotaxis_index"][2] == 1.0 and fast["chemotaxis_index"][3] == -1.0
        assert np.isfinite(fast["time_to_source_s"]).all()
    else:
        assert np.isnan(fast["final_distance_m"]).all() and np.isnan(fast["chemotaxis_index"]).all()
    assert fast["contacts"][0] == 0 and fast["contacts"][1:].max() > 0
    assert fast["reversal_fraction"][1] == 0.0 and 0 < fast["reversal_fraction"].max() <= 1.0


def test_compiled_rollout_measures_are_the_numpy_measures_of_its_records(task, monkeypatch):
    # real episodes: the compiled rollout's records measured both ways
    worm = load()
    space = ParameterSpace.from_spec(task.space, worm)
    X = np.vstack([space.x0(), np.random.default_rng(5).uniform(0.5, 2.5, (2, space.dim))])
    weights = space.weights(worm, X)
    seen = []
    compiled = ev._compiled_measures

    def both(task, world, records, dt_s):
        fast = compiled(task, world, records, dt_s)
        seen.append((fast, ev._measures(task, [world], [(0, world.n_robots)], *records, dt_s)))
        return fast

    monkeypatch.setattr(ev, "_compiled_measures", both)
    ev.rollout(task.replace(episode_s=30.0), worm, weights, task.train_starts[:3], threads=1, compiled=True)
    assert seen
    for fast, slow in seen:
        _assert_equal(fast, slow)
        assert np.any(slow["distance_m"] > 0)
