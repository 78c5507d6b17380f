"""``worminator validate``: the simulated worm against measurements.

    worminator validate atlas --out runs/atlas                     # busbice, 100 shuffles
    worminator validate atlas --model busbice,lif --shuffles 100 --seed 0 --out DIR
    worminator validate atlas --dataset witvliet2021-8 --out DIR   # any connectome by name or file

``atlas`` needs the optional wormneuroatlas package (GPL-3): pip install 'worminator[atlas]'.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from worminator.cli.common import require_at_least, writable_folder
from worminator.errors import ConfigError, WorminatorError


def register(sub) -> None:
    p = sub.add_parser("validate", help="compare the simulated worm with measurements (the signal propagation atlas)",
                       description="Compare the simulated worm with measurements.")
    vsub = p.add_subparsers(dest="validate_command", metavar="ACTION")
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])

    q = vsub.add_parser(
        "atlas", help="stimulate every neuron in silico and compare with Randi et al. 2023's atlas",
        description="Stimulate each neuron the atlas stimulated, record every other, and compare the "
                    "responses with the measured signal propagation atlas (Randi et al. 2023) against "
                    "degree-preserving shuffles and the anatomical baseline. Needs the wormneuroatlas "
                    "package (GPL-3): pip install 'worminator[atlas]'.")
    q.add_argument("--dataset", default="celegans", metavar="SOURCE",
                   help="connectome: dataset name (worminator datasets) or file (default: celegans)")
    q.add_argument("--model", default="busbice", metavar="NAMES",
                   help="neuron model(s), comma-separated, or 'all' (worminator models; default: busbice)")
    q.add_argument("--shuffles", type=int, default=100, metavar="N",
                   help="degree-preserving shuffles, each simulated, for the p-values (default: 100)")
    q.add_argument("--seed", type=int, default=0, help="seed of the shuffles and of the simulations (default: 0)")
    q.add_argument("--swaps-per-edge", type=int, default=10, metavar="K",
                   help="double-edge swaps per edge in each shuffle (default: 10)")
    q.add_argument("--strain", default="wt", choices=("wt", "unc31"),
                   help="atlas strain: wild type, or unc-31 mutants without dense-core-vesicle release (default: wt)")
    q.add_argument("--q", dest="q_threshold", type=float, default=0.05, metavar="Q",
                   help="q-value below which a measured pair counts as significant (default: 0.05)")
    q.add_argument("--pulse-s", type=float, default=0.1, metavar="SECONDS",
                   help="length of the stimulating pulse train (default: 0.1)")
    q.add_argument("--rate-hz", type=float, default=100.0, metavar="HZ",
                   help="electrode firings per second in the train (default: 100)")
    q.add_argument("--window-s", type=float, default=0.3, metavar="SECONDS",
                   help="response window from pulse onset (default: 0.3)")
    q.add_argument("--dt-s", default=None, metavar="MODEL=SECONDS[,...]",
                   help="a model's time step, e.g. hh=1e-4 (default: the model's own: hh 2.5e-5, others 1e-3); "
                        "the report states every model's step")
    q.add_argument("--no-signs", action="store_true",
                   help="skip the network signed from neurotransmitter/receptor data (Fenyves et al. 2020)")
    q.add_argument("--shuffle-signed", action="store_true",
                   help="also shuffle and simulate the transmitter-signed network, for its own p-values "
                        "(doubles the simulations)")
    q.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=_atlas)


def _models(spec: str) -> list[str]:
    from worminator.models.base import available_models

    known = available_models()
    names = known if spec.strip() == "all" else [m.strip() for m in spec.split(",") if m.strip()]
    if not names:
        raise ConfigError("--model: give at least one model name (worminator models)")
    for m in names:
        if m not in known:
            raise ConfigError(f"--model: unknown neuron model {m!r}; available: {', '.join(known)}")
    return list(dict.fromkeys(names))


def _dt_s(spec: str | None, models: list[str]) -> dict[str, float]:
    """``--dt-s hh=1e-4,graded=2e-3`` -> {model: seconds}; ConfigError naming the flag."""
    out: dict[str, float] = {}
    for item in (spec or "").split(","):
        if not item.strip():
            continue
        model, sep, value = item.partition("=")
        model = model.strip()
        try:
            dt = float(value)
        except ValueError:
            dt = math.nan
        if not sep or not model or not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"--dt-s {item.strip()!r}: expected MODEL=SECONDS with a positive step, e.g. hh=1e-4")
        if model not in models:
            raise ConfigError(f"--dt-s {item.strip()}: {model!r} is not among --model ({', '.join(models)})")
        out[model] = dt
    return out


def _atlas(args: argparse.Namespace) -> int:
    from worminator.connectome import load
    from worminator.validation.atlas import simulations_per_model, validate_atlas
    from worminator.validation.atlas_data import load_measured_atlas, load_synapse_signs
    from worminator.validation.experiment import Protocol
    from worminator.validation.report import write_report

    require_at_least("--shuffles", args.shuffles, 0)
    require_at_least("--swaps-per-edge", args.swaps_per_edge, 0)
    if not (math.isfinite(args.q_threshold) and 0 < args.q_threshold < 1):
        raise ConfigError(f"--q must lie between 0 and 1, got {args.q_threshold:g}")
    for flag, v in (("--pulse-s", args.pulse_s), ("--rate-hz", args.rate_hz), ("--window-s", args.window_s)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{flag} must be a positive number, got {v:g}")
    if args.window_s < args.pulse_s:
        raise ConfigError(f"--window-s ({args.window_s:g}) must be at least --pulse-s ({args.pulse_s:g})")
    if args.shuffle_signed and args.no_signs:
        raise ConfigError("--shuffle-signed shuffles the transmitter-signed network, which --no-signs leaves out")
    models = _models(args.model)
    dt_s = _dt_s(args.dt_s, models)
    protocol = Protocol(pulse_s=args.pulse_s, rate_hz=args.rate_hz, window_s=args.window_s)
    out = writable_folder("--out", args.out)
    started = time.perf_counter()
    try:
        connectome = load(args.dataset)
    except WorminatorError as exc:
        raise type(exc)(f"--dataset {args.dataset}: {exc}") from None
    atlas = load_measured_atlas(args.strain, args.q_threshold)
    signs, note = None, "not used (--no-signs)"
    if not args.no_signs:
        signs, note = load_synapse_signs(atlas.neuron_ids), ""
    total = len(models) * simulations_per_model(args.shuffles, signs is not None, args.shuffle_signed)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="sim", desc="atlas", file=sys.stderr, mininterval=0.5)

    def progress(label: str) -> None:
        if bar is not None:
            bar.set_postfix_str(label, refresh=False)
            bar.update(1)

    try:
        result = validate_atlas(connectome, atlas, models, n_shuffles=args.shuffles, seed=args.seed,
                                protocol=protocol, signs=signs, sign_note=note,
                                n_swaps_per_edge=args.swaps_per_edge, shuffle_signed=args.shuffle_signed,
                                dt_s=dt_s,
                                progress=progress)
    finally:
        if bar is not None:
            bar.close()
    result.timings_s["total"] = time.perf_counter() - started
    paths = write_report(result, out)
    print(f"wrote {paths['md']}, {paths['json']}, {paths['matrices'].name}, {paths['null'].name} "
          f"({total} simulations, {result.timings_s['total']:.1f} s)")
    return 0
