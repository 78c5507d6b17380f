"""``worminator experiment``: perturbation experiments from TOML specs (and the paper's).

    worminator experiment paper --out results/paper            # Figures 2, 3, speeds, report
    worminator experiment paper --out DIR --source white1986-a --model lif
    worminator experiment run my_spec.toml --out DIR --workers 4
    worminator experiment run my_spec.toml --out DIR --resume  # after Ctrl-C or a crash
    worminator experiment analyse DIR                          # tables, figures, report again
    worminator experiment replay DIR/runs/no-gaba/seed-000.parquet
    worminator experiment show paper                           # the expanded spec as TOML
    worminator experiment presets
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from worminator.cli.common import (
    brain_period_s,
    require_duration,
    require_file,
    require_loop_memory,
    writable_folder,
)
from worminator.errors import ConfigError


def _run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted experiment in DIR (finished runs are kept)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="run on a local Ray with N worker CPUs (default: in this process)")
    where.add_argument("--address", default=None, metavar="ADDR",
                       help="run on an existing Ray cluster (auto, ray://host:10001, ...)")
    p.add_argument("--source", default=None, help="run the spec on this connectome (dataset name or file)")
    p.add_argument("--model", default=None, help="run the spec with this neuron model")
    p.add_argument("--robots", type=int, default=None, help="robots per condition and seed (default: the spec's)")
    p.add_argument("--seeds", type=int, default=None, help="replicate runs per condition (default: the spec's)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds per run (default: the spec's)")
    p.add_argument("--seed", type=int, default=None, help="the spec seed every run's seed derives from")
    p.add_argument("--physics", default=None, choices=("kinematic", "mujoco"),
                   help="run every condition on this body physics (default: the spec's [body] physics, kinematic)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(sub) -> None:
    p = sub.add_parser("experiment", help="perturbation experiments: conditions x seeds, tables, figures, report",
                       description="Run perturbation experiments described by TOML specs.")
    esub = p.add_subparsers(dest="experiment_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])

    q = esub.add_parser("paper", help="the paper's Figure 2, Figure 3 and speed figures (preset 'paper')")
    _run_options(q)
    q.set_defaults(func=_paper)

    q = esub.add_parser("run", help="run an experiment spec (TOML file or preset name)")
    q.add_argument("spec", metavar="SPEC", help="spec file (.toml) or preset name")
    _run_options(q)
    q.set_defaults(func=_run)

    q = esub.add_parser("analyse", aliases=["analyze"], help="write tables, figures and the report of a finished DIR")
    q.add_argument("dir", type=Path, metavar="DIR")
    q.set_defaults(func=_analyse)

    q = esub.add_parser("replay", help="re-run saved runs from their files and check they are identical")
    q.add_argument("runs", nargs="+", type=Path, metavar="RUN.parquet")
    q.set_defaults(func=_replay)

    q = esub.add_parser("show", help="print a spec expanded (sweeps as conditions, run seeds)")
    q.add_argument("spec", metavar="SPEC", help="spec file (.toml) or preset name")
    q.add_argument("--runs", action="store_true", help="list the runs with their seeds instead")
    q.set_defaults(func=_show)

    q = esub.add_parser("presets", help="list the bundled experiment presets")
    q.set_defaults(func=_presets)

    from worminator.cli import variants_cmd  # the paper-variants preset has its own runner

    variants_cmd.register(esub)


def _adjusted(spec, args):
    spec = spec.with_network(source=args.source, model=args.model)
    changes = {}
    if args.robots is not None:
        if args.robots < 1:
            raise ConfigError(f"--robots must be >= 1, got {args.robots}")
        changes["robots"] = args.robots
    if args.seeds is not None:
        if args.seeds < 1:
            raise ConfigError(f"--seeds must be >= 1, got {args.seeds}")
        changes["seeds"] = tuple(range(args.seeds))
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        changes["duration_s"] = float(args.duration)
    if args.seed is not None:
        if args.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {args.seed}")
        changes["seed"] = args.seed
    if getattr(args, "physics", None) is not None:
        changes["body"] = {**spec.body, "physics": args.physics}
    return spec.replace(**changes) if changes else spec


def _paper(args) -> int:
    from worminator.experiments.spec import load_preset

    return _execute(_adjusted(load_preset("paper"), args), args, "worminator experiment paper")


def _run(args) -> int:
    from worminator.experiments.spec import load_spec

    spec = load_spec(args.spec)
    if spec.variants:  # every reading it lists, not its conditions once (cli.variants_cmd)
        from worminator.cli import variants_cmd

        return variants_cmd.run_from_experiment(args)
    return _execute(_adjusted(spec, args), args, f"worminator experiment run {args.spec}")


def _execute(spec, args, command: str) -> int:
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    from worminator.plots.worker import FigureWorker

    # the figure worker starts first: its start (matplotlib's import, the fonts) takes the
    # second core while this process checks the spec and loads the kernels
    worker = FigureWorker()
    try:
        return _checked_and_run(spec, args, command, worker)
    except BaseException:
        worker.close(now=True)  # an error or Ctrl-C before any figure: no waiting for the worker
        raise
    finally:
        worker.close()


def _checked_and_run(spec, args, command: str, worker) -> int:
    from worminator.experiments.runner import base_network, preflight, run_experiment

    # every condition's network and body load, before the banner and --out: an error names
    # the spec file and key, or the flag that set the value
    preflight(spec, given={k: f"--{k}" for k in ("source", "model") if getattr(args, k) is not None})
    # a run shorter than one brain period simulates nothing: every table would be empty
    period_s = min(brain_period_s(spec.loop_config(c, spec.seeds[0])) for c in spec.conditions)
    require_duration("--duration" if args.duration is not None else f"{spec.path or spec.name}: duration_s",
                     spec.duration_s, period_s)
    where = f"{spec.path or spec.name}:"
    top_seed = spec.seed + max(spec.seeds)
    if top_seed > 2**63 - 1:  # runs store their seed as a 64-bit integer
        raise ConfigError(f"{'--seed' if args.seed is not None else where + ' seed'} {spec.seed}: the run seeds "
                          f"(seed + replicate, up to {top_seed}) must be below 2**63")
    connectome, _ = base_network(spec.loop_config(spec.conditions[0], spec.seeds[0]))  # compiled by preflight
    require_loop_memory("--robots" if args.robots is not None else f"{where} robots", spec.robots,
                        connectome.n_cells, int(spec.duration_s / period_s),
                        duration_flag="--duration" if args.duration is not None else f"{where} duration_s")
    connected = _connect_ray(args.address)  # an unreachable cluster is told now, naming the flag
    try:
        writable_folder("--out", args.out)  # a file or an unwritable place in the way: say so before the runs
        n_runs = len(spec.runs())
        where = (f"Ray ({args.workers} workers)" if args.workers else f"Ray at {args.address}" if args.address
                 else "this process")
        print(f"{spec.name}: {len(spec.conditions)} conditions x {len(spec.seeds)} seed(s) x {spec.robots} robots x "
              f"{spec.duration_s:g} s = {n_runs} runs, in {where}; writing {args.out}", flush=True)
        t0 = time.perf_counter()
        try:
            result = run_experiment(spec, args.out, resume=args.resume, workers=args.workers, address=args.address,
                                    progress=not args.no_progress, checked=True, figure_worker=worker)
        except KeyboardInterrupt:
            saved = len(list((args.out / "runs").rglob("*.parquet"))) if (args.out / "runs").exists() else 0
            print(f"\ninterrupted: {saved} of {n_runs} runs are saved in {args.out}; continue with: "
                  f"{command} --out {args.out} --resume" + _flags(args), file=sys.stderr)
            return 130
        wall = time.perf_counter() - t0  # the run and analysis, not the disconnect
    finally:
        if connected:
            import ray

            ray.shutdown()
    reused = f", {len(result.reused)} reused" if result.reused else ""
    print(f"{len(result.ran)} runs in {result.run_wall_s:.2f} s{reused}; analysis {result.analysis_wall_s:.2f} s; "
          f"total {wall:.2f} s")
    _print_outcome(result.outputs, args.out)
    return 0


def _connect_ray(address: str | None) -> bool:
    """Connect to the Ray cluster at --address (True), before the banner and the runs, so
    that a bad or unreachable address is one line naming the flag; False without one."""
    if address is None:
        return False
    try:
        import ray
    except ImportError:
        raise ConfigError("--address: distributed runs need Ray: pip install 'worminator[distributed]'") from None
    try:
        ray.init(address=address, logging_level="ERROR")
    except Exception as exc:  # noqa: BLE001 -- Ray raises ValueError, ConnectionError, its own types: all unreachable
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"--address {address}: cannot connect to a Ray cluster ({reason})") from None
    return True


def _flags(args) -> str:
    out = ""
    for flag in ("source", "model", "robots", "seeds", "duration", "seed", "physics", "workers", "address"):
        v = getattr(args, flag, None)
        if v is not None:
            out += f" --{flag} {v}"
    return out


def _print_outcome(outputs: dict, out: Path) -> None:
    print(f"{'condition':<28} {'robots':>6} {'speed m/s':>10} {'SEM':>8}")
    for r in outputs["speed"]:
        print(f"{r['label'][:28]:<28} {r['robots']:>6} {r['mean_speed_mps']:>10.4f} {r['sem_mps']:>8.4f}")
    for r in outputs.get("reference", []):
        print(f"{r['label']}: {r['metric']} reference {r['reference']:g} (SEM {r['reference_sem']:g}), measured "
              f"{r['measured']:.4g} (SEM {r['measured_sem']:.2g}): {r['verdict']}")
    for c in outputs.get("claims", []):
        print(f"claim {c['verdict']}: {c['text']}")
    print(f"wrote {out / 'report.md'}, {out / 'tables'}/, {out / 'figures'}/, {out / 'runs'}/")


def _analyse(args) -> int:
    from worminator.experiments.analysis import analyse_experiment
    from worminator.experiments.spec import ExperimentSpec

    spec_path = args.dir / "spec.toml"
    if not spec_path.exists():
        raise ConfigError(f"{args.dir}: no spec.toml; not an experiment folder")
    spec = ExperimentSpec.load(spec_path)
    t0 = time.perf_counter()
    outputs = analyse_experiment(spec, args.dir)
    print(f"analysed {args.dir} in {time.perf_counter() - t0:.2f} s")
    _print_outcome(outputs, args.dir)
    return 0


def _replay(args) -> int:
    from worminator.experiments.runner import replay_run

    different = 0
    for path in args.runs:
        require_file("", path)
        saved, again = replay_run(path)
        same = saved.equals(again)
        different += not same
        exp = saved.config["experiment"]
        print(f"{path}: {exp['condition']} seed {exp['replicate']}, {saved.n_robots} robots, "
              f"{saved.t_s[-1] if saved.n_ticks else 0:g} s: " + ("identical" if same else "DIFFERENT"))
    return 1 if different else 0


def _show(args) -> int:
    from worminator.experiments.spec import load_spec

    spec = load_spec(args.spec)
    if args.runs:
        for run in spec.runs():
            print(f"{run.relpath(spec)}\tcondition={run.condition}\treplicate={run.replicate}\tseed={run.seed}")
    else:
        sys.stdout.write(spec.to_toml())
    return 0


def _presets(args) -> int:
    from worminator.experiments.spec import load_preset, preset_names

    for name in preset_names():
        spec = load_preset(name)
        print(f"{name}\t{spec.description}")
    return 0
