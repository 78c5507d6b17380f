"""What the first closed-loop run compiles (issue 10: the first `worminator run` after
install spends its time compiling kernels): each kernel once, for the one set of argument
types the run uses, and nothing of a model or an entry point the run does not use.

Timings belong in benchmarks/first_run.py; this checks the compile events numba reports,
in a fresh process over an empty cache (so every kernel compiles rather than loads)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter

import pytest
from compile_events import RECORDER

# Records the worminator dispatcher of every numba compile (one event per signature, nested
# compiles included) while the default closed loop runs 60 s: long enough that its robots
# tick together and apart. All in this one process (WORMINATOR_COMPILE_CHILD=0: no child
# compiling half of them, whose events this process would not see).
CHILD = r"""
import json
""" + RECORDER + r"""from worminator.loop import ClosedLoop, LoopConfig

ClosedLoop(LoopConfig(n_robots=10)).run(60.0)
print(json.dumps(compiled))
"""


@pytest.fixture(scope="module")
def compiled(tmp_path_factory) -> Counter:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path_factory.mktemp("numba-cache")), WORMINATOR_COMPILE_CHILD="0")
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return Counter(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.slow
def test_each_kernel_compiles_once(compiled):
    # a kernel reached with another array layout (C vs strided) or dtype compiles again,
    # and its callers with it: the lane kernel compiled four times before issue 10
    # (an @overload's implementations, "<locals>" lambdas, are one per argument type by
    # design: records.as_args has one for SenseState and one for ActState)
    assert {name: n for name, n in compiled.items() if n > 1 and "<locals>" not in name} == {}
    assert compiled["worminator.loop.fused.run_periods"] == 1
    assert compiled["worminator.models.busbice._run_busbice_range"] == 1
    assert compiled["worminator.body.world.act_kernel"] == 1


@pytest.mark.slow
def test_ten_robots_never_compile_the_lane_kernel(compiled):
    # a slice under fused.LANES_MIN_SLICE robots ticks every brain with the per-instance
    # kernel, and run_periods calls the lane kernel by address only (call_none_at), so the
    # default run compiles none of it (about a third of its compile before)
    assert [name for name in compiled if name.endswith(("_lanes_blocks", "_block_ticks"))] == []


@pytest.mark.slow
def test_the_default_run_calls_its_kernels_by_address(compiled):
    # run_periods calls the body and brain kernels through kernel_calls.call_none_at, so their
    # code is not compiled into it: the lane wrapper it used to inline is not compiled,
    # and the laser run compiles no generated run_periods_for variant
    assert "worminator.models.busbice.tick_lanes" not in compiled
    assert not [name for name in compiled if "periods" in name and name != "worminator.loop.fused.run_periods"]


@pytest.mark.slow
def test_nothing_the_run_does_not_use(compiled):
    # the Simulation's batch entry points and the other model are not the closed loop's
    unused = [name for name in compiled
              if ".lif" in name or name.endswith(("_run_busbice_lanes_range", "run_busbice_serial",
                                                  "run_busbice_lanes_serial"))]
    assert unused == []


def test_the_laser_run_uses_run_periods_itself():
    # the default World senses with body.world.sense_kernel: no generated variant to compile
    from worminator.body.world import sense_kernel
    from worminator.loop import fused

    periods = fused.run_periods_for(sense_kernel)
    assert periods.kernel is fused.run_periods
    assert fused.run_periods_for(sense_kernel) is periods  # its addresses are found once
