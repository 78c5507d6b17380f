"""Analyse an experiment folder: per-robot measures, comparisons, figures, the report.

Reads only the run files (``runs/<condition>/seed-NNN.parquet``) and the spec, so an
experiment analysed after a resume, on another machine or from Ray gives the same tables.
(The experiment runner hands over the runs it has just written, still in memory, rather
than have them read back: :func:`as_saved` makes them what reading their files gives.)
Writes (every table as CSV and Parquet, every figure as PNG and SVG)::

    tables/per_robot     one row per robot: condition, replicate, seed, robot, every measure
    tables/conditions    per condition: mean and SEM of every measure
    tables/speed         per condition: robots, mean speed, SEM, SD (the paper's numbers)
    tables/comparisons   per condition and measure vs the control: difference, Welch's t,
                         Mann-Whitney U, Hedges' g, bootstrap and Welch CIs
    tables/radial        per condition and ring: mean fraction of time, SEM
    tables/reference     the spec's reference values (the paper's) beside the measured ones
    tables/claims        the spec's claims, each tested
    figures/<name>       the spec's figures (trajectory panels, speed, radial, coverage)
    report.md            all of it in words, with the figures
    results.json         the numbers of report.md, for programs
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from worminator.experiments import metrics as M
from worminator.experiments.equivalence import tost_summary
from worminator.experiments.spec import Condition, ExperimentSpec, FigureSpec

#: measures compared with the control in tables/comparisons and the report
COMPARED = ("mean_speed_mps", "barrier_contacts", "contact_reversal_fraction", "reversals", "coverage_m2",
            "mean_radius_m", "turning_rad_per_m", "straightness", "moving_fraction")
#: measures of the report's condition table
REPORTED = ("mean_speed_mps", "barrier_contacts", "contact_reversals", "contact_reversal_fraction",
            "coverage_m2", "moving_fraction")


def stack_robots(trajs: Sequence):
    """One Trajectories holding the robots of several runs of equal length, side by side."""
    from worminator.loop import Trajectories

    if len(trajs) == 1:
        return trajs[0]
    # every per-robot (n_ticks, n_robots) field, found from the dataclass so a new column is
    # never dropped; metadata (config, versions, brain) from the first run
    meta = ("config", "versions", "brain", "observable_units")
    names = [f.name for f in dataclasses.fields(Trajectories) if f.name not in ("t_s", *meta)]
    return Trajectories(t_s=trajs[0].t_s, **{k: np.hstack([getattr(t, k) for t in trajs]) for k in names},
                        **{k: getattr(trajs[0], k) for k in meta})


def write_table(rows: list[dict[str, Any]], path_stem: Path) -> list[Path]:
    """rows (dicts with the same keys) as ``<stem>.csv`` and ``<stem>.parquet``, atomically."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from worminator.arrow_arrays import to_arrow

    path_stem.parent.mkdir(parents=True, exist_ok=True)
    columns: dict[str, list] = {}
    for row in rows:
        for k in row:
            columns.setdefault(k, [])
    for row in rows:
        for k in columns:
            v = row.get(k)
            columns[k].append(v.item() if hasattr(v, "item") else v)
    # to_arrow, not pa.table of the lists: the same Arrow columns without pyarrow's pandas import
    table = pa.table({k: to_arrow(v) for k, v in columns.items()}) if columns else pa.table({})
    out = []
    for suffix, write in ((".csv", pacsv.write_csv), (".parquet", pq.write_table)):
        p = path_stem.with_suffix(suffix)
        tmp = p.with_name(p.name + ".tmp")
        write(table, tmp)
        tmp.replace(p)
        out.append(p)
    return out


def _seed_for(spec: ExperimentSpec, *parts: str) -> int:
    return int(np.random.SeedSequence([spec.seed, *(zlib.crc32(p.encode()) for p in parts)]).generate_state(1)[0])


