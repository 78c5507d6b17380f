"""``worminator experiment paper-variants`` end to end, beside the same work one simulation at a time.

    python benchmarks/paper_variants.py [--workers 2] [--sample 2] [--figure3-all] [--json out.json]

Batched: the whole preset (every variant x condition, the population candidates, Figure 3's
independent draws, the report) in a fresh process, ``--workers`` worker processes; wall and
CPU time. The target is under 5 minutes on a 2-core machine. ``--figure3-all``: Figure 3's
draws on every variant (``paper-variants --figure3-all``), on both sides.

One simulation at a time: the same robot runs, each its own closed loop of one robot, one
after the other in one process. Not all are run (that would take much longer): per run
set-up (motor map, brain period, network, contact; the robot profile and scanner as the
jobs give them), ``--sample`` single-robot runs are timed (after one untimed warm-up per
set-up), and the median is multiplied by that set-up's robot-run count in the plan. The
figure printed is that extrapolation, and says so.

Agreement, checked in this run before the ratio is printed: robot 0 of a job run alone
gives the same measures as robot 0 of the job's batched run (a robot's rollout depends on
its run seed and index only), for the first sampled job of every set-up: counts exactly,
float measures to a relative 1e-12 (numpy sums a one-robot column in another order).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import load_after, load_average, machine_line  # noqa: E402

TARGET_S = 300.0


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def batched(out: Path, workers: int, figure3_all: bool = False) -> tuple[float, float, str]:
    cmd = [sys.executable, "-m", "worminator.cli", "experiment", "paper-variants", "--out", str(out),
           "--no-progress", "--workers", str(workers)] + (["--figure3-all"] if figure3_all else [])
    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"worminator experiment paper-variants failed:\n{done.stderr}")
    return wall, _children_cpu_s() - cpu0, done.stdout


def _setup(job) -> tuple:
    c = job.config
    return (c["motor_map"], c["brain_dt_s"], Path(str(c["source"])).name, c["contact"])


def one_at_a_time(sample: int, figure3_all: bool = False) -> tuple[float, dict, bool, list[str]]:
    """(extrapolated s, per set-up figures, agreement, disagreements)."""
    import dataclasses

    import numpy as np

    from worminator.experiments import populations as P
    from worminator.experiments.spec import load_preset
    from worminator.experiments.variants import Job, plan, run_job, variant_jobs

    spec = load_preset("paper-variants")
    analysis = spec.analysis.to_dict()
    with tempfile.TemporaryDirectory() as tmp:
        _, variants, pops = plan(spec)
        if figure3_all:  # as paper-variants --figure3-all: the draws on every variant
            pops = dataclasses.replace(pops, figure3=dataclasses.replace(pops.figure3, only={}))
        jobs = variant_jobs(spec, variants, Path(tmp)) + P.population_jobs(spec, pops, variants, Path(tmp))
        groups: dict[tuple, list] = defaultdict(list)
        for j in jobs:
            groups[_setup(j)].append(j)
        total, rows, bad = 0.0, {}, []
        for setup, members in groups.items():
            robot_runs = sum(int(j.config["n_robots"]) for j in members)
            times = []
            for k, j in enumerate(members[: sample + 1]):
                single = Job(j.key, {**j.config, "n_robots": 1}, j.perturbations, j.seed)
                t0 = time.perf_counter()
                _, alone = run_job(single, analysis)
                dt = time.perf_counter() - t0
                if k == 0:  # the warm-up (its network compiled, its kernels loaded): check, untimed
                    _, batch = run_job(j, analysis)
                    for name, v in alone.items():
                        a, b = np.asarray(v)[:1], np.asarray(batch[name])[:1]
                        # integer counts exactly; float measures to 1e-12: numpy sums a (ticks, 1)
                        # and a (ticks, 10) column in another order (pairwise summation)
                        same = (np.array_equal(a, b) if a.dtype.kind in "iub"
                                else np.allclose(a, b, rtol=1e-12, atol=0, equal_nan=True))
                        if not same:
                            bad.append(f"{setup} {j.key} {name}: alone {a!r} batched {b!r}")
                    continue
                times.append(dt)
            per = statistics.median(times) if times else float("nan")
            rows[setup] = {"robot_runs": robot_runs, "timed": len(times), "median_s": per,
                           "extrapolated_s": per * robot_runs}
            total += per * robot_runs
    return total, rows, not bad, bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the batched run (default 2)")
    ap.add_argument("--sample", type=int, default=2, help="timed single-robot runs per set-up (default 2)")
    ap.add_argument("--figure3-all", action="store_true", help="Figure 3's draws on every variant, both sides")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    print(machine_line(), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu, stdout = batched(Path(tmp) / "out", args.workers, args.figure3_all)
    print(f"batched ({args.workers} worker processes, fresh process, end to end with the report): "
          f"{wall:.1f} s wall, {cpu:.1f} s CPU; load average now {load_average()}", flush=True)
    line = next((x for x in stdout.splitlines() if " runs (" in x), "")
    print(f"  {line}")
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    t0 = time.perf_counter()
    extrapolated, rows, agree, bad = one_at_a_time(args.sample, args.figure3_all)
    spent = time.perf_counter() - t0
    print(f"one simulation at a time, EXTRAPOLATED from {sum(r['timed'] for r in rows.values())} timed single-robot "
          f"runs ({args.sample} per set-up, {len(rows)} set-ups; {spent:.0f} s spent here):")
    for setup, r in sorted(rows.items(), key=lambda kv: -kv[1]["extrapolated_s"]):
        print(f"  {setup}: {r['robot_runs']} robot runs x {r['median_s'] * 1e3:.0f} ms = {r['extrapolated_s']:.0f} s")
    print(f"  total: {extrapolated:.0f} s ({extrapolated / 60:.1f} min)")
    if agree:
        print(f"robot 0 alone == robot 0 of its batched run, every set-up checked: ratio {extrapolated / wall:.1f}x "
              f"(extrapolated one-at-a-time wall / batched wall); by CPU {extrapolated / cpu:.1f}x "
              f"(one process one-at-a-time vs the batched run's {cpu:.0f} CPU s over its processes)")
    else:
        print("no ratio: results disagree:\n  " + "\n  ".join(bad))
    verdict = "met" if wall < TARGET_S else "NOT met"
    print(f"target: under {TARGET_S:.0f} s on 2 cores: {verdict} here ({wall:.0f} s)")
    print(load_after())
    if args.json:
        args.json.write_text(json.dumps({"batched_wall_s": wall, "batched_cpu_s": cpu, "workers": args.workers,
                                         "one_at_a_time_extrapolated_s": extrapolated, "agree": agree,
                                         "setups": {str(k): v for k, v in rows.items()}}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
