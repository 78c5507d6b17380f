"""Run an experiment: every condition x seed run, in-process or on Ray, resumable.

    from worminator.experiments import load_spec, run_experiment
    result = run_experiment(load_spec("paper"), "results/paper")              # in-process
    result = run_experiment(spec, "results/paper", workers=4)                 # local Ray
    result = run_experiment(spec, "results/paper", address="auto")            # a Ray cluster
    result = run_experiment(spec, "results/paper", resume=True)               # after Ctrl-C

Output folder::

    spec.toml                         the expanded spec (sweeps as conditions)
    experiment.json                   name, fingerprint, runs, versions
    runs/<condition>/seed-NNN.parquet one file per condition x seed run (Trajectories)
    tables/, figures/, report.md      written by worminator.experiments.analysis

Determinism: a run's result depends only on the spec and the run (its seed is
``spec.run_seed(spec seed, replicate)``: spec seed + replicate), never on where or in which order
it runs, so in-process, Ray and resumed experiments give identical files.

Crash safety: each run is written (atomically: a temporary file, then a rename) as soon as
it finishes, by the driver process; a run interrupted (Ctrl-C, kill, crash) leaves no file
and is run again by ``resume=True``. A run file records the fingerprint of the
configuration that produced it, so resuming with a changed spec never mixes results.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from worminator.errors import ConfigError, WorminatorError
from worminator.experiments.spec import ExperimentSpec, RunSpec

# compiled base networks of this process, by the settings that determine them
_NETWORKS: dict[str, tuple[Any, Any]] = {}
# loaded connectomes of this process, by source (preflight checks the source, then compiles)
_CONNECTOMES: dict[str, Any] = {}


def base_network(config) -> tuple[Any, Any]:
    """(Connectome, unperturbed Network) for a LoopConfig; compiled once per process."""
    key = json.dumps([config.source, config.model, config.model_params, config.order, config.readout],
                     sort_keys=True, default=str)
    hit = _NETWORKS.get(key)
    if hit is None:
        from worminator.engine import compile_network

        connectome = _connectome(config.source)
        net = compile_network(connectome, config.model, params=config.model_params, order=config.order,
                              readout=config.readout)
        hit = _NETWORKS[key] = (connectome, net)
    return hit


def run_fingerprint(spec: ExperimentSpec, run: RunSpec) -> str:
    """SHA-256 (16 hex) of everything that determines one run's result."""
    cond = spec.conditions[run.condition_index]
    data = {"config": spec.loop_config(cond, run.replicate).to_dict(),
            "perturbations": cond.perturbation.to_list(), "replicate": run.replicate}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def execute_run(spec: ExperimentSpec, run: RunSpec):
    """Run one condition x seed: perturb the base network, run the closed loop.

    Returns the Trajectories, with ``config["experiment"]`` naming the experiment, the
    condition, its perturbations (dicts) and the run's fingerprint.
    """
    from worminator.loop import ClosedLoop

    cond = spec.conditions[run.condition_index]
    config = spec.loop_config(cond, run.replicate)
    connectome, net = base_network(config)
    net = cond.perturbation.apply(net, seed=run.seed)
    loop = ClosedLoop(config, connectome=connectome, network=net)
    traj = loop.run()
    traj.config["experiment"] = {
        "name": spec.name, "condition": cond.name, "label": cond.title, "replicate": run.replicate,
        "seed": run.seed, "spec_seed": spec.seed, "perturbations": cond.perturbation.to_list(),
        "params": dict(cond.params), "run_fingerprint": run_fingerprint(spec, run),
    }
    return traj


def replay_run(path: str | Path):
    """Re-run one saved experiment run from what its file records: (saved, re-run).

    The file holds the run's LoopConfig, its perturbations (as dicts) and its seed, so no
    spec is needed; ``saved.equals(rerun)`` says whether the result reproduces.
    """
    from worminator.experiments.perturbations import parse_list
    from worminator.loop import ClosedLoop, LoopConfig, Trajectories

    saved = Trajectories.load(path)
    cfg = dict(saved.config)
    exp = cfg.pop("experiment", None)
    if exp is None:
        raise ConfigError(f"{path}: not an experiment run (replay it with `worminator run --replay`)")
    for k in ("perturbations", "connectome", "start_x_m", "start_y_m"):
        cfg.pop(k, None)
    config = LoopConfig.from_dict(cfg, where=str(path))
    connectome, net = base_network(config)
    net = parse_list(exp["perturbations"], f"{path} perturbations").apply(net, seed=exp["seed"])
    rerun = ClosedLoop(config, connectome=connectome, network=net).run(saved.t_s[-1] if saved.n_ticks else 0.0)
    return saved, rerun