def _nanmean_sem(v: np.ndarray) -> tuple[float, float, int]:
    v = np.asarray(v, np.float64)
    v = v[~np.isnan(v)]
    if not v.size:
        return float("nan"), float("nan"), 0
    return float(v.mean()), M.sem(v), int(v.size)


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, int | np.integer):
        return str(int(v))
    a = abs(v)
    if a != 0 and (a < 10 ** -(digits + 1) or a >= 10**6):
        return f"{v:.{digits}g}"
    return f"{v:.{digits}g}" if a < 1 else f"{v:.{max(digits - 1, 1)}f}".rstrip("0").rstrip(".")


def _p(p: float) -> str:
    if p is None or math.isnan(p):
        return "n/a"
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def as_saved(traj):
    """A run's Trajectories as loading its saved file gives them: the same arrays (the file
    keeps their types and values), with config, versions and brain through JSON as the file
    stores them (sorted keys, tuples as lists, other objects as strings)."""
    def stored(d):
        return json.loads(json.dumps(d, sort_keys=True, default=str))

    return dataclasses.replace(traj, config=stored(traj.config), versions=stored(traj.versions),
                               brain=stored(traj.brain))


class _Data:
    """Per condition: the stacked trajectories and the per-robot measures.

    given: (condition, replicate) -> that run's Trajectories as saved (:func:`as_saved`),
    used instead of reading its file; every other run is read from ``out``."""

    def __init__(self, spec: ExperimentSpec, out: Path, given: Mapping[tuple[str, int], Any] | None = None) -> None:
        from worminator.loop import Trajectories

        given = given or {}
        self.spec = spec
        self.runs: dict[str, list[tuple[Any, Any]]] = {}
        for run in spec.runs():
            traj = given.get((run.condition, run.replicate))
            if traj is None:
                path = out / run.relpath(spec)
                if not path.exists():
                    from worminator.errors import ConfigError

                    raise ConfigError(f"{path} is missing: the experiment has not finished (run it with --resume)")
                traj = Trajectories.load(path)
            self.runs.setdefault(run.condition, []).append((run, traj))
        a = spec.analysis
        self.traj = {c.name: stack_robots([t for _, t in self.runs[c.name]]) for c in spec.conditions}
        self.measures: dict[str, dict[str, np.ndarray]] = {}
        for c in spec.conditions:
            per = [M.behaviour(t, reversal_window_s=a.reversal_window_s, grid_m=a.grid_m, moving_mps=a.moving_mps)
                   for _, t in self.runs[c.name]]
            self.measures[c.name] = {k: np.concatenate([p[k] for p in per]) for k in M.BEHAVIOUR_METRICS}


def prefetch_statistics() -> threading.Thread:
    """Import scipy.stats (about a second of module set-up) in a background thread and
    return it: started before the runs, the import mostly overlaps the simulation kernels,
    which release the GIL. The statistics' own import then finds it done (or waits for it
    on the module's import lock)."""
    def load() -> None:
        import scipy.stats  # noqa: F401

    thread = threading.Thread(target=load, name="worminator-prefetch-scipy.stats", daemon=True)
    thread.start()
    return thread


def analyse_experiment(spec: ExperimentSpec, out: str | Path, *, figure_worker=None,
                       drawn: dict[str, Any] | None = None,
                       runs: Mapping[tuple[str, int], Any] | None = None) -> dict[str, Any]:
    """Write tables, figures, report.md and results.json for a finished experiment folder;
    returns the numbers (as results.json holds them) with the written paths.

    figure_worker: a :class:`worminator.plots.worker.FigureWorker` to draw the figures in
    while this process computes the statistics (started early by the caller, so that its
    imports overlap other work); None: one is started here; False: drawn in this process.
    The files are the same either way. drawn: figures already being drawn (name -> the
    ``render`` of that one figure's job, from :func:`trajectory_figure_job`; the experiment
    runner starts them as soon as their runs are done), not drawn again. runs: (condition,
    replicate) -> Trajectories of runs this process has just saved, as :func:`as_saved` gives
    them, taken instead of reading their files (the same numbers; the runner's runs).
    """
    from worminator.plots.worker import FigureWorker

    out = Path(out)
    own_worker = figure_worker is None
    if own_worker:
        figure_worker = FigureWorker()
    elif figure_worker is False:
        figure_worker = FigureWorker(parallel=False)
    try:
        return _analyse(spec, out, figure_worker, dict(drawn or {}), runs)
    finally:
        if own_worker:
            figure_worker.close()


