"""The controls runner: the same optimisation and budget from the connectome, shuffles and
random networks, with the unmodified connectome and klinotaxis as reference points."""

from __future__ import annotations

import json

import numpy as np
import pytest

from worminator.connectome import load
from worminator.errors import ConfigError
from worminator.learning.controls import ControlsReport, main, run_controls, start_networks
from worminator.learning.evaluate import evaluate
from worminator.learning.klinotaxis import TurnWhenFalling, evaluate_klinotaxis
from worminator.learning.params import ParameterSpace
from worminator.learning.tasks import OptimiserSpec, load_task


@pytest.fixture(scope="module")
def small():
    """The chemotaxis preset cut down to seconds: 2 train and 2 held-out starts, 20 s
    episodes, CMA-ES with 4 candidates."""
    task = load_task("chemotaxis")
    task = task.replace(episode_s=20.0, train_starts=task.train_starts[:2], heldout_starts=task.heldout_starts[-2:],
                        optimiser=OptimiserSpec(method="cma", generations=2, population=4, sigma=0.5))
    worm = load()
    return task, worm, ParameterSpace.from_spec(task.space, worm)


@pytest.fixture(scope="module")
def report(small, tmp_path_factory):
    task, worm, space = small
    out = tmp_path_factory.mktemp("controls")
    return out, run_controls(task, worm, space, budget=2, n_controls=1, seed=5, out_dir=out)


def test_every_start_network_gets_the_same_budget(report, small):
    out, rep = report
    assert [n.label for n in rep.networks] == ["connectome", "shuffle-5", "random-5"]
    for n in rep.networks:
        assert len(n.curve_best) == len(n.curve_mean) == 2
        assert (out / n.label / "checkpoint.pkl").exists()
        # the best train fitness is the best of what the optimiser saw
        assert n.best_train == pytest.approx(max(n.curve_best))
        assert n.best_train >= n.curve_mean[0]
    assert rep.budget_generations == 2 and rep.population == 4


def test_reference_points_are_the_unmodified_connectome_and_klinotaxis(report, small):
    task, worm, space = small
    _, rep = report
    labels = [r.label for r in rep.references]
    assert labels == ["unmodified connectome", "klinotaxis controller", "turn-when-falling controller"]
    unmod = evaluate(task, worm, space, space.x0()[None], task.heldout_starts)
    assert rep.references[0].heldout == pytest.approx(float(unmod.mean()[0]))
    assert rep.network("connectome").initial_heldout == pytest.approx(float(unmod.mean()[0]))
    kl = evaluate_klinotaxis(task, task.train_starts)
    assert rep.references[1].train == pytest.approx(float(kl.mean()[0]))
    tw = evaluate_klinotaxis(task, task.heldout_starts, TurnWhenFalling())
    assert rep.references[2].heldout_ci == pytest.approx(float(tw.chemotaxis_index()[0]))


def test_controls_start_from_other_networks(report):
    _, rep = report
    own = {n.label: n.initial_train for n in rep.networks}
    # a rewired network behaves differently from the connectome before any learning
    assert len(set(np.round(list(own.values()), 12))) > 1


def test_report_files(report):
    out, rep = report
    data = json.loads((out / "controls.json").read_text())
    assert [n["label"] for n in data["networks"]] == ["connectome", "shuffle-5", "random-5"]
    assert set(data["comparison"]) == {"learning_area", "heldout"}
    cmp = data["comparison"]["heldout"]
    assert cmp["of"] == 3 and 1 <= cmp["rank"] <= 3
    assert cmp["shuffle"]["p_value"] in (0.5, 1.0)  # (k + 1) / (n + 1) with n = 1
    md = (out / "controls.md").read_text()
    for label in ("| connectome |", "| shuffle-5 |", "| random-5 |", "| klinotaxis controller |",
                  "| unmodified connectome |", "controls.png"):
        assert label in md
    assert (out / "controls.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert ControlsReport.from_dict(data).to_markdown() == md


def test_resume_reuses_the_checkpoints(report, small):
    task, worm, space = small
    out, rep = report
    again = run_controls(task, worm, space, budget=2, n_controls=1, seed=5, out_dir=out, resume=True)
    for a, b in zip(rep.networks, again.networks, strict=True):
        assert a.curve_best == b.curve_best
        assert a.heldout == b.heldout


def test_start_networks_are_seeded(small):
    _, worm, _ = small
    a, b = start_networks(worm, 2, seed=3), start_networks(worm, 2, seed=3)
    assert [x[0] for x in a] == ["connectome", "shuffle-3", "shuffle-4", "random-3", "random-4"]
    for (_, _, _, n1), (_, _, _, n2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(n1.post, n2.post)


def test_bad_input_is_named(small, tmp_path):
    task, worm, space = small
    with pytest.raises(ConfigError, match="number of control networks"):
        run_controls(task, worm, space, 1, 0, 0, tmp_path)
    with pytest.raises(ConfigError, match="budget"):
        run_controls(task, worm, space, 0, 1, 0, tmp_path)
    with pytest.raises(ConfigError, match="no \\[\\[heldout\\]\\] starts"):
        run_controls(task.replace(heldout_starts=()), worm, space, 1, 1, 0, tmp_path)


def test_main_writes_the_report_and_names_bad_flags(small, tmp_path, capsys):
    task, _, _ = small
    spec = tmp_path / "small.toml"
    spec.write_text(task.replace(episode_s=5.0, optimiser=OptimiserSpec(method="es", generations=1, population=2))
                    .to_toml())
    assert main([str(spec), "--out", str(tmp_path / "out"), "--controls", "1"]) == 0
    assert (tmp_path / "out" / "controls.md").exists()
    assert main([str(spec), "--out", str(tmp_path / "o2"), "--controls", "0"]) == 2
    err = capsys.readouterr().err
    assert "--controls" in err and "Traceback" not in err
    assert main([str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o3")]) == 2
    assert "missing.toml" in capsys.readouterr().err
