"""Evaluate a population: candidates x starts as ONE batch of brains and bodies.

``evaluate(task, connectome, space, X, starts)`` runs every candidate of X (C, dim) from
every start (S of them) for the task's episode: B = C x S robots in the task's world, the
brains in one :class:`~worminator.learning.brains.PopulationBrain` (instance b has its
candidate's weights), the bodies in the body's batched :class:`~worminator.body.World`
(one World per food position the starts use, normally one). Each brain period is the closed
loop's (``ClosedLoop.step``): robots whose motor program is done sense, their brains tick
with the electrode set the sensor map chose, the motor map starts their programs, physics
moves every robot.

Determinism: busbice brains start at rest and are deterministic; the body's noise of robot
(c, s) is the stream of ``start.seed`` alone, so an episode's result depends neither on the
batch it ran in nor on how candidates were split over workers, and every candidate meets
the same noise at a start (common random numbers). Episode (c, s) is what ``worminator run
LEARNED.graphml --robots 1 --seed SEED`` does from that start's pose (tested).

Measures (each (C, S), :data:`MEASURES`); distances are to the nearest food source:

- ``chemotaxis_index``: +1 where the robot ends in the attractant region (within
  ``task.radius_m`` of the source), -1 in the control region (as far around the control
  point: the source mirrored through the arena's centre, or ``task.control_m``), else 0.
  Its mean over episodes is the assay's index CI = (A - C) / N over all N robots
  (Bargmann & Horvitz 1991; robots ending elsewhere count in N), in [-1, 1];
- ``approach``: (d0 - d_end) / d0; ``proximity``: 1 - mean over time of d / d0;
- ``final_distance_m``; ``time_to_source_s`` (first time within radius_m; the episode
  length if never); ``time_at_source_s`` (seconds within radius_m: food eaten);
- ``coverage_cells`` (0.5 m grid cells visited); ``distance_m`` (path length);
- ``contacts`` (contact onsets: a wall stopped the robot); ``contact_free_m`` (path length
  before the first contact);
- ``reversal_fraction``: touch onsets followed by a backward program within 2 s, over
  touch onsets (0 with no touch), as ``experiments.metrics.contact_reversal_fraction``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import threading
from dataclasses import dataclass

import numba as nb
import numpy as np

from worminator.body.arena import Arena, load_arena
from worminator.body.motor_map import KIND_BUSBICE, load_motor_map
from worminator.body.robots import load_robot
from worminator.body.scanner import load_scanner
from worminator.body.sensor_map import load_sensor_map
from worminator.body.streams import make_streams
from worminator.body.world import World
from worminator.connectome.types import Connectome
from worminator.errors import ConfigError
from worminator.learning.brains import PopulationBrain, brain_network
from worminator.learning.params import ParameterSpace
from worminator.learning.tasks import Start, Task
from worminator.loop.trajectory import ACTION_CODE

MEASURES = ("chemotaxis_index", "approach", "proximity", "final_distance_m", "time_to_source_s",
            "time_at_source_s", "coverage_cells", "distance_m", "contacts", "contact_free_m", "reversal_fraction")
#: the coverage grid (as experiments.metrics.coverage_cells's default)
COVERAGE_GRID_M = 0.5
#: a touch counts as reversed when a backward program starts within this many seconds
REVERSAL_WINDOW_S = 2.0
#: a rollout thread's smallest share of robots (fewer: starting a thread costs more than it saves)
ROBOTS_PER_THREAD = 256
#: robots per compiled episode call (whole candidates): 64 (8 candidates x 8 starts) keep a
#: call's brain state, fired masks and weights (~0.3 MB) in a core's L2 through the episode
ROBOTS_PER_CALL = 64


@dataclass
class Fitness:
    """What a population did: ``fitness`` (C, S) = sum of weight x measure, less the
    parameters' penalty (C,); ``measures``: name -> (C, S) float64 (:data:`MEASURES`)."""

    fitness: np.ndarray
    measures: dict[str, np.ndarray]
    penalty: np.ndarray

    @property
    def n_candidates(self) -> int:
        return int(self.fitness.shape[0])

    def mean(self) -> np.ndarray:
        """(C,) mean fitness over starts: what the optimiser maximises."""
        return self.fitness.mean(axis=1)

    def chemotaxis_index(self) -> np.ndarray:
        """(C,) the assay's CI = (A - C) / N over each candidate's episodes."""
        return self.measures["chemotaxis_index"].mean(axis=1)

    def summary(self, c: int) -> dict[str, float]:
        """Candidate c's measures averaged over starts (and its fitness)."""
        out = {"fitness": float(self.fitness[c].mean())}
        out.update({k: float(np.mean(v[c])) for k, v in self.measures.items()})
        return out

    @staticmethod
    def concatenate(parts: list[Fitness]) -> Fitness:
        return Fitness(np.concatenate([p.fitness for p in parts]),
                       {k: np.concatenate([p.measures[k] for p in parts]) for k in parts[0].measures},
                       np.concatenate([p.penalty for p in parts]))