def _analyse(spec: ExperimentSpec, out: Path, figure_worker, drawn: dict[str, Any],
             given: Mapping[tuple[str, int], Any] | None = None) -> dict[str, Any]:
    data = _Data(spec, out, given)
    control = spec.control_condition
    tables = out / "tables"
    written: list[Path] = []
    a = spec.analysis

    # -- radial occupancy: what the figures need besides the measures, then the figures
    # start (in the worker) while the statistics below are computed
    arena = _arena(spec)
    wall = float(arena.circles[:, 2].max()) if arena is not None and arena.circles.size else None
    reach = max(float(data.measures[c.name]["max_radius_m"].max()) for c in spec.conditions)
    top = max(wall or 0.0, reach, a.radial_bin_m)
    radial = {}
    for c in spec.conditions:
        edges, radial[c.name] = M.radial_occupancy(data.traj[c.name], a.radial_bin_m, top)
    jobs = _figure_jobs(spec, data, radial, edges, wall, arena, out / "figures", skip=drawn)
    drawing = figure_worker.render([job for name, job in jobs.items() if name not in drawn])
    # after the jobs are sent: the equivalence tests need scipy.stats, which may still be
    # importing in the background (prefetch_statistics)
    reference_rows = [_reference_row(r, data, spec) for r in spec.reference]

    # -- per robot ------------------------------------------------------------------------
    param_names: list[str] = []
    for c in spec.conditions:
        param_names += [p for p in c.params if p not in param_names]
    rows = []
    for c in spec.conditions:
        i = 0
        for run, t in data.runs[c.name]:
            for b in range(t.n_robots):
                row: dict[str, Any] = {"condition": c.name, "label": c.title, "replicate": run.replicate,
                                       "seed": run.seed, "robot": b}
                for p in param_names:
                    row[p] = c.params.get(p)
                for k in M.BEHAVIOUR_METRICS:
                    row[k] = float(data.measures[c.name][k][i])
                rows.append(row)
                i += 1
    written += write_table(rows, tables / "per_robot")

    # -- per condition --------------------------------------------------------------------
    summary: dict[str, dict[str, Any]] = {}
    cond_rows, speed_rows = [], []
    for c in spec.conditions:
        m = data.measures[c.name]
        s: dict[str, Any] = {"condition": c.name, "label": c.title, "perturbations": str(c.perturbation),
                             "robots": int(m["mean_speed_mps"].size), "runs": len(data.runs[c.name])}
        for p in param_names:
            s[p] = c.params.get(p)
        for k in M.BEHAVIOUR_METRICS:
            mean, err, n = _nanmean_sem(m[k])
            s[k] = mean
            s[f"{k}_sem"] = err
            if n != s["robots"]:
                s[f"{k}_n"] = n
        for k in M.BEHAVIOUR_METRICS:  # every row has the same columns
            s.setdefault(f"{k}_n", s["robots"])
        summary[c.name] = s
        cond_rows.append(s)
        v = m["mean_speed_mps"]
        speed_rows.append({"condition": c.name, "label": c.title, "robots": int(v.size),
                           "mean_speed_mps": float(v.mean()), "sem_mps": M.sem(v),
                           "sd_mps": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                           "min_mps": float(v.min()), "max_mps": float(v.max())})
    written += write_table(cond_rows, tables / "conditions")
    written += write_table(speed_rows, tables / "speed")

    # -- comparisons with the control ------------------------------------------------------
    comparisons: list[dict[str, Any]] = []
    for c in spec.conditions:
        if c.name == control.name:
            continue
        for k in COMPARED:
            r = M.compare(data.measures[control.name][k], data.measures[c.name][k],
                          seed=_seed_for(spec, c.name, k), n_boot=a.bootstrap, confidence=a.confidence)
            comparisons.append({"condition": c.name, "control": control.name, "metric": k, **r})
    written += write_table(comparisons, tables / "comparisons")

    # -- radial occupancy -----------------------------------------------------------------
    radial_rows = []
    for c in spec.conditions:
        occ = radial[c.name]
        mean = occ.mean(axis=0)
        err = occ.std(axis=0, ddof=1) / math.sqrt(occ.shape[0]) if occ.shape[0] > 1 else np.zeros_like(mean)
        for j in range(mean.size):
            radial_rows.append({"condition": c.name, "r_low_m": float(edges[j]), "r_high_m": float(edges[j + 1]),
                                "occupancy": float(mean[j]), "occupancy_sem": float(err[j])})
    written += write_table(radial_rows, tables / "radial")

    # -- reference values and claims ------------------------------------------------------
    if reference_rows:
        written += write_table(reference_rows, tables / "reference")
    claim_rows = [_claim_row(cl, data, spec) for cl in spec.claims]
    if claim_rows:
        written += write_table(claim_rows, tables / "claims")

    # -- figures (drawn meanwhile): the report names their files, known before they are
    # written, so it is written while the worker still draws; then the drawings are awaited
    from worminator.plots.experiments import figure_paths

    figures = {name: figure_paths(out / "figures" / name) for name in jobs}
    results = {"name": spec.name, "fingerprint": spec.fingerprint(), "control": control.name,
               "conditions": cond_rows, "speed": speed_rows, "comparisons": comparisons,
               "reference": reference_rows, "claims": claim_rows}
    (out / "results.json").write_text(json.dumps(results, indent=1, default=_json_default, allow_nan=True) + "\n")
    report = render_report(spec, data, summary, comparisons, reference_rows, claim_rows, figures, out)
    tmp = out / "report.md.tmp"
    tmp.write_text(report, encoding="utf-8")
    tmp.replace(out / "report.md")
    left = iter(drawing.result())
    for name in jobs:
        paths = drawn[name].result()[0] if name in drawn else next(left)
        if paths != figures[name]:  # a plot function that names its files otherwise
            raise RuntimeError(f"figure {name!r} wrote {paths}, the report names {figures[name]}")
        written += paths
    written += [out / "results.json", out / "report.md"]
    results["written"] = [str(p) for p in written]
    results["figures"] = {k: [str(p) for p in v] for k, v in figures.items()}
    return results


