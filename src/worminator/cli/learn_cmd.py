"""``worminator learn``: train connectome weights for a task, checkpointed, with a report."""

from __future__ import annotations

import math
import time
from pathlib import Path

from worminator.cli.common import require_at_least, writable_folder
from worminator.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("learn", help="train the connectome's weights for a task (chemotaxis, foraging, ...)")
    p.add_argument("spec", metavar="SPEC.toml|PRESET",
                   help="a learning task file or a preset: chemotaxis, chemotaxis-graded, chemotaxis-steer, foraging, "
                        "obstacle-avoidance, barrier-reversal")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="output folder: checkpoint.pkl, learned.graphml/.csv, learning_curve.png, report.md/.json")
    p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.pkl (identical to a run never stopped)")
    p.add_argument("--generations", type=int, default=None, metavar="N",
                   help="total generations (default: the spec's [optimiser] generations)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="spread each generation's candidates over K local Ray workers (default: one process)")
    p.add_argument("--address", default=None, metavar="RAY",
                   help="join this Ray cluster instead (auto, ray://host:10001)")
    p.add_argument("--controls", type=int, default=0, metavar="N",
                   help="also learn from N degree-preserving shuffles and N random networks (same budget) and add "
                        "the comparison to the report (DIR/controls/; docs/learning-controls.md)")
    p.add_argument("--controls-seed", type=int, default=0, metavar="S",
                   help="first seed of the control networks (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from worminator.connectome import load
    from worminator.learning.optimise import learn
    from worminator.learning.params import ParameterSpace
    from worminator.learning.report import finish
    from worminator.learning.tasks import load_task

    if args.generations is not None:
        require_at_least("--generations", args.generations, 1)
    if args.workers is not None:
        require_at_least("--workers", args.workers, 1)
    require_at_least("--controls", args.controls, 0)
    require_at_least("--controls-seed", args.controls_seed, 0)
    try:
        task = load_task(args.spec)
    except ConfigError as exc:
        raise ConfigError(f"SPEC {exc}") from None
    if args.resume and not (args.out / "checkpoint.pkl").is_file():
        raise ConfigError(f"--resume: {args.out / 'checkpoint.pkl'}: no checkpoint to resume from "
                          "(run without --resume first)")
    writable_folder("--out", args.out)
    connectome = load(task.source)
    space = ParameterSpace.from_spec(task.space, connectome)
    total = task.optimiser.generations if args.generations is None else args.generations
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="gen", desc=f"learn {task.name}", leave=True)

    def progress(state, fit) -> None:
        if bar is None:
            return
        h = state.history[-1]
        bar.n = state.generation
        bar.set_postfix_str(f"best {h['best']:.3f} mean {h['mean']:.3f} best ever {state.best_fitness:.3f}")
        bar.refresh()

    t0 = time.perf_counter()
    if args.resume:
        print(f"resuming from {args.out / 'checkpoint.pkl'}")
    print(f"learn {task.name}: {space.dim} {space.kind} gains, {task.optimiser.method} x {task.optimiser.population} "
          f"candidates x {len(task.train_starts)} starts per generation, {total} generations -> {args.out}")
    try:
        state = learn(task, args.out, connectome=connectome, space=space, generations=args.generations,
                      workers=args.workers or 0, address=args.address, resume=args.resume, on_generation=progress)
    finally:
        if bar is not None:
            bar.close()
    wall_s = time.perf_counter() - t0
    sections = []
    if args.controls:
        from worminator.learning.controls import run_controls
        from worminator.learning.report import ReportSection

        controls = run_controls(task, connectome, space, args.generations, args.controls, args.controls_seed,
                                args.out / "controls", workers=args.workers or 0, address=args.address,
                                resume=args.resume, progress=None if args.no_progress else print)
        body = controls.to_markdown().split("\n")
        if body and body[0].startswith("# "):  # its own title: the report's section heading stands for it
            body = body[1:]
        sections.append(ReportSection("Controls", "\n".join(body).strip(), "controls", controls.to_dict()))
    res = finish(task, args.out, connectome, space, state, workers=args.workers or 0, address=args.address,
                 wall_s=wall_s, sections=sections)
    ev = res["evaluation"]["learned"]

    def scores(part: dict) -> str:
        ci = part["chemotaxis_index"]
        return f"fitness {part['fitness']:.3f}" + ("" if math.isnan(ci) else f", chemotaxis index {ci:.2f}")

    line = [f"learned (generation {state.best_generation}): train {scores(ev['train'])}"]
    if "heldout" in ev:
        line.append(f"held-out {scores(ev['heldout'])}")
    print("; ".join(line))
    print(f"wrote {res['graphml']}, {res['csv']}, {res['curve']}, {res['md']}, {res['json']}")
    return 0
