"""Write an :class:`AtlasValidation` out: report.json, report.md and two figures.

- ``report.json``: every statistic, p-value and null distribution, the protocol, the
  name mapping and where the data came from;
- ``report.md``: one table per model (real network, its shuffles, the transmitter-signed
  network, the anatomical baselines), and sentences saying where the simulated worm beats
  its shuffles (p < 0.05) and where it does not;
- ``matrices.png``: measured against simulated response matrices (the atlas's stimulated
  neurons as columns), per model;
- ``null.png``: each statistic's null distribution over the shuffles with the observed
  value, per model and for the anatomical baseline.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from worminator.validation.atlas import AtlasValidation, PredictionScore
from worminator.validation.stats import STATISTICS

ALPHA = 0.05
STAT_TITLES = {"sign_agreement": "sign agreement (significant pairs)",
               "spearman_rho": "Spearman rho (measured pairs)",
               "auroc": "AUROC, significant vs not"}


def _num(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _score_json(s: PredictionScore) -> dict:
    return {"label": s.label,
            "stats": {k: _num(v) for k, v in s.stats.items()},
            "p_shuffle": {k: _num(v) for k, v in s.p_shuffle.items()},
            "null_median": {k: _num(np.nanmedian(v)) if np.isfinite(v).any() else None for k, v in s.null.items()},
            "null": {k: [_num(x) for x in v] for k, v in s.null.items()}}


def to_json(result: AtlasValidation) -> dict:
    """Everything in the report as plain JSON types."""
    names = result.names
    return {
        "connectome": result.connectome,
        "atlas": result.atlas.source,
        "q_threshold": result.atlas.q_threshold,
        "protocol": result.protocol.to_dict(),
        "n_shuffles": result.n_shuffles,
        "seed": result.seed,
        "pairs_measured_and_mapped": int(result.pairs.sum()),
        "pairs_significant": int(result.significant.sum()),
        "stimulated_neurons": int(result.pairs.any(axis=0).sum()),
        "atlas_neurons_mapped": int(names.mapped.size),
        "unmapped": names.unmapped,
        "transmitter_signs": result.sign_note,
        "scores": {model: [_score_json(s) for s in scores] for model, scores in result.scores.items()},
        "diverged_responses": result.diverged,
        "dt_s": result.dt_s,
        "dt_given": list(result.dt_given),
        "timings_s": {k: round(v, 3) for k, v in result.timings_s.items()},
    }


def _fmt(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _table(scores: list[PredictionScore]) -> list[str]:
    head = "| prediction | " + " | ".join(STAT_TITLES[k] for k in STATISTICS) + " |"
    lines = [head, "|---|" + "---|" * len(STATISTICS)]
    notes: list[str] = []
    for s in scores:
        cells = []
        for k in STATISTICS:
            cell = _fmt(s.stats[k])
            if k in s.p_shuffle:
                cell += f" (p = {_fmt(s.p_shuffle[k])})"
            cells.append(cell)
        lines.append(f"| {s.label} | " + " | ".join(cells) + " |")
        notes.append(f"- {s.label}: responds on {_fmt(s.stats.get('responding_fraction'))} of the measured "
                     f"pairs; where it responds to a significant pair its sign is right in "
                     f"{_fmt(s.stats.get('sign_agreement_responding'))}.")
        if s.null:
            med = [f"{_fmt(np.nanmedian(s.null[k]))} [{_fmt(np.nanpercentile(s.null[k], 5))}, "
                   f"{_fmt(np.nanpercentile(s.null[k], 95))}]" if np.isfinite(s.null[k]).any() else "n/a"
                   for k in STATISTICS]
            lines.append(f"| ... its {len(next(iter(s.null.values())))} shuffles, median [5%, 95%] | "
                         + " | ".join(med) + " |")
    return lines + [""] + notes


def _verdicts(label: str, s: PredictionScore) -> list[str]:
    if not s.p_shuffle:
        return []
    n_null = len(next(iter(s.null.values())))
    if 1 / (1 + n_null) >= ALPHA:
        return [f"- {label}: {n_null} shuffles cannot show p < {ALPHA} (the smallest p they allow is "
                f"1/{n_null + 1}); run with --shuffles {int(np.ceil(1 / ALPHA))} or more. Observed above the "
                "shuffles' 95th percentile on: "
                + (", ".join(STAT_TITLES[k] for k in STATISTICS
                             if np.isfinite(s.null[k]).any() and s.stats[k] > np.nanpercentile(s.null[k], 95))
                   or "none") + "."]
    beats = [STAT_TITLES[k] for k in STATISTICS if s.beats_shuffles(k, ALPHA)]
    not_ = [STAT_TITLES[k] for k in STATISTICS if s.beats_shuffles(k, ALPHA) is False]
    undefined = [STAT_TITLES[k] for k in STATISTICS if s.beats_shuffles(k, ALPHA) is None]
    out = []
    if beats:
        out.append(f"- {label} beats its degree-preserving shuffles (p < {ALPHA}) on: {', '.join(beats)}.")
    if not_:
        out.append(f"- {label} does **not** beat its shuffles on: {', '.join(not_)}.")
    if undefined:
        out.append(f"- {label}: undefined (constant prediction or no shuffles) for: {', '.join(undefined)}.")
    return out


def _against_baselines(result: AtlasValidation) -> list[str]:
    """Each model's real network against the anatomical and the constant baselines."""
    anatomy = result.scores.get("anatomy", [])
    if len(anatomy) < 2:
        return []
    weights, constant = anatomy[0], anatomy[1]
    out = []
    for model, scores in result.scores.items():
        if model == "anatomy":
            continue
        real = scores[0]
        above = [STAT_TITLES[k] for k in STATISTICS if real.stats[k] > weights.stats[k]]
        below = [STAT_TITLES[k] for k in STATISTICS if real.stats[k] <= weights.stats[k]]
        text = f"- `{model}` against the anatomical weights alone: above on {', '.join(above) or 'none'}"
        out.append(text + (f"; not above on {', '.join(below)}." if below else "."))
        sa, c = real.stats["sign_agreement"], constant.stats["sign_agreement"]
        verdict = "above" if sa > c else "**below**"
        out.append(f"- `{model}` sign agreement {_fmt(sa)} is {verdict} the {_fmt(c)} of predicting every "
                   "pair excitatory.")
    return out


