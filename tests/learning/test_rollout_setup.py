"""The rollout's set-up: each World is given its robots' start streams (World(streams=...)),
so none spawns its seed's streams only to have them overwritten."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.body.streams import make_streams
from worminator.body.world import World
from worminator.errors import ConfigError


def test_world_starts_from_the_streams_it_is_given():
    rows = np.stack([make_streams(s, 1)[0] for s in (3, 9, 3)])
    given = World(3, streams=rows)
    np.testing.assert_array_equal(given.streams, rows)
    assert given.streams is not rows  # its own copy: the robots' draws do not write the caller's
    # the same as overwriting the seed's streams afterwards (what rollout did), draw for draw
    later = World(3)
    later.streams[:] = rows
    for w in (given, later):
        w.act(np.full(3, 2.0), np.full(3, 1.0), dt_s=0.2)
    np.testing.assert_array_equal(given.x_m, later.x_m)
    np.testing.assert_array_equal(given.streams, later.streams)
    given.reset(streams=rows)
    np.testing.assert_array_equal(given.streams, rows)
    given.reset()  # without streams: the seed's again
    np.testing.assert_array_equal(given.streams, make_streams(0, 3))


@pytest.mark.parametrize("bad", [np.zeros((2, 4), np.uint64), np.zeros((3, 4), np.int64), np.zeros((3, 2), np.uint64)])
def test_wrong_streams_are_named(bad):
    with pytest.raises(ConfigError, match=r"streams must be \(3, 4\) uint64"):
        World(3, streams=bad)


def test_chunks_taken_by_threads_give_the_one_call_measures(monkeypatch):
    # the compiled rollout runs a World's robots in chunks of whole candidates that the
    # threads take in turn: chunks of one candidate on 3 threads, two food worlds, equal to
    # one call per world on one thread
    from worminator.connectome import load
    from worminator.learning import evaluate as ev
    from worminator.learning.params import ParameterSpace
    from worminator.learning.tasks import Start, load_task

    worm = load()
    task = load_task("chemotaxis").replace(episode_s=10.0)
    space = ParameterSpace.from_spec(task.space, worm)
    X = np.vstack([space.x0(), np.random.default_rng(8).uniform(0.5, 2.5, (4, space.dim))])
    weights = space.weights(worm, X)
    starts = (Start(-2.0, 0.0, 90.0, seed=0), Start(-1.5, 1.0, 200.0, seed=4),
              Start(0.0, -2.0, 70.0, seed=7, food_m=(0.0, 2.0)))
    whole = ev.rollout(task, worm, weights, starts, threads=1, compiled=True)
    monkeypatch.setattr(ev, "ROBOTS_PER_CALL", 1)
    chunked = ev.rollout(task, worm, weights, starts, threads=3, compiled=True)
    for k in whole:
        np.testing.assert_array_equal(chunked[k], whole[k], err_msg=k)
    assert np.any(whole["distance_m"] > 0)


def test_compiled_rollout_brains_run_in_int16_and_give_the_period_loop_s_measures(monkeypatch):
    # the compiled rollout's brains are readout_only: the chemotaxis preset's sums fit int16,
    # so they tick two candidates per 16-lane block; the period loop (every cell kept, int32)
    # is the reference
    from worminator.connectome import load
    from worminator.learning import brains
    from worminator.learning import evaluate as ev
    from worminator.learning.params import ParameterSpace
    from worminator.learning.tasks import load_task

    worm = load()
    task = load_task("chemotaxis").replace(episode_s=10.0)
    space = ParameterSpace.from_spec(task.space, worm)
    X = np.vstack([space.x0(), np.random.default_rng(3).uniform(0.5, 2.5, (2, space.dim))])
    weights = space.weights(worm, X)
    starts = task.train_starts[:5]
    built = []

    class Recorded(brains.PopulationBrain):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append((kwargs.get("readout_only", False), self.state.dtype, self.state.shape[2]))

    monkeypatch.setattr(ev, "PopulationBrain", Recorded)
    fast = ev.rollout(task, worm, weights, starts, threads=1, compiled=True)
    assert built and all(b == (True, np.int16, brains.WIDE_LANES) for b in built)
    built.clear()
    slow = ev.rollout(task, worm, weights, starts, threads=1, compiled=False)
    assert built and all(not ro and dtype == np.int32 for ro, dtype, _ in built)
    for k in fast:
        np.testing.assert_array_equal(fast[k], slow[k], err_msg=k)
    assert np.any(fast["distance_m"] > 0)


def test_next_generation_restarts_the_kept_worlds_with_the_same_measures(monkeypatch):
    # a compiled rollout keeps its Worlds and brain network for the next one of the same
    # task, connectome, starts and population size: restarted, they give what new ones give
    from worminator.connectome import load
    from worminator.learning import evaluate as ev
    from worminator.learning.params import ParameterSpace
    from worminator.learning.tasks import Start, load_task

    worm = load()
    task = load_task("chemotaxis").replace(episode_s=10.0)
    space = ParameterSpace.from_spec(task.space, worm)
    rng = np.random.default_rng(21)
    first, second = (space.weights(worm, rng.uniform(0.5, 2.5, (3, space.dim))) for _ in range(2))
    starts = (Start(-2.0, 0.0, 90.0, seed=0), Start(-1.5, 1.0, 200.0, seed=4),
              Start(0.0, -2.0, 70.0, seed=7, food_m=(0.0, 2.0)))
    monkeypatch.setattr(ev, "_SETUPS", [])
    built = []
    build = ev._build_setup
    monkeypatch.setattr(ev, "_build_setup", lambda *a: built.append(a) or build(*a))
    ev.rollout(task, worm, first, starts, compiled=True)
    kept = ev.rollout(task, worm, second, starts, compiled=True)
    assert len(built) == 1  # the second generation built nothing
    monkeypatch.setattr(ev, "_SETUPS", [])
    new = ev.rollout(task, worm, second, starts, compiled=True)
    assert len(built) == 2
    for k in new:
        np.testing.assert_array_equal(kept[k], new[k], err_msg=k)
    # another population size, other starts or another task object: a set-up of its own
    ev.rollout(task, worm, second[:2], starts, compiled=True)
    ev.rollout(task, worm, second, starts[:2], compiled=True)
    ev.rollout(task.replace(episode_s=10.0), worm, second, starts, compiled=True)
    assert len(built) == 5
