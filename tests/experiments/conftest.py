"""A small experiment spec (3 conditions x 2 seeds x 3 robots x 30 s) used across the tests."""

from __future__ import annotations

import pytest

SMALL_SPEC = """
name = "small"
seed = 5
robots = 3
seeds = 2
duration_s = 30.0
control = "unmodified"

[analysis]
bootstrap = 500

[[conditions]]
name = "unmodified"

[[conditions]]
name = "no-gaba"
label = "No GABA (Table 1)"
perturbations = [{ type = "ablate", cells = ["table1-gaba"] }]

[[sweeps]]
id = "noise"
name = "noise-{std}"
grid = { std = [2.0] }
perturbations = [{ type = "weight_noise", std = "${std}" }]

[[figures]]
name = "panels"
conditions = ["unmodified", "no-gaba"]

[[figures]]
name = "speed"
kind = "speed"

[[reference]]
condition = "unmodified"
metric = "mean_speed_mps"
value = 0.12
sem = 0.0038

[[claims]]
text = "no GABA, no reversal at the barrier"
test = "zero"
metric = "contact_reversals"
condition = "no-gaba"
given = "barrier_contacts"

[[claims]]
text = "no GABA, slower"
test = "less"
metric = "mean_speed_mps"
condition = "no-gaba"
than = "unmodified"
"""


@pytest.fixture
def small_spec_path(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL_SPEC)
    return p


@pytest.fixture
def small_spec(small_spec_path):
    from worminator.experiments.spec import ExperimentSpec

    return ExperimentSpec.load(small_spec_path)
