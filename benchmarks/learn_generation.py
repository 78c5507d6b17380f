"""One generation of learning: 64 candidates x 8 starts, Worminator's batched evaluate vs Brian2.

The work: the chemotaxis task (``learning/presets/chemotaxis.toml``: the food-patch plate,
the paper's touch plus the klinotaxis senses, 8 training starts, 150 s episodes) with each
of 64 candidate weight sets (neuron-class gains drawn around 1, as CMA-ES's first
generation does), every candidate from every start: 512 episodes, and each candidate's
fitness (every measure of every episode).

Both sides run the same brain rule and the same body: busbice's order-free
("synchronous") variant, the one Brian2 can express (as ``benchmarks/closed_loop.py``), and
the ``differential`` motor map (Brian2 cannot pause a brain during a timed motor program),
so the task is the preset with ``order = "synchronous"`` and ``motor_map = "differential"``.

* Worminator: ``worminator.learning.evaluate.evaluate(task, connectome, space, X, starts)``,
  the 512 robots as one batch (:class:`~worminator.learning.brains.PopulationBrain` with a
  weight row per candidate, one batched :class:`~worminator.body.world.World`).
* Brian2, the peer route: the candidates one at a time, each as ``closed_loop.py``'s Brian2
  brain (its 8 starts as 8 copies of the network in one NeuronGroup, the electrode group,
  the synapses with the candidate's weights) closed through a World of 8 robots by two
  network_operations (sense at the start of the step, motor readout and the body at the
  end). The Brian2 network is built and its code generated once, outside the timings;
  per candidate only its weights are set (``Synapses.w``), the state and the World reset,
  and the episode run. That is generous to the peer: one Brian2 network per candidate
  would pay code generation each time.

Checked in the same run: before timing for a few candidates (``--check-candidates``), and
for all of them after every timed run, every measure of every episode (chemotaxis index, final distance, time-mean distance, path length,
coverage, contacts, ...) from Brian2 equals Worminator's exactly (the body is the same code
and the brain's arithmetic is integer on both sides, so the trajectories are the same to
the bit; a time-mean of the distance and the path length differ if any pose of any tick
does). The ratio is printed only where they agree. Same repeats on both sides, medians
(min-max), machine line and load average before and after; each side's process CPU beside
its wall time (the target is the wall-time ratio). Needs the benchmark
environment (``bash benchmarks/setup_env.sh``):

    .venv-bench/bin/python benchmarks/learn_generation.py [--repeats 3] [--modes numpy cython]
        [--candidates 64] [--episode-s 150] [--quick]

Worminator's rollout runs its robots in chunks of 64 (8 candidates x 8 starts), each chunk's
whole episode and then its measures one compiled call each (``learning.episode_kernel``,
``learning.episode_measures``), taken in turn by ``NUMBA_NUM_THREADS`` threads (one per 256
robots at most), without the GIL; ``NUMBA_NUM_THREADS=1`` runs them on one thread. This host schedules by
session: while other sessions load it past its cores a second thread adds no CPU share, so
quote the load average with every figure (docs/learning-generation.md has the measured
figures).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _brian2_busbice import busbice_groups  # noqa: E402
from _common import Timer, load_after, machine_line, ratio  # noqa: E402

MODES = ("numpy", "cython")


def benchmark_task(episode_s: float | None = None):
    """The chemotaxis preset on the rule and motor map both sides can run."""
    from worminator.learning.tasks import load_task

    task = load_task("chemotaxis").replace(order="synchronous", motor_map="differential")
    return task if episode_s is None else task.replace(episode_s=float(episode_s))


def candidates(space, n: int, seed: int = 0) -> np.ndarray:
    """(n, dim) gains around 1 (sigma 0.5, clipped to the bounds): a first CMA-ES generation."""
    rng = np.random.default_rng(seed)
    return space.clip(1.0 + 0.5 * rng.standard_normal((n, space.dim)))


class Brian2Candidate:
    """One candidate at a time in Brian2: S copies of the network (one per start), closed
    through a World of S robots, the rule of ``closed_loop.py``'s Brian2Loop; the electrode
    sets are the sensor map's fire sets (laser outcome x klinotaxis bindings)."""

    def __init__(self, task, connectome, starts, target: str) -> None:
        import brian2 as b2

        from worminator.body.streams import make_streams
        from worminator.body.world import World
        from worminator.engine import compile_network
        from worminator.learning.evaluate import world_arena
        from worminator.models.busbice import BusbiceModel

        b2.start_scope()
        b2.prefs.codegen.target = target
        b2.prefs.logging.console_log_level = "WARNING"
        if any(s.food_m is not None for s in starts):
            raise SystemExit("the benchmark's starts must share the world's food position")
        self.task, self.starts = task, tuple(starts)
        S = len(starts)
        self.world = world = World(S, arena=world_arena(task), robot=task.robot, scanner=task.scanner,
                                   sensor_map=task.sensor_map, motor_map=task.motor_map, contact=task.contact,
                                   x_m=np.array([s.x_m for s in starts]), y_m=np.array([s.y_m for s in starts]),
                                   heading_rad=np.array([s.heading_rad for s in starts]))
        # each robot's noise is its start's own stream, as evaluate gives it
        self.streams = np.stack([make_streams(s.seed, 1)[0] for s in starts])
        self.dt_s = dt_s = float(task.brain_dt_s or world.scanner.period_s)
        world.sense_period_s = dt_s
        self.n_ticks = int(math.floor(task.episode_s / dt_s + 1e-9))
        net = compile_network(connectome, BusbiceModel(order="synchronous"), order="synchronous",
                              readout=task.readout)
        self.network = net
        # the engine's CSR is the connectome's edges sorted by (pre, post)
        self.csr = np.lexsort((connectome.post, connectome.pre))
        dt = dt_s * b2.second
        smap = world.sensor_map
        sets = [np.unique([net.index[c] for c in smap.fire_set_neurons(k) if c in net.index]).astype(np.int64)
                for k in range(smap.n_fire_sets)]
        K = len(sets)
        n = net.n_cells
        cells, syn, electrodes, stim, self.stim_edge = busbice_groups(b2, net, S, sets, dt)
        self.syn, self.stim = syn, stim
        self.v = cells.variables["v"].get_value()
        switch = electrodes.variables["on"].get_value()
        ro = net.readout
        base = (np.arange(S) * n)[:, None]
        left_idx, right_idx = (base + ro.left[None, :]).ravel(), (base + ro.right[None, :]).ravel()
        reset_idx = (base + ro.reset_cells[None, :]).ravel()
        touch_rule = 0 if smap.n_rules else -2
        self.xs = np.zeros((self.n_ticks + 1, S))
        self.ys = np.zeros_like(self.xs)
        self.contact = np.zeros((self.n_ticks, S), bool)
        self.touch = np.zeros((self.n_ticks, S), bool)
        self._t = 0
        all_ticked = np.ones(S, bool)

        @b2.network_operation(dt=dt, when="start", name="sense")
        def sense():
            if world.busy.any():
                raise RuntimeError("a robot is busy: the Brian2 brain cannot pause (use the differential motor map)")
            outcome = world.sense(mask=all_ticked)
            choice = world.fire_choice
            switch[:] = False
            hit = np.flatnonzero(choice >= 0)
            switch[hit * K + choice[hit]] = True
            self.touch[self._t] = outcome == touch_rule

        @b2.network_operation(dt=dt, when="end", name="act")
        def act():
            v = self.v
            ml = np.rint(v[left_idx].reshape(S, -1).sum(axis=1))
            mr = np.rint(v[right_idx].reshape(S, -1).sum(axis=1))
            v[reset_idx] = 0.0
            world.act(ml, mr, all_ticked, dt_s=dt_s)
            t = self._t = self._t + 1
            self.xs[t], self.ys[t] = world.x_m, world.y_m
            self.contact[t - 1] = world.contact

        self.net = b2.Network(cells, syn, electrodes, stim, sense, act)
        self.net.run(0 * b2.second)  # code generation (cython: compilation) outside the timings

    def evaluate_one(self, weights: np.ndarray) -> dict[str, np.ndarray]:
        """One candidate's episodes from every start: measures name -> (S,); weights
        (n_edges,) in the connectome's edge order."""
        import brian2 as b2

        from worminator.learning.evaluate import _measures

        S = len(self.starts)
        # (not named w: Brian2 resolves names in the caller's namespace too, and warns)
        csr_weight = weights[self.csr].astype(np.float64)
        self.syn.w = np.tile(csr_weight, S)
        self.stim.w = np.tile(csr_weight[self.stim_edge], S)
        world = self.world
        world.reset(np.array([s.x_m for s in self.starts]), np.array([s.y_m for s in self.starts]),
                    np.array([s.heading_rad for s in self.starts]))
        world.streams[:] = self.streams
        self.v[:] = 0.0
        self._t = 0
        self.xs[0], self.ys[0] = world.x_m, world.y_m
        self.net.run(self.n_ticks * self.dt_s * b2.second)
        if self._t != self.n_ticks:
            raise RuntimeError(f"Brian2 ran {self._t} steps, not {self.n_ticks}")
        backward = np.zeros_like(self.contact)  # the differential map runs no backward programs
        return _measures(self.task, [world], [(0, S)], self.xs, self.ys, self.contact, self.touch,
                         backward, self.dt_s)

    def evaluate(self, weights: np.ndarray) -> dict[str, np.ndarray]:
        """Every candidate, one at a time: weights (C, n_edges) -> measures name -> (C, S)."""
        rows = [self.evaluate_one(w) for w in weights]
        return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


