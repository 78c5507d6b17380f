"""The first run compiles on both cores (issue 10): a child process compiles the period loop
and brain kernels into numba's disk cache while the run's own process compiles the body
kernels, then loads the child's. The results must be those of compiling everything in one
process, and a small batch must not need the lane kernel at all.

Timings belong in benchmarks/first_run.py; these check what compiles where and the results."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from compile_events import RECORDER

from worminator import kernel_cache
from worminator.loop import ClosedLoop, LoopConfig, fused

# the default closed loop (10 robots) for 20 s in a fresh process over the cache in
# NUMBA_CACHE_DIR: prints the worminator kernels this process compiled, then a digest of
# the trajectories and final brain states
CHILD = r"""
import hashlib, json
import numpy as np
""" + RECORDER + r"""from worminator.loop import ClosedLoop, LoopConfig

loop = ClosedLoop(LoopConfig(n_robots=10))
traj = loop.run(20.0)
h = hashlib.sha256()
for name in ("x_m", "y_m", "heading_rad", "touch", "ticked", "action", "motor_left", "motor_right"):
    h.update(np.ascontiguousarray(getattr(traj, name)).tobytes())
h.update(np.ascontiguousarray(loop.sim.state).tobytes())
print(json.dumps({"compiled": compiled, "digest": h.hexdigest()}))
"""


def _fresh_run(cache_dir, child: bool) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), WORMINATOR_COMPILE_CHILD="1" if child else "0")
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_first_run_compiles_in_a_child_and_gives_the_same_results(tmp_path):
    split = _fresh_run(tmp_path / "split", child=True)
    alone = _fresh_run(tmp_path / "alone", child=False)
    assert split["digest"] == alone["digest"]
    # the period loop compiled in the child; this process compiled the acting kernel
    assert "worminator.loop.fused.run_periods" in alone["compiled"]
    assert "worminator.loop.fused.run_periods" not in split["compiled"]
    assert "worminator.body.world.act_kernel" in split["compiled"]
    # and over the cache the child filled, a second run compiles nothing of worminator's
    again = _fresh_run(tmp_path / "split", child=True)
    assert again == {"compiled": [], "digest": split["digest"]}


def test_ten_robots_ticking_every_period_compiled_equals_stepping():
    # all 10 brains tick every period (differential map): at or above PER_INSTANCE_MAX, which
    # in a slice under LANES_MIN_SLICE runs the per-instance kernel rather than the lane one
    assert fused.PER_INSTANCE_MAX <= 10 < fused.LANES_MIN_SLICE
    cfg = LoopConfig(n_robots=10, duration_s=20.0, motor_map="differential", seed=3)
    fast, slow = ClosedLoop(cfg), ClosedLoop(cfg)
    slow.compiled_run = False
    assert fast.run().equals(slow.run())
    np.testing.assert_array_equal(fast.sim.state, slow.sim.state)
    np.testing.assert_array_equal(fast.world.streams, slow.world.streams)


def test_a_small_slice_passes_no_lane_kernel():
    loop = ClosedLoop(LoopConfig(n_robots=10, duration_s=1.0))
    loop.run()  # builds the scratch the compiled loop used
    w = loop.world
    periods = fused.run_periods_for(w.sense_entry, w.act_entry)
    plan = loop.sim.busbice_plan()
    callees = periods.callees(loop.physics_dt_s, plan, w.sense_state(0, 10), w.act_state(0, 10),
                              loop._fused_scratch[0])
    assert [k for k, _ in callees] == [w.sense_entry, w.act_entry, fused._run_busbice_range, None]


def test_no_child_when_switched_off_or_nothing_is_cold(monkeypatch):
    from worminator.engine.kernels import chosen_sets_csr

    args = (np.zeros(2, np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(2, np.int64),
            np.zeros(0, np.int64))
    monkeypatch.setenv(kernel_cache.CHILD_ENV, "0")
    assert kernel_cache.compile_in_child([(chosen_sets_csr, args)]) is None
    monkeypatch.delenv(kernel_cache.CHILD_ENV)
    chosen_sets_csr(*args)  # compiled (or loaded) here: nothing left for a child
    assert kernel_cache.compile_in_child([(chosen_sets_csr, args)]) is None


def test_the_child_compiles_a_job_into_the_cache(tmp_path):
    # a fresh process over an empty cache sends one kernel to a child and, after wait(),
    # loads it rather than compiling it
    code = r"""
import json
import numpy as np
from numba.core import event
from worminator import kernel_cache
from worminator.engine.kernels import chosen_sets_csr

compiled = []


class Recorder(event.Listener):
    def on_start(self, ev):
        pass

    def on_end(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)


args = (np.array([0, 2], np.int64), np.array([3, 4], np.int64), np.array([0], np.int64), np.zeros(2, np.int64),
        np.zeros(2, np.int64))
child = kernel_cache.compile_in_child([(chosen_sets_csr, args)])
ok = child is not None and child.wait()
event.register("numba:compile", Recorder())
n = chosen_sets_csr(*args)
print(json.dumps({"ok": ok, "compiled": compiled, "n": int(n), "cells": args[4].tolist()}))
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["ok"] and got["compiled"] == []
    assert got["n"] == 2 and got["cells"] == [3, 4]
