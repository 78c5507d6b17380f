"""The act phase of the 1024-robot closed loop alone, replayed: old commit vs this tree.

The paper's set-up at 1024 robots runs ``--warm`` simulated seconds (600: desynchronised),
the World's state is copied, and ``--periods`` more periods run as usual (their trajectory
records which brains ticked and their motor sums). Then the copy is put back and the same
periods are replayed in one compiled loop of the World's own kernels: sense (which draws
from the robots' streams, so it must run too) and act, fed the recorded motor sums. The act
calls are timed by the cycle counter (their sum, converted to seconds by the wall clock
around the loop), and the replay must end at the recorded poses (else no figure).

    python benchmarks/act_replay.py [--warm 600] [--periods 500] [--rounds 5]
    python benchmarks/act_replay.py --against REV [--repeats 3]   # REV and this tree, alternating

One thread; the figures are ns of act per robot-period (cycle counter: wall time, swayed
by preemption on a shared machine) and, with ``--ab``, the whole replay's thread CPU time
per robot-period (sense and act; sense is the same code on both sides), medians over
``--rounds`` replays.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import load_after, machine_line  # noqa: E402

#: the World arrays sense and act change (restored before each replay)
STATE = ("x_m", "y_m", "heading_rad", "_cos_h", "_sin_h", "_gap_lb", "v_mps", "omega_radps", "contact",
         "x_odom_m", "y_odom_m", "heading_odom_rad", "_cos_odom", "_sin_odom", "v_odom_mps", "omega_odom_radps",
         "outcome", "streams", "_busy", "readings", "_prev", "_count", "observed", "fire_choice")


def _replayer(sense, act):
    from closed_loop_phases import _rdtsc
    from numba import njit

    from worminator.body.records import as_args

    rdtsc = _rdtsc()

    @njit(nogil=True)
    def replay(ml, mr, busy, buf, dt, sense_state, act_state, cycles):
        b = busy.shape[0]
        tk = np.zeros(b, np.bool_)
        no = np.zeros(b, np.bool_)
        lf = np.zeros(b)
        rf = np.zeros(b)
        total = np.int64(0)
        for p in range(ml.shape[0]):
            for k in range(b):
                tk[k] = not busy[k]
                lf[k] = ml[p, k]
                rf[k] = mr[p, k]
            sense(tk, buf, *as_args(sense_state))
            c0 = rdtsc()
            act(lf, rf, tk, no, True, dt, *as_args(act_state))
            total += rdtsc() - c0
        cycles[0] = total

    return replay


def old_act(rev: str):
    """Commit ``rev``'s act_kernel, compiled in this process from its sources: its
    body/kinematics.py loaded as a module of its own, and its act_kernel's source run
    against it (everything else from this tree), so that old and new act alternate in
    one process on the same replayed inputs."""
    import importlib.util
    import inspect
    import re

    from numba import njit
    from sensor_overhead import worktree

    from worminator.body import world

    root = worktree(rev) / "src" / "worminator" / "body"
    spec = importlib.util.spec_from_file_location("_old_kinematics", root / "kinematics.py")
    kin = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(kin)
    src = (root / "world.py").read_text()
    src = src[src.index("def act_kernel("):]
    src = src[:re.search(r"\n(?=\S)", src).start()] + "\n"
    ns = dict(vars(world))
    ns.update({k: v for k, v in vars(kin).items() if not k.startswith("__")})
    exec(src, ns)  # noqa: S102 - the old commit's own act_kernel
    del inspect
    return njit(nogil=True)(ns["act_kernel"])


def profile(warm_s: float, n_periods: int, rounds: int, against: str | None = None) -> dict:
    from worminator.loop import ClosedLoop, LoopConfig

    loop = ClosedLoop(LoopConfig(n_robots=1024, duration_s=warm_s, order="file", motor_map="busbice", seed=0))
    loop.run(warm_s)
    w = loop.world
    assert loop._substeps == 1, "the replay drives one physics step per period"
    saved = {k: getattr(w, k).copy() for k in STATE}
    prog = w.motor.prog.copy()
    traj = loop.run(n_periods * loop.brain_dt_s)
    want = (traj.x_m[-1].copy(), traj.y_m[-1].copy(), traj.heading_rad[-1].copy(), traj.x_odom_m[-1].copy())
    ml = traj.motor_left.astype(np.float64)
    mr = traj.motor_right.astype(np.float64)
    sides = {"new": _replayer(w.sense_entry, w.act_entry)}
    if against:
        sides = {"old": _replayer(w.sense_entry, old_act(against)), **sides}
    cycles = np.zeros(1, np.int64)
    buf = np.empty(w.beam_buffer_size)
    samples = {side: [] for side in sides}
    cpu_ns = {side: [] for side in sides}  # the whole replay's (sense and act) thread CPU time
    for r, side in [(r, side) for r in range(rounds + 1) for side in sides]:  # round 0 compiles
        replay = sides[side]
        for k, a in saved.items():
            getattr(w, k)[...] = a
        w.motor.prog[...] = prog
        t0, cpu0 = time.perf_counter(), time.thread_time()
        c_start = _cycles_now()
        replay(ml, mr, w._busy, buf, loop.physics_dt_s, w.sense_state(), w.act_state(), cycles)
        wall, c_all = time.perf_counter() - t0, _cycles_now() - c_start
        cpu = time.thread_time() - cpu0
        got = (w.x_m, w.y_m, w.heading_rad, w.x_odom_m)
        if not all(np.array_equal(a, b) for a, b in zip(got, want, strict=True)):
            sys.exit("the replay did not end at the recorded poses")
        if r:
            samples[side].append(cycles[0] / c_all * wall / (n_periods * w.n_robots) * 1e9)
            cpu_ns[side].append(cpu / (n_periods * w.n_robots) * 1e9)
    return {"act_ns": samples["new"], "old_act_ns": samples.get("old", []), "cpu_ns": cpu_ns["new"],
            "old_cpu_ns": cpu_ns.get("old", []), "ticked": float(traj.ticked.mean()),
            "digest": float(np.sum(want[0]) + np.sum(want[3]))}


def _cycles_now() -> int:
    from numba import njit

    global _NOW
    if "_NOW" not in globals():
        from closed_loop_phases import _rdtsc

        rdtsc = _rdtsc()

        @njit
        def now():
            return rdtsc()

        _NOW = now
    return int(_NOW())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--warm", type=float, default=600.0)
    ap.add_argument("--periods", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--against", metavar="REV", help="commit REV's act as well, in fresh processes")
    ap.add_argument("--ab", metavar="REV", help="commit REV's act_kernel compiled in the same process, "
                    "alternating rounds with this tree's on the same inputs")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[1] / "src",
                    help="the source folder measured as 'new' (default this tree's src)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.json:
        print(json.dumps(profile(args.warm, args.periods, args.rounds, args.ab)))
        return 0
    print(f"# {machine_line()}")
    print(f"# act phase replayed: 1024 robots after {args.warm:.0f} s of the paper's set-up, {args.periods} periods, "
          "one thread; ns of act per robot-period, median (min-max) over the rounds")
    trees = {"new": args.src}
    if args.against:
        from sensor_overhead import worktree

        trees = {"old": worktree(args.against) / "src", **trees}
    res: dict = {s: [] for s in trees}
    for _ in range(args.repeats if args.against else 1):
        for side, src in trees.items():
            env = dict(os.environ, PYTHONPATH=str(src), NUMBA_NUM_THREADS="1")
            done = subprocess.run([sys.executable, __file__, "--json", "--warm", str(args.warm), "--periods",
                                   str(args.periods), "--rounds", str(args.rounds)]
                                  + (["--ab", args.ab] if args.ab else []), env=env, capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit(f"the {side} tree's replay failed:\n{done.stderr[-4000:]}")
            r = json.loads(done.stdout.strip().splitlines()[-1])
            res[side].append(r)
            s = sorted(r["act_ns"])
            print(f"{side}: {statistics.median(s):.1f} ({s[0]:.1f}-{s[-1]:.1f}) ns per robot-period; "
                  f"{r['ticked']:.0%} tick", flush=True)
            if r["old_act_ns"]:
                o = sorted(r["old_act_ns"])
                print(f"  {args.ab}'s act_kernel, same process, alternating: {statistics.median(o):.1f} "
                      f"({o[0]:.1f}-{o[-1]:.1f}) ns; new/old {statistics.median(o) / statistics.median(s):.2f}x "
                      "faster (both ended at the recorded poses)", flush=True)
                c, oc = sorted(r["cpu_ns"]), sorted(r["old_cpu_ns"])
                print(f"  sense + act, thread CPU per robot-period: new {statistics.median(c):.1f} "
                      f"({c[0]:.1f}-{c[-1]:.1f}) ns, old {statistics.median(oc):.1f} ({oc[0]:.1f}-{oc[-1]:.1f}) ns; "
                      f"new/old {statistics.median(oc) / statistics.median(c):.2f}x", flush=True)
    if args.against:
        if len({r["digest"] for side in res for r in res[side]}) != 1:
            print("the trees' poses differ: no ratio")
        else:
            med = {s: statistics.median(statistics.median(r["act_ns"]) for r in res[s]) for s in res}
            print(f"act new/old: {med['old'] / med['new']:.2f}x faster (same poses)")
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