def _json_default(o):
    if hasattr(o, "item"):
        return o.item()
    return str(o)


def _arena(spec: ExperimentSpec):
    from worminator.body.arena import load_arena

    name = spec.body.get("arena", "paper")
    return load_arena(name)


def _reference_row(r: dict, data: _Data, spec: ExperimentSpec) -> dict[str, Any]:
    cond = spec.condition(r["condition"])
    metric = r["metric"]
    if metric not in M.BEHAVIOUR_METRICS:
        from worminator.errors import ConfigError

        raise ConfigError(f"reference: unknown metric {metric!r}; metrics: {', '.join(M.BEHAVIOUR_METRICS)}")
    mean, err, n = _nanmean_sem(data.measures[cond.name][metric])
    value = float(r["value"])
    ref_sem = float(r.get("sem", 0.0))
    se = math.sqrt(err**2 + ref_sem**2) if n else float("nan")
    z = (mean - value) / se if se > 0 else (0.0 if mean == value else math.copysign(math.inf, mean - value))
    # equivalence within the spec's margin (TOST, normal approximation), not "p >= alpha":
    # a test that fails to reject says only that the data cannot tell
    margin = float(r["margin"]) if "margin" in r else abs(value) * spec.analysis.equivalence_margin
    eq = tost_summary(mean, err if n else float("nan"), value, ref_sem, margin, spec.analysis.alpha)
    return {"condition": cond.name, "label": cond.title, "metric": metric, "reference": value, "reference_sem": ref_sem,
            "measured": mean, "measured_sem": err, "robots": n,
            "ratio": mean / value if value else float("nan"), "z": z, "p": eq.p_difference,
            "margin": margin, "p_tost": eq.p_tost, "ci_low": eq.ci_low, "ci_high": eq.ci_high,
            "verdict": eq.verdict, "source": r.get("source", ""), "note": r.get("note", "")}


