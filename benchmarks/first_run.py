"""The first `worminator run` on a fresh machine: wall time with an empty numba cache (every
kernel compiles), then again warm (every kernel loads from that cache).

Each sample is a fresh process running the default `worminator run` (10 robots, 600 s, the
paper's ring) exactly as a user types it, with NUMBA_CACHE_DIR pointing at a new empty
folder for the cold run and at the same folder for the warm one, so the machine's own
caches (``__pycache__`` beside the sources) are neither used nor disturbed. The child's CPU
seconds (user + system) are printed beside the wall time: on a shared machine they move
less with the load than the wall time does.

    python benchmarks/first_run.py              # one cold + one warm sample
    python benchmarks/first_run.py --repeat 3   # three of each, medians compared
    python benchmarks/first_run.py --kernels    # also: each kernel's compile seconds
    python benchmarks/first_run.py --repeat 3 --baseline /tmp/old/src   # A/B against another checkout

``--baseline SRC`` runs the same cold/warm pairs of another checkout's ``src`` folder (put
first on PYTHONPATH, e.g. a ``git worktree`` of an older commit), alternating with this one
in the same run, and prints the ratio of the medians.

The first run compiles on both cores (a child process compiles the period loop and the
brain kernels while the run compiles the body's; ``WORMINATOR_COMPILE_CHILD=0`` compiles
all in the run's own process), so its CPU seconds are the run's and the child's together.

``--kernels`` runs the default closed loop once more in a fresh process over an empty cache,
every kernel compiled in that process (``WORMINATOR_COMPILE_CHILD=0``), and lists numba's
compile events (``numba.core.event``) per worminator kernel: CPU seconds
of the whole compile (nested compiles of the kernels it calls included) and of its own part
(those excluded).

Target (issue 10): the cold run under 30 s wall on a 2-core Intel Xeon 2.0 GHz.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import load_average, machine_line  # noqa: E402

TARGET_COLD_S = 30.0
#: what runner.py prints before compiling (kernel_cache.is_cold)
COLD_NOTICE = "compiling kernels once"


def worminator_command() -> list[str]:
    """The installed console script (what a user runs), else the module."""
    exe = shutil.which("worminator")
    return [exe] if exe else [sys.executable, "-m", "worminator.cli"]


def run_once(cache_dir: Path, out_dir: Path, extra: list[str], src: str | None = None) -> tuple[float, float, bool]:
    """(wall s, child CPU s, whether it said it compiles) of one `worminator run` (of the
    checkout whose package folder is ``src``, if given)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    if src:
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [os.environ.get("PYTHONPATH")])])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([*worminator_command(), "run", "--out", str(out_dir), *extra], env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"worminator run failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, COLD_NOTICE in proc.stderr


# the closed loop of `worminator run` (10 robots), 60 s, with numba's compile events timed
KERNELS_CHILD = r"""
import json, time
from numba.core import event

stack, rows = [], []


class Timer(event.Listener):
    def on_start(self, ev):
        stack.append([time.process_time(), 0.0])

    def on_end(self, ev):
        t0, nested = stack.pop()
        total = time.process_time() - t0
        if stack:
            stack[-1][1] += total
        fn = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        if fn is not None and fn.__module__.startswith("worminator"):
            rows.append((f"{fn.__module__}.{fn.__qualname__}", total, total - nested))


event.register("numba:compile", Timer())
from worminator.loop import ClosedLoop, LoopConfig

ClosedLoop(LoopConfig(n_robots=10)).run(60.0)
print(json.dumps(rows))
"""


def kernel_compiles() -> list[tuple[str, float, float]]:
    """(kernel, compile CPU s with nested compiles, without) over an empty cache."""
    import json

    with tempfile.TemporaryDirectory(prefix="worminator-first-run-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, WORMINATOR_COMPILE_CHILD="0")
        proc = subprocess.run([sys.executable, "-c", KERNELS_CHILD], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"the compile-event run failed (exit {proc.returncode}):\n{proc.stderr}")
    return [tuple(r) for r in json.loads(proc.stdout.strip().splitlines()[-1])]


def pairs(label: str, extra: list[str], src: str | None, into: dict, i: int) -> None:
    """One cold + one warm sample of ``label``'s checkout, appended to ``into``."""
    with tempfile.TemporaryDirectory(prefix="worminator-first-run-") as tmp:
        cache, out = Path(tmp) / "numba-cache", Path(tmp) / "out"
        for phase in ("cold", "warm"):
            wall, cpu, said = run_once(cache, out, extra, src)
            into.setdefault((label, phase), []).append((wall, cpu))
            shown = {"cold": ("shown", "MISSING"), "warm": ("SHOWN (cache not used?)", "not shown")}[phase]
            print(f"{label} {phase} {i + 1}: {wall:6.2f} s wall, {cpu:6.2f} s CPU; compile notice "
                  f"{shown[0] if said else shown[1]}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="cold/warm pairs to run (default 1)")
    ap.add_argument("--kernels", action="store_true", help="also list each kernel's compile seconds")
    ap.add_argument("--baseline", metavar="SRC", default=None,
                    help="also time another checkout's src folder (first on PYTHONPATH), alternating")
    ap.add_argument("extra", nargs="*", help="more `worminator run` arguments (after --)")
    args = ap.parse_args()
    print(machine_line())
    print(f"# command: NUMBA_CACHE_DIR=<empty dir> {' '.join(worminator_command())} run --out <tmp> "
          + " ".join(args.extra))
    sides = [("this", None)] + ([("baseline", args.baseline)] if args.baseline else [])
    samples: dict = {}
    for i in range(args.repeat):
        for label, src in sides:
            pairs(label, args.extra, src, samples, i)
    medians = {}
    for label, _ in sides:
        for phase, what in (("cold", "empty cache"), ("warm", "cached")):
            rows = samples[(label, phase)]
            walls = [w for w, _ in rows]
            medians[(label, phase)] = statistics.median(walls)
            print(f"{label} {phase} ({what}): median {statistics.median(walls):.2f} s wall "
                  f"({min(walls):.2f}-{max(walls):.2f}), {statistics.median(c for _, c in rows):.2f} s CPU, "
                  f"n={len(walls)}")
    if args.baseline:
        for phase in ("cold", "warm"):
            print(f"{phase}: this / baseline = {medians[('this', phase)] / medians[('baseline', phase)]:.2f} "
                  f"(median wall)")
    cold = medians[("this", "cold")]
    verdict = "met" if cold < TARGET_COLD_S else "NOT met"
    print(f"target: first run (cold) < {TARGET_COLD_S:.0f} s wall: {verdict} ({cold:.2f} s)")
    if args.kernels:
        rows = sorted(kernel_compiles(), key=lambda r: -r[2])
        print("per-kernel compile (empty cache, CPU s): own part, with nested compiles")
        for name, total, own in rows:
            print(f"  {own:6.2f} {total:6.2f}  {name.removeprefix('worminator.')}")
        print(f"  {sum(r[2] for r in rows):6.2f}         sum of own parts")
    print(f"# load average after: {load_average()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
