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


def _same_outputs(a, b) -> None:
    """Two experiment folders hold identical runs and identical tables and report."""
    from worminator.loop import Trajectories

    runs_a = sorted(p.relative_to(a) for p in (a / "runs").rglob("*.parquet"))
    runs_b = sorted(p.relative_to(b) for p in (b / "runs").rglob("*.parquet"))
    assert runs_a == runs_b and runs_a
    for rel in runs_a:
        ta, tb = Trajectories.load(a / rel), Trajectories.load(b / rel)
        assert ta.equals(tb), rel
        assert ta.config == tb.config, rel
    for rel in ["tables/per_robot.csv", "tables/conditions.csv", "tables/speed.csv", "tables/comparisons.csv",
                "tables/radial.csv", "results.json", "report.md", "spec.toml"]:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    for rel in ["tables/reference.csv", "tables/claims.csv"]:
        assert (a / rel).exists() == (b / rel).exists(), rel
        if (a / rel).exists():
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


@pytest.fixture
def same_outputs():
    return _same_outputs


@pytest.fixture
def small_spec_path(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL_SPEC)
    return p


@pytest.fixture
def small_spec(small_spec_path):
    from worminator.experiments.spec import ExperimentSpec

    return ExperimentSpec.load(small_spec_path)