def _claim_row(cl: dict, data: _Data, spec: ExperimentSpec) -> dict[str, Any]:
    from scipy import stats

    metric, test = cl["metric"], cl["test"]
    if metric not in M.BEHAVIOUR_METRICS:
        from worminator.errors import ConfigError

        raise ConfigError(f"claim: unknown metric {metric!r}; metrics: {', '.join(M.BEHAVIOUR_METRICS)}")
    alpha = spec.analysis.alpha
    vals = data.measures
    row = {"text": cl["text"], "test": test, "metric": metric, "source": cl.get("source", "")}
    if test in ("zero", "nonzero"):
        v = vals[cl["condition"]][metric]
        keep = ~np.isnan(v)
        of = "robots"
        if cl.get("given"):  # only robots where the claim can apply (e.g. that touched the barrier)
            keep &= vals[cl["condition"]][cl["given"]] > 0
            of = f"robots with {cl['given']} > 0"
        v = v[keep]
        row["condition"] = cl["condition"]
        nz = int(np.count_nonzero(v))
        if not v.size:
            verdict, evidence = "not testable", f"no robot of {cl['condition']} qualifies ({of}: none)"
        elif test == "zero":
            verdict = "supported" if nz == 0 else "not supported"
            evidence = f"{metric} is 0 for {v.size - nz} of {v.size} {of} (mean {_fmt(float(v.mean()))})"
        else:
            verdict = "supported" if nz == v.size else ("partly" if nz else "not supported")
            evidence = f"{metric} is above 0 for {nz} of {v.size} {of} (mean {_fmt(float(v.mean()))})"
    elif test in ("less", "greater"):
        r = M.compare(vals[cl["than"]][metric], vals[cl["condition"]][metric], seed=_seed_for(spec, "claim", cl["text"]),
                      n_boot=spec.analysis.bootstrap, confidence=spec.analysis.confidence)
        row["condition"] = cl["condition"]
        sign = -1 if test == "less" else 1
        p = r["welch_p"] if not math.isnan(r["welch_p"]) else r["mannwhitney_p"]
        if math.isnan(r["difference"]) or math.isnan(p):
            verdict = "not testable"
        elif p < alpha and np.sign(r["difference"]) == sign:
            verdict = "supported"
        elif p < alpha:
            verdict = "contradicted"
        else:
            verdict = "not shown"
        evidence = (f"{cl['condition']} {_fmt(r['mean'])} vs {cl['than']} {_fmt(r['mean_control'])} "
                    f"(difference {_fmt(r['difference'])}, {round(100 * spec.analysis.confidence)}% CI "
                    f"{_fmt(r['bootstrap_ci_low'])} to {_fmt(r['bootstrap_ci_high'])}; Welch p {_p(r['welch_p'])}, "
                    f"Mann-Whitney p {_p(r['mannwhitney_p'])})")
    else:
        names = cl["conditions"]
        xs = np.concatenate([np.full(vals[n][metric].size, k) for k, n in enumerate(names)])
        ys = np.concatenate([vals[n][metric] for n in names])
        ok = ~np.isnan(ys)
        row["condition"] = ", ".join(names)
        if ok.sum() < 3 or np.ptp(ys[ok]) == 0:
            verdict, rho, p = "not testable", float("nan"), float("nan")
        else:
            res = stats.spearmanr(xs[ok], ys[ok])
            rho, p = float(res.statistic), float(res.pvalue)
            sign = 1 if test == "increasing" else -1
            verdict = ("supported" if p < alpha and np.sign(rho) == sign else
                       "contradicted" if p < alpha else "not shown")
        means = ", ".join(f"{n} {_fmt(float(np.nanmean(vals[n][metric])))}" for n in names)
        evidence = f"means in order: {means}; Spearman rho {_fmt(rho)}, p {_p(p)}"
    row["verdict"] = verdict
    row["evidence"] = evidence
    return row


