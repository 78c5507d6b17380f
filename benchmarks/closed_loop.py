"""Closed-loop robot-ticks per second: Worminator vs Brian2 running the same brain rule.

A robot-tick is one brain period (0.2 s, the LDS-01's scan rate) of one robot with all of
it: sensing (frontal laser beams against the ring), the brain's tick, the motor map and the
physics. Both sides use the same connectome (bundled celegans), the same body (Worminator's
``World``: arena, scanner, sensor map, ``differential`` motor map, exact kinematics, seeds)
and the same brain rule: busbice's order-free ("synchronous") variant, the one Brian2 can
express (it has no sweep-order reset). Per tick, with the state a at the start of the tick:

1. F = cells that may fire (not muscles) with |a| > 30 (Brian2: the threshold);
2. the robot's electrode set (chosen by its sensor map) delivers its cells' out-weights to
   every cell not in F (Brian2: an electrode group whose synapses run right after the
   threshold, before the reset);
3. cells in F restart from 0 (Brian2: the reset, moved before the synapses); then every
   cell in F delivers its out-weights to every target (Brian2: the synapses);
4. motor readout: L and R = sums over the left/right muscle lists, then both lists are set
   to 0; the World turns (L, R) into wheel speeds (Brian2: a network_operation at the end
   of the step; another at its start senses and switches the electrode group's cells on).

Worminator runs ``ClosedLoop`` with ``order="synchronous"``. Before timing, the two loops
run side by side tick by tick and every accumulator of every robot is compared after every
tick (and the motor sums and the poses); every timed run is then checked too (the motor
sums of every robot at every tick and the final poses), and a ratio is printed only where
they agree. Both sides get the same repeats; medians with min-max are printed.

What the ratio measures: the wall time of the same closed-loop work (the same robot-ticks,
the same numbers out), Brian2's runtime modes (numpy, cython; ``cpp_standalone`` cannot
call Python during a run) over Worminator's ``ClosedLoop.run``. The body is the same code
on both sides; on Brian2's side the coupling goes through Python every step (the two
network_operations touch only the electrode and motor cells, never the whole state).

Also printed, Worminator alone (no peer: Brian2 cannot pause a brain during a motor
program): the paper's set-up (file order, Busbice's motor programs) and the project's
targets (1024 robots for whole 10-minute runs; one robot for one simulated hour). Needs
the benchmark environment (``bash benchmarks/setup_env.sh``):

    .venv-bench/bin/python benchmarks/closed_loop.py [--quick] [--robots 1 64] [--repeats 5]
    python benchmarks/closed_loop.py --targets-only     # the targets alone (any environment)
    python benchmarks/closed_loop.py --targets-only --against REV [--repeats 3]

``--against REV``: the 1024-robot target, this tree and commit REV (a git worktree under
/tmp, as ``sensor_overhead.py`` makes) side by side: fresh processes, alternating old and
new, the same repeats each; wall and process-CPU robot-ticks/s, medians (min-max), and
the ratio only where both trees gave the same poses (a digest of every robot's pose at
every tick).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _brian2_busbice import busbice_groups  # noqa: E402
from _common import Timer, load_after, machine_line, ratio  # noqa: E402

MODES = ("numpy", "cython")
#: simulated seconds per timed run, by robot count: the same on both sides, long enough that
#: Brian2's fixed cost per run() call (~0.1-0.2 s: a gc.collect and its checks) is amortised
DURATION_S = {1: 600.0, 64: 60.0, 1024: 20.0}


def loop_config(n_robots: int, duration_s: float, order: str = "synchronous", motor_map: str = "differential"):
    from worminator.loop import LoopConfig

    return LoopConfig(n_robots=n_robots, duration_s=duration_s, order=order, motor_map=motor_map, seed=0)


class Brian2Loop:
    """B copies of the network in one Brian2 NeuronGroup, closed through a World.

    The rule is the one in the module docstring; ``compare_with`` (a ClosedLoop stepped
    alongside) makes every tick compare the whole state, else only the motor sums are kept
    (``motor_left``/``motor_right``: (ticks, B)).
    """

    def __init__(self, network, config, target: str) -> None:
        import brian2 as b2

        from worminator.body.world import World

        b2.start_scope()
        b2.prefs.codegen.target = target
        b2.prefs.logging.console_log_level = "WARNING"
        self.world = world = World(config.n_robots, arena=config.arena, robot=config.robot, scanner=config.scanner,
                                   sensor_map=config.sensor_map, motor_map=config.motor_map, seed=config.seed)
        self.seed = config.seed
        self.dt_s = dt_s = world.scanner.period_s
        n, B = network.n_cells, config.n_robots
        dt = dt_s * b2.second
        # electrodes: one cell per (robot, outcome); its synapses are the out-edges of the
        # outcome's neurons (a neuron named once per set, as the engine counts it)
        sets = [np.array([network.index[c] for c in names if c in network.index], np.int64)
                for names in world.sensor_map.outcome_neurons]
        K = self.n_outcomes = len(sets)
        # busbice's synchronous rule in Brian2 (_brian2_busbice: the groups and their order
        # in the step, shared with learn_generation.py)
        cells, syn, electrodes, stim, stim_edge = busbice_groups(b2, network, B, sets, dt)
        syn.w = np.tile(network.weight.astype(np.float64), B)
        stim.w = np.tile(network.weight[stim_edge].astype(np.float64), B)

        # the arrays Brian2's runtime code works on (no copies through the group's views)
        self.v = cells.variables["v"].get_value()
        switch = electrodes.variables["on"].get_value()
        left, right = network.readout.left, network.readout.right
        base = (np.arange(B) * n)[:, None]
        left_idx, right_idx = (base + left[None, :]).ravel(), (base + right[None, :]).ravel()
        reset_idx = (base + np.union1d(left, right)[None, :]).ravel()
        self.compare_with = None
        self.mismatch: str | None = None
        self._t = 0
        self.motor_left = self.motor_right = np.zeros((0, B), np.int64)

        @b2.network_operation(dt=dt, when="start", name="sense")
        def sense():
            ticked = ~world.busy
            if not ticked.all():
                raise RuntimeError("a robot is busy: the Brian2 brain cannot pause (use the differential motor map)")
            outcome = world.sense(mask=ticked)
            switch[:] = False
            hit = np.flatnonzero(outcome >= 0)
            switch[hit * K + outcome[hit]] = True

        @b2.network_operation(dt=dt, when="end", name="act")
        def act():
            v = self.v
            ml = np.rint(v[left_idx].reshape(B, -1).sum(axis=1)).astype(np.int64)
            mr = np.rint(v[right_idx].reshape(B, -1).sum(axis=1)).astype(np.int64)
            v[reset_idx] = 0.0
            world.act(ml, mr, np.ones(B, bool), dt_s=dt_s)
            t = self._t
            if t < self.motor_left.shape[0]:
                self.motor_left[t], self.motor_right[t] = ml, mr
            self._t = t + 1
            if self.compare_with is not None and self.mismatch is None:
                self.mismatch = _compare_tick(t, self, self.compare_with, ml, mr)

        self.net = b2.Network(cells, syn, electrodes, stim, sense, act)
        self.net.run(0 * b2.second)  # code generation (cython: compilation) outside the timings

    def reset(self, n_ticks: int) -> None:
        self.world.reset(seed=self.seed)
        self.v[:] = 0.0
        self._t = 0
        self.motor_left = np.zeros((n_ticks, self.world.n_robots), np.int64)
        self.motor_right = np.zeros_like(self.motor_left)

    def run(self, n_ticks: int) -> None:
        import brian2 as b2

        self.net.run(n_ticks * self.dt_s * b2.second)
        if self._t != n_ticks:
            raise RuntimeError(f"Brian2 ran {self._t} steps, not {n_ticks}")


def _compare_tick(t, brian, loop, ml, mr) -> str | None:
    """Step the Worminator loop once and compare everything after tick t; a message if not equal."""
    loop.step()
    ours = loop.sim.state
    theirs = brian.v.reshape(ours.shape)
    if not np.array_equal(ours, theirs):
        b, c = np.argwhere(ours != theirs)[0]
        return (f"tick {t}: accumulator of {loop.network.cells[c]} in robot {b}: "
                f"Worminator {ours[b, c]}, Brian2 {theirs[b, c]:g}")
    if not (np.array_equal(loop.motor_left, ml) and np.array_equal(loop.motor_right, mr)):
        return f"tick {t}: motor sums differ"
    if not (np.array_equal(loop.world.x_m, brian.world.x_m) and np.array_equal(loop.world.y_m, brian.world.y_m)):
        return f"tick {t}: robot positions differ"
    return None


def check_tick_by_tick(brian: Brian2Loop, n_robots: int, n_ticks: int) -> str | None:
    """Both loops side by side for n_ticks, every accumulator compared after every tick."""
    from worminator.loop import ClosedLoop

    loop = ClosedLoop(loop_config(n_robots, n_ticks * brian.dt_s))
    brian.reset(n_ticks)
    brian.compare_with = loop
    try:
        brian.run(n_ticks)
    finally:
        brian.compare_with = None
    return brian.mismatch


def time_worminator(config, repeats: int):
    """(Timer, last Trajectories) of ClosedLoop.run, a warm-up run excluded."""
    from worminator.loop import ClosedLoop

    loop = ClosedLoop(config)
    loop.run(2.0)  # compiles or loads the kernels
    timer, traj = Timer(), None
    for _ in range(repeats):
        loop.reset()
        with timer:
            traj = loop.run()
    return timer, traj


def time_brian2(brian: Brian2Loop, traj, repeats: int) -> tuple[Timer, bool]:
    """(Timer, agree): every repeat's motor sums (all robots, all ticks) and final poses
    compared with Worminator's run."""
    n_ticks = traj.n_ticks
    timer, agree = Timer(), True
    for _ in range(repeats):
        brian.reset(n_ticks)
        with timer:
            brian.run(n_ticks)
        agree &= bool(np.array_equal(brian.motor_left, traj.motor_left)
                      and np.array_equal(brian.motor_right, traj.motor_right)
                      and np.array_equal(brian.world.x_m, traj.x_m[-1])
                      and np.array_equal(brian.world.y_m, traj.y_m[-1]))
    return timer, agree