def world_arena(task: Task, food_m: tuple[float, float] | None = None) -> Arena:
    """The task's world, with its one food source moved to ``food_m`` when given."""
    arena = load_arena(task.world)
    if food_m is None:
        return arena
    food = [k for k, f in enumerate(arena.fields) if f.kind == "food"]
    if len(food) != 1:
        raise ConfigError(f"task {task.name!r}: a start's food_m moves the world's food source, but world "
                          f"{arena.name!r} has {len(food)} food sources")
    fields = list(arena.fields)
    fields[food[0]] = dataclasses.replace(fields[food[0]], center_m=tuple(food_m))
    return dataclasses.replace(arena, fields=tuple(fields))


def control_point(task: Task, arena: Arena, source_m) -> tuple[float, float]:
    """The chemotaxis assay's control point: ``task.control_m``, else the source mirrored
    through the centre of the arena's bounds."""
    if task.control_m is not None:
        return task.control_m
    x0, y0, x1, y1 = arena.bounds_m()
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return 2 * cx - source_m[0], 2 * cy - source_m[1]


def evaluate(task: Task, connectome: Connectome, space: ParameterSpace, X, starts: tuple[Start, ...] | None = None,
             *, workers: int = 0, address: str | None = None) -> Fitness:
    """Run candidates X (C, dim) from ``starts`` (default: the task's train starts) as one
    batch and return their Fitness (fitness (C, S) and the measures).

    workers > 1 (or ``address``, a Ray cluster) splits the candidates over Ray workers,
    each evaluating its share as one batch; results are the same as in one process.
    """
    X = space.clip(np.atleast_2d(np.asarray(X, np.float64)))
    starts = tuple(task.train_starts if starts is None else starts)
    if not starts:
        raise ConfigError(f"task {task.name!r}: no starts to evaluate")
    if (workers and workers > 1) or address:
        from worminator.learning.distributed import evaluate_distributed

        return evaluate_distributed(task, connectome, space, X, starts, workers=workers, address=address)
    weights = space.weights(connectome, X)
    measures = rollout(task, connectome, weights, starts)
    fit = np.zeros((X.shape[0], len(starts)))
    for k, wk in task.fitness_weights.items():
        fit += wk * measures[k]
    penalty = space.penalty(X)
    return Fitness(fit - penalty[:, None], measures, penalty)