def _default_figures(spec: ExperimentSpec) -> list[FigureSpec]:
    names = tuple(c.name for c in spec.conditions)
    return [FigureSpec("trajectories", "trajectories", names, "Trajectories", min(3, len(names))),
            FigureSpec("speed", "speed", names, "Mean speed"),
            FigureSpec("radial", "radial", names, "Radial occupancy"),
            FigureSpec("coverage", "coverage", names, "Area covered")]


def trajectory_figure_job(spec: ExperimentSpec, name: str, trajs: dict[str, Any], folder: Path):
    """The FigureJob of the spec's trajectory-panel figure ``name``: trajs holds each of its
    conditions' Trajectories (the robots of all its runs, as :func:`stack_robots` joins them).
    The same job as the analysis makes, so a runner can start drawing it once those runs are
    done (``analyse_experiment(drawn=...)``)."""
    from worminator.plots.experiments import ArenaOutline

    f = next(f for f in (list(spec.figures) or _default_figures(spec)) if f.name == name)
    arena = _arena(spec)
    return _trajectory_job(spec, f, trajs, ArenaOutline.of(arena) if arena is not None else None, folder)


def trajectory_frame_job(spec: ExperimentSpec, name: str, folder: Path):
    """The FigureJob that builds and lays out the trajectory-panel figure ``name`` before its
    runs are done (``plots.experiments.prepare_trajectory_panels``): the later
    :func:`trajectory_figure_job` of that figure then only adds the paths and saves."""
    from worminator.plots.experiments import ArenaOutline
    from worminator.plots.worker import FigureJob

    f = next(f for f in (list(spec.figures) or _default_figures(spec)) if f.name == name)
    arena = _arena(spec)
    outline = ArenaOutline.of(arena) if arena is not None else None
    return FigureJob("prepare_trajectory_panels", ([spec.condition(n).title for n in f.conditions], outline,
                                                   folder / f.name), {"title": f.title or None, "ncols": f.columns})


def _trajectory_job(spec: ExperimentSpec, f: FigureSpec, trajs: dict[str, Any], outline, folder: Path):
    from worminator.plots.experiments import PanelPaths
    from worminator.plots.worker import FigureJob

    panels = [(spec.condition(n).title, PanelPaths.of(trajs[n])) for n in f.conditions]
    return FigureJob("plot_trajectory_panels", (panels, outline, folder / f.name),
                     {"title": f.title or None, "ncols": f.columns})


def trajectory_figures(spec: ExperimentSpec) -> dict[str, tuple[str, ...]]:
    """The spec's trajectory-panel figures: name -> the conditions it draws."""
    return {f.name: tuple(f.conditions) for f in (list(spec.figures) or _default_figures(spec))
            if f.kind == "trajectories"}


def _figure_jobs(spec, data: _Data, radial, edges, wall, arena, folder: Path, skip=()) -> dict[str, Any]:
    """The spec's figures as FigureJobs (name -> job; None for the names in ``skip``, drawn
    already): plain arrays, so that a worker process can draw them without the simulator or
    scipy."""
    from worminator.plots.experiments import ArenaOutline
    from worminator.plots.worker import FigureJob

    jobs: dict[str, FigureJob] = {}
    figs = list(spec.figures) or _default_figures(spec)
    conds: dict[str, Condition] = {c.name: c for c in spec.conditions}
    # the spec's reference speeds as tables/reference holds them (value, sem), read from the
    # spec so that no statistic waits for them
    speed_ref = {spec.condition(r["condition"]).title: (float(r["value"]), float(r.get("sem", 0.0)))
                 for r in spec.reference if r["metric"] == "mean_speed_mps"}
    outline = ArenaOutline.of(arena) if arena is not None else None
    for f in figs:
        chosen = [conds[n] for n in f.conditions]
        stem = folder / f.name
        if f.name in skip:
            jobs[f.name] = None
        elif f.kind == "trajectories":
            jobs[f.name] = _trajectory_job(spec, f, data.traj, outline, folder)
        elif f.kind == "speed":
            jobs[f.name] = FigureJob("plot_metric_bars",
                                     ([(c.title, data.measures[c.name]["mean_speed_mps"]) for c in chosen], stem),
                                     {"ylabel": "mean speed (m/s)", "title": f.title or None,
                                      "reference": speed_ref or None})
        elif f.kind == "coverage":
            jobs[f.name] = FigureJob("plot_metric_bars",
                                     ([(c.title, data.measures[c.name]["coverage_m2"]) for c in chosen], stem),
                                     {"ylabel": f"area covered (m², {spec.analysis.grid_m:g} m grid)",
                                      "title": f.title or None})
        elif f.kind == "radial":
            jobs[f.name] = FigureJob("plot_radial", (edges, [(c.title, radial[c.name]) for c in chosen], stem),
                                     {"wall_m": wall, "title": f.title or None})
    return jobs