def _remote_run(spec: ExperimentSpec, run: RunSpec):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    return execute_run(spec, run)


@dataclass
class ExperimentResult:
    """What run_experiment did and wrote."""

    spec: ExperimentSpec
    out: Path
    runs: list[RunSpec]
    ran: list[RunSpec] = field(default_factory=list)
    reused: list[RunSpec] = field(default_factory=list)
    wall_s: float = 0.0
    run_wall_s: float = 0.0
    analysis_wall_s: float = 0.0
    outputs: dict[str, Any] = field(default_factory=dict)
    #: the figures started while the runs went on (their runs done), not after the last run
    figures_during_runs: list[str] = field(default_factory=list)

    def run_path(self, run: RunSpec) -> Path:
        return self.out / run.relpath(self.spec)

    def load(self, run: RunSpec):
        from worminator.loop import Trajectories

        return Trajectories.load(self.run_path(run))


#: the body settings of a LoopConfig that name bundled data or a file, and their loaders
_BODY_LOADERS = (
    ("arena", "worminator.body.arena", "load_arena"),
    ("robot", "worminator.body.robots", "load_robot"),
    ("scanner", "worminator.body.scanner", "load_scanner"),
    ("sensor_map", "worminator.body.sensor_map", "load_sensor_map"),
    ("motor_map", "worminator.body.motor_map", "load_motor_map"),
)


def preflight(spec: ExperimentSpec, given: Mapping[str, str] | None = None) -> None:
    """Fail fast, before any run or file: every condition's network compiles and takes its
    perturbations (selections resolve in this connectome), every distinct loop set-up builds.

    A bad source, model or body setting is a ConfigError naming where it was set: the spec
    file and key (``spec.toml [body] arena``, ``spec.toml condition 'a' overrides arena``),
    or, for the keys in ``given`` (setting -> flag, e.g. ``{"source": "--source"}``), the
    command-line flag that set it.
    """
    import importlib

    from worminator.loop import ClosedLoop
    from worminator.models.base import get_model

    given = dict(given or {})
    built = set()
    for cond in spec.conditions:
        config = spec.loop_config(cond, spec.seeds[0])
        for key, module, loader in _BODY_LOADERS:
            _checked(spec, cond, key, getattr(config, key), given, getattr(importlib.import_module(module), loader))
        _checked(spec, cond, "source", config.source, given, _connectome)
        # every model by name or file; its constructor options (busbice's order: NeuronModel.options)
        # come from model_params / order and configure the instance compile_network builds
        if isinstance(config.model, str):
            _checked(spec, cond, "model", config.model, given, get_model)
        connectome, net = base_network(config)
        perturbed = cond.perturbation.apply(net, seed=config.seed)
        key = json.dumps(config.replace(seed=0).to_dict(), sort_keys=True, default=str)
        if key not in built:
            ClosedLoop(config.replace(n_robots=1), connectome=connectome, network=perturbed)
            built.add(key)


def _checked(spec: ExperimentSpec, cond, key: str, value, given: Mapping[str, str], load: Callable) -> None:
    """``load(value)``; its WorminatorError again, prefixed with where ``key`` was set."""
    try:
        load(value)
    except WorminatorError as exc:
        text, message = str(value), str(exc)
        if message.startswith(text):  # file errors already start with the file's name
            message = message[len(text):].lstrip(": ")
        if message == "no such file" and spec.path and not spec.path.startswith("preset:") \
                and not Path(text).is_absolute():
            folder = Path(spec.path).resolve().parent
            also = "" if folder == Path.cwd().resolve() else ", and in the working directory"
            message += f" (looked for in {folder}, the spec's folder{also})"
        raise ConfigError(f"{_setting_where(spec, cond, key, given)} {text}: {message}") from None


def _setting_where(spec: ExperimentSpec, cond, key: str, given: Mapping[str, str]) -> str:
    """Where a condition's setting ``key`` comes from, for messages."""
    if key in given:
        return given[key]
    label = spec.path.replace("preset:", "preset ") if spec.path else f"spec {spec.name!r}"
    if key in cond.overrides:
        return f"{label} condition {cond.name!r} overrides {key}"
    for table in ("network", "body"):
        if key in getattr(spec, table):
            return f"{label} [{table}] {key}"
    return f"{label}: {key} (default)"


def _connectome(source):
    """The Connectome ``source`` names, loaded once per process."""
    key = json.dumps(source, default=str)
    hit = _CONNECTOMES.get(key)
    if hit is None:
        from worminator.connectome import load

        hit = _CONNECTOMES[key] = load(source)
    return hit