def rollout(task: Task, connectome: Connectome, weights: np.ndarray, starts: tuple[Start, ...], *,
            threads: int | None = None, compiled: bool | None = None) -> dict[str, np.ndarray]:
    """The measures (name -> (C, S)) of candidates with edge weights (C, n_edges) from
    ``starts``: C x S robots in one batch (see the module docstring), on ``threads`` threads
    (default :func:`rollout_threads`). compiled: the robots of each World (one per food
    position) in chunks of whole candidates (about :data:`ROBOTS_PER_CALL` robots), each
    chunk's episode one call of :func:`~worminator.learning.episode_kernel.run_episode`, the
    threads taking chunks in turn (default: unless the sensor map has inject / clamp
    bindings, which only the period by period loop applies); False: period by period from
    Python, the candidates in ``threads`` slices (at most one per candidate). The measures
    are the same."""
    C, S = weights.shape[0], len(starts)
    # rows grouped by food position (one World each); within a group, candidate-major
    groups = _food_groups(starts)
    # the robots run in independent chunks or slices, on threads with no per-tick barrier
    # between them (numba's per-tick threads were 2.5x slower than one thread on a loaded machine)
    compiled_arg = compiled
    setup = _taken_setup(task, connectome, starts, C, compiled)
    if setup is None:
        setup = _build_setup(task, connectome, starts, C, compiled, threads)
    compiled = setup.compiled
    n_slices = rollout_threads(C * S, compiled=compiled) if threads is None else max(1, int(threads))
    worlds, spans, slices, row_c, row_s = setup.worlds, setup.spans, setup.slices, setup.row_c, setup.row_s
    B = row_c.size
    brain_dt_s, n_ticks, network = setup.brain_dt_s, setup.n_ticks, setup.network

    def brain_for(a: int, b: int) -> PopulationBrain:
        own, local = np.unique(row_c[a:b], return_inverse=True)
        # compiled episodes read the brains' motor output alone: readout_only drops the pushes
        # into unread muscles and runs the state in int16 where its bound fits (the period
        # loop, the reference, keeps every cell's accumulator)
        return PopulationBrain(connectome, weights[own], local, order=task.order, readout=task.readout,
                               network=network, readout_only=compiled)

    if compiled:
        # a world's robots run in chunks of whole candidates, ROBOTS_PER_CALL robots or so
        # (a chunk's brain state, fired masks and weights stay in a core's L2 through its
        # episode), taken in turn by the threads, so they finish together; a chunk's episode
        # and then its measures are one compiled call each, in its thread (both let go of the
        # GIL; its brain is built there too, while the other threads run): only (B,) measures
        # come back
        chunks = []
        for q, ((a, b), ss) in enumerate(zip(spans, groups.values(), strict=True)):
            step = len(ss) * max(1, ROBOTS_PER_CALL // len(ss))
            chunks += [(q, lo, min(lo + step, b - a)) for lo in range(0, b - a, step)]
        done: list = [None] * len(chunks)
        taken = itertools.count()  # next() is atomic under the GIL: each chunk runs once

        def run_chunks() -> None:
            for i in iter(taken.__next__, None):
                if i >= len(chunks):
                    return
                q, lo, hi = chunks[i]
                a = spans[q][0]
                brain = brain_for(a + lo, a + hi)
                done[i] = _compiled_measures(task, worlds[q], _run_compiled(worlds[q], brain, n_ticks, brain_dt_s,
                                                                            lo, hi), brain_dt_s)

        n_threads = min(n_slices, len(chunks))
        if n_threads == 1:
            run_chunks()
        else:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="rollout") as pool:
                for f in [pool.submit(run_chunks) for _ in range(n_threads)]:
                    f.result()  # a chunk's error is raised here
        for w in worlds:
            for _ in range(n_ticks):  # as World.act keeps it, one period at a time
                w.time_s += brain_dt_s
        measured = [{name: np.concatenate([m[name] for m in done]) for name in done[0]}]
    else:
        xs = np.empty((n_ticks + 1, B))
        ys = np.empty((n_ticks + 1, B))
        contact = np.zeros((n_ticks, B), bool)
        touch = np.zeros((n_ticks, B), bool)
        backward = np.zeros((n_ticks, B), bool)
        brains = [brain_for(a, b) for a, b in spans]

        def run_slice(k: int) -> dict[str, np.ndarray]:
            for q in range(*slices[k]):
                a, b = spans[q]
                _step_episode(task, [worlds[q]], [(0, b - a)], brains[q], n_ticks, brain_dt_s, xs[:, a:b],
                              ys[:, a:b], contact[:, a:b], touch[:, a:b], backward[:, a:b])
            # the slice's measures in its own thread (numpy lets go of the GIL on the big
            # arrays, so the slices' measures overlap); every measure is a robot's own (one
            # column each, summed as one contiguous row), so they are those of the whole batch
            q0, q1 = slices[k]
            lo_k, hi_k = spans[q0][0], spans[q1 - 1][1]
            cols = slice(lo_k, hi_k)
            return _measures(task, worlds[q0:q1], [(a - lo_k, b - lo_k) for a, b in spans[q0:q1]], xs[:, cols],
                             ys[:, cols], contact[:, cols], touch[:, cols], backward[:, cols], brain_dt_s)

    if compiled:
        pass
    elif len(slices) == 1:
        measured = [run_slice(0)]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=len(slices), thread_name_prefix="rollout") as pool:
            measured = list(pool.map(run_slice, range(len(slices))))  # list(): a slice's error is raised here
    out = {}
    for k in measured[0]:
        out[k] = np.empty((C, S))
        out[k][row_c, row_s] = np.concatenate([m[k] for m in measured])
    if compiled:  # the next generation restarts these Worlds instead of building its own
        _keep_setup(task, connectome, starts, C, compiled_arg, setup)
    return out


