"""``worminator experiment paper-variants``: the paper's experiments under every reading of its set-up.

    worminator experiment paper-variants --out results/variants          # every variant (< 5 min, 2 cores)
    worminator experiment paper-variants --out DIR --only network=celegans
    worminator experiment paper-variants --out DIR --only motor=differential --only rate=scan

Registered under ``worminator experiment`` by cli.experiment_cmd; the work is
worminator.experiments.variants (runs) and fidelity_report (report.md, variants.json, figure).
``worminator experiment run SPEC`` hands a spec with a ``[variants]`` table to
:func:`run_from_experiment` (every variant, as here): running its conditions once, on the
spec's own network and body, would silently drop the readings the spec lists.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from worminator.errors import ConfigError


def register(esub) -> None:
    q = esub.add_parser("paper-variants",
                        help="the paper's experiments under each plausible reading of its set-up (preset 'paper-variants')",
                        description="Run the paper-variants preset: every combination of the readings it lists "
                                    "(motor readout, contact, speed measure, brain rate, network), its population "
                                    "candidates and Figure 3 over independent networks; one report.")
    add_options(q)
    q.set_defaults(func=main)


def add_options(q: argparse.ArgumentParser) -> None:
    q.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    q.add_argument("--only", action="append", default=None, metavar="AXIS=OPTION[,OPTION]",
                   help="run only these options of an axis (repeatable), e.g. --only network=celegans")
    q.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: 2, or 1 on a one-CPU machine)")
    q.add_argument("--robots", type=int, default=None,
                   help="robots per condition, for the variants and the population candidates (default: the spec's)")
    q.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="simulated seconds per run (default: the spec's)")
    q.add_argument("--draws", type=int, default=None, metavar="N",
                   help="Figure 3's independent networks per SD (default: the spec's [populations.figure3] draws)")
    q.add_argument("--figure3-all", action="store_true",
                   help="Figure 3's draws on every variant run, not only those its [populations.figure3] only "
                        "names (the 50 Hz loop's draws cost about 2x the rest of the preset)")
    q.add_argument("--spec", default="paper-variants", metavar="SPEC",
                   help="another spec with [variants] (file or preset name; default: paper-variants)")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")


#: ``experiment run`` flags a [variants] spec cannot take: (flag, attribute, why)
_RUN_ONLY_FLAGS = (
    ("--resume", "resume", "its runs are not stored as files, so there is nothing to resume"),
    ("--address", "address", "it runs on local worker processes (--workers N), not on a Ray cluster"),
    ("--source", "source", "the network is one of its variant axes"),
    ("--model", "model", "the network is one of its variant axes"),
    ("--seeds", "seeds", "each variant runs one seed; Figure 3's draws are its replicates"),
    ("--seed", "seed", "its seeds are fixed in the spec, before any run"),
    ("--physics", "physics", "its body is fixed per variant in the spec"),
)


def run_from_experiment(args) -> int:
    """``worminator experiment run SPEC`` for a spec with ``[variants]``: every variant, its
    populations and one report, as ``worminator experiment paper-variants --spec SPEC``.
    A flag of ``experiment run`` that has no meaning here is a ConfigError naming it."""
    for flag, attr, why in _RUN_ONLY_FLAGS:
        v = getattr(args, attr, None)
        if v is not None and v is not False:
            raise ConfigError(f"{flag}: {args.spec} has a [variants] table ({why}); run it without {flag}, or "
                              f"pick variants with: worminator experiment paper-variants --spec {args.spec} "
                              f"--only AXIS=OPTION --out DIR")
    ns = argparse.Namespace(out=args.out, only=None, workers=args.workers, robots=args.robots,
                            duration=args.duration, draws=None, figure3_all=False, spec=args.spec,
                            no_progress=args.no_progress)
    return main(ns)


def main(args) -> int:
    from worminator.cli.common import writable_folder
    from worminator.experiments.spec import load_spec
    from worminator.experiments.variants import parse_only, plan, run_variants

    spec = load_spec(args.spec)
    changes = {}
    if args.robots is not None:
        if args.robots < 2:
            raise ConfigError(f"--robots must be >= 2 (an SEM needs two robots), got {args.robots}")
        changes["robots"] = args.robots
        if spec.populations:  # the candidates' robots too
            changes["populations"] = {**spec.populations, "robots": args.robots}
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        changes["duration_s"] = float(args.duration)
    if args.draws is not None:
        if args.draws < 2:
            raise ConfigError(f"--draws must be >= 2 (a CI over draws needs two), got {args.draws}")
        fig = spec.populations.get("figure3")
        if fig is None:
            raise ConfigError(f"--draws: {spec.path or spec.name} has no [populations.figure3]")
        changes["populations"] = {**changes.get("populations", spec.populations), "figure3": {**fig, "draws": args.draws}}
    if getattr(args, "figure3_all", False):
        pops = changes.get("populations", spec.populations)
        fig = pops.get("figure3")
        if fig is None:
            raise ConfigError(f"--figure3-all: {spec.path or spec.name} has no [populations.figure3]")
        changes["populations"] = {**pops, "figure3": {**fig, "only": {}}}
    spec = spec.replace(**changes) if changes else spec
    workers = args.workers if args.workers is not None else min(2, os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    only = parse_only(args.only)
    plan(spec, only)  # every spec, --only or network-file error before the banner and --out
    if (args.out / "variants.json").exists():
        raise ConfigError(f"--out {args.out}: already holds a paper-variants result; choose another --out")
    writable_folder("--out", args.out)
    print(f"{spec.name}: writing {args.out} ({workers} worker process(es))", flush=True)
    t0 = time.perf_counter()
    result = run_variants(spec, args.out, only=only, workers=workers, progress=not args.no_progress)
    wall = time.perf_counter() - t0
    print(f"{len(result.variants)} variants, {result.n_jobs} runs ({result.robot_runs} robot runs) in "
          f"{result.run_wall_s:.1f} s; total {wall:.1f} s")
    for row in result.outputs["variants"]:
        got = "; ".join(row["reproduces"]) or "nothing"
        print(f"{row['variant']}: reproduces {got}")
    print(f"wrote {args.out / 'report.md'}, {args.out / 'variants.json'}, {args.out / 'figures'}/")
    return 0
