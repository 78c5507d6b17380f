"""PopulationBrain's lane kernel (instances of a candidate as SIMD lanes) against the
per-instance kernel, tick by tick: the same accumulators and the same motor output."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.learning import brains
from worminator.learning.brains import LANES, PopulationBrain, lane_blocks, tick_population


@pytest.fixture(scope="module")
def worm():
    return load()


def _scalar_tick(brain, acc, active, fire_sets, choice):
    """One tick of busbice's per-instance kernel on (B, N) state ``acc``, in place; motor (B, 2)."""
    return tick_population(acc, brain.cand, brain.weight, brain.threshold, brain.can_fire, brain.network.indptr,
                           brain.network.post, brain.synchronous, brain.left, brain.right, brain.reset_cells,
                           active, fire_sets[0], fire_sets[1], choice)


@pytest.mark.parametrize("threads", [False, True])
@pytest.mark.parametrize("order", ["file", "synchronous"])
def test_lane_kernel_is_the_per_instance_rule(worm, order, threads, monkeypatch):
    if threads:  # the threaded kernel, whatever the batch size
        monkeypatch.setattr(brains, "PARALLEL_MIN_ACTIVE", 0)
    rng = np.random.default_rng(3)
    C = 5
    base = np.rint(worm.weight * 4)
    weights = np.rint(base * rng.uniform(0.0, 3.0, (C, worm.n_edges)))
    # uneven groups in shuffled order: a candidate with 1, one with 8, one with 11 instances ...
    cand = rng.permutation(np.repeat(np.arange(C), [1, 8, 11, 3, 9]))
    brain = PopulationBrain(worm, weights, cand, order=order)
    assert brain.state.dtype == np.int32  # these weights cannot pass int32 for a long while
    state = rng.integers(-40, 40, (cand.size, brain.n_cells)).astype(np.int64)
    brain.acc = state
    np.testing.assert_array_equal(brain.acc, state)
    assert _same_as_per_instance(brain, state, rng, 60) > 1000  # the comparison covered firing


def _same_as_per_instance(brain, state, rng, n_ticks):
    """Ticks brain and the per-instance kernel (from ``state``) side by side with random
    active instances and electrode choices, asserting equal motor and state every tick;
    returns how many cells fired."""
    N = brain.n_cells
    # electrode sets as CSR, one naming a cell twice (it must count once)
    sets = [rng.choice(N, size=rng.integers(1, 12), replace=False) for _ in range(6)]
    sets[2] = np.concatenate([sets[2], sets[2][:2]])
    ptr = np.zeros(len(sets) + 1, np.int64)
    np.cumsum([s.size for s in sets], out=ptr[1:])
    fire_sets = (ptr, np.concatenate(sets).astype(np.int64))
    ref = state.copy()
    n_fired = 0
    for t in range(n_ticks):
        active = rng.random(ref.shape[0]) < 0.8
        choice = rng.integers(-1, len(sets), ref.shape[0])
        n_fired += int(np.count_nonzero(brain.can_fire & (np.abs(ref) > brain.threshold)))
        want = _scalar_tick(brain, ref, active, fire_sets, choice)
        got = brain.tick(active, fire_sets, choice)
        np.testing.assert_array_equal(got, want, err_msg=f"motor at tick {t}")
        np.testing.assert_array_equal(brain.acc, ref, err_msg=f"state at tick {t}")
    return n_fired


def test_int32_state_widens_to_int64_before_it_could_overflow(worm):
    rng = np.random.default_rng(5)
    base = np.rint(worm.weight * 4)[None, :] * np.ones((2, 1))
    cand = np.repeat([0, 1], 9)
    probe = PopulationBrain(worm, base, cand)
    # weights large enough that ~10 ticks could pass the int32 headroom
    scale = max(1, int(probe._headroom // (probe._per_tick * 10)))
    brain = PopulationBrain(worm, base * scale, cand)
    assert brain.state.dtype == np.int32
    _same_as_per_instance(brain, np.zeros((cand.size, brain.n_cells), np.int64), rng, 40)
    assert brain.state.dtype == np.int64
    # a state set beyond int32 is held exactly
    big = np.full((cand.size, brain.n_cells), 3 * 2**31, np.int64)
    small = PopulationBrain(worm, base, cand)
    small.acc = big
    np.testing.assert_array_equal(small.acc, big)


def test_lane_blocks_cover_every_instance_once():
    cand = np.array([2, 0, 2, 1, 2] + [0] * 9)
    block_cand, lane_inst = lane_blocks(cand)
    assert lane_inst.shape == (block_cand.size, LANES)
    inst = lane_inst[lane_inst >= 0]
    assert sorted(inst.tolist()) == list(range(cand.size))
    for g in range(block_cand.size):
        row = lane_inst[g][lane_inst[g] >= 0]
        assert np.all(cand[row] == block_cand[g])  # a block is one candidate's instances
    assert block_cand.size == 4  # candidate 0's ten instances take two blocks


def test_rollout_on_threads_gives_the_same_measures(worm):
    from worminator.learning import evaluate as ev
    from worminator.learning.params import ParameterSpace
    from worminator.learning.tasks import Start, load_task

    task = load_task("chemotaxis").replace(episode_s=20.0)
    space = ParameterSpace.from_spec(task.space, worm)
    X = np.vstack([space.x0(), np.random.default_rng(2).uniform(0.5, 2.5, (2, space.dim))])
    weights = space.weights(worm, X)
    starts = (Start(-2.0, 0.0, 90.0, seed=0), Start(-1.5, 1.0, 200.0, seed=4),
              Start(0.0, -2.0, 70.0, seed=7, food_m=(0.0, 2.0)))
    one = ev.rollout(task, worm, weights, starts, threads=1)
    two = ev.rollout(task, worm, weights, starts, threads=2)  # candidates split 2 + 1, each slice both worlds
    for k in one:
        np.testing.assert_array_equal(two[k], one[k], err_msg=k)


def test_rollout_threads_follow_the_robots_and_numba():
    import numba

    from worminator.learning import evaluate as ev

    assert ev.rollout_threads(ev.ROBOTS_PER_THREAD - 1) == 1  # too few robots for a second thread

    numba.set_num_threads(1)
    try:
        assert ev.rollout_threads(100 * ev.ROBOTS_PER_THREAD) == 1
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