@dataclass
class _Setup:
    """A rollout's set-up, kept between generations (:func:`_taken_setup`): the Worlds (one
    per slice and food position; world k holds rows spans[k], its robots from starts
    world_rows[k]), the rows' candidates and starts, the brains' compiled network."""

    compiled: bool
    worlds: list
    spans: list
    slices: list
    row_c: np.ndarray
    row_s: np.ndarray
    world_rows: list
    start_streams: np.ndarray
    starts: tuple
    brain_dt_s: float
    n_ticks: int
    network: object

    def restart(self) -> None:
        """Every World back at its robots' starts, as a new World starts them (World()
        ends with the same reset)."""
        for w, sidx in zip(self.worlds, self.world_rows, strict=True):
            w.reset(np.array([self.starts[s].x_m for s in sidx]), np.array([self.starts[s].y_m for s in sidx]),
                    np.array([self.starts[s].heading_rad for s in sidx]), streams=self.start_streams[sidx])
            w.sense_period_s = self.brain_dt_s


#: compiled rollouts' set-ups kept for the next generation (task, connectome, key, setup):
#: parsing the body's files, the arenas, a World per food position (its sensors' composed
#: kernel) and the brain network cost ~20 ms a generation on the main thread, before any
#: robot moves. A set-up is taken out while a rollout uses it (so threads never share one)
#: and given back when it ends well
_SETUPS: list = []
_SETUPS_LOCK = threading.Lock()
#: set-ups kept at most (the oldest goes first)
SETUPS_KEPT = 4


def _taken_setup(task: Task, connectome: Connectome, starts: tuple, C: int, compiled: bool | None) -> _Setup | None:
    """A kept set-up for the same task and connectome (the same objects), starts and number
    of candidates, restarted; None where there is none (or it is in use)."""
    key = (tuple(starts), C, compiled)
    with _SETUPS_LOCK:
        for k, (t, c, kk, _) in enumerate(_SETUPS):
            if t is task and c is connectome and kk == key:
                setup = _SETUPS.pop(k)[3]
                break
        else:
            return None
    setup.restart()
    return setup


def _keep_setup(task: Task, connectome: Connectome, starts: tuple, C: int, compiled: bool | None,
                setup: _Setup) -> None:
    with _SETUPS_LOCK:
        _SETUPS.append((task, connectome, (tuple(starts), C, compiled), setup))
        del _SETUPS[:-SETUPS_KEPT]


def _food_groups(starts: tuple) -> dict[tuple | None, list[int]]:
    """The starts' indices by food position (None: no food), in order of first appearance:
    a rollout's Worlds, one per position, in this order."""
    groups: dict[tuple | None, list[int]] = {}
    for s, st in enumerate(starts):
        groups.setdefault(None if st.food_m is None else tuple(st.food_m), []).append(s)
    return groups


