"""Nothing written is lost when an experiment is killed or interrupted, and --resume ends with
exactly the results of an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from worminator.experiments.runner import run_experiment
from worminator.experiments.spec import ExperimentSpec
from worminator.loop import Trajectories

# 12 runs of 10 robots x 300 s: long enough to be caught between runs
SPEC = """
name = "interrupt"
seed = 3
robots = 10
seeds = 6
duration_s = 300.0
[analysis]
bootstrap = 200
[[conditions]]
name = "unmodified"
[[conditions]]
name = "no-gaba"
perturbations = [{ type = "ablate", cells = ["table1-gaba"] }]
"""
N_RUNS = 12


def start(spec_path, out):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "worminator.cli", "experiment", "run", str(spec_path),
                             "--out", str(out), "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def wait_for_runs(proc, out, n=1, timeout_s=120.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        done = len(list((out / "runs").rglob("*.parquet"))) if (out / "runs").exists() else 0
        if done >= n:
            return done
        if proc.poll() is not None:
            pytest.fail(f"experiment ended before being interrupted: {proc.communicate()}")
        time.sleep(0.005)
    proc.kill()
    pytest.fail("no run finished in time")


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("spec") / "interrupt.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def uninterrupted(spec_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "out"
    run_experiment(ExperimentSpec.load(spec_path), out)
    return out


def test_kill_then_resume_equals_an_uninterrupted_run(spec_path, tmp_path, uninterrupted, same_outputs):
    out = tmp_path / "killed"
    proc = start(spec_path, out)
    wait_for_runs(proc, out, 1)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    saved = sorted((out / "runs").rglob("*.parquet"))
    assert 1 <= len(saved) < N_RUNS, "the kill must land mid-way"
    for p in saved:  # every file that exists is whole
        assert Trajectories.load(p).n_ticks == 1500
    assert not (out / "report.md").exists()
    res = run_experiment(ExperimentSpec.load(spec_path), out, resume=True)
    assert len(res.reused) == len(saved) and len(res.ran) == N_RUNS - len(saved)
    same_outputs(uninterrupted, out)


def test_ctrl_c_keeps_finished_runs_and_says_how_to_resume(spec_path, tmp_path, uninterrupted, same_outputs):
    out = tmp_path / "interrupted"
    proc = start(spec_path, out)
    wait_for_runs(proc, out, 2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    saved = sorted((out / "runs").rglob("*.parquet"))
    assert 2 <= len(saved) < N_RUNS
    assert "interrupted" in err and f"{len(saved)} of {N_RUNS} runs are saved" in err and "--resume" in err
    assert "Traceback" not in err
    for p in saved:
        Trajectories.load(p)
    # resume through the command line, as the message says
    done = subprocess.run([sys.executable, "-m", "worminator.cli", "experiment", "run", str(spec_path),
                           "--out", str(out), "--resume", "--no-progress"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"{len(saved)} reused" in done.stdout
    same_outputs(uninterrupted, out)