class CpuTimer(Timer):
    """Process CPU seconds (all threads) of repeated calls: beside the wall time, what a
    loaded host cannot inflate as much (while other sessions fill both cores, Worminator's
    second thread adds wall time but no CPU share; Brian2's runtime is one thread)."""

    def __enter__(self):
        self._c0 = time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.samples.append(time.process_time() - self._c0)


def same_measures(ours: dict, theirs: dict) -> str | None:
    """None where every measure of every episode is equal, else what differs first."""
    for k, a in ours.items():
        b = theirs[k]
        if not np.array_equal(a, b, equal_nan=True):
            c, s = np.argwhere(~((a == b) | (np.isnan(a) & np.isnan(b))))[0]
            return f"{k} of candidate {c} from start {s}: Worminator {a[c, s]!r}, Brian2 {b[c, s]!r}"
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--episode-s", type=float, default=None, help="episode length (default: the preset's 150 s)")
    ap.add_argument("--modes", nargs="*", default=list(MODES), choices=MODES,
                    help="Brian2 runtime modes (none: Worminator's side alone, no ratio)")
    ap.add_argument("--repeats", type=int, default=3, help="timed generations per side (default 3)")
    ap.add_argument("--check-candidates", type=int, default=4,
                    help="candidates compared before timing (every timed run is compared in full too)")
    ap.add_argument("--quick", action="store_true", help="8 candidates, 30 s episodes, numpy only, 1 repeat")
    args = ap.parse_args(argv)
    if args.quick:
        args.candidates, args.episode_s, args.modes, args.repeats = 8, args.episode_s or 30.0, ["numpy"], 1
    try:
        import brian2 as b2
    except ImportError:
        print("brian2 is not installed here: run with .venv-bench/bin/python (bash benchmarks/setup_env.sh)")
        return 2
    from worminator.connectome import load
    from worminator.learning.evaluate import evaluate
    from worminator.learning.params import ParameterSpace

    task = benchmark_task(args.episode_s)
    connectome = load(task.source or "celegans")
    space = ParameterSpace.from_spec(task.space, connectome)
    starts = task.train_starts
    X = candidates(space, args.candidates)
    weights = space.weights(connectome, X)
    C, S = X.shape[0], len(starts)
    print(f"# one generation: {C} candidates x {S} starts, task {task.name!r} ({task.episode_s:g} s episodes, "
          f"busbice synchronous, differential motor map), {space.kind} gains (dim {space.dim}); Brian2 "
          f"{b2.__version__}; {args.repeats} timed generations per side, median (min-max)")
    print("# " + machine_line())

    evaluate(task, connectome, space, X[:2], starts)  # compiles or loads the kernels
    ours, ours_cpu, fit = Timer(), CpuTimer(), None
    for _ in range(args.repeats):
        with ours, ours_cpu:
            fit = evaluate(task, connectome, space, X, starts)
    n_ticks = int(math.floor(task.episode_s / float(task.brain_dt_s or 0.2) + 1e-9))
    work = C * S * n_ticks
    print(f"Worminator batched evaluate ({C * S} robots in one batch): {ours.seconds()} per generation, "
          f"{ours.rate(work)} robot-ticks, process CPU {ours_cpu.seconds()}; mean fitness {fit.mean().mean():.4f}, "
          f"best {fit.mean().max():.4f}")
    for mode in args.modes:
        brian = Brian2Candidate(task, connectome, starts, mode)
        k = min(args.check_candidates, C)  # untimed check on a subset first
        mismatch = same_measures({n: m[:k] for n, m in fit.measures.items()}, brian.evaluate(weights[:k]))
        if mismatch:
            print(f"Brian2 {mode}: DISAGREES with Worminator ({mismatch}); not timed")
            continue
        theirs, theirs_cpu, agree = Timer(), CpuTimer(), True
        for _ in range(args.repeats):
            with theirs, theirs_cpu:
                measures = brian.evaluate(weights)
            agree &= same_measures(fit.measures, measures) is None
        print(f"Brian2 {mode:6s} one candidate at a time ({S} robots each): {theirs.seconds()} per generation, "
              f"{theirs.rate(work)} robot-ticks; every measure of all {C * S} episodes "
              f"{'equal' if agree else 'DIFFER'} in every timed run ({k} candidates checked before); Worminator is "
              f"{ratio(theirs, ours, agree)} faster (target >= 50x); process CPU {theirs_cpu.seconds()}, "
              f"{ratio(theirs_cpu, ours_cpu, agree)} Worminator's")
    print("# ratio: Brian2's wall time over Worminator's for the same generation (same rule, same body, same "
          "measures out)")
    print(load_after())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