def _build_setup(task: Task, connectome: Connectome, starts: tuple, C: int, compiled: bool | None,
                 threads: int | None) -> _Setup:
    """The Worlds, rows and brain network of a rollout of C candidates from ``starts``
    (see :func:`rollout`); ConfigError naming the task where its body or a start is wrong."""
    S = len(starts)
    groups = _food_groups(starts)
    # the body's components loaded once (each World would parse their files again)
    try:
        body = {"robot": load_robot(task.robot), "scanner": load_scanner(task.scanner),
                "sensor_map": load_sensor_map(task.sensor_map), "motor_map": load_motor_map(task.motor_map)}
    except ConfigError as exc:
        raise ConfigError(f"task {task.name!r} ({task.path or 'spec'}) body: {exc}") from None
    if compiled is None:
        compiled = not body["sensor_map"].analogue
    n_slices = rollout_threads(C * S, compiled=compiled) if threads is None else max(1, int(threads))
    # compiled: one World per food position, its robots run in chunks that the threads take
    # in turn (below); the period loop: the candidates split into slices, a World each
    parts = [np.arange(C)] if compiled else [p for p in np.array_split(np.arange(C), n_slices) if p.size]
    arenas = {}
    for food, ss in groups.items():
        arenas[food] = arena = world_arena(task, food)
        x0, y0, x1, y1 = arena.bounds_m()
        for s in ss:
            if not (x0 < starts[s].x_m < x1 and y0 < starts[s].y_m < y1):
                raise ConfigError(f"task {task.name!r} ({task.path or 'spec'}) starts: start #{s + 1} at "
                                  f"({starts[s].x_m:g}, {starts[s].y_m:g}) m is outside world {arena.name!r} "
                                  f"(walls span x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m)")
    per_seed = {seed: make_streams(seed, 1)[0] for seed in {st.seed for st in starts}}
    start_streams = np.stack([per_seed[st.seed] for st in starts])  # (S, 4): start s's stream
    # rows: slice-major, then grouped by food position (one World each), then candidate-major
    row_c, row_s, worlds, spans, slices, world_rows = [], [], [], [], [], []
    lo = 0
    for part in parts:
        first = len(worlds)
        for food, ss in groups.items():
            cc, sidx = np.meshgrid(part, np.array(ss), indexing="ij")
            cc, sidx = cc.ravel(), sidx.ravel()
            n = cc.size
            try:
                # each robot's noise is its start's own stream (the one `worminator run --seed`
                # gives robot 0), handed to the World (spawning its seed's n would be wasted)
                w = World(n, arena=arenas[food], **body, contact=task.contact,
                          x_m=np.array([starts[s].x_m for s in sidx]), y_m=np.array([starts[s].y_m for s in sidx]),
                          heading_rad=np.array([starts[s].heading_rad for s in sidx]),
                          streams=start_streams[sidx])
            except ConfigError as exc:
                raise ConfigError(f"task {task.name!r} ({task.path or 'spec'}) starts: {exc}") from None
            worlds.append(w)
            world_rows.append(sidx)
            spans.append((lo, lo + n))
            row_c.append(cc)
            row_s.append(sidx)
            lo += n
        slices.append((first, len(worlds)))
    row_c, row_s = np.concatenate(row_c), np.concatenate(row_s)
    brain_dt_s = float(task.brain_dt_s or worlds[0].scanner.period_s)
    for w in worlds:
        w.sense_period_s = brain_dt_s
    n_ticks = int(math.floor(task.episode_s / brain_dt_s + 1e-9))
    # one brain per world (its robots' instances in its rows' order): a world's episode is
    # one unit of work, its robots independent of every other world's. Each brain holds its
    # own candidates' weights only (instances renumbered to them): the weights' set-up
    # (CSR order, integer widths, the state's headroom) is done once per candidate
    network = brain_network(connectome, order=task.order, readout=task.readout)
    return _Setup(compiled, worlds, spans, slices, row_c, row_s, world_rows, start_streams, starts, brain_dt_s,
                  n_ticks, network)



