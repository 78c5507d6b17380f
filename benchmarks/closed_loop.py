"""Closed-loop robot-ticks per second: Worminator vs Brian2 with a network_operation.

A robot-tick is one brain period (0.2 s, the LDS-01's scan rate) of one robot with all of
it: sensing (frontal laser beams against the ring), the brain's tick, the motor map and the
physics. Both sides use the same connectome (bundled celegans), the same body (Worminator's
``World``: the same arena, scanner, sensor map, motor map and exact kinematics) and the same
per-robot electrode sets; they differ in the brain:

- Worminator: ``ClosedLoop`` (the busbice rule, batched kernels).
- Brian2: B copies of the network as one NeuronGroup (``v`` accumulates; threshold
  ``abs(v) > 30`` where the cell may fire; reset ``v = 0``; synapses ``v_post += w``) run
  with ``dt`` = the brain period, and a ``network_operation`` doing the robot I/O every step:
  it applies the sensor map's electrode sets, reads the motor sums, and drives the World.
  Brian2 cannot express Busbice's sweep-order reset, so its brain is the order-free variant
  (the throughput comparison is what this measures; equivalence is tested elsewhere).
  ``cpp_standalone`` cannot run Python network_operations, so Brian2 runs in its runtime
  modes (numpy, cython).

The motor map is ``differential`` (every brain ticks every period) so both sides do the
same work; Worminator's default ``busbice`` map (brains pause during motor programs) is
reported beside it. Run with the benchmark environment (``bash benchmarks/setup_env.sh``):

    .venv-bench/bin/python benchmarks/closed_loop.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import load_average, machine_line

BRAIN_DT_S = 0.2


def worminator_rate(n_robots: int, duration_s: float, motor_map: str) -> tuple[float, float]:
    """(robot-ticks per second, wall seconds) of ClosedLoop.run, warm-up excluded."""
    from worminator.loop import ClosedLoop, LoopConfig

    loop = ClosedLoop(LoopConfig(n_robots=n_robots, duration_s=duration_s, motor_map=motor_map))
    loop.run(2.0)  # compile / warm caches
    loop.reset()
    t0 = time.perf_counter()
    traj = loop.run(duration_s)
    wall = time.perf_counter() - t0
    return n_robots * traj.n_ticks / wall, wall


def brian2_rate(n_robots: int, duration_s: float, target: str) -> tuple[float, float]:
    """(robot-ticks per second, wall seconds) of the Brian2 closed loop (build excluded)."""
    import brian2 as b2

    from worminator.body.world import World
    from worminator.connectome import load
    from worminator.engine import compile_network

    b2.prefs.codegen.target = target
    b2.prefs.logging.console_log_level = "WARNING"
    b2.start_scope()
    net = compile_network(load())
    n = net.n_cells
    B = n_robots
    world = World(B, motor_map="differential", seed=0)
    sets = []
    for names in world.sensor_map.outcome_neurons:
        sets.append(np.array([net.index[c] for c in names if c in net.index], np.int64))
    # electrode delivery matrix: outcome k -> summed outgoing weights of its cells (K, n)
    stim = np.zeros((len(sets), n))
    for k, cells in enumerate(sets):
        for s in cells:
            row = slice(net.indptr[s], net.indptr[s + 1])
            np.add.at(stim[k], net.post[row], net.weight[row])
    left, right = net.readout.left, net.readout.right
    may_fire = np.tile(net.populations[0].params["can_fire"], B)

    G = b2.NeuronGroup(B * n, "v : 1\ncan_fire : boolean (constant)", threshold="abs(v) > 30 and can_fire",
                       reset="v = 0", method="exact", dt=BRAIN_DT_S * b2.second)
    G.can_fire = may_fire
    S = b2.Synapses(G, G, "w : 1", on_pre="v_post += w", dt=BRAIN_DT_S * b2.second)
    offsets = np.repeat(np.arange(B) * n, net.n_edges)
    S.connect(i=np.tile(net.pre, B) + offsets, j=np.tile(net.post, B) + offsets)
    S.w = np.tile(net.weight, B)
    ticked = np.ones(B, bool)

    @b2.network_operation(dt=BRAIN_DT_S * b2.second, when="start")
    def sense_and_stimulate():
        outcome = world.sense(mask=ticked)
        v = G.v_[:].reshape(B, n)
        v += np.where(outcome[:, None] >= 0, stim[np.maximum(outcome, 0)], 0.0)
        G.v_[:] = v.ravel()

    @b2.network_operation(dt=BRAIN_DT_S * b2.second, when="end")
    def read_motors_and_drive():
        v = G.v_[:].reshape(B, n)
        lsum, rsum = v[:, left].sum(axis=1), v[:, right].sum(axis=1)
        v[:, left] = 0.0
        v[:, right] = 0.0
        G.v_[:] = v.ravel()
        world.act(lsum, rsum, ticked, dt_s=BRAIN_DT_S)

    network = b2.Network(G, S, sense_and_stimulate, read_motors_and_drive)
    network.run(2 * BRAIN_DT_S * b2.second)  # code generation and compilation
    n_ticks = int(round(duration_s / BRAIN_DT_S))
    t0 = time.perf_counter()
    network.run(n_ticks * BRAIN_DT_S * b2.second)
    wall = time.perf_counter() - t0
    return B * n_ticks / wall, wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args(argv)
    print(machine_line())
    sizes = {1: 600.0, 64: 120.0, 1024: 60.0}
    b2_sizes = {1: 60.0, 64: 20.0, 1024: 4.0}
    if args.quick:
        sizes = {k: v / 4 for k, v in sizes.items()}
        b2_sizes = {k: v / 2 for k, v in b2_sizes.items()}
    try:
        import brian2  # noqa: F401

        have_brian2 = True
    except ImportError:
        have_brian2 = False
        print("# brian2 is not installed here: run with .venv-bench/bin/python (bash benchmarks/setup_env.sh)")
    print(f"{'robots':>7} {'worminator diff.':>18} {'worminator busbice':>19} {'brian2 numpy':>14} "
          f"{'brian2 cython':>14} {'ratio vs best':>14}")
    for B, dur in sizes.items():
        ours, _ = worminator_rate(B, dur, "differential")
        ours_bb, _ = worminator_rate(B, dur, "busbice")
        theirs = {}
        if have_brian2:
            for target in ("numpy", "cython"):
                try:
                    theirs[target], _ = brian2_rate(B, b2_sizes[B], target)
                except Exception as exc:  # noqa: BLE001 - report and go on
                    print(f"# brian2 {target} at {B} robots failed: {exc}")
        best = max(theirs.values()) if theirs else float("nan")
        fmt = lambda x: f"{x:,.0f}" if x == x else "n/a"  # noqa: E731
        print(f"{B:>7} {fmt(ours):>18} {fmt(ours_bb):>19} {fmt(theirs.get('numpy', float('nan'))):>14} "
              f"{fmt(theirs.get('cython', float('nan'))):>14} {ours / best if theirs else float('nan'):>13.1f}x")
    # The target at 1024 robots is sustained throughput: robots started identically tick in
    # step at first (cheap periods, while most brains wait for their motor program), then
    # drift apart; so whole 10-minute runs, the first from the start and the second going on
    # from where the first ended (desynchronised).
    from worminator.loop import ClosedLoop, LoopConfig

    loop = ClosedLoop(LoopConfig(n_robots=1024, motor_map="busbice"))
    loop.run(2.0)
    loop.reset()
    for label in ("first 10 minutes", "next 10 minutes"):
        t0 = time.perf_counter()
        traj = loop.run(600.0)
        wall = time.perf_counter() - t0
        rate = 1024 * traj.n_ticks / wall
        print(f"1024 robots, busbice motor map, {label}: {rate:,.0f} robot-ticks/s in {wall:.2f} s "
              f"({traj.ticked.mean():.0%} of brains tick per period; target >= 3,000,000: "
              f"{'met' if rate >= 3e6 else 'NOT met'})")
    _, wall = worminator_rate(1, 3600.0, "busbice")
    print(f"one robot-hour at 5 Hz (18000 robot-ticks, busbice motor map): {wall:.3f} s (target < 1 s)")
    print(f"(robot-ticks per second; load average {load_average()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
