"""Issue 13 target: a learned network reaches a chemotaxis index >= 0.8 on held-out starts
of the food-patch world in under 10 minutes wall on this 2-core machine.

Runs ``worminator learn chemotaxis`` end to end in this process (a fresh output folder, the
numba kernels loaded from the disk cache or compiled, counted in the time), then the report's
held-out evaluation, and prints the wall time, the train and held-out chemotaxis index and
fitness of the learned network and of the unmodified one, the machine line and the load
average before and after. One run: the optimisation is seeded and deterministic, so a
repeat gives the same numbers (only the time varies with the machine's load).

    python benchmarks/learn_chemotaxis.py [--spec PRESET|FILE] [--generations N] [--population P] [--workers K] [--json out.json]

The default, ``chemotaxis-steer``, is the set-up that meets the target (docs/learning.md,
"Target and measurement": the steer motor law, the food derivative injected, 46 per-cell
gains); ``--spec chemotaxis-graded`` the graded set-up before it, ``--spec chemotaxis`` the
first preset.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import load_after, machine_line  # noqa: E402

TARGET_CI = 0.8
TARGET_WALL_S = 600.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="chemotaxis-steer", help="task preset or file (default chemotaxis-steer)")
    ap.add_argument("--generations", type=int, default=None, help="total generations (default: the spec's)")
    ap.add_argument("--population", type=int, default=None, help="candidates per generation (default: the spec's)")
    ap.add_argument("--workers", type=int, default=0, help="Ray workers (default: one process)")
    ap.add_argument("--out", type=Path, default=None, help="keep the run's folder here (default: a temporary one)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    print(machine_line())
    from worminator.connectome import load
    from worminator.learning.optimise import learn
    from worminator.learning.params import ParameterSpace
    from worminator.learning.report import finish
    from worminator.learning.tasks import load_task

    t0 = time.perf_counter()
    task = load_task(args.spec)
    if args.population is not None:
        import dataclasses

        task = task.replace(optimiser=dataclasses.replace(task.optimiser, population=args.population))
    worm = load(task.source)
    space = ParameterSpace.from_spec(task.space, worm)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        state = learn(task, out, connectome=worm, space=space, generations=args.generations, workers=args.workers)
        t_learn = time.perf_counter() - t0
        res = finish(task, out, worm, space, state, workers=args.workers, wall_s=t_learn)
    wall = time.perf_counter() - t0
    ev = res["evaluation"]
    o = task.optimiser
    print(f"task {task.name}: {space.dim} {space.kind} gains, {o.method} x {o.population} candidates x "
          f"{len(task.train_starts)} train starts, {state.generation} generations, episode {task.episode_s:g} s")
    print(f"wall: {wall:.1f} s (learning {t_learn:.1f} s, then the held-out evaluation and report)")
    for who in ("learned", "unmodified"):
        tr, ho = ev[who]["train"], ev[who]["heldout"]
        print(f"{who:>10}: train CI {tr['chemotaxis_index']:+.3f} fitness {tr['fitness']:+.3f} "
              f"final distance {tr['final_distance_m']:.2f} m | held-out ({ho['n_starts']} starts) CI "
              f"{ho['chemotaxis_index']:+.3f} fitness {ho['fitness']:+.3f} final distance {ho['final_distance_m']:.2f} m")
    ci = ev["learned"]["heldout"]["chemotaxis_index"]
    met = ci >= TARGET_CI and wall < TARGET_WALL_S
    print(f"target: held-out CI >= {TARGET_CI} in < {TARGET_WALL_S:.0f} s wall: {'met' if met else 'not met'} "
          f"(CI {ci:+.3f}, {wall:.0f} s)")
    print(load_after())
    if args.json:
        args.json.write_text(json.dumps({"wall_s": wall, "learn_s": t_learn, "generations": state.generation,
                                         "evaluation": ev, "history": state.history, "met": met}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
