"""Controls for learning: does the real wiring learn faster or generalise better?

Two null networks stand beside the connectome:

* degree-preserving shuffles (:func:`worminator.connectome.shuffles.degree_preserving_shuffle`):
  every cell keeps its in- and out-degree per synapse class, the partners are rewired;
* random networks (:func:`random_network`): the same cells and, per synapse class, the same
  number of edges, self-loops and weights (so the same fraction of negative weights and the
  same weight distribution), placed uniformly at random.

:func:`run_controls` runs the same optimisation (the task's optimiser, seed, population and
number of generations: the same budget of evaluations) from the connectome and from each
null network, the parameter space bound to the connectome and applied to each (a gain per
presynaptic neuron class scales the same cells' outgoing weights in every network), then
evaluates each network's best candidate on the task's held-out starts. The report puts the
learning curves and the train and held-out fitness of every start network in one table
(``controls.md``, ``controls.json``) and one figure (``controls.png``), beside two reference
points: the unmodified connectome's fitness and the hand-written klinotaxis controller's
(:mod:`worminator.learning.klinotaxis`).

Reading it: "learns faster" is the area under the best-so-far curve (the mean over
generations of the best fitness found so far); "generalises better" is the held-out
fitness of the best candidate. Each is given for the connectome with its rank among the
controls and the one-sided empirical p-value (k + 1) / (n + 1), k the controls at least as
good, n the controls: with n = 19 the smallest is 0.05.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from worminator.connectome.types import SYNAPSE_CLASSES, Connectome
from worminator.errors import ConfigError


def random_network(connectome: Connectome, seed: int) -> Connectome:
    """A random network of the same size and sign balance as ``connectome``, seeded.

    Per synapse class: the same number of edges and of self-loops, between the cells that
    send and the cells that receive that class in ``connectome`` (so muscles, which send
    nothing, still send nothing), pairs drawn uniformly without repetition; the class's
    weights are the original ones in a random order (the same multiset: the same fraction
    of negative weights, the same distribution). Gap junctions conduct both ways, so an
    electrical edge whose reverse exists moves with it as one undirected pair (the bundled
    worm: 527 such pairs of its 1084 electrical edges), its two weights kept together: the
    random network's gap junctions are at least as symmetric as the real ones. Cells, their order
    and metadata are unchanged.

    Same (connectome, seed): the same network. (The original's own edges are among the
    allowed pairs, so there are always enough to draw from.)
    """
    rng = np.random.default_rng(np.random.SeedSequence([_seed(seed), 0x52414E44]))  # "RAND"
    pre_all, post_all, w_all, cls_all = [], [], [], []
    for cls in SYNAPSE_CLASSES:
        m = connectome.synapse_class == cls
        if not m.any():
            continue
        pre, post, w = connectome.pre[m], connectome.post[m], connectome.weight[m]
        a, b, wn = _random_class(rng, pre, post, w, connectome.n_cells, symmetric=cls == "electrical")
        pre_all.append(a)
        post_all.append(b)
        w_all.append(wn)
        cls_all.append(np.full(a.size, cls, dtype="<U10"))
    if pre_all:
        pre_new, post_new = np.concatenate(pre_all), np.concatenate(post_all)
        w_new, cls_new = np.concatenate(w_all), np.concatenate(cls_all)
    else:
        pre_new = post_new = np.zeros(0, np.int64)
        w_new, cls_new = np.zeros(0), np.zeros(0, "<U10")
    label = connectome.name or "connectome"
    return connectome.replace(pre=pre_new, post=post_new, weight=w_new, synapse_class=cls_new,
                              name=f"{label}-random-{_seed(seed)}",
                              source=f"random_network({connectome.source or label!s}, seed={_seed(seed)})")


def _seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _random_class(rng: np.random.Generator, pre: np.ndarray, post: np.ndarray, w: np.ndarray, n_cells: int,
                  symmetric: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One class's random edges (pre, post, weight), each (n_edges,): loops, then
    reciprocal pairs (``symmetric`` only), then one-way edges, as the original has them."""
    senders, receivers = np.unique(pre), np.unique(post)
    both = np.intersect1d(senders, receivers)
    key = pre * n_cells + post
    loop = pre == post
    recip = np.isin(post * n_cells + pre, key) & ~loop if symmetric else np.zeros(pre.size, bool)
    lower = recip & (pre < post)  # one row per reciprocal pair: (w_ab, w_ba)
    pair_w = np.stack([w[lower], w[_reverse_index(key, pre[lower], post[lower], n_cells)]], axis=1)
    one_way = ~loop & ~recip
    # self-loops sit on distinct cells that both send and receive the class
    loops = np.sort(rng.choice(both, size=int(loop.sum()), replace=False)).astype(np.int64)
    # reciprocal pairs: unordered pairs {a < b} of cells that both send and receive
    ia, ib = np.triu_indices(both.size, k=1)
    pick = np.sort(rng.choice(ia.size, size=pair_w.shape[0], replace=False))
    pa, pb = both[ia[pick]], both[ib[pick]]
    # one-way edges: sender x receiver pairs, no self-pair and neither direction of a pair taken
    flat = np.arange(senders.size * receivers.size, dtype=np.int64)
    oa, ob = senders[flat // receivers.size], receivers[flat % receivers.size]
    taken = np.concatenate([pa * n_cells + pb, pb * n_cells + pa])
    free = (oa != ob) & ~np.isin(oa * n_cells + ob, taken) & ~np.isin(ob * n_cells + oa, taken)
    pick = np.sort(rng.choice(np.flatnonzero(free), size=int(one_way.sum()), replace=False))
    oa, ob = oa[pick], ob[pick]
    # weights: the class's own, shuffled (a reciprocal pair's two weights travel together,
    # in a random orientation)
    pw = pair_w[rng.permutation(pair_w.shape[0])]
    flip = rng.random(pw.shape[0]) < 0.5
    pw[flip] = pw[flip, ::-1]
    a = np.concatenate([loops, pa, pb, oa]).astype(np.int64)
    b = np.concatenate([loops, pb, pa, ob]).astype(np.int64)
    wn = np.concatenate([rng.permutation(w[loop]), pw[:, 0], pw[:, 1], rng.permutation(w[one_way])])
    return a, b, wn


def _reverse_index(key: np.ndarray, a: np.ndarray, b: np.ndarray, n_cells: int) -> np.ndarray:
    """Index in ``key`` (pre * n_cells + post, unique) of each edge b -> a."""
    order = np.argsort(key)
    return order[np.searchsorted(key[order], b * n_cells + a)]


# -- the controls runner ---------------------------------------------------------------------
#: start network kinds, in the report's order
KINDS = ("connectome", "shuffle", "random")


@dataclass
class StartNetwork:
    """One start network's learning run: its curve, train and held-out results.

    label: ``connectome``, ``shuffle-<seed>`` or ``random-<seed>``; kind: one of KINDS;
    seed: the null network's seed (None for the connectome). curve_best / curve_mean:
    (generations,) the population's best and mean train fitness per generation;
    initial_train / initial_train_ci: the start network's own train fitness and
    chemotaxis index (gains all 1); best_train: the best candidate's train fitness;
    heldout / heldout_ci: the best candidate's held-out fitness and chemotaxis index;
    initial_heldout / initial_heldout_ci: the start network's own; wall_s: seconds its
    learning and evaluation took.
    """

    label: str
    kind: str
    seed: int | None
    curve_best: list[float]
    curve_mean: list[float]
    initial_train: float
    initial_train_ci: float
    best_train: float
    heldout: float
    heldout_ci: float
    initial_heldout: float
    initial_heldout_ci: float
    wall_s: float

    @property
    def learning_area(self) -> float:
        """Mean over generations of the best fitness found so far (higher: learns faster)."""
        return float(np.mean(np.maximum.accumulate(np.asarray(self.curve_best))))


@dataclass
class Reference:
    """A fixed controller's fitness: train and held-out mean fitness and chemotaxis index."""

    label: str
    train: float
    train_ci: float
    heldout: float
    heldout_ci: float


@dataclass
class ControlsReport:
    """What :func:`run_controls` found (module docstring); :meth:`save` writes it."""

    task: str
    budget_generations: int
    population: int
    optimiser: str
    n_train: int
    n_heldout: int
    networks: list[StartNetwork]
    references: list[Reference]
    seed: int
    wall_s: float = 0.0
    comparison: dict = field(default_factory=dict)

    def network(self, label: str) -> StartNetwork:
        for n in self.networks:
            if n.label == label:
                return n
        raise KeyError(label)

    def compare(self) -> dict:
        """For the learning area and the held-out fitness: the connectome's value, each
        control kind's mean and SD, the connectome's rank among all and the empirical
        one-sided p-value per kind (module docstring)."""
        real = self.network("connectome")
        out = {}
        for metric in ("learning_area", "heldout"):
            v0 = getattr(real, metric)
            row = {"connectome": v0}
            for kind in KINDS[1:]:
                vals = np.array([getattr(n, metric) for n in self.networks if n.kind == kind], np.float64)
                if vals.size == 0:
                    continue
                k = int((vals >= v0).sum())
                row[kind] = {"n": int(vals.size), "mean": float(vals.mean()),
                             "sd": float(vals.std(ddof=1)) if vals.size > 1 else 0.0,
                             "at_least_as_good": k, "p_value": (k + 1) / (vals.size + 1)}
            everyone = sorted((getattr(n, metric) for n in self.networks), reverse=True)
            row["rank"] = 1 + sum(1 for v in everyone if v > v0)
            row["of"] = len(everyone)
            out[metric] = row
        return out

    def to_dict(self) -> dict:
        d = asdict(self)
        for n, row in zip(self.networks, d["networks"], strict=True):
            row["learning_area"] = n.learning_area
        d["comparison"] = self.compare()
        return d

    @classmethod
    def from_dict(cls, data: dict) -> ControlsReport:
        """The report :meth:`to_dict` wrote (``controls.json``), e.g. to re-render it."""
        nets = [StartNetwork(**{k: v for k, v in n.items() if k != "learning_area"}) for n in data["networks"]]
        refs = [Reference(**r) for r in data["references"]]
        rest = {k: v for k, v in data.items() if k not in ("networks", "references", "comparison")}
        return cls(networks=nets, references=refs, **rest)

    def to_markdown(self) -> str:
        cmp = self.compare()
        lines = [f"# Controls: task {self.task}", "",
                 f"The same optimisation ({self.optimiser}, population {self.population}, "
                 f"{self.budget_generations} generations, seed {self.seed}) from the connectome, "
                 f"{sum(n.kind == 'shuffle' for n in self.networks)} degree-preserving shuffles and "
                 f"{sum(n.kind == 'random' for n in self.networks)} random networks of the same size and sign "
                 f"balance; train fitness on {self.n_train} starts, held-out on {self.n_heldout} never trained on. "
                 f"Learning area: the mean over generations of the best fitness found so far.", "",
                 "| start network | own train fitness | best train fitness | learning area | own held-out | "
                 "held-out fitness | held-out CI | wall s |",
                 "|---|---|---|---|---|---|---|---|"]
        for n in self.networks:
            lines.append(f"| {n.label} | {n.initial_train:.4f} | {n.best_train:.4f} | {n.learning_area:.4f} | "
                         f"{n.initial_heldout:.4f} | {n.heldout:.4f} | {n.heldout_ci:.3f} | {n.wall_s:.1f} |")
        lines += ["", "Reference points (no learning):", "",
                  "| controller | train fitness | train CI | held-out fitness | held-out CI |", "|---|---|---|---|---|"]
        for r in self.references:
            lines.append(f"| {r.label} | {r.train:.4f} | {r.train_ci:.3f} | {r.heldout:.4f} | {r.heldout_ci:.3f} |")
        lines += ["", "The connectome against the controls (p: one-sided empirical, (k + 1) / (n + 1), k controls "
                  "at least as good):", "",
                  "| measure | connectome | rank | shuffles mean (SD), p | random mean (SD), p |", "|---|---|---|---|---|"]
        for metric, row in cmp.items():
            cells = []
            for kind in KINDS[1:]:
                k = row.get(kind)
                cells.append(f"{k['mean']:.4f} ({k['sd']:.4f}), p = {k['p_value']:.3f}" if k else "-")
            name = {"learning_area": "learning area", "heldout": "held-out fitness"}[metric]
            lines.append(f"| {name} | {row['connectome']:.4f} | {row['rank']} of {row['of']} | "
                         f"{cells[0]} | {cells[1]} |")
        lines += ["", "![learning curves](controls.png)", ""]
        return "\n".join(lines)

    def save(self, out_dir: str | Path) -> Path:
        """controls.md, controls.json and controls.png in ``out_dir``; returns the .md path."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "controls.json").write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        plot_controls(self, out / "controls.png")
        md = out / "controls.md"
        md.write_text(self.to_markdown())
        return md


def plot_controls(report: ControlsReport, path: str | Path) -> Path:
    """Learning curves (best train fitness per generation) of every start network, the
    reference points as horizontal lines, and the held-out fitness per network."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"connectome": "black", "shuffle": "tab:blue", "random": "tab:orange"}
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [2, 1]})
    seen = set()
    for n in report.networks:
        g = np.arange(1, len(n.curve_best) + 1)
        label = n.kind if n.kind not in seen else None
        seen.add(n.kind)
        ax.plot(g, np.maximum.accumulate(n.curve_best), color=colours[n.kind], lw=2.2 if n.kind == "connectome" else 1,
                alpha=1.0 if n.kind == "connectome" else 0.6, label=label)
    styles = iter(["--", ":", "-."])
    for r in report.references:
        ax.axhline(r.train, color="grey", ls=next(styles, "--"), lw=1, label=f"{r.label} (no learning)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel("generation")
    ax.set_ylabel("best train fitness so far")
    ax.set_title(f"{report.task}: learning from each start network")
    ax.legend(fontsize=8)
    for i, kind in enumerate(KINDS):
        vals = [n.heldout for n in report.networks if n.kind == kind]
        bx.scatter(np.full(len(vals), i) + np.linspace(-0.1, 0.1, len(vals)) * (len(vals) > 1), vals,
                   color=colours[kind], s=30 if kind == "connectome" else 15)
    for r, ls in zip(report.references, ["--", ":", "-."], strict=False):
        bx.axhline(r.heldout, color="grey", ls=ls, lw=1)
    bx.set_xticks(range(len(KINDS)), KINDS)
    bx.set_ylabel("held-out fitness of the best candidate")
    bx.set_title("generalisation")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def start_networks(connectome: Connectome, n_controls: int, seed: int) -> list[tuple[str, str, int | None, Connectome]]:
    """(label, kind, seed, network): the connectome, then n_controls shuffles, then
    n_controls random networks, their seeds seed, seed + 1, ..."""
    from worminator.connectome.shuffles import degree_preserving_shuffle

    if isinstance(n_controls, bool) or not isinstance(n_controls, int | np.integer) or n_controls < 1:
        raise ConfigError(f"controls: the number of control networks must be an integer >= 1, got {n_controls!r}")
    base = _seed(seed)
    nets: list[tuple[str, str, int | None, Connectome]] = [("connectome", "connectome", None, connectome)]
    seeds = [base + k for k in range(int(n_controls))]
    nets += [(f"shuffle-{s}", "shuffle", s, degree_preserving_shuffle(connectome, s)) for s in seeds]
    nets += [(f"random-{s}", "random", s, random_network(connectome, s)) for s in seeds]
    return nets


def run_controls(task, connectome: Connectome, space, budget: int | None, n_controls: int, seed: int,
                 out_dir: str | Path, *, workers: int = 0, address: str | None = None, resume: bool = False,
                 progress: Callable[[str], None] | None = None) -> ControlsReport:
    """Learn the task from the connectome and from n_controls degree-preserving shuffles and
    n_controls random networks of it, with the same optimiser, seed and budget (``budget``
    generations of the task's population; None: the task's), and report (module docstring).

    task: a :class:`~worminator.learning.tasks.Task`; connectome: the real network; space:
    its :class:`~worminator.learning.params.ParameterSpace` (applied to every network);
    seed: the null networks' first seed; out_dir: one folder per start network (its
    checkpoint, so ``resume`` continues an interrupted run) and the report's files.
    workers/address: Ray, as :func:`worminator.learning.optimise.learn`. progress: called
    with a line per finished start network.
    """
    from worminator.learning.evaluate import evaluate
    from worminator.learning.klinotaxis import TurnWhenFalling, evaluate_klinotaxis
    from worminator.learning.optimise import learn

    t_start = time.perf_counter()
    out = Path(out_dir)
    generations = task.optimiser.generations if budget is None else int(budget)
    if generations < 1:
        raise ConfigError(f"controls: the budget must be >= 1 generation, got {budget!r}")
    if not task.heldout_starts:
        raise ConfigError(f"controls: task {task.name!r} ({task.path or 'spec'}) has no [[heldout]] starts; the "
                          "controls compare how each start network generalises to starts it never trained on")
    heldout = task.heldout_starts
    nets = start_networks(connectome, n_controls, seed)
    results = []
    for label, kind, s, net in nets:
        t0 = time.perf_counter()
        state = learn(task, out / label, connectome=net, space=space, generations=generations, workers=workers,
                      address=address, resume=resume and (out / label / "checkpoint.pkl").exists())
        x = np.vstack([space.x0(), state.best_x])
        train = evaluate(task, net, space, x[:1], task.train_starts, workers=workers, address=address)
        held = evaluate(task, net, space, x, heldout, workers=workers, address=address)
        results.append(StartNetwork(
            label=label, kind=kind, seed=s,
            curve_best=[h["best"] for h in state.history], curve_mean=[h["mean"] for h in state.history],
            initial_train=float(train.mean()[0]), initial_train_ci=float(train.chemotaxis_index()[0]),
            best_train=float(state.best_fitness),
            heldout=float(held.mean()[1]), heldout_ci=float(held.chemotaxis_index()[1]),
            initial_heldout=float(held.mean()[0]), initial_heldout_ci=float(held.chemotaxis_index()[0]),
            wall_s=time.perf_counter() - t0))
        if progress is not None:
            r = results[-1]
            progress(f"{label}: best train {r.best_train:.4f}, held-out {r.heldout:.4f} (CI {r.heldout_ci:.3f}), "
                     f"{r.wall_s:.1f} s")
    real = results[0]
    refs = [Reference("unmodified connectome", real.initial_train, real.initial_train_ci, real.initial_heldout,
                      real.initial_heldout_ci)]
    try:
        k_train, k_held = evaluate_klinotaxis(task, task.train_starts), evaluate_klinotaxis(task, heldout)
        refs.append(Reference("klinotaxis controller", float(k_train.mean()[0]), float(k_train.chemotaxis_index()[0]),
                              float(k_held.mean()[0]), float(k_held.chemotaxis_index()[0])))
        # the strategy a constant-speed steering body lets a network express (klinotaxis.TurnWhenFalling)
        t_train = evaluate_klinotaxis(task, task.train_starts, TurnWhenFalling())
        t_held = evaluate_klinotaxis(task, heldout, TurnWhenFalling())
        refs.append(Reference("turn-when-falling controller", float(t_train.mean()[0]),
                              float(t_train.chemotaxis_index()[0]), float(t_held.mean()[0]),
                              float(t_held.chemotaxis_index()[0])))
    except ConfigError as exc:  # a world without food: no klinotaxis reference, said in the report
        if progress is not None:
            progress(f"klinotaxis reference skipped: {exc}")
    report = ControlsReport(task=task.name, budget_generations=generations, population=task.optimiser.population,
                            optimiser=task.optimiser.method, n_train=len(task.train_starts), n_heldout=len(heldout),
                            networks=results, references=refs, seed=_seed(seed),
                            wall_s=time.perf_counter() - t_start)
    report.save(out)
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m worminator.learning.controls SPEC --out DIR [--controls N] ...``: the
    controls of a task (what ``worminator learn SPEC --controls N`` is to run). Returns the
    exit status; bad input is one line on stderr and status 2."""
    import argparse
    import sys

    from worminator.errors import WorminatorError

    ap = argparse.ArgumentParser(prog="worminator-learn-controls", description=__doc__.splitlines()[0])
    ap.add_argument("spec", help="task preset name or TOML file (as worminator learn takes)")
    ap.add_argument("--out", required=True, help="output folder (one subfolder per start network, the report)")
    ap.add_argument("--controls", type=int, default=3, metavar="N",
                    help="shuffles and random networks, N of each (default 3)")
    ap.add_argument("--generations", type=int, default=None, help="the budget (default: the task's)")
    ap.add_argument("--seed", type=int, default=0, help="first seed of the null networks (default 0)")
    ap.add_argument("--workers", type=int, default=0, help="Ray workers (as worminator learn)")
    ap.add_argument("--address", default=None, help="Ray cluster address (as worminator learn)")
    ap.add_argument("--resume", action="store_true", help="continue the start networks' checkpoints in --out")
    args = ap.parse_args(argv)
    try:
        if args.controls < 1:
            raise ConfigError(f"--controls: need at least 1 control network of each kind, got {args.controls}")
        if args.generations is not None and args.generations < 1:
            raise ConfigError(f"--generations: need at least 1, got {args.generations}")
        if args.seed < 0:
            raise ConfigError(f"--seed: must be >= 0, got {args.seed}")
        from worminator.connectome import load
        from worminator.learning.params import ParameterSpace
        from worminator.learning.tasks import load_task

        task = load_task(args.spec)
        connectome = load(task.source or "celegans")
        space = ParameterSpace.from_spec(task.space, connectome)
        report = run_controls(task, connectome, space, args.generations, args.controls, args.seed, args.out,
                              workers=args.workers, address=args.address, resume=args.resume,
                              progress=lambda line: print(line, flush=True))
    except WorminatorError as exc:
        print(f"worminator learn --controls: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {Path(args.out) / 'controls.md'} ({report.wall_s:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