# -- the report ---------------------------------------------------------------------------
def render_report(spec: ExperimentSpec, data: _Data, summary, comparisons, reference_rows, claim_rows,
                  figures, out: Path) -> str:
    """report.md: setup, conditions, reference values, claims, comparisons, figures, notes."""
    from worminator.loop.runner import versions

    control = spec.control_condition
    any_traj = data.traj[control.name]
    cfg = any_traj.config
    conn = cfg.get("connectome", {})
    title = spec.report.get("title") or f"Experiment {spec.name}"
    L: list[str] = [f"# {title}", ""]
    if spec.description:
        L += [spec.description.strip(), ""]
    L += ["## Set-up", "",
          f"- Connectome: {conn.get('name') or conn.get('source')} ({conn.get('cells')} cells, {conn.get('edges')} edges); "
          f"model {cfg.get('model')}, update order {cfg.get('order')}, readout {cfg.get('readout')}",
          f"- Body: arena {cfg.get('arena')}, robot {cfg.get('robot')}, scanner {cfg.get('scanner')}, "
          f"sensor map {cfg.get('sensor_map')}, motor map {cfg.get('motor_map')}; brain tick {cfg.get('brain_dt_s')} s",
          f"- {len(spec.conditions)} conditions x {len(spec.seeds)} seed(s) x {spec.robots} robots, "
          f"{spec.duration_s:g} simulated seconds each ({len(spec.runs())} runs, "
          f"{len(spec.runs()) * spec.robots} robot runs); spec seed {spec.seed}, fingerprint {spec.fingerprint()}",
          f"- Control: {control.title}; statistics over robots (each robot one sample): Welch's t, Mann-Whitney U "
          f"(two-sided), Hedges' g, {int(round(100 * spec.analysis.confidence))}% bootstrap CI of the difference "
          f"({spec.analysis.bootstrap} resamples, seeded); alpha {spec.analysis.alpha:g}",
          f"- Reversal after contact: a backward program within {spec.analysis.reversal_window_s:g} s of a touch onset; "
          f"coverage on a {spec.analysis.grid_m:g} m grid; moving: faster than {spec.analysis.moving_mps:g} m/s over a tick",
          f"- Versions: {', '.join(f'{k} {v}' for k, v in versions().items())}", ""]

    if reference_rows:
        L += ["## Against the reference", "",
              f"Equivalence by two one-sided tests (TOST, normal approximation, alpha {spec.analysis.alpha:g}) within "
              f"the margin the spec states before any run (+-{spec.analysis.equivalence_margin:g} of the reference value "
              "unless a reference row gives its own): **equivalent** when TOST rejects, **different** when it does not "
              "and the two-sided test of no difference does, else **not shown either way**.", "",
              "| condition | measure | reference | measured | ratio | margin | TOST p | two-sided p | verdict |",
              "|---|---|---|---|---|---|---|---|---|"]
        for r in reference_rows:
            L.append(f"| {r['label']} | {r['metric']} | {_fmt(r['reference'])} (SEM {_fmt(r['reference_sem'])}) | "
                     f"{_fmt(r['measured'])} (SEM {_fmt(r['measured_sem'])}, n={r['robots']}) | {_fmt(r['ratio'])} | "
                     f"+-{_fmt(r['margin'])} | {_p(r['p_tost'])} | {_p(r['p'])} | **{r['verdict']}** |")
        L.append("")
        ci = f"{round(100 * (1 - 2 * spec.analysis.alpha))}% CI"
        for r in reference_rows:
            within = (f"difference {_fmt(r['measured'] - r['reference'])} ({ci} {_fmt(r['ci_low'])} to "
                      f"{_fmt(r['ci_high'])}), margin +-{_fmt(r['margin'])}: TOST p {_p(r['p_tost'])}, "
                      f"two-sided p {_p(r['p'])}")
            if r["verdict"] == "equivalent":
                how = f"equivalent to the reference within the margin ({within})"
            elif r["verdict"] == "different":
                how = (f"different from the reference: {_fmt(r['ratio'])} times its value, "
                       f"{abs(r['z']):.1f} combined standard errors away ({within})")
            else:
                how = f"neither equivalence nor a difference is shown ({within})"
            L.append(f"- {r['label']}, {r['metric']}: reference {_fmt(r['reference'])} (SEM {_fmt(r['reference_sem'])}), "
                     f"measured {_fmt(r['measured'])} (SEM {_fmt(r['measured_sem'])}): {how}."
                     + (f" {r['note']}" if r.get("note") else ""))
        L.append("")
    if claim_rows:
        L += ["## Claims", ""]
        for c in claim_rows:
            L.append(f"- **{c['verdict']}**: \"{c['text']}\" ({c['test']} {c['metric']}; {c['condition']}). {c['evidence']}.")
        L.append("")

    L += ["## Conditions", "",
          "| condition | perturbations | robots | " + " | ".join(_short(k) for k in REPORTED) + " |",
          "|---|---|---|" + "---|" * len(REPORTED)]
    for c in spec.conditions:
        s = summary[c.name]
        cells = []
        for k in REPORTED:
            v, e = s[k], s[f"{k}_sem"]
            n = s.get(f"{k}_n", s["robots"])
            cells.append(f"{_fmt(v)} ± {_fmt(e)}" + (f" (n={n})" if n != s["robots"] else ""))
        L.append(f"| {c.title} | {c.perturbation} | {s['robots']} | " + " | ".join(cells) + " |")
    L += ["", "Values are mean ± SEM over robots. " + "; ".join(f"{_short(k)}: {M.BEHAVIOUR_METRICS[k]}" for k in REPORTED)
          + ".", ""]

    if comparisons:
        L += [f"## Differences from the control ({control.title})", "",
              "| condition | measure | control | condition | difference [CI] | Welch p | Mann-Whitney p | Hedges' g |",
              "|---|---|---|---|---|---|---|---|"]
        for r in comparisons:
            L.append(f"| {spec.condition(r['condition']).title} | {r['metric']} | {_fmt(r['mean_control'])} | {_fmt(r['mean'])} | "
                     f"{_fmt(r['difference'])} [{_fmt(r['bootstrap_ci_low'])}, {_fmt(r['bootstrap_ci_high'])}] | "
                     f"{_p(r['welch_p'])} | {_p(r['mannwhitney_p'])} | {_fmt(r['hedges_g'])} |")
        L += ["", "Welch's p is n/a where both groups are constant; Hedges' g is n/a where the pooled SD is 0.", ""]

    if figures:
        L += ["## Figures", ""]
        fig_specs = {f.name: f for f in (list(spec.figures) or _default_figures(spec))}
        for name, paths in figures.items():
            png = next((p for p in paths if p.suffix == ".png"), paths[0])
            f = fig_specs.get(name)
            L += [f"### {f.title if f and f.title else name}", "", f"![{name}]({png.relative_to(out).as_posix()})",
                  f"({', '.join(p.relative_to(out).as_posix() for p in paths)})", ""]
    notes = spec.report.get("notes")
    if notes:
        L += ["## Notes", "", notes.strip(), ""]
    return "\n".join(L)


def _short(k: str) -> str:
    return {"mean_speed_mps": "speed (m/s)", "barrier_contacts": "contacts", "contact_reversals": "reversed contacts",
            "contact_reversal_fraction": "reversal fraction", "coverage_m2": "coverage (m²)",
            "moving_fraction": "time moving"}.get(k, k)
