"""The whole paper preset, end to end, against the time the paper's set-up needed.

    python benchmarks/paper_preset.py [--repeat 3] [--workers N] [--json out.json]

Runs ``worminator experiment paper`` (4 Table 1 ablation conditions + 4 weight-noise
levels, 10 robots x 600 simulated seconds each, then tables, figures PNG+SVG and the report)
in a fresh Python process, ``--repeat`` times, and prints the wall time beside the paper's:
Gazebo ran in real time, one robot after the other, so each condition took
10 robots x 10 min = 100 min. Also prints the in-process breakdown (runs vs analysis).
The target is under 10 s end to end on a small (2-core) machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 10.0


def fresh_process(out: Path, workers: int | None) -> float:
    cmd = [sys.executable, "-m", "worminator.cli", "experiment", "paper", "--out", str(out), "--no-progress"]
    if workers:
        cmd += ["--workers", str(workers)]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"worminator experiment paper failed:\n{done.stderr}")
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="fresh-process runs (default 3; the median is reported)")
    ap.add_argument("--workers", type=int, default=None, help="also pass --workers N (local Ray)")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers here")
    args = ap.parse_args()

    from worminator.experiments.runner import run_experiment
    from worminator.experiments.spec import load_preset

    spec = load_preset("paper")
    n_cond, robots, dur = len(spec.conditions), spec.robots, spec.duration_s
    n_ablation = sum(1 for c in spec.conditions if c.sweep is None)
    n_noise = n_cond - n_ablation
    paper_s = n_cond * len(spec.seeds) * robots * dur  # real time, one robot after the other

    with tempfile.TemporaryDirectory() as tmp:
        walls = [fresh_process(Path(tmp) / f"fresh{k}", args.workers) for k in range(args.repeat)]
        # in-process breakdown, numba caches and imports warm
        run_experiment(spec, Path(tmp) / "warmup", workers=args.workers)
        res = run_experiment(spec, Path(tmp) / "inproc", workers=args.workers)
        n_files = len(list((Path(tmp) / "inproc" / "figures").glob("*")))

    median = statistics.median(walls)
    cpus = os.cpu_count()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _common import machine_line

    print(f"# {machine_line()}")
    print(f"paper preset: {n_cond} conditions ({n_ablation} ablation incl. control + {n_noise} weight-noise levels) "
          f"x {robots} robots x {dur:g} s simulated = {n_cond * robots * dur:g} robot-seconds, "
          f"{n_files} figure files, tables, report; {cpus} CPUs")
    print(f"end to end, fresh process `worminator experiment paper`: median {median:.2f} s "
          f"(runs: {', '.join(f'{w:.2f}' for w in walls)} s; target < {TARGET_S:g} s: "
          f"{'met' if median < TARGET_S else 'NOT met'})")
    print(f"  in one warm process: {res.wall_s:.2f} s = runs {res.run_wall_s:.2f} s + analysis, figures, report "
          f"{res.analysis_wall_s:.2f} s")
    print(f"paper's set-up (Gazebo in real time, robots one after the other): {n_cond} conditions x {robots} robots x "
          f"{dur / 60:g} min = {paper_s / 60:g} min ({paper_s / 3600:.1f} h)")
    print(f"ratio: {paper_s / median:,.0f}x less wall time end to end ({paper_s / res.run_wall_s:,.0f}x for the "
          f"simulation alone, warm)")
    if args.json:
        args.json.write_text(json.dumps({
            "conditions": n_cond, "robots": robots, "duration_s": dur, "fresh_process_s": walls,
            "fresh_process_median_s": median, "warm_total_s": res.wall_s, "warm_runs_s": res.run_wall_s,
            "warm_analysis_s": res.analysis_wall_s, "paper_setup_s": paper_s, "ratio_end_to_end": paper_s / median,
            "cpus": cpus, "target_s": TARGET_S,
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
