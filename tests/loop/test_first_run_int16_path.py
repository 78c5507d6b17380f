"""The default first run (10 robots: every slice under fused.LANES_MIN_SLICE, so no lane
kernel) compiles none of run_periods' int16 path (issue 10: a user who never reaches a
path does not pay to compile it). The int16 tick is ``fused.tick_narrow``, called by
address; compiled into run_periods it cost the first run ~4 s of CPU. Checked by the
compile events numba reports in a fresh process over an empty cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter

import pytest
from compile_events import RECORDER

CHILD = r"""
import json
""" + RECORDER + r"""from worminator.loop import ClosedLoop, LoopConfig

ClosedLoop(LoopConfig(n_robots=10)).run(60.0)
print(json.dumps(compiled))
"""


@pytest.mark.slow
def test_ten_robots_never_compile_the_int16_tick(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), WORMINATOR_COMPILE_CHILD="0")
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    compiled = Counter(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert compiled["worminator.loop.fused.run_periods"] == 1
    # the int16 tick and the fit check only it uses
    assert [n for n in compiled if n.endswith(("tick_narrow", "_lanes_fit"))] == []
