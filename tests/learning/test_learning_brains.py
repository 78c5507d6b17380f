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


def _unread(brain) -> np.ndarray:
    """(N,) bool: the cells a readout_only brain gives no input (cannot fire, not read)."""
    read = np.zeros(brain.n_cells, bool)
    read[brain.left] = read[brain.right] = True
    return ~brain.can_fire & ~read


@pytest.mark.parametrize(("order", "counts"), [("file", [8, 5, 10]), ("synchronous", [8, 5, 10]),
                                               ("synchronous", [8, 3, 8])])
def test_readout_only_brain_runs_in_int16_with_the_rule_s_motor(worm, order, counts):
    # a rollout's brain: no pushes into unread muscles, so every sum has a lasting bound and
    # the state runs in int16, two candidates' 8-lane blocks interleaved in 16 lanes (three
    # blocks: the last pair's second half empty); the motor and every other cell stay the
    # per-instance rule's
    rng = np.random.default_rng(11)
    C = len(counts)
    weights = np.rint(worm.weight[None, :] * rng.uniform(0.5, 2.0, (C, worm.n_edges)))
    cand = rng.permutation(np.repeat(np.arange(C), counts))
    brain = PopulationBrain(worm, weights, cand, order=order, readout_only=True)
    assert brain.state.dtype == np.int16 and brain.cap <= np.iinfo(np.int16).max
    assert brain.state.shape[2] == brains.WIDE_LANES
    assert brain.state.shape[0] == (len(lane_blocks(cand)[0]) + 1) // 2
    assert brain._lane_post.size < worm.n_edges  # the unread muscles' inputs are dropped
    unread = _unread(brain)
    assert unread.any()
    N = brain.n_cells
    sets = [rng.choice(N, size=rng.integers(1, 12), replace=False) for _ in range(5)]
    ptr = np.zeros(len(sets) + 1, np.int64)
    np.cumsum([s.size for s in sets], out=ptr[1:])
    fire_sets = (ptr, np.concatenate(sets).astype(np.int64))
    ref = np.zeros((cand.size, N), np.int64)
    n_fired = 0
    for t in range(120):
        active = rng.random(cand.size) < 0.8
        choice = rng.integers(-1, len(sets), cand.size)
        n_fired += int(np.count_nonzero(brain.can_fire & (np.abs(ref) > brain.threshold)))
        want = _scalar_tick(brain, ref, active, fire_sets, choice)
        got = brain.tick(active, fire_sets, choice)
        np.testing.assert_array_equal(got, want, err_msg=f"motor at tick {t}")
        acc = brain.acc
        np.testing.assert_array_equal(acc[:, ~unread], ref[:, ~unread], err_msg=f"state at tick {t}")
        assert not acc[:, unread].any()  # the unread muscles got nothing
        assert np.abs(acc).max() <= brain.cap
    assert brain.state.dtype == np.int16
    assert n_fired > 1000


def test_readout_only_state_set_past_its_int16_bound_widens(worm):
    rng = np.random.default_rng(4)
    weights = np.rint(worm.weight[None, :] * np.ones((2, 1)))
    cand = np.repeat([0, 1], 8)
    brain = PopulationBrain(worm, weights, cand, order="synchronous", readout_only=True)
    assert brain.state.dtype == np.int16
    big = rng.integers(-3000, 3000, (cand.size, brain.n_cells))
    big[:, _unread(brain)] = 0
    brain.acc = big  # the next tick's motor sums could pass int16
    assert brain.state.dtype == np.int32 and brain.state.shape[2] == LANES
    np.testing.assert_array_equal(brain.acc, big)
    ptr, cells = np.array([0, 3]), np.array([1, 5, 9])
    ref = big.astype(np.int64)
    for t in range(20):
        active = np.ones(cand.size, bool)
        choice = np.zeros(cand.size, np.int64)
        want = _scalar_tick(brain, ref, active, (ptr, cells), choice)
        np.testing.assert_array_equal(brain.tick(active, (ptr, cells), choice), want, err_msg=f"motor at tick {t}")


def test_full_brain_keeps_every_edge(worm):
    brain = PopulationBrain(worm, np.rint(worm.weight)[None, :], np.zeros(8, np.int64))
    assert brain.cap is None and brain._lane_post.size == worm.n_edges
    assert brain.state.dtype == np.int32
