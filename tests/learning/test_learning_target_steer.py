"""The chemotaxis-steer preset (the issue-13 target set-up): its body can express the
strategy (the TurnWhenFalling reference reaches every held-out food), and a small budget of
its CMA-ES already learns gains that beat the unmodified connectome on the held-out starts,
never trained on. Deterministic: the optimiser is seeded and each start has its own noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from worminator.connectome import load
from worminator.learning.evaluate import evaluate
from worminator.learning.klinotaxis import TurnWhenFalling, evaluate_klinotaxis
from worminator.learning.optimise import learn
from worminator.learning.params import ParameterSpace
from worminator.learning.tasks import load_task

GENERATIONS = 4
POPULATION = 16
N_TRAIN = 8


@pytest.fixture(scope="module")
def setup():
    task = load_task("chemotaxis-steer")
    task = task.replace(train_starts=task.train_starts[:N_TRAIN],
                        optimiser=dataclasses.replace(task.optimiser, population=POPULATION))
    worm = load(task.source)
    return task, worm, ParameterSpace.from_spec(task.space, worm)


def test_the_preset_keeps_the_chemotaxis_heldout_starts_and_steers(setup):
    task, _, space = setup
    assert task.heldout_starts == load_task("chemotaxis").heldout_starts
    assert task.motor_map.endswith("motor_steer-0.1.toml") and space.dim == 46


def test_the_reference_strategy_reaches_every_heldout_food(setup):
    task, _, _ = setup
    ref = evaluate_klinotaxis(task, task.heldout_starts, TurnWhenFalling())
    assert ref.chemotaxis_index()[0] == 1.0, ref.measures["final_distance_m"]


def test_a_few_generations_beat_the_unmodified_network_on_heldout_starts(setup, tmp_path):
    task, worm, space = setup
    state = learn(task, tmp_path, connectome=worm, space=space, generations=GENERATIONS)
    held = evaluate(task, worm, space, np.vstack([space.x0(), state.best_x]), task.heldout_starts)
    ci = held.chemotaxis_index()
    assert held.mean()[1] > held.mean()[0] + 0.5, held.mean()
    assert ci[1] >= ci[0] + 0.5, ci
