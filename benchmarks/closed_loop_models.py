"""Closed-loop rate of the non-busbice models: step() period by period (old) vs the compiled
period loop (new, ``worminator.loop.contract_periods``), side by side with ratios.

A robot-tick is one body period (0.2 s) of one robot: sense, the brain's period (lif and
izhikevich: 200 steps of 1 ms, the electrode set at the first), the motor map, the physics.
"old" is ``ClosedLoop.run`` with ``compiled_run = False``: each period is the sense kernel,
``Simulation.step`` of the period's steps (one fused-kernel call) and the act kernel, called
from Python; "new" is ``ClosedLoop.run`` as shipped, whole chunks of periods in one compiled
call per thread. Both loops are warmed up (kernels compiled or loaded), then reset and run
alternately ``--repeats`` times; every pair of runs must give identical trajectories (else
no ratio is printed). Medians with min-max; the load average before and after.

    python benchmarks/closed_loop_models.py
    python benchmarks/closed_loop_models.py --models lif izhikevich graded --robots 1 64 --ticks 100
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Timer, load_after, machine_line, ratio  # noqa: E402


def measure(model: str, n_robots: int, n_ticks: int, repeats: int, motor_map: str) -> dict:
    """Timers of the stepped and the compiled loop and whether every pair agreed."""
    from worminator.loop import ClosedLoop, LoopConfig

    cfg = LoopConfig(n_robots=n_robots, model=model, motor_map=motor_map, seed=11, random_initial_state=True)
    duration = n_ticks * ClosedLoop(cfg.replace(n_robots=1)).brain_dt_s
    loops = {"old": ClosedLoop(cfg), "new": ClosedLoop(cfg)}
    loops["old"].compiled_run = False
    for loop in loops.values():
        loop.run(duration / 10)  # warm-up
    timers = {k: Timer() for k in loops}
    agree = True
    ticked = 0.0
    for _ in range(repeats):
        runs = {}
        for k, loop in loops.items():  # alternating, so that load changes hit both sides alike
            loop.reset()
            with timers[k]:
                runs[k] = loop.run(duration)
        agree &= runs["old"].equals(runs["new"])
        ticked = float(runs["new"].ticked.mean())
    return {"timers": timers, "agree": agree, "work": n_ticks * n_robots, "ticked": ticked,
            "steps": loops["new"].brain_steps_per_period}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["lif", "izhikevich"])
    ap.add_argument("--robots", nargs="+", type=int, default=[1, 64])
    ap.add_argument("--ticks", type=int, default=100, help="body periods per run (0.2 s each)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--motor-map", default="differential",
                    help="differential: never busy, every brain ticks every period (closed_loop_lif.py's choice)")
    args = ap.parse_args(argv)
    print(machine_line())
    print(f"# {args.ticks} body periods per run, {args.repeats} alternating repeats, motor map {args.motor_map}")
    print(f"{'model':<12}{'robots':>7}{'steps':>7}  {'old: step() robot-ticks/s':<36}"
          f"{'new: compiled robot-ticks/s':<36}{'new/old':<24}{'same runs'}")
    for model in args.models:
        for n in args.robots:
            r = measure(model, n, args.ticks, args.repeats, args.motor_map)
            old, new = r["timers"]["old"], r["timers"]["new"]
            print(f"{model:<12}{n:>7}{r['steps']:>7}  {old.rate(r['work']):<36}{new.rate(r['work']):<36}"
                  f"{ratio(old, new, r['agree']):<24}{'yes' if r['agree'] else 'NO'} "
                  f"(ticking {r['ticked']:.0%})", flush=True)
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
