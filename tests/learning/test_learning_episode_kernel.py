"""The compiled episode (learning.episode_kernel.run_episode: every period of a world's robots
in one numba call) against the period-by-period loop it replaces: every measure of every
episode equal, with touches and backward programs, two food worlds, threads, and a brain
state that must widen from int32 to int64 during the episode."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.learning import evaluate as ev
from worminator.learning.brains import PopulationBrain
from worminator.learning.params import ParameterSpace
from worminator.learning.tasks import Start, load_task


@pytest.fixture(scope="module")
def worm():
    return load()


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _population(task, worm, n: int, seed: int):
    space = ParameterSpace.from_spec(task.space, worm)
    X = np.vstack([space.x0(), np.random.default_rng(seed).uniform(0.5, 2.5, (n - 1, space.dim))])
    return space.weights(worm, X)


@pytest.mark.parametrize("threads", [1, 2])
def test_compiled_episode_is_the_period_loop(worm, threads):
    # Busbice's motor programs (robots busy between ticks), the chemotaxis senses, two food worlds
    task = load_task("chemotaxis").replace(episode_s=20.0)
    weights = _population(task, worm, 3, 2)
    starts = (Start(-2.0, 0.0, 90.0, seed=0), Start(-1.5, 1.0, 200.0, seed=4),
              Start(0.0, -2.0, 70.0, seed=7, food_m=(0.0, 2.0)))
    slow = ev.rollout(task, worm, weights, starts, threads=1, compiled=False)
    fast = ev.rollout(task, worm, weights, starts, threads=threads, compiled=True)
    _assert_same(fast, slow)
    assert np.any(slow["distance_m"] > 0)  # the robots moved


def test_compiled_episode_records_touches_and_backward_programs(worm, monkeypatch):
    # the paper's ring from near the barrier: robots touch it and run backward programs; the
    # records the measures come from (poses, contacts, touches, backward programs) are equal
    task = load_task("barrier-reversal")
    weights = _population(task, worm, 2, 3)
    starts = task.train_starts[:4]
    seen = []
    measures, compiled_measures = ev._measures, ev._compiled_measures

    def keep(task, worlds, spans, xs, ys, contact, touch, backward, dt_s):
        seen.append([a.copy() for a in (xs, ys, contact, touch, backward)])
        return measures(task, worlds, spans, xs, ys, contact, touch, backward, dt_s)

    def keep_compiled(task, world, records, dt_s):
        seen.append([a.copy() for a in records])
        return compiled_measures(task, world, records, dt_s)

    monkeypatch.setattr(ev, "_measures", keep)
    monkeypatch.setattr(ev, "_compiled_measures", keep_compiled)
    _assert_same(ev.rollout(task, worm, weights, starts, threads=1, compiled=True),
                 ev.rollout(task, worm, weights, starts, threads=1, compiled=False))
    (fast, slow) = seen
    for name, a, b in zip(("xs", "ys", "contact", "touch", "backward"), fast, slow, strict=True):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert slow[3].any() and slow[4].any()  # touches and backward programs happened


def test_compiled_episode_widens_the_brain_state_on_the_way(worm):
    task = load_task("chemotaxis").replace(episode_s=8.0)
    base = np.rint(worm.weight * 4)[None, :] * np.ones((2, 1))
    cand = np.repeat([0, 1], 2)
    probe = PopulationBrain(worm, base, cand)
    # weights large enough that ~10 ticks could pass the int32 headroom: the 40-tick episode
    # runs a chunk in int32, then the rest in int64
    weights = base * max(1, int(probe._headroom // (probe._per_tick * 10)))
    brain = PopulationBrain(worm, weights, cand)
    assert brain.state.dtype == np.int32
    first = brain.reserve(40)
    assert 1 <= first < 40 and brain.state.dtype == np.int32
    assert brain.reserve(40 - first) >= 1 and brain.state.dtype == np.int64
    starts = task.train_starts[:2]
    slow = ev.rollout(task, worm, weights, starts, threads=1, compiled=False)
    fast = ev.rollout(task, worm, weights, starts, threads=1, compiled=True)
    _assert_same(fast, slow)


def test_inject_bindings_take_the_period_loop_by_default(worm):
    # the graded chemotaxis map injects into the brain: the compiled episode does not apply
    # inject / clamp bindings, so rollout keeps the loop that does
    task = load_task("chemotaxis-graded").replace(episode_s=6.0)
    weights = _population(task, worm, 2, 4)
    starts = task.train_starts[:2]
    _assert_same(ev.rollout(task, worm, weights, starts, threads=1),
                 ev.rollout(task, worm, weights, starts, threads=1, compiled=False))