def target_runs() -> dict:
    """The 1024-robot target's two runs in this process: {label: {wall_s, cpu_s, work,
    ticked, digest}} (CPU: the process's, all threads)."""
    import numpy as np

    from worminator.loop import ClosedLoop

    loop = ClosedLoop(loop_config(1024, 600.0, order="file", motor_map="busbice"))
    loop.run(2.0)
    loop.reset()
    out = {}
    for label in ("first 10 minutes", "next 10 minutes"):
        t0, c0 = time.perf_counter(), time.process_time()
        traj = loop.run(600.0)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        h = hashlib.sha256()
        for a in (traj.x_m, traj.y_m, traj.heading_rad):
            h.update(np.ascontiguousarray(a).tobytes())
        out[label] = {"wall_s": wall, "cpu_s": cpu, "work": 1024 * traj.n_ticks, "ticked": float(traj.ticked.mean()),
                      "digest": h.hexdigest()[:16]}
    return out


def targets_against(rev: str, repeats: int, src: Path | None = None) -> None:
    """The 1024-robot target, commit ``rev`` and this tree (or the source folder ``src``)
    side by side (see the module doc)."""
    from sensor_overhead import REPO, worktree

    trees = {"old": worktree(rev) / "src", "new": src or REPO / "src"}
    runs: dict = {"old": [], "new": []}
    for _ in range(repeats):
        for side in ("old", "new"):  # alternating, so both meet the same load
            env = dict(os.environ, PYTHONPATH=str(trees[side]))
            done = subprocess.run([sys.executable, __file__, "--targets-json"], env=env, capture_output=True,
                                  text=True)
            if done.returncode != 0:
                sys.exit(f"the {side} tree's run failed:\n{done.stderr[-4000:]}")
            runs[side].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"# 1024 robots, paper's set-up: {rev} (old) against this tree (new), {repeats} runs each, alternating; "
          "robot-ticks/s median (min-max), wall and per CPU-second of the process")
    for label in ("first 10 minutes", "next 10 minutes"):
        rates = {}
        for side in ("old", "new"):
            rs = [r[label] for r in runs[side]]
            wall = sorted(r["work"] / r["wall_s"] for r in rs)
            cpu = sorted(r["work"] / r["cpu_s"] for r in rs)
            rates[side] = (statistics.median(wall), statistics.median(cpu))
            print(f"{label}, {side}: {rates[side][0]:,.0f} ({wall[0]:,.0f}-{wall[-1]:,.0f}) wall; "
                  f"{rates[side][1]:,.0f} ({cpu[0]:,.0f}-{cpu[-1]:,.0f}) per CPU-s; {rs[0]['ticked']:.0%} tick")
        digests = {r[label]["digest"] for side in runs for r in runs[side]}
        if len(digests) != 1:
            print(f"{label}: the trees' poses DIFFER: no ratio")
            continue
        print(f"{label}: new/old {rates['new'][0] / rates['old'][0]:.2f}x wall, "
              f"{rates['new'][1] / rates['old'][1]:.2f}x per CPU-s (same poses in every run)")