def to_markdown(result: AtlasValidation) -> str:
    j = to_json(result)
    p = result.protocol
    lines = [
        "# The signal propagation atlas, in silico",
        "",
        f"Connectome `{result.connectome}` against {result.atlas.source} (Randi et al. 2023, Nature 623:406).",
        f"{j['pairs_measured_and_mapped']} measured pairs with both neurons in the connectome, "
        f"{j['pairs_significant']} of them significant (q < {result.atlas.q_threshold}); "
        f"{j['stimulated_neurons']} stimulated neurons, each one instance of one batch per network.",
        f"Stimulation: `fire` electrode at {p.rate_hz:g} Hz for {p.pulse_s:g} s; response = mean state over "
        f"{p.window_s:g} s from pulse onset, stimulated instance minus an unstimulated control instance.",
        "Time step: " + ", ".join(f"`{m}` {dt * 1e3:g} ms" + (" (set by --dt-s)" if m in result.dt_given else "")
                                  for m, dt in result.dt_s.items()) + ".",
        f"Null: {result.n_shuffles} degree-preserving shuffles (seeds {result.seed + 1}..{result.seed + result.n_shuffles}); "
        "p = (1 + #{shuffle >= observed}) / (1 + shuffles), one-sided.",
        "",
        "Sign agreement counts a significant pair as a hit when the prediction has its sign (a silent "
        "prediction is a miss); AUROC ranks |prediction| for significant against non-significant measured pairs.",
        "",
    ]
    if result.sign_note:
        lines += [f"Transmitter/receptor signs (Fenyves et al. 2020 via wormneuroatlas): {result.sign_note}", ""]
    else:
        lines += ["Transmitter/receptor signs: not used (see report.json).", ""]
    lines += ["## Where the simulated worm beats its shuffles", ""]
    for model, scores in result.scores.items():
        for s in scores:
            lines += _verdicts(f"`{model}` {s.label}" if model != "anatomy" else s.label, s)
    lines += _against_baselines(result)
    lines.append("")
    for model, scores in result.scores.items():
        title = "Anatomical baselines (no simulation)" if model == "anatomy" else f"Model `{model}`"
        lines += [f"## {title}", ""] + _table(scores) + [""]
        if model == "anatomy":
            lines += ["A constant prediction has no rank correlation (n/a) and an AUROC of 0.5; its sign "
                      "agreement is the share of significant pairs that are excitatory, the level a "
                      "prediction's sign agreement must pass to say more than 'responses are positive'.", ""]
    for model, nets in result.diverged.items():
        real = nets.get(result.connectome, 0)
        lines += [f"Warning: `{model}`'s state diverged (NaN or infinite) on {sum(nets.values())} responses over "
                  f"{len(nets)} of its networks ({real} in the real network); they are scored as silent.", ""]
    if result.names.unmapped:
        lines += ["## Atlas neurons not mapped", ""]
        lines += [f"- {n}: {why}" for n, why in sorted(result.names.unmapped.items())]
        lines.append("")
    lines += ["Figures: `matrices.png` (measured vs simulated responses), `null.png` (null distributions).", ""]
    return "\n".join(lines)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_matrices(result: AtlasValidation, path: Path) -> Path:
    """Measured ΔF/F and each model's simulated response on the used pairs, same order."""
    plt = _pyplot()
    rows = np.flatnonzero(result.pairs.any(axis=1))
    cols = np.flatnonzero(result.pairs.any(axis=0))
    panels = [("measured ΔF/F (atlas)", result.atlas.dff)] + [(f"simulated, {m}", r) for m, r in result.responses.items()]
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5), squeeze=False)
    for ax, (title, m) in zip(axes[0], panels, strict=True):
        block = np.where(result.pairs, m, np.nan)[np.ix_(rows, cols)]
        lim = np.nanpercentile(np.abs(block), 98) if np.isfinite(block).any() else 1.0
        lim = lim if lim > 0 else 1.0
        im = ax.imshow(block, cmap="coolwarm", vmin=-lim, vmax=lim, aspect="auto", interpolation="nearest")
        ax.set_title(title)
        ax.set_xlabel(f"stimulated neuron ({cols.size})")
        ax.set_ylabel(f"responding neuron ({rows.size})")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_nulls(result: AtlasValidation, path: Path) -> Path:
    """Histogram of each statistic over the shuffles, observed value as a line."""
    plt = _pyplot()
    shuffled = [(model, s) for model, scores in result.scores.items() for s in scores if s.null]
    fig, axes = plt.subplots(max(1, len(shuffled)), len(STATISTICS),
                             figsize=(4.2 * len(STATISTICS), 3 * max(1, len(shuffled))), squeeze=False)
    for r, (model, s) in enumerate(shuffled):
        for c, k in enumerate(STATISTICS):
            ax = axes[r][c]
            null = s.null[k][np.isfinite(s.null[k])]
            if null.size:
                ax.hist(null, bins=min(30, max(5, null.size // 3)), color="0.7")
            if np.isfinite(s.stats[k]):
                ax.axvline(s.stats[k], color="crimson", lw=2, label=f"observed, p = {_fmt(s.p_shuffle.get(k))}")
                ax.legend(fontsize=8)
            ax.set_title(f"{model}: {STAT_TITLES[k]}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(result: AtlasValidation, out: Path) -> dict[str, Path]:
    """Write report.json, report.md, matrices.png and null.png into ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "report.json", "md": out / "report.md"}
    paths["json"].write_text(json.dumps(to_json(result), indent=1) + "\n", encoding="utf-8")
    paths["md"].write_text(to_markdown(result), encoding="utf-8")
    paths["matrices"] = plot_matrices(result, out / "matrices.png")
    paths["null"] = plot_nulls(result, out / "null.png")
    return paths


__all__ = ["ALPHA", "plot_matrices", "plot_nulls", "to_json", "to_markdown", "write_report"]