def _prepare(spec: ExperimentSpec, out: Path, resume: bool) -> tuple[list[RunSpec], list[RunSpec]]:
    """Create or check the output folder; (runs to do, runs already done)."""
    from worminator.loop.runner import versions

    runs = spec.runs()
    meta = out / "experiment.json"
    if out.exists() and not resume and (meta.exists() or (out / "runs").exists()):
        raise ConfigError(f"{out} already holds an experiment: pass --resume to continue it, or choose another --out")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    for tmp in (out / "runs").rglob("*.tmp"):  # a write cut short by a crash
        tmp.unlink()
    todo, done = [], []
    for run in runs:
        path = out / run.relpath(spec)
        if resume and path.exists():
            stored = _stored_fingerprint(path)
            if stored is None:  # unreadable: run it again
                path.unlink()
            elif stored != run_fingerprint(spec, run):
                raise ConfigError(
                    f"{path} was written by a different configuration of condition {run.condition!r} "
                    f"(the spec changed since?); remove it, or write to another --out")
            else:
                done.append(run)
                continue
        todo.append(run)
    _write_text(out / "spec.toml", spec.to_toml())
    info = {"name": spec.name, "fingerprint": spec.fingerprint(), "spec": spec.path,
            "runs": [{**r.to_dict(), "path": r.relpath(spec), "fingerprint": run_fingerprint(spec, r)} for r in runs],
            "versions": versions()}
    _write_text(meta, json.dumps(info, indent=2) + "\n")
    return todo, done


def _stored_fingerprint(path: Path) -> str | None:
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
        cfg = json.loads(meta.get(b"worminator.config", b"{}"))
    except (OSError, ValueError):
        return None
    return cfg.get("experiment", {}).get("run_fingerprint")