def project_targets() -> None:
    """Worminator alone: the paper's set-up at 1024 robots over whole 10-minute runs, and
    one robot-hour (no peer can run this loop: brains pause during motor programs)."""
    from worminator.loop import ClosedLoop

    # robots started identically tick in step at first (cheap periods, while most brains
    # wait for their motor program), then drift apart: the first 10 minutes from the start,
    # the next going on from where the first ended (desynchronised)
    loop = ClosedLoop(loop_config(1024, 600.0, order="file", motor_map="busbice"))
    loop.run(2.0)
    loop.reset()
    for label in ("first 10 minutes", "next 10 minutes"):
        t0 = time.perf_counter()
        traj = loop.run(600.0)
        wall = time.perf_counter() - t0
        rate = 1024 * traj.n_ticks / wall
        print(f"target: 1024 robots, paper's set-up, {label}: {rate:,.0f} robot-ticks/s in {wall:.2f} s "
              f"({traj.ticked.mean():.0%} of brains tick per period; target >= 3,000,000: "
              f"{'met' if rate >= 3e6 else 'NOT met'})")
    timer, _ = time_worminator(loop_config(1, 3600.0, order="file", motor_map="busbice"), 3)
    print(f"target: one robot-hour at 5 Hz (18000 robot-ticks, paper's set-up): {timer.seconds()} (target < 1 s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=list(DURATION_S))
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--repeats", type=int, help="timed runs per side (default 5; 3 with --quick or --against)")
    ap.add_argument("--check-ticks", type=int, default=50, help="ticks compared accumulator by accumulator")
    ap.add_argument("--quick", action="store_true", help="3 repeats, shorter runs, no target runs")
    ap.add_argument("--against", metavar="REV", help="with --targets-only: the 1024-robot target, commit REV "
                    "and this tree side by side (--repeats runs each)")
    ap.add_argument("--src", type=Path, help="with --against: the source folder run as 'new' (default this tree's "
                    "src; e.g. a copy of this tree without a colleague's half-made change)")
    ap.add_argument("--targets-json", action="store_true", help=argparse.SUPPRESS)  # --against's child
    ap.add_argument("--targets-only", action="store_true",
                    help="only the project's targets (Worminator alone, no Brian2 needed): runs in any "
                         "environment, also with PYTHONPATH=<an older tree>/src for a side-by-side")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick or args.against else 5)
    if args.targets_json:
        print(json.dumps(target_runs()))
        return 0
    if args.targets_only and args.against:
        print("# " + machine_line())
        targets_against(args.against, repeats, args.src)
        print(load_after())
        return 0
    if args.targets_only:
        print("# " + machine_line())
        project_targets()
        print(load_after())
        return 0
    try:
        import brian2 as b2
    except ImportError:
        print("brian2 is not installed here: run with .venv-bench/bin/python (bash benchmarks/setup_env.sh)")
        return 2
    from worminator.connectome import load
    from worminator.engine import compile_network
    from worminator.models.busbice import BusbiceModel

    network = compile_network(load(), BusbiceModel(order="synchronous"), order="synchronous")
    print(f"# closed loop, busbice synchronous on both sides, differential motor map; Brian2 {b2.__version__}; "
          f"{repeats} timed runs per side, median (min-max)")
    print("# " + machine_line())
    for B in args.robots:
        duration = DURATION_S.get(B, 20.0) / (4 if args.quick else 1)
        config = loop_config(B, duration)
        ours, traj = time_worminator(config, repeats)
        work = B * traj.n_ticks
        print(f"B={B:5d}, {traj.n_ticks} ticks: Worminator {ours.rate(work)} robot-ticks")
        for mode in args.modes:
            brian = Brian2Loop(network, config, mode)
            mismatch = check_tick_by_tick(brian, B, min(args.check_ticks, traj.n_ticks))
            if mismatch:
                print(f"B={B:5d}  Brian2 {mode}: DISAGREES with Worminator ({mismatch}); not timed")
                continue
            theirs, agree = time_brian2(brian, traj, repeats)
            print(f"B={B:5d}  Brian2 {mode:6s}: {theirs.rate(work)} robot-ticks; every accumulator equal for "
                  f"{min(args.check_ticks, traj.n_ticks)} ticks, timed runs' motor sums and poses "
                  f"{'equal' if agree else 'DIFFER'}; Worminator is {ratio(theirs, ours, agree)} faster")
    print("# ratio: Brian2's wall time over Worminator's for the same robot-ticks (same rule, same body, same "
          "numbers out): brain plus coupling, the body's cost on both sides")
    for B in args.robots:  # the paper's set-up, ours only (Brian2 cannot pause a brain)
        duration = DURATION_S.get(B, 20.0) / (4 if args.quick else 1)
        timer, traj = time_worminator(loop_config(B, duration, order="file", motor_map="busbice"), repeats)
        print(f"B={B:5d}  Worminator, paper's set-up (file order, Busbice's motor programs; no peer): "
              f"{timer.rate(B * traj.n_ticks)} robot-ticks ({traj.ticked.mean():.0%} of brains tick)")
    if not args.quick:
        project_targets()
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
