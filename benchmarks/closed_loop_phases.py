"""Where a period of the compiled closed loop goes: the phase split of ``loop/fused.run_periods``.

The paper's set-up at 1024 robots is run for ``--warm`` simulated seconds (600: the robots
desynchronised, about a fifth of the brains ticking per period), then one thread's slice
(robots 0..511) runs ``--chunks`` chunks of 250 periods in a copy of ``run_periods`` whose
source has a cycle-counter read put before each phase (sense, brain, act, trajectory row)
and at the end of the period; nothing else in the copy changes. Medians over the periods
(means are swayed by preemption on a shared machine), in microseconds (cycles over the
counter's rate, measured against the wall clock around the chunks).

    python benchmarks/closed_loop_phases.py [--warm 600] [--chunks 8]
    python benchmarks/closed_loop_phases.py --against REV [--repeats 2]   # REV and this tree, alternating

``--against REV``: the same in fresh processes of commit REV (a git worktree under /tmp, as
``sensor_overhead.py`` makes) and of this tree, alternating, ``--repeats`` each.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import load_after, machine_line  # noqa: E402

PHASES = ("sense", "brain", "act", "row")
MARKS = ("# 1. sense", "# 2. the brains", "# 3. motor programs", "# 4. the trajectory row")


def _rdtsc():
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def rdtsc(typingctx):
        def codegen(context, builder, sig, args):
            fnty = ir.FunctionType(ir.IntType(64), [])
            return builder.call(cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter"), [])

        return types.int64(), codegen

    return rdtsc


def timed_run_periods():
    """run_periods compiled from its own source with ``stats[p, j] = rdtsc()`` before each
    phase j and at the period's end (column 4); takes ``stats`` (n_periods, 5) last."""
    from numba import njit

    from worminator.loop import fused

    src = inspect.getsource(fused.run_periods)
    src = src[src.index("def run_periods("):]
    src = src.replace("sensed, calls):", "sensed, calls, stats):", 1)
    for j, mark in enumerate(MARKS):
        src, n = re.subn(r"\n(\s*)" + re.escape(mark), lambda m, j=j, mark=mark: f"\n{m.group(1)}stats[p, {j}] = "
                         f"rdtsc()\n{m.group(1)}{mark}", src, count=1)
        assert n == 1, mark
    # the end of the period: before the first statement after the period loop (the first
    # line after it indented by 4 spaces only)
    lines = src.split("\n")
    start = lines.index("    for p in range(n_periods):")
    end = next(i for i in range(start + 1, len(lines)) if re.match(r"    \S", lines[i]))
    lines.insert(end, "        stats[p, 4] = rdtsc()")
    src = "\n".join(lines)
    assert src.count("rdtsc()") == 5, "run_periods' phase comments moved: update MARKS"
    ns = dict(vars(fused))
    ns["rdtsc"] = _rdtsc()
    exec(src, ns)  # noqa: S102 - run_periods' own source, with the counter reads
    return njit(nogil=True, boundscheck=False)(ns["run_periods"])


def profile(warm_s: float, n_chunks: int) -> dict:
    """{phase: median us, "period": median us, "ticking": median brains per period, ...}."""
    from worminator.loop import ClosedLoop, LoopConfig, fused
    from worminator.loop.trajectory import Trajectories

    kernel = timed_run_periods()
    loop = ClosedLoop(LoopConfig(n_robots=1024, duration_s=warm_s, order="file", motor_map="busbice", seed=0))
    loop.run(warm_s)
    w = loop.world
    lo, hi = loop._slices()[0]
    plan = loop.sim.busbice_plan()
    ptr, cells = loop._fire_sets
    scratch = fused.make_scratch(loop.n_robots, hi - lo, int(np.diff(ptr).max(initial=0)), w.beam_buffer_size)
    n = 250
    traj = Trajectories.allocate(n, loop.n_robots, observable_units=w.observable_units)
    out = tuple(getattr(traj, c) for c in fused.OUT_COLUMNS)
    args = (n, 0, lo, loop._substeps, loop.physics_dt_s, plan, w.sense_state(lo, hi), w.act_state(lo, hi), ptr,
            cells, loop._touch[lo:hi], out, scratch, np.zeros(3, np.int64),
            (w.fire_choice[lo:hi], loop._touch_outcome, w.observed[lo:hi], traj.observed))
    found = fused.run_periods_for(w.sense_entry, w.act_entry).addresses(args[4], args[5], args[6], args[7], args[12])
    if len(found) == 2:  # (calls, the narrow lane kernel's address in scratch[16]) since 4224721
        calls, scratch[16][:] = found
    else:
        calls = found
    stats = np.zeros((n, 5), np.int64)
    kernel(*args, calls, stats)  # compiles
    runs, ticking = [], []
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n_chunks):
        kernel(*args, calls, stats)
        runs.append(stats.copy())
        ticking.append(traj.ticked[:, lo:hi].sum(axis=1))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = np.concatenate(runs)
    per_us = wall * 1e6 / (st[:, 4] - st[:, 0]).sum()  # one cycle of the counter, in us
    res = {name: float(np.median(st[:, j + 1] - st[:, j])) * per_us for j, name in enumerate(PHASES)}
    res["period"] = float(np.median(st[:, 4] - st[:, 0])) * per_us
    res["ticking"] = float(np.median(np.concatenate(ticking)))
    res["slice"] = hi - lo
    res["cpu_share"] = cpu / wall
    return res


def show(label: str, r: dict) -> None:
    split = ", ".join(f"{k} {r[k]:.1f}" for k in PHASES)
    rate = r["slice"] / (r["period"] * 1e-6)
    print(f"{label}: period {r['period']:.1f} us ({split}); {r['ticking']:.0f} of {r['slice']} brains tick; "
          f"{rate:,.0f} robot-ticks/s per thread at the median period; CPU/wall {r['cpu_share']:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--warm", type=float, default=600.0, help="simulated seconds before the profile (default 600)")
    ap.add_argument("--chunks", type=int, default=8, help="chunks of 250 periods profiled (default 8)")
    ap.add_argument("--against", metavar="REV", help="also commit REV, alternating fresh processes")
    ap.add_argument("--repeats", type=int, default=2, help="with --against: runs per tree (default 2)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # --against's child
    args = ap.parse_args(argv)
    if args.json:
        print(json.dumps(profile(args.warm, args.chunks)))
        return 0
    print(f"# {machine_line()}")
    print(f"# phase split of run_periods, one thread's slice, after {args.warm:.0f} s of the paper's set-up at 1024 "
          "robots; medians over the periods, us")
    if not args.against:
        show("this tree", profile(args.warm, args.chunks))
        print(load_after())
        return 0
    from sensor_overhead import REPO, worktree

    trees = {"old": worktree(args.against) / "src", "new": REPO / "src"}
    for i in range(args.repeats):
        for side in ("old", "new"):
            env = dict(os.environ, PYTHONPATH=str(trees[side]))
            done = subprocess.run([sys.executable, __file__, "--json", "--warm", str(args.warm), "--chunks",
                                   str(args.chunks)], env=env, capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit(f"the {side} tree's profile failed:\n{done.stderr[-4000:]}")
            show(f"{side} ({args.against if side == 'old' else 'this tree'}) run {i + 1}",
                 json.loads(done.stdout.strip().splitlines()[-1]))
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