def _write_text(path: Path, text: str) -> None:
    """Atomic text write (temporary file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def execute(spec: ExperimentSpec, runs: Sequence[RunSpec], on_done: Callable[[RunSpec, Any], None], *,
            workers: int | None = None, address: str | None = None) -> None:
    """Run ``runs``, calling ``on_done(run, trajectories)`` in this process as each finishes.

    workers=None and address=None: one after the other, in this process. workers=N: a local
    Ray with N CPUs (``ray.init(num_cpus=N, include_dashboard=False)``); address: join that
    Ray cluster (``"auto"``, ``"ray://host:10001"``); worminator must be installed on its nodes.
    """
    if workers is None and address is None:
        for run in runs:
            on_done(run, execute_run(spec, run))
        return
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    _execute_ray(spec, runs, on_done, workers, address)


def _execute_ray(spec, runs, on_done, workers, address) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("distributed runs need Ray: pip install 'worminator[distributed]'") from None
    started = False
    if not ray.is_initialized():
        if address is not None:
            ray.init(address=address, logging_level="ERROR")
        else:
            ray.init(num_cpus=workers, include_dashboard=False, logging_level="ERROR")
        started = True
    pending: dict[Any, RunSpec] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_remote_run)
        spec_ref = ray.put(spec)
        pending = {task.remote(spec_ref, run): run for run in runs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    traj = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = getattr(exc, "cause", None)
                    if isinstance(cause, WorminatorError):
                        raise cause from None
                    raise
                on_done(run, traj)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def run_experiment(spec: ExperimentSpec, out: str | Path, *, resume: bool = False, workers: int | None = None,
                   address: str | None = None, progress: bool = False, analyse: bool = True,
                   checked: bool = False, figure_worker=None) -> ExperimentResult:
    """Run (or continue) every run of ``spec`` into ``out``, then analyse (tables, figures,
    report). See the module docstring for the folder layout and the guarantees.

    checked: the caller has run :func:`preflight` on this spec already (the command line
    does, to name its flags in errors), so it is not run again. figure_worker: a
    :class:`worminator.plots.worker.FigureWorker` the caller started (and closes), e.g.
    before its own checks so that the worker's start overlaps them; None: one is started
    here, before the preflight, and closed here."""
    from worminator.plots.worker import FigureWorker

    t0 = time.perf_counter()
    out = Path(out)
    own_worker = analyse and figure_worker is None
    if own_worker:
        # started first, so that its imports (matplotlib, fonts) overlap the preflight and the
        # runs; the figures are then drawn there while this process computes the statistics
        figure_worker = FigureWorker()
    elif not analyse:
        figure_worker = None
    try:
        if not checked:
            preflight(spec)
        todo, done = _prepare(spec, out, resume)
    except BaseException:
        if own_worker:
            figure_worker.close(now=True)  # no figure to wait for: the error goes out at once
        raise
    if analyse and todo and workers is None and address is None:  # in-process runs leave the GIL free
        from worminator.experiments.analysis import prefetch_statistics

        prefetch_statistics()
    try:
        return _run_and_analyse(spec, out, todo, done, figure_worker, t0, workers=workers, address=address,
                                progress=progress)
    finally:
        if own_worker:
            figure_worker.close()


def _run_and_analyse(spec: ExperimentSpec, out: Path, todo: list[RunSpec], done: list[RunSpec], figure_worker,
                     t0: float, *, workers: int | None, address: str | None, progress: bool) -> ExperimentResult:
    result = ExperimentResult(spec=spec, out=out, runs=spec.runs(), reused=done)
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(result.runs), initial=len(done), unit="run", desc=spec.name)

    early = _EarlyFigures(spec, out, todo, figure_worker)
    # the runs made here, kept for the analysis: reading them back from their files (which
    # hold the same values) would delay the figures that need every run by that long
    made: dict[tuple[str, int], Any] = {}

    def on_done(run: RunSpec, traj) -> None:
        traj.save(out / run.relpath(spec))
        result.ran.append(run)
        early.add(run, traj)
        if figure_worker is not None:
            from worminator.experiments.analysis import as_saved

            made[(run.condition, run.replicate)] = as_saved(traj)
        if bar is not None:
            bar.set_postfix_str(f"{run.condition} seed {run.replicate}", refresh=False)
            bar.update(1)

    try:
        execute(spec, todo, on_done, workers=workers, address=address)
    finally:
        if bar is not None:
            bar.close()
    result.run_wall_s = time.perf_counter() - t0
    if figure_worker is not None:
        from worminator.experiments.analysis import analyse_experiment

        t1 = time.perf_counter()
        result.figures_during_runs = list(early.drawn)
        result.outputs = analyse_experiment(spec, out, figure_worker=figure_worker, drawn=early.drawn, runs=made)
        result.analysis_wall_s = time.perf_counter() - t1
    result.wall_s = time.perf_counter() - t0
    return result


class _EarlyFigures:
    """Starts each trajectory-panel figure in the figure worker as soon as the runs of its
    conditions are done, rather than after the last run: on a small machine the panels are
    most of the figures' cost, and drawn meanwhile they overlap the remaining runs (one core)
    and the statistics. Only figures whose every run is made in this call (not resumed from
    files): those are drawn by the analysis, from the files, as before. Same figure files."""

    def __init__(self, spec: ExperimentSpec, out: Path, todo: Sequence[RunSpec], figure_worker) -> None:
        self.spec, self.out, self.worker = spec, out, figure_worker
        self.drawn: dict[str, Any] = {}
        self.waiting: dict[str, tuple[str, ...]] = {}
        if figure_worker is None:
            return
        from worminator.experiments.analysis import trajectory_figures

        runs_of: dict[str, list[RunSpec]] = {}
        for r in spec.runs():
            runs_of.setdefault(r.condition, []).append(r)
        self.runs_of = runs_of
        self.expected = {c: len(rs) for c, rs in runs_of.items()}
        todo_of = {c: sum(1 for r in todo if r.condition == c) for c in runs_of}
        self.waiting = {name: conds for name, conds in trajectory_figures(spec).items()
                        if all(todo_of.get(c) == self.expected[c] for c in conds)}
        self.trajs: dict[str, dict[int, Any]] = {}  # condition -> replicate -> Trajectories
        # each figure's axes, arena, ticks, titles and layout (about half its cost) need no
        # run: the worker makes them now (after its start-up, during the preflight and the
        # first runs), and the job sent when the runs are done only adds the paths
        from worminator.experiments.analysis import trajectory_frame_job

        for name in self.waiting:
            figure_worker.render([trajectory_frame_job(spec, name, out / "figures")])

    def add(self, run: RunSpec, traj) -> None:
        if not any(run.condition in conds for conds in self.waiting.values()):
            return
        self.trajs.setdefault(run.condition, {})[run.replicate] = traj
        for name, conds in list(self.waiting.items()):
            if all(len(self.trajs.get(c, ())) == self.expected[c] for c in conds):
                from worminator.experiments.analysis import stack_robots, trajectory_figure_job

                # the robots of a condition's runs in the spec's run order, as the analysis stacks them
                stacked = {c: stack_robots([self.trajs[c][r.replicate] for r in self.runs_of[c]]) for c in conds}
                job = trajectory_figure_job(self.spec, name, stacked, self.out / "figures")
                self.drawn[name] = self.worker.render([job])
                del self.waiting[name]
