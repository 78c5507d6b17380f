"""The compiled closed loop before and after the sensor plug-ins (issue 11): old commit vs now.

    python benchmarks/sensor_overhead.py [--old b9fd36f] [--robots 1 64 1024] [--duration 120] [--repeats 3]
                                         [--desync 600]

Checks out ``--old`` (default b9fd36f, the compiled closed loop before sensors, worlds,
robots and contact models were added) into a git worktree under /tmp (``git worktree add
--detach``, kept for later runs) and runs the paper's set-up (bundled celegans, busbice in
file order, Busbice's motor programs, the 9.5 m ring, the paper's laser map) with
``ClosedLoop.run`` in fresh processes: the old tree (``PYTHONPATH=<worktree>/src``) and this
one, with the same seed, robot count, duration and number of timed runs, each process
warmed by one untimed run (numba compiles or loads its cache; the old tree's cache lives in
its worktree). This tree runs twice:

* ``paper``: the same set-up;
* ``paper + every sensor``: a sensor map that also reads every registered sensor beyond the
  laser every period (one binding per sensor on its first reading, at a threshold no
  reading reaches, sensor noise off), so the composed sensing kernel, the observables and
  their trajectory columns all run while the brains get exactly the paper's electrode
  sets. (The laser's own reading is the paper's laser stage already; a ``laser`` binding
  would draw range noise from the robots' streams and so change the rollout.)

``--desync S`` first runs S simulated seconds untimed and then times runs that each go on
from where the last ended: robots started together tick in step at first (cheap periods,
while most brains wait for their motor program) and drift apart later, which is the
steady state of a long run (issue 11's target is stated desynchronised).

All three must give the same poses (x, y, heading of every robot at every tick, compared
by digest in this run) before a ratio is printed; robot-ticks/s are medians (min-max) over
the timed runs, and under each row the same work per CPU-second of the process (its threads
together; steadier than wall time when other jobs share the machine).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import load_after, machine_line  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

#: the child process: one set-up, timed; prints a JSON line
CHILD = r'''
import hashlib, json, sys, time
import numpy as np
from worminator.loop import ClosedLoop, LoopConfig
args = json.loads(sys.argv[1])
kw = dict(n_robots=args["robots"], duration_s=args["duration"], seed=args["seed"])
if args["sensors"]:
    from worminator.body.sensor_map import Binding, SensorMap, load_sensor_map
    from worminator.body.sensors import get_sensor, sensor_names
    binds = tuple(Binding(f"read-{n}", n, get_sensor(n).columns[0], ("AWCL",), above=1e300)
                  for n in sensor_names() if n != "laser")
    opts = {n: {"noise_sd": 0.0} for n in sensor_names() if "noise_sd" in get_sensor(n).options}
    kw["sensor_map"] = load_sensor_map("paper").combine(SensorMap((), "food", (), 0.0, "every-sensor", "", binds, opts))
loop = ClosedLoop(LoopConfig(**kw))
loop.run()  # untimed: compiles or loads the kernels
if args["desync"] > 0:
    loop.reset()
    loop.run(args["desync"])  # untimed: the robots drift apart from their common start
samples, cpu = [], []
for _ in range(args["repeats"]):
    if args["desync"] <= 0:
        loop.reset()
    t0, c0 = time.perf_counter(), time.process_time()
    traj = loop.run()  # desynchronised: each timed run goes on from where the last ended
    samples.append(time.perf_counter() - t0)
    cpu.append(time.process_time() - c0)
h = hashlib.sha256()
for a in (traj.x_m, traj.y_m, traj.heading_rad):
    h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"samples": samples, "cpu": cpu, "work": int(traj.n_ticks * traj.n_robots), "digest": h.hexdigest()[:16],
                  "observed": int(getattr(traj, "observed", np.zeros((0, 0, 0))).shape[2])}))
'''


def worktree(commit: str) -> Path:
    """A worktree of ``commit`` under the temporary folder (made once, reused)."""
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short=10", commit], check=True,
                         capture_output=True, text=True).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"worminator-old-{sha}"
    if not (path / "src" / "worminator").is_dir():
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), sha], check=True,
                       capture_output=True, text=True)
    return path


def run_child(src: Path, robots: int, duration: float, repeats: int, seed: int, sensors: bool,
              desync_s: float = 0.0) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    arg = json.dumps({"robots": robots, "duration": duration, "repeats": repeats, "seed": seed, "sensors": sensors,
                      "desync": desync_s})
    done = subprocess.run([sys.executable, "-c", CHILD, arg], env=env, capture_output=True, text=True, cwd=src.parent)
    if done.returncode != 0:
        sys.exit(f"run in {src} failed:\n{done.stderr[-4000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def rate(res: dict) -> str:
    r = sorted(res["work"] / s for s in res["samples"])
    return f"{statistics.median(r):,.0f} ({r[0]:,.0f}-{r[-1]:,.0f})"


def cpu_rate(res: dict) -> str:
    """robot-ticks per CPU-second of the process (all its threads), median: less swayed by
    other jobs on a shared machine than the wall-clock rate."""
    return f"{statistics.median(res['work'] / c for c in res['cpu']):,.0f}"


def ratio(new: dict, old: dict) -> str:
    """old median time / new median time, only where both gave the same poses."""
    if new["digest"] != old["digest"] or new["work"] != old["work"]:
        return "differ"  # not the same trajectories: no ratio
    return f"{statistics.median(old['samples']) / statistics.median(new['samples']):.2f}x"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="b9fd36f", help="the older commit (default b9fd36f)")
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds per timed run (default 120)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per side (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--desync", type=float, default=0.0, metavar="SECONDS",
                    help="run this many simulated seconds untimed first, then time runs that each go on from "
                         "where the last ended (robots desynchronised; default 0: every run from the start)")
    ap.add_argument("--src", type=Path, default=REPO / "src",
                    help="the source folder run as 'new' (default this tree's src)")
    args = ap.parse_args(argv)
    old = worktree(args.old) / "src"
    new = args.src
    print(machine_line())
    print(f"# old: {args.old} ({old.parent}); new: this tree; paper's set-up, seed {args.seed}, "
          f"{args.duration:g} s per run, {args.repeats} timed runs each side"
          + (f", after {args.desync:g} s untimed (desynchronised)" if args.desync > 0 else ", each from the start")
          + "; robot-ticks/s, median (min-max)")
    print(f"{'robots':>6}  {'old paper':<28} {'new paper':<28} {'new/old':>8}  {'new paper + every sensor':<28} "
          f"{'new/old':>8}")
    for n in args.robots:
        a = run_child(old, n, args.duration, args.repeats, args.seed, False, args.desync)
        b = run_child(new, n, args.duration, args.repeats, args.seed, False, args.desync)
        c = run_child(new, n, args.duration, args.repeats, args.seed, True, args.desync)
        print(f"{n:>6}  {rate(a):<28} {rate(b):<28} {ratio(b, a):>8}  {rate(c):<28} {ratio(c, a):>8}", flush=True)
        print(f"{'':>6}  per CPU-second: old {cpu_rate(a)}, new {cpu_rate(b)}, new + every sensor {cpu_rate(c)}",
              flush=True)
        if c["observed"] == 0:
            print("# warning: the every-sensor run recorded no observables", flush=True)
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
