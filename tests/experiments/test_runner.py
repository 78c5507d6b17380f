"""Running experiments: the runs are the closed loop on the perturbed network, written per run,
deterministic, resumable, and analysed into tables, figures and a report."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from worminator.connectome import load
from worminator.engine import compile_network
from worminator.errors import ConfigError
from worminator.experiments.runner import execute_run, run_experiment, run_fingerprint
from worminator.loop import ClosedLoop, Trajectories


def test_a_run_is_the_closed_loop_on_the_perturbed_network(small_spec):
    run = small_spec.runs()[3]  # no-gaba, replicate 1
    traj = execute_run(small_spec, run)
    cfg = small_spec.loop_config(small_spec.conditions[1], 1)
    c = load("celegans")
    loop = ClosedLoop(cfg, connectome=c, network=compile_network(c).remove_cells("table1-gaba"))
    assert traj.equals(loop.run())
    exp = traj.config["experiment"]
    assert exp["condition"] == "no-gaba" and exp["replicate"] == 1 and exp["seed"] == run.seed
    assert exp["perturbations"] == [{"type": "ablate", "cells": ["table1-gaba"]}]
    assert exp["run_fingerprint"] == run_fingerprint(small_spec, run)
    assert traj.config["perturbations"][0].startswith("remove_cells(AVL")


def test_an_ablation_does_not_leak_into_later_runs(small_spec):
    control = small_spec.runs()[0]
    fresh = execute_run(small_spec, control)
    execute_run(small_spec, small_spec.runs()[2])  # no-gaba on the cached base network
    assert execute_run(small_spec, control).equals(fresh)


def test_experiment_outputs(small_spec, tmp_path):
    out = tmp_path / "out"
    res = run_experiment(small_spec, out)
    assert len(res.ran) == 6 and not res.reused
    for run in small_spec.runs():
        t = Trajectories.load(out / run.relpath(small_spec))
        assert t.n_robots == 3 and t.t_s[-1] == pytest.approx(30.0)
    for stem in ("per_robot", "conditions", "speed", "comparisons", "radial", "reference", "claims"):
        csv = (out / "tables" / f"{stem}.csv").read_text()
        assert pq.read_table(out / "tables" / f"{stem}.parquet").num_rows == csv.count("\n") - 1
    per_robot = pq.read_table(out / "tables" / "per_robot.parquet").to_pydict()
    assert len(per_robot["robot"]) == 18 and per_robot["std"][-1] == 2.0 and per_robot["std"][0] is None
    speed = pq.read_table(out / "tables" / "speed.parquet").to_pydict()
    assert speed["condition"] == ["unmodified", "no-gaba", "noise-2"] and speed["robots"] == [6, 6, 6]
    v = np.array(per_robot["mean_speed_mps"][:6])
    assert speed["mean_speed_mps"][0] == pytest.approx(v.mean())
    assert speed["sem_mps"][0] == pytest.approx(v.std(ddof=1) / np.sqrt(6))
    comp = pq.read_table(out / "tables" / "comparisons.parquet").to_pydict()
    assert set(comp["condition"]) == {"no-gaba", "noise-2"} and set(comp["control"]) == {"unmodified"}
    for name in ("panels", "speed"):
        for ext in ("png", "svg"):
            assert (out / "figures" / f"{name}.{ext}").stat().st_size > 1000
    report = (out / "report.md").read_text()
    assert "## Against the reference" in report and "0.12 (SEM 0.0038)" in report
    assert "![panels](figures/panels.png)" in report
    assert "no GABA, slower" in report
    info = json.loads((out / "experiment.json").read_text())
    assert info["fingerprint"] == small_spec.fingerprint() and len(info["runs"]) == 6


def test_same_spec_same_results(small_spec, tmp_path, same_outputs):
    run_experiment(small_spec, tmp_path / "a")
    run_experiment(small_spec, tmp_path / "b")
    same_outputs(tmp_path / "a", tmp_path / "b")


def test_resume_runs_only_what_is_missing(small_spec, tmp_path, same_outputs):
    a, b = tmp_path / "a", tmp_path / "b"
    run_experiment(small_spec, a)
    run_experiment(small_spec, b)
    runs = small_spec.runs()
    (b / runs[4].relpath(small_spec)).unlink()
    (b / runs[1].relpath(small_spec)).write_bytes(b"cut short")  # unreadable: run again
    (b / "runs" / "unmodified" / "seed-009.parquet.tmp").write_bytes(b"partial")
    (b / "report.md").unlink()
    res = run_experiment(small_spec, b, resume=True)
    assert sorted(r.replicate + 10 * r.condition_index for r in res.ran) == [1, 20]
    assert len(res.reused) == 4
    assert not list((b / "runs").rglob("*.tmp"))
    same_outputs(a, b)


def test_existing_folder_needs_resume(small_spec, tmp_path):
    run_experiment(small_spec, tmp_path / "a", analyse=False)
    with pytest.raises(ConfigError, match="already holds an experiment: pass --resume"):
        run_experiment(small_spec, tmp_path / "a")


def test_resume_refuses_results_of_another_configuration(small_spec, tmp_path):
    run_experiment(small_spec, tmp_path / "a", analyse=False)
    changed = small_spec.replace(duration_s=20.0)
    with pytest.raises(ConfigError, match="written by a different configuration"):
        run_experiment(changed, tmp_path / "a", resume=True)
    # a condition added: the existing runs are kept, only the new one runs
    from worminator.experiments.spec import ExperimentSpec

    text = small_spec.to_toml() + '\n[[conditions]]\nname = "no-electrical"\n' \
        'perturbations = [{ type = "lesion", synapse_class = "electrical" }]\n'
    grown = ExperimentSpec.from_toml(text)
    res = run_experiment(grown, tmp_path / "a", resume=True, analyse=False)
    assert {r.condition for r in res.ran} == {"no-electrical"} and len(res.reused) == 6


def test_unfinished_folder_cannot_be_analysed(small_spec, tmp_path):
    from worminator.experiments.analysis import analyse_experiment

    run_experiment(small_spec, tmp_path / "a", analyse=False)
    (tmp_path / "a" / small_spec.runs()[0].relpath(small_spec)).unlink()
    with pytest.raises(ConfigError, match="is missing: the experiment has not finished"):
        analyse_experiment(small_spec, tmp_path / "a")


def test_a_saved_run_replays_from_its_file_alone(small_spec, tmp_path, capsys):
    from worminator.cli import main
    from worminator.experiments.runner import replay_run

    out = tmp_path / "a"
    run_experiment(small_spec, out, analyse=False)
    noise = out / small_spec.runs()[5].relpath(small_spec)  # weight noise seeded by the run
    saved, again = replay_run(noise)
    assert saved.equals(again)
    assert main(["experiment", "replay", str(noise), str(out / small_spec.runs()[2].relpath(small_spec))]) == 0
    assert capsys.readouterr().out.count("identical") == 2
    plain = tmp_path / "plain.parquet"
    ClosedLoop().run(1.0).save(plain)
    with pytest.raises(ConfigError, match="not an experiment run"):
        replay_run(plain)