def rollout_threads(n_robots: int, *, compiled: bool = True) -> int:
    """How many slices (threads) a rollout of n_robots runs in: numba's thread count
    (``NUMBA_NUM_THREADS``), one per ROBOTS_PER_THREAD robots at most. Compiled episodes
    (GIL-free calls per chunk of robots) take them all. The period-by-period loop takes at most
    one more than the cores the load average leaves idle: its slices hand the GIL to each
    other between kernels, and on a machine loaded past its cores each hand-over waits for
    the scheduler (2 slices measured 1.5x slower than 1 at load 3.7 on 2 cores). The
    results are the same however many slices run (each robot's episode is its own)."""
    most = max(1, min(nb.get_num_threads(), n_robots // ROBOTS_PER_THREAD))
    if compiled:
        return most
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    idle = cores - (os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0)
    return max(1, min(most, 1 + int(max(idle, 0.0))))


def _run_compiled(world: World, brain: PopulationBrain, n_ticks: int, dt_s: float, lo: int = 0,
                  hi: int | None = None) -> tuple[np.ndarray, ...]:
    """The episode of a world's robots lo..hi-1 (b of them, brain instance k = robot lo + k)
    in compiled calls of :func:`~worminator.learning.episode_kernel.run_episode` (one,
    unless the brain's state must widen on the way). Returns their records, as
    :func:`_step_episode` records them: xs, ys (n_ticks + 1, b) float64, contact, touch,
    backward (n_ticks, b) bool, C-contiguous. The caller advances ``world.time_s``."""
    from worminator.body.world import act_kernel
    from worminator.kernel_calls import address_of
    from worminator.learning.act_kernel import act_body
    from worminator.learning.brains import tick_lanes
    from worminator.learning.episode_kernel import run_episode

    hi = world.n_robots if hi is None else hi
    b = hi - lo
    smap = world.sensor_map
    fire_sets = brain.fire_sets(smap)
    # the world's own contiguous records: the kernels' argument types are the same for
    # every slice (one compile), and each thread writes its own memory
    own = (np.empty((n_ticks + 1, b)), np.empty((n_ticks + 1, b)), np.zeros((n_ticks, b), np.bool_),
           np.zeros((n_ticks, b), np.bool_), np.zeros((n_ticks, b), np.bool_))
    own[0][0], own[1][0] = world.x_m[lo:hi], world.y_m[lo:hi]
    # views of robots lo..hi-1 (contiguous, so the kernels' argument types are the world's)
    sense_state, act_state = world.sense_state(lo, hi), world.act_state(lo, hi)
    ticked, no_pause = np.zeros(b, np.bool_), np.zeros(b, np.bool_)
    left, right = np.zeros(b), np.zeros(b)
    scratch = (np.empty(world.beam_buffer_size), ticked, no_pause, left, right, np.zeros(b, np.bool_))
    choice = world.fire_choice[lo:hi]  # the sense kernel writes each robot's electrode set here
    touch_outcome = 0 if smap.n_rules else -2
    busbice_motor = world.motor.kind == KIND_BUSBICE
    sense = address_of(world.sense_entry, (ticked, scratch[0], *sense_state))
    # the body's own act kernel less its wheel odometry, which no measure reads (a motor
    # law's composed kernel is kept as it is)
    act_entry = act_body if world.act_entry is act_kernel else world.act_entry
    act = address_of(act_entry, (left, right, ticked, no_pause, True, float(dt_s), *act_state))
    t = 0
    while t < n_ticks:
        n = brain.reserve(n_ticks - t)
        args = brain.lane_args(fire_sets)  # (the state may have widened: its dtype picks the brain's code)
        lanes = address_of(tick_lanes, (*args[:12], ticked, *args[12:14], choice, *args[14:]))
        run_episode(t, t + n, float(dt_s), busbice_motor, touch_outcome, args, choice, sense_state, act_state,
                    scratch, own, (sense, lanes, act))
        t += n
    return own


def _compiled_measures(task: Task, world: World, records: tuple[np.ndarray, ...], dt_s: float) -> dict[str, np.ndarray]:
    """One world's measures (name -> (b,)) from its :func:`_run_compiled` records, in one
    compiled pass (:func:`~worminator.learning.episode_measures.measure_world`): the numbers
    :func:`_measures` gives for the same records."""
    from worminator.learning.episode_measures import measure_world

    food = _food_m(world.arena)
    control = control_point(task, world.arena, food[0]) if food.shape[0] else (np.nan, np.nan)
    return measure_world(*records, food, control, radius_m=task.radius_m, grid_m=COVERAGE_GRID_M,
                         reversal_window_s=REVERSAL_WINDOW_S, dt_s=dt_s)


def _step_episode(task, worlds, spans, brain, n_ticks, brain_dt_s, xs, ys, contact, touch, backward) -> None:
    """Step one slice's robots (worlds with their row spans in the slice) for the episode,
    recording positions xs, ys (n_ticks + 1, b) and events (n_ticks, b) in place. Each
    brain period is the closed loop's: robots whose motor program is done sense, their
    brains tick with the electrode set the sensor map chose, the motor map starts their
    programs, physics moves every robot."""
    B = xs.shape[1]
    smap = worlds[0].sensor_map
    fire_sets = brain.fire_sets(smap)
    analogue = _analogue_cells(smap, brain)
    touch_outcome = 0 if smap.n_rules else -2
    ticked = np.empty(B, bool)
    choice = np.empty(B, np.int64)
    left = np.empty(B)
    right = np.empty(B)
    busbice_motor = worlds[0].motor.kind == KIND_BUSBICE
    from worminator.loop import fused

    action = np.empty(B, np.int8)
    for w, (a, b) in zip(worlds, spans, strict=True):
        xs[0, a:b], ys[0, a:b] = w.x_m, w.y_m
    # the worlds' kernels called as World.sense / World.act call them, with their argument
    # records built once (no setting changes during an episode): per tick, Python only
    # passes arrays along
    sense_args = [(np.empty(w.beam_buffer_size), *w.sense_state()) for w in worlds]
    act_args = [w.act_state() for w in worlds]
    no_pause = np.zeros(B, bool)
    last_touch = np.zeros(B, bool)
    for t in range(n_ticks):
        for w, (a, b), args in zip(worlds, spans, sense_args, strict=True):
            np.logical_not(w.busy, out=ticked[a:b])
            w.sense_entry(ticked[a:b], *args)
            out = w.outcome
            choice[a:b] = w.fire_choice
            if touch_outcome == 0:
                np.copyto(last_touch[a:b], out == 0, where=ticked[a:b])
        clamps = _apply_analogue(analogue, worlds, spans, ticked, brain) if analogue else ()
        motor = brain.tick(ticked, fire_sets, choice, parallel=False)
        if clamps:  # a clamp holds the state before and after the step
            acc = brain.acc
            for rows, cells, v in clamps:
                acc[rows[:, None], cells[None, :]] = v[:, None]
            brain.acc = acc
        left[:] = motor[:, 0]
        right[:] = motor[:, 1]
        for w, (a, b), args in zip(worlds, spans, act_args, strict=True):
            # = w.act(left, right, ticked, dt_s=brain_dt_s): pause where the outcome says
            w.act_entry(left[a:b], right[a:b], ticked[a:b], no_pause[a:b], True, brain_dt_s, *args)
            w.time_s += brain_dt_s
            xs[t + 1, a:b], ys[t + 1, a:b] = w.x_m, w.y_m
            contact[t, a:b] = w.contact
            if busbice_motor:
                fused.classify_programs(w.motor.prog, action[a:b])
        np.logical_and(ticked, last_touch, out=touch[t])
        if busbice_motor:
            np.logical_and(ticked, action == ACTION_CODE["backward"], out=backward[t])


def _analogue_cells(smap, brain: PopulationBrain) -> list[tuple]:
    """The sensor map's inject / clamp bindings as (binding index, binding, cells (k,) int64)."""
    index = brain.network.index
    out = []
    for q, b in enumerate(smap.analogue):
        cells = np.array(sorted(index[n] for n in b.neurons if n in index), np.int64)
        if not cells.size:
            raise ConfigError(f"sensor map {smap.name!r}: none of the binding {b.name!r} neurons "
                              f"({', '.join(b.neurons)}) is in the connectome")
        out.append((q, b, cells))
    return out


def _apply_analogue(analogue, worlds, spans, ticked, brain: PopulationBrain) -> list[tuple]:
    """Apply inject / clamp bindings to the brains that tick, as ``loop.analogue`` does for
    busbice (an integer accumulator): inject adds ``rint(offset + gain * reading)`` before
    the tick, clamp sets it (returned as (rows, cells, values) to set again after the tick).
    The reading gates by (above, below). Goes through ``brain.acc`` (B, N), read and
    assigned back whole: the brain may keep its state in another layout."""
    clamps = []
    acc = brain.acc
    changed = False
    for q, b, cells in analogue:
        for w, (a, e) in zip(worlds, spans, strict=True):
            r = w.observed[:, w.analogue_columns[q]]
            on = ticked[a:e] & (b.above < r) & (r < b.below)
            rows = np.flatnonzero(on)
            if not rows.size:
                continue
            v = np.rint(b.offset + b.gain * r[rows]).astype(np.int64)
            changed = True
            if b.mode == "inject":
                acc[(a + rows)[:, None], cells[None, :]] += v[:, None]
            else:
                acc[(a + rows)[:, None], cells[None, :]] = v[:, None]
                clamps.append((a + rows, cells, v))
    if changed:
        brain.acc = acc
    return clamps


def _food_m(arena: Arena) -> np.ndarray:
    """(F, 2) the centres of the arena's food sources (F may be 0)."""
    return np.array([f.center_m for f in arena.fields if f.kind == "food"], np.float64).reshape(-1, 2)


def _measures(task, worlds, spans, xs, ys, contact, touch, backward, dt_s) -> dict[str, np.ndarray]:
    """Per-row measures (B,) from the recorded positions (T+1, B) and events (T, B): the
    reference (numpy) computation; the compiled episodes use :func:`_compiled_measures`."""
    B = xs.shape[1]
    T = contact.shape[0]
    d = np.full_like(xs, np.nan)
    dc = np.full_like(xs, np.nan)
    for w, (a, b) in zip(worlds, spans, strict=True):
        food = _food_m(w.arena)
        if food.shape[0]:
            dd = np.hypot(xs[:, a:b, None] - food[:, 0], ys[:, a:b, None] - food[:, 1])
            d[:, a:b] = dd.min(axis=2)
            cx, cy = control_point(task, w.arena, food[0])
            dc[:, a:b] = np.hypot(xs[:, a:b] - cx, ys[:, a:b] - cy)
    r = task.radius_m
    d0 = d[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        approach = (d0 - d[-1]) / d0
        proximity = 1.0 - _over_time(d[1:]) / T / d0
    inside = d[1:] <= r
    first = np.where(inside.any(axis=0), inside.argmax(axis=0) + 1, T)
    ci = np.where(d[-1] <= r, 1.0, np.where(dc[-1] <= r, -1.0, 0.0))
    ci[np.isnan(d[-1])] = np.nan
    step = np.hypot(np.diff(xs, axis=0), np.diff(ys, axis=0))
    onset = contact & ~np.vstack([np.zeros((1, B), bool), contact[:-1]])
    any_contact = onset.any(axis=0)
    first_contact = np.where(any_contact, onset.argmax(axis=0), T)
    before = np.arange(T)[:, None] < first_contact[None, :]
    gx = np.floor(xs / COVERAGE_GRID_M).astype(np.int64)
    gy = np.floor(ys / COVERAGE_GRID_M).astype(np.int64)
    span = int(max(gx.max() - gx.min(), gy.max() - gy.min())) + 1
    code = (gx - gx.min()) * span + (gy - gy.min())
    # cells visited per robot: distinct codes in its column (sorted, then counted where they change)
    ordered = np.sort(code, axis=0)
    cov = (1 + (ordered[1:] != ordered[:-1]).sum(axis=0)).astype(np.float64)
    t_onset = touch & ~np.vstack([np.zeros((1, B), bool), touch[:-1]])
    window = int(round(REVERSAL_WINDOW_S / dt_s))
    csum = np.vstack([np.zeros((1, B), np.int64), np.cumsum(backward, axis=0)])
    ends = np.minimum(np.arange(T) + window + 1, T)
    reversed_ = (csum[ends] - csum[np.arange(T)]) > 0
    n_touch = t_onset.sum(axis=0)
    rev = np.where(n_touch > 0, (t_onset & reversed_).sum(axis=0) / np.maximum(n_touch, 1), 0.0)
    return {
        "chemotaxis_index": ci,
        "approach": approach,
        "proximity": proximity,
        "final_distance_m": d[-1],
        "time_to_source_s": np.where(np.isnan(d[-1]), np.nan, first * dt_s),
        "time_at_source_s": inside.sum(axis=0) * dt_s,
        "coverage_cells": cov,
        "distance_m": _over_time(step),
        "contacts": onset.sum(axis=0).astype(np.float64),
        "contact_free_m": _over_time(step * before),
        "reversal_fraction": rev.astype(np.float64),
    }


def _over_time(a: np.ndarray) -> np.ndarray:
    """(B,) sums over time of a (T, B): each robot's column summed as one contiguous row, so
    the rounding is the same whatever the batch (numpy sums a strided axis otherwise)."""
    return np.ascontiguousarray(a.T).sum(axis=1)


def chemotaxis_summary(x_m: np.ndarray, y_m: np.ndarray, arena: Arena, *, radius_m: float = 1.0,
                       control_m: tuple[float, float] | None = None) -> dict[str, object] | None:
    """The chemotaxis assay of robots ending at (x_m, y_m) (n,) in ``arena``: None without
    food; else ``chemotaxis_index`` = (A - C) / N (A: robots within radius_m of the nearest
    food source, C: within radius_m of the control point, the first source mirrored through
    the arena's centre unless ``control_m``), the counts, and the final distance to the
    nearest source per robot and its mean. What ``worminator run`` puts in summary.json."""
    food = np.array([f.center_m for f in arena.fields if f.kind == "food"], np.float64).reshape(-1, 2)
    if not food.shape[0]:
        return None
    x, y = np.asarray(x_m, np.float64), np.asarray(y_m, np.float64)
    d = np.hypot(x[:, None] - food[:, 0], y[:, None] - food[:, 1]).min(axis=1)
    if control_m is None:
        x0, y0, x1, y1 = arena.bounds_m()
        control_m = (x0 + x1 - food[0, 0], y0 + y1 - food[0, 1])
    dc = np.hypot(x - control_m[0], y - control_m[1])
    a = int(np.sum(d <= radius_m))
    c = int(np.sum((d > radius_m) & (dc <= radius_m)))
    return {"chemotaxis_index": (a - c) / max(x.size, 1), "attractant_robots": a, "control_robots": c,
            "region_radius_m": float(radius_m), "control_m": [float(v) for v in control_m],
            "final_distance_to_food_m": [float(v) for v in d], "mean_final_distance_to_food_m": float(d.mean())}


__all__ = ["MEASURES", "Fitness", "chemotaxis_summary", "control_point", "evaluate", "rollout", "world_arena"]
