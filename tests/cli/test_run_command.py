"""`worminator run` as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys

import pyarrow.parquet as pq


def worminator(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "worminator.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=600)


def test_run_writes_trajectories_figure_and_summary(tmp_path):
    out = tmp_path / "run"
    r = worminator("run", "--robots", 4, "--duration", 120, "--seed", 2, "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    for name in ("trajectories.parquet", "trajectories.png", "trajectories.svg", "summary.json"):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robots"] == 4 and summary["duration_s"] == 120.0
    assert 0.0 < summary["mean_speed_mps"] <= 0.22  # the Burger's top speed
    assert len(summary["per_robot"]["mean_speed_mps"]) == 4
    table = pq.read_table(out / "trajectories.parquet")
    assert table.num_rows == 600 * 4
    assert "mean speed" in r.stdout
    r2 = worminator("run", "--replay", out / "trajectories.parquet")
    assert r2.returncode == 0 and "identical" in r2.stdout, r2.stdout + r2.stderr


def test_run_ablation_is_recorded_in_the_file(tmp_path):
    out = tmp_path / "abl"
    r = worminator("run", "--robots", 2, "--duration", 20, "--ablate", "table1-gaba", "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    meta = json.loads(pq.read_schema(out / "trajectories.parquet").metadata[b"worminator.config"])
    assert any("remove_cells" in p and "DD1" in p for p in meta["perturbations"])


def test_run_bad_input_is_one_line(tmp_path):
    for args, needle in (
        (["run", "--robots", "0"], "--robots"),
        (["run", "--robot", "roomba"], "roomba"),
        (["run", "--ablate", "GABAX"], "GABAX"),
        (["run", "--replay", tmp_path / "none.parquet"], "none.parquet"),
    ):
        r = worminator(*args, "--out", tmp_path / "x", cwd=tmp_path)
        assert r.returncode != 0, args
        assert needle in r.stderr and "Traceback" not in r.stderr, r.stderr
