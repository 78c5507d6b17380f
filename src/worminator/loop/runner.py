"""The closed loop: a batch of robots, each driven by its own copy of the connectome.

Per brain period (``brain_dt_s``, the scanner period by default), for the whole batch at once:

1. robots whose motor program is done sense: the scanner's frontal beams against the
   arena, then the sensor map (touch, else food) -> which electrode set fires;
2. their brains run one period (Simulation.step with per-robot electrode sets; busy robots'
   brains hold their state, as in Busbice's program, which does not tick while it moves):
   ``brain_steps_per_period`` steps of the network's dt_s (one for Busbice's integer model,
   by its definition; round(period / dt_s) for a continuous-time one), the electrode set
   firing at the first step and the motor readout summed over all of them (docs/body.md);
3. the motor map turns each ticked brain's left/right muscle sums into a motor program;
4. physics drives every robot through its program exactly (arcs, ramps, wall contact).

The engine and the body never see each other: this module couples them through the sensor
map's neuron names (resolved once to index sets) and the motor readout. It names no neuron
model: :meth:`ClosedLoop.run` asks the simulation which compiled period loop runs its
brain (:meth:`Simulation.period_loop`, the model's own ``NeuronModel.period_loop``) and
calls that one (:data:`PERIOD_LOOPS`).
"""

from __future__ import annotations

import functools
import math
import sys
from importlib import metadata

import numba
import numpy as np

from worminator import kernel_cache
from worminator.body.motor_map import KIND_BUSBICE
from worminator.body.world import World, act_kernel, sense_kernel
from worminator.connectome.readouts import no_readout_message
from worminator.connectome.types import Connectome
from worminator.engine import Network, Simulation, compile_network
from worminator.errors import ConfigError, SimulationError
from worminator.kernel_calls import address_of
from worminator.loop import contract_periods, fused
from worminator.loop.analogue import AnalogueInputs
from worminator.loop.config import LoopConfig
from worminator.loop.trajectory import ACTION_CODE, Trajectories
from worminator.models.simd import thread_pool

#: periods per compiled call of a run (a progress-bar update each)
CHUNK_PERIODS = 250
#: the compiled run gives each thread at least this many robots (fewer: one thread)
MIN_ROBOTS_PER_THREAD = 64
#: a compiled run's slices are cut at multiples of this many robots where they are wider
#: (the SIMD lane kernels' groups, e.g. 16 x 64 doubles per cell: no partial group)
SLICE_ALIGN = 16
#: the compiled period loops by the name a model gives (``NeuronModel.period_loop``): the
#: ClosedLoop method that runs n periods through it, and the loop's kernel (what a first
#: run compiles)
PERIOD_LOOPS = {
    "fused": ("_run_fused", fused.run_periods),
    "contract": ("_run_contract", contract_periods.run_contract_periods),
}


class ClosedLoop:
    """n_robots robots in one arena, each with its own brain state and random streams.

    Args:
        config: a LoopConfig.
        connectome: use this Connectome instead of loading ``config.source``.
        network: use this compiled (e.g. perturbed) Network; it must be compiled from the
            same connectome.
    """

    def __init__(self, config: LoopConfig | None = None, *, connectome: Connectome | None = None,
                 network: Network | None = None) -> None:
        self.config = config = config or LoopConfig()
        if connectome is None:
            if network is not None:
                connectome = network.connectome
            else:
                from worminator.connectome import load

                connectome = load(config.source)
        self.connectome = connectome
        if network is None:
            network = compile_network(connectome, config.model, populations=config.populations or None,
                                      params=config.model_params, order=config.order, readout=config.readout)
        if network.readout is None:
            raise ConfigError(no_readout_message(connectome.name or str(connectome.source), connectome.cells))
        if config.readout == "auto" and network.readout.name != "custom":
            # the run's record names the readout ``auto`` chose, so a replay needs no choice
            self.config = config = config.replace(readout=network.readout.name)
        self.base_network = network
        self.world = _make_world(config)
        self.brain_dt_s = float(config.brain_dt_s or self.world.scanner.period_s)
        self.world.sense_period_s = self.brain_dt_s  # the sensors' derivatives span one period
        # the trajectories' touch column: the first laser rule's outcome (none without rules)
        self._touch_outcome = 0 if self.world.sensor_map.n_rules else -2
        self.physics_dt_s = float(config.physics_dt_s or self.brain_dt_s)
        n_sub = self.brain_dt_s / self.physics_dt_s
        if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ConfigError(f"brain_dt_s ({self.brain_dt_s}) must be a whole multiple of physics_dt_s ({self.physics_dt_s})")
        self._substeps = int(round(n_sub))
        #: engine ticks per brain period (the network's steps_per_period: period / dt_s)
        self.brain_steps_per_period = self._steps_per_period(network)
        self._fire_sets = self._resolve_outcomes(network)
        #: the sensor map's inject / clamp bindings (:mod:`worminator.loop.analogue`); a run
        #: with any takes step() by step(): the compiled brain kernels take electrode sets only
        self._analogue = AnalogueInputs(self.world.sensor_map, self.world.analogue_columns, network, config.n_robots)
        # The brain's own seed is derived from the config seed so that brains and bodies
        # draw from independent streams.
        self._brain_seed = np.random.SeedSequence([int(config.seed), 1])
        self.sim = Simulation(network, config.n_robots, seed=self._brain_seed,
                              random_initial_state=config.random_initial_state)
        self._ablations: dict[str, np.ndarray] = {}
        self._pending: np.ndarray | None = None  # (B, N) electrode stimulations not yet delivered
        self._record_cells = self.sim.network.select(config.record_cells) if config.record_cells else None
        self.want_fired = False
        #: run() executes whole chunks of periods in compiled code where it can (the same
        #: result as step() by step(); :mod:`worminator.loop.fused`); False: step() by step().
        self.compiled_run = True
        self._compiled_for: set[int] = set()  # period loops whose callees _compile_callees saw
        self.reset()

    # -- wiring ---------------------------------------------------------------------------
    def _steps_per_period(self, network: Network) -> int:
        """Engine ticks per brain period of ``network``; ConfigError naming the settings
        when the period is not a whole number of the network's steps."""
        try:
            return network.steps_per_period(self.brain_dt_s)
        except ConfigError as exc:
            period = ("brain_dt_s" if self.config.brain_dt_s is not None
                      else f"brain_dt_s (unset: the scanner {self.config.scanner!r}'s period)")
            raise ConfigError(
                f"closed loop: {period} = {self.brain_dt_s:g} s must be a whole multiple of the network's "
                f"dt_s = {network.dt_s:g} s (model_params MODEL dt_s, or compile_network(dt_s=...)): {exc}") from None

    def _resolve_outcomes(self, network: Network) -> tuple[np.ndarray, np.ndarray]:
        """Each electrode set's neuron names -> cell indices (CSR over the sensor map's
        sets: its outcomes, each with every subset of its bindings)."""
        smap = self.world.sensor_map
        named = [*zip(self.world.outcome_names, smap.outcome_neurons, strict=True),
                 *((f"binding {b.name}", b.neurons) for b in smap.all_binds)]
        for outcome, names in named:
            if names and not any(n in network.index for n in names):
                raise ConfigError(
                    f"sensor map {smap.name!r}: none of the {outcome!r} neurons "
                    f"({', '.join(names)}) is in the connectome {self.connectome.name or self.connectome.source!r}")
        sets = []
        for k in range(smap.n_fire_sets):
            present = [n for n in smap.fire_set_neurons(k) if n in network.index]
            sets.append(np.array([network.index[n] for n in present], np.int64))
        ptr = np.zeros(len(sets) + 1, np.int64)
        np.cumsum([s.size for s in sets], out=ptr[1:])
        return ptr, np.concatenate(sets) if sets else np.zeros(0, np.int64)

    @property
    def network(self) -> Network:
        return self.sim.network

    @property
    def arena(self):
        return self.world.arena

    @property
    def n_robots(self) -> int:
        return self.config.n_robots

    # -- state for front ends ------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Simulated seconds: ticks x brain_dt_s (counted, so no float drift over long runs)."""
        return self.n_ticks * self.brain_dt_s

    @property
    def pose(self) -> np.ndarray:
        """(B, 3) [x_m, y_m, heading_rad]."""
        w = self.world
        return np.stack([w.x_m, w.y_m, w.heading_rad], axis=1)

    @property
    def velocity(self) -> np.ndarray:
        """(B, 2) [v_mps, omega_radps]."""
        return np.stack([self.world.v_mps, self.world.omega_radps], axis=1)

    @property
    def touch(self) -> np.ndarray:
        """(B,) bool: the last sensed outcome was the first rule's (touch) outcome."""
        return self._touch.copy()

    @property
    def activity(self) -> np.ndarray:
        """(B, N) float32 in [0, 1]: depolarisation of every cell, for display."""
        return self.sim.activity()

    @property
    def sensor_sector_rad(self) -> tuple[float, float]:
        """(lo, hi) angles, robot frame, of the first sensor rule (the frontal touch sector);
        (0, 0) for a map without laser rules."""
        if not self.world.sensor_map.rules:
            return 0.0, 0.0
        lo, hi = self.world.sensor_map.rules[0].sector_deg
        return math.radians(lo), math.radians(hi)

    # -- control --------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Every robot back at the start pose with a fresh brain; same seed, same rollout."""
        if seed is not None:
            self.config = self.config.replace(seed=int(seed))
            self._brain_seed = np.random.SeedSequence([int(seed), 1])
        self.world.reset(seed=self.config.seed)
        self.sim.rng = np.random.default_rng(self._brain_seed)
        self.sim.reset()
        self._analogue.reset()
        B = self.config.n_robots
        self._touch = np.zeros(B, bool)
        self.action = np.zeros(B, np.int8)
        self.ticked = np.zeros(B, bool)
        self.motor_left = np.zeros(B, np.int64)
        self.motor_right = np.zeros(B, np.int64)
        self.fired = np.zeros((B, self.network.n_cells), bool)
        self._pending = None
        self.n_ticks = 0

    def stimulate(self, cells, instances=None) -> None:
        """Fire ``cells`` by electrode at each robot's next brain tick (one-shot), in
        ``instances`` (None: all)."""
        idx = self.network.select(cells)
        rows = slice(None) if instances is None else np.atleast_1d(instances)
        if self._pending is None:
            self._pending = np.zeros((self.n_robots, self.network.n_cells), bool)
        self._pending[rows, idx] = True

    def set_network(self, network: Network) -> None:
        """Swap in a perturbed network (same cells) live; brain states are kept."""
        steps = self._steps_per_period(network)
        self.sim.set_network(network)
        self.brain_steps_per_period = steps

    def set_ablation(self, cells, on: bool) -> None:
        """Toggle the ablation of a group/selection live (composes with other toggles)."""
        key = cells if isinstance(cells, str) else ",".join(map(str, cells))
        if on:
            self._ablations[key] = self.base_network.select(cells)
        else:
            self._ablations.pop(key, None)
        net = self.base_network
        if self._ablations:
            net = net.remove_cells(np.unique(np.concatenate(list(self._ablations.values()))))
        self.sim.set_network(net)

    @property
    def ablations(self) -> tuple[str, ...]:
        return tuple(self._ablations)

    # -- stepping -------------------------------------------------------------------------
    def step(self, electrodes: np.ndarray | None = None) -> None:
        """One brain period for every robot (sense, tick, motor program, physics).

        electrodes: (B, N) bool, cells to fire instead of what the sensor map chooses (an
        external controller, e.g. a Gymnasium agent); robots still sense (``touch``).
        """
        w = self.world
        ticked = ~w.busy
        outcome = w.sense(mask=ticked)
        fire = None
        if self._pending is not None:
            # a robot busy with its motor program does not tick: its stimulation waits
            fire = self._pending & ticked[:, None]
            self._pending[ticked] = False
            if not self._pending.any():
                self._pending = None
        choice = w.fire_choice
        if electrodes is not None:
            electrodes = np.asarray(electrodes, bool)
            fire = electrodes if fire is None else (fire | electrodes)
            choice = np.full(self.n_robots, -1, np.int64)
        # inject / clamp bindings (also under an agent's electrodes: they are the body's senses)
        self._analogue.before(self.sim, w.observed, ticked, self.brain_steps_per_period)
        try:
            res = self.sim.step(fire, active=ticked, fire_sets=self._fire_sets, fire_choice=choice,
                                want_fired=self.want_fired, n_ticks=self.brain_steps_per_period)
        finally:
            self._analogue.after(self.sim)
        left, right = res.motor_left, res.motor_right
        w.act(left, right, ticked, dt_s=self.physics_dt_s)
        for _ in range(self._substeps - 1):
            w.act(dt_s=self.physics_dt_s)
        self.ticked = ticked
        self._touch = np.where(ticked, outcome == self._touch_outcome, self._touch)
        self.action = np.where(ticked, self._actions(), ACTION_CODE["none"]).astype(np.int8)
        self.motor_left = np.where(ticked, left, 0).astype(np.int64)
        self.motor_right = np.where(ticked, right, 0).astype(np.int64)
        if res.fired is not None:
            self.fired = res.fired
        self.n_ticks += 1

    def _actions(self) -> np.ndarray:
        """(B,) action code of the program each robot started (valid where it ticked)."""
        e = self.world.motor
        if e.kind != KIND_BUSBICE:
            return np.full(self.n_robots, ACTION_CODE["drive"], np.int8)
        out = np.empty(self.n_robots, np.int8)
        fused.classify_programs(e.prog, out)
        return out

    def run(self, duration_s: float | None = None, progress: bool = False) -> Trajectories:
        """Step for ``duration_s`` (default: the config's) and return the trajectories.

        A SimulationError (a brain's accumulator about to overflow, a float brain's state
        gone NaN or infinite) stops the run and leaves the loop in an undefined state: reset() it.
        The error's ``trajectories`` attribute holds the periods before the failing call.
        """
        duration = self.config.duration_s if duration_s is None else float(duration_s)
        n_ticks = int(math.floor(duration / self.brain_dt_s + 1e-9))
        traj = Trajectories.allocate(n_ticks, self.n_robots, config=self.describe(), versions=versions(self.config.physics),
                                     brain=self.brain_time(), observable_units=self.world.observable_units)
        states = None
        if self._record_cells is not None:
            states = np.zeros((n_ticks, self.n_robots, self._record_cells.size), self.sim.state.dtype)
        bar = None
        t = 0
        # (the compiled period loop the brain's model offers, if any (Simulation.period_loop:
        # PERIOD_LOOPS), moves the kinematic World only: MuJoCo runs outside numba, so a
        # mujoco loop always takes step(); its brain kernels fire electrode sets, so a sensor
        # map with inject / clamp bindings takes step() too -- this is the one place the
        # choice is made)
        kind = self.sim.period_loop(self.brain_steps_per_period)
        compiled = (self.compiled_run and states is None and not self.want_fired and kind is not None
                    and self.config.physics == "kinematic" and not self._analogue)
        run_compiled, loop_kernel = PERIOD_LOOPS[kind] if compiled else (None, None)
        if progress and self.compiled_run and self._analogue:
            print(f"sensor map {self.world.sensor_map.name!r} has inject/clamp bindings: the run takes the "
                  "step-by-step loop (the compiled one fires electrode sets only)", file=sys.stderr, flush=True)
        sense = self.world.sense_entry
        if progress and n_ticks and kernel_cache.is_cold(
                [loop_kernel] if compiled and sense is sense_kernel and self.world.act_entry is act_kernel
                else [self.world.act_entry, sense]):
            # numba compiles on first use (a minute or more): say so rather than sit silent at 0
            print("compiling kernels once (cached for later runs)...", file=sys.stderr, flush=True)
        while t < n_ticks:
            try:
                if compiled and self._pending is None:
                    n = min(CHUNK_PERIODS, n_ticks - t)
                    getattr(self, run_compiled)(traj, t, n)
                else:
                    n = 1
                    self.step()
                    self._record(traj, t, states)
            except SimulationError as exc:
                # the periods before the failing call or chunk are whole: the caller may keep them
                exc.trajectories = traj.truncated(t)
                raise
            t += n
            if progress and bar is None:
                # the bar starts after the first chunk, which compiled or loaded the kernels,
                # so that its rate and estimate count the simulation only
                from tqdm import tqdm

                bar = tqdm(total=n_ticks, initial=t, unit="tick", desc=f"{self.n_robots} robot(s)", leave=False)
            elif bar is not None and (t % 50 < n or t == n_ticks):
                bar.update(t - bar.n)
        if bar is not None:
            bar.close()
        if states is not None:
            traj.neural_state = states
            traj.neural_cells = tuple(self.network.cells[i] for i in self._record_cells)
        return traj

    def _record(self, traj: Trajectories, t: int, states) -> None:
        """Row t of the trajectories (and neural states) after a step()."""
        w = self.world
        traj.t_s[t] = self.t_s
        traj.x_m[t] = w.x_m
        traj.y_m[t] = w.y_m
        traj.heading_rad[t] = w.heading_rad
        traj.v_mps[t] = w.v_mps
        traj.omega_radps[t] = w.omega_radps
        traj.touch[t] = self.ticked & self._touch
        traj.ticked[t] = self.ticked
        traj.action[t] = self.action
        traj.motor_left[t] = self.motor_left
        traj.motor_right[t] = self.motor_right
        if hasattr(w, "x_odom_m"):  # a body that integrates wheel odometry (else NaN)
            traj.x_odom_m[t] = w.x_odom_m
            traj.y_odom_m[t] = w.y_odom_m
            traj.heading_odom_rad[t] = w.heading_odom_rad
        if traj.observed.shape[2]:
            traj.observed[t] = w.observed
        if states is not None:
            states[t] = self.sim.state[:, self._record_cells]

    def _run_fused(self, traj: Trajectories, t0: int, n: int) -> None:
        """Rows t0..t0+n-1 of ``traj``: n periods of every robot in compiled code, the
        robots split over threads, for a brain whose model ticks in :mod:`worminator.loop.fused`
        (one tick per period from the simulation's tick plan; same result as n step()s)."""
        plan = self.sim.fused_plan()
        B = self.n_robots
        bounds = self._slices()
        k = len(bounds)
        key = (B, k, id(self._fire_sets))
        if getattr(self, "_fused_key", None) != key:
            max_set = int(np.diff(self._fire_sets[0]).max(initial=0))
            self._fused_scratch = [fused.make_scratch(B, hi - lo, max_set, self.world.beam_buffer_size)
                                   for lo, hi in bounds]
            self._fused_faults = [np.zeros(3, np.int64) for _ in bounds]
            self._fused_key = key
        w = self.world
        out = tuple(getattr(traj, c) for c in fused.OUT_COLUMNS)
        ptr, cells = self._fire_sets
        run_periods = fused.run_periods_for(w.sense_entry, w.act_entry)
        args = [(n, t0, lo, self._substeps, self.physics_dt_s, plan, w.sense_state(lo, hi), w.act_state(lo, hi), ptr,
                 cells, self._touch[lo:hi], out, self._fused_scratch[c], self._fused_faults[c],
                 (w.fire_choice[lo:hi], self._touch_outcome, w.observed[lo:hi], traj.observed))
                for c, (lo, hi) in enumerate(bounds)]
        if id(run_periods) not in self._compiled_for:
            self._compile_callees(run_periods, args[0])
            self._compiled_for.add(id(run_periods))
        if k == 1:
            done = [run_periods(*args[0])]
        else:
            pool = thread_pool()
            futures = [pool.submit(run_periods, *a) for a in args[1:]]
            done = [run_periods(*args[0])] + [f.result() for f in futures]
        if min(done) < n:
            c = int(np.argmin(done))
            fault = self._fused_faults[c]
            overflow = np.array([[0, fault[1], fault[2]]], np.int64)
            self.sim.raise_overflow(overflow, tick_offset=int(fault[0]))
        self._after_compiled(traj, t0, n, counted=False)

    def _slices(self, steps: int = 1) -> list[tuple[int, int]]:
        """The compiled run's robot slices, one per thread: at least MIN_ROBOTS_PER_THREAD
        brain ticks per period each (a brain of ``steps`` ticks a period counts ``steps``:
        a brain of 200 steps a period is worth a thread of its own), cut at multiples of
        SLICE_ALIGN robots for such brains where the slices are wider (whole lane groups of
        the SIMD kernels)."""
        B = self.n_robots
        k = max(1, min(numba.get_num_threads(), B * steps // MIN_ROBOTS_PER_THREAD, B))
        cuts = [c * B // k for c in range(k + 1)]
        if steps > 1 and B >= k * SLICE_ALIGN:  # (one tick a period: the slices as they were)
            cuts = [0, *(round(c * B / k / SLICE_ALIGN) * SLICE_ALIGN for c in range(1, k)), B]
        return [(lo, hi) for lo, hi in zip(cuts, cuts[1:], strict=False) if hi > lo]

    def _run_contract(self, traj: Trajectories, t0: int, n: int) -> None:
        """Rows t0..t0+n-1 of ``traj``: n periods of every robot in compiled code for a
        brain whose model offers its fused kernel (:meth:`Simulation.period_call`), the
        robots split over threads (:mod:`worminator.loop.contract_periods`; same result as
        n step()s, ``sim.spike_count`` too: the last period's)."""
        steps = self.brain_steps_per_period
        chunk = max(contract_periods.tick_chunks(steps)[0], 1)
        bounds = self._slices(steps)
        key = (tuple(bounds), id(self._fire_sets), steps)
        if getattr(self, "_contract_key", None) != key:
            max_set = int(np.diff(self._fire_sets[0]).max(initial=0))
            self._contract_scratch = [contract_periods.make_scratch(hi - lo, steps, max_set, self.world.beam_buffer_size)
                                      for lo, hi in bounds]
            self._contract_key = key
        w = self.world
        out = tuple(getattr(traj, c) for c in fused.OUT_COLUMNS)
        ptr, cells = self._fire_sets
        periods = contract_periods.contract_periods_for(w.sense_entry, w.act_entry)
        # the brain's views are taken each chunk: a reset or set_network makes new state arrays
        args = [(n, t0, lo, self._substeps, self.physics_dt_s, steps, self.sim.period_call(lo, hi, chunk),
                 w.sense_state(lo, hi), w.act_state(lo, hi), ptr, cells, self._touch[lo:hi], out,
                 self._contract_scratch[c], (w.fire_choice[lo:hi], self._touch_outcome, w.observed[lo:hi],
                                             traj.observed))
                for c, (lo, hi) in enumerate(bounds)]
        if id(periods) not in self._compiled_for:
            self._compile_contract_callees(periods, args[0])
            self._compiled_for.add(id(periods))
        sim = self.sim

        def run_slice(a, lo, hi):
            # step() counts the spikes of its call, a period: the kernels count into the
            # period counts, cleared before the chunk's last period (a call of its own)
            if n > 1:
                periods(n - 1, *a[1:])
            sim.clear_period_spikes(lo, hi)
            periods(1, t0 + n - 1, *a[2:])

        if len(args) == 1:
            run_slice(args[0], *bounds[0])
        else:
            pool = thread_pool()
            futures = [pool.submit(run_slice, a, *b) for a, b in zip(args[1:], bounds[1:], strict=True)]
            run_slice(args[0], *bounds[0])
            for f in futures:
                f.result()
        # a diverged brain (NaN / inf state) stops the run here, as step() does after its call
        tick = self.sim.tick
        self.sim.check_finite(f"periods {t0}..{t0 + n - 1} (brain ticks {tick}..{tick + n * steps - 1})")
        self._after_compiled(traj, t0, n, counted=True)

    def _compile_contract_callees(self, periods: contract_periods.ContractPeriods, args: tuple) -> None:
        """Before the first call of a cold contract period loop (a first run), a child
        process compiles the loop into numba's disk cache while this one compiles its
        callees (sense, act, the brain's kernel: a composed one cannot compile in a child);
        as :meth:`_compile_callees` does for the fused loop. Same machine code either way."""
        physics_dt, brain, sense_state, act_state, scratch = args[4], args[6], args[7], args[8], args[13]
        callees = periods.callees(physics_dt, brain, sense_state, act_state, scratch)
        if not kernel_cache.is_cold([periods.kernel]):
            return
        loop_args = (*args[:6], brain.head, brain.middle, *args[7:], ((0, 1),) * 4)
        child = kernel_cache.compile_in_child([(periods.kernel, loop_args)])
        if child is None:
            return
        for kernel, kernel_args in callees:
            if kernel is not None:
                address_of(kernel, kernel_args)
        child.wait()

    def _after_compiled(self, traj: Trajectories, t0: int, n: int, counted: bool) -> None:
        """The loop's and the brain's counters after n compiled periods, as n step()s leave
        them (``counted``: the brain's kernels counted the last period's spikes)."""
        w = self.world
        last = t0 + n - 1
        traj.t_s[t0:t0 + n] = (self.n_ticks + 1 + np.arange(n)) * self.brain_dt_s
        self.ticked = traj.ticked[last].copy()
        self.action = traj.action[last].copy()
        self.motor_left = traj.motor_left[last].copy()
        self.motor_right = traj.motor_right[last].copy()
        self.n_ticks += n
        self.sim.periods_done(n * self.brain_steps_per_period, counted)
        for _ in range(n * self._substeps):  # one addition per act(), as step() adds: the same float
            w.time_s += self.physics_dt_s

    def _compile_callees(self, periods: fused.Periods, args: tuple) -> None:
        """Before the period loop's first call, where its kernels must compile (an empty
        numba cache: a first run), compile them on both cores: a child process compiles the
        period loop itself and the brain kernels into numba's disk cache
        (:func:`kernel_cache.compile_in_child`) while this one compiles the sensing and
        acting kernels; then it waits, and the loop's first call loads the child's kernels.
        The loop calls its callees by address (``kernel_calls.call_none_at``), so it
        compiles without them. Same machine code as compiling all here, so the same
        results; where no child can run, this does nothing and all compiles here."""
        physics_dt, brain, sense_state, act_state, scratch = args[4], args[5], args[6], args[7], args[12]
        sense, act, one, lane = periods.callees(physics_dt, brain, sense_state, act_state, scratch)
        loop = (periods.kernel, (*args, ((0, 1),) * 4))  # the addresses' values differ, not their types
        kernels = [k for k, _ in (sense, act, one, lane, loop) if k is not None]
        if not kernel_cache.is_cold(kernels):
            return
        # a split of about equal compile seconds (CPU s on the slow 2-core host, issue 10):
        # the acting kernel (motor programs, kinematics, contact; ~18) and the laser (~3)
        # here; the loop (~13), the per-instance brain (~5) and the child's own start (~1.5)
        # there; the lane kernel (~16), when called (slices of LANES_MIN_SLICE robots or
        # more), goes there and the per-instance brain comes here
        if lane[0] is not None:
            here, there = [act, sense, one], [loop, lane]
        else:
            here, there = [act, sense], [loop, one]
        child = kernel_cache.compile_in_child(there)
        if child is None:
            return
        # and here, what a child cannot compile (a generated sensing kernel)
        for kernel, kernel_args in here + [c for c in there if not kernel_cache.child_can_compile(c[0])]:
            if kernel is not periods.kernel:
                address_of(kernel, kernel_args)
        child.wait()

    def describe(self) -> dict:
        """The run's full configuration: the LoopConfig plus the network's perturbations."""
        d = self.config.to_dict()
        d["perturbations"] = list(self.network.perturbations)
        d["connectome"] = {"name": self.connectome.name, "source": str(self.connectome.source),
                           "cells": self.connectome.n_cells, "edges": self.connectome.n_edges}
        d["start_x_m"], d["start_y_m"] = (float(v) for v in self.world.arena.start_m)
        d["brain_dt_s"] = self.brain_dt_s
        d["physics_dt_s"] = self.physics_dt_s
        return d

    def brain_time(self) -> dict:
        """The brain's time per period, as the run records it: ``period_s`` (the body's
        brain period, the config's ``brain_dt_s``), ``shared_clock`` (True: every population
        steps at the engine's tick ``engine_dt_s``) and per population ``model``, ``cells``,
        ``brain_dt_s`` (its own time step) and ``steps_per_period`` (brain_dt_s x
        steps_per_period = period_s): :meth:`worminator.engine.network.Network.brain_time`."""
        return {"period_s": self.brain_dt_s, **self.network.brain_time(self.brain_dt_s)}


def _make_world(config: LoopConfig):
    """The body of a loop: the kinematic World, or a MujocoWorld for ``physics="mujoco"``
    (same interface; mujoco imported only then)."""
    kwargs = dict(arena=config.arena, robot=config.robot, scanner=config.scanner, sensor_map=config.sensor_map,
                  motor_map=config.motor_map, seed=config.seed)
    if config.physics == "mujoco":
        from worminator.body.mujoco_world import MujocoWorld

        return MujocoWorld(config.n_robots, **kwargs)  # its contact is MuJoCo's own (it slides)
    return World(config.n_robots, contact=config.contact, **kwargs)


def versions(physics: str = "kinematic") -> dict[str, str]:
    """Versions of worminator and the libraries a result depends on (mujoco's too for a
    mujoco run); a new dict each call."""
    return dict(_versions(physics))


@functools.cache
def _versions(physics: str) -> tuple[tuple[str, str], ...]:
    # looked up once per process: each metadata.version parses a METADATA file (about 15 ms
    # of CPU for the five, on every ClosedLoop.run; a 1024-robot minute runs in ~0.1 s)
    out = []
    for pkg in ("worminator", "numpy", "numba", "networkx", "pyarrow") + (("mujoco",) if physics == "mujoco" else ()):
        try:
            out.append((pkg, metadata.version(pkg)))
        except metadata.PackageNotFoundError:
            out.append((pkg, "unknown"))
    return tuple(out)


def replay(path) -> tuple[Trajectories, Trajectories]:
    """Re-run a saved run from the configuration in its file: (saved, re-run).

    Runs with perturbations beyond the LoopConfig (experiments) are replayed by the
    experiment layer, which knows how to rebuild them.
    """
    saved, loop = replay_loop(path)
    return saved, loop.run(saved.t_s[-1] if saved.n_ticks else 0.0)


def replay_loop(path) -> tuple[Trajectories, ClosedLoop]:
    """(saved run, a fresh ClosedLoop of its configuration): what :func:`replay` runs,
    for a caller that also needs the loop (its network and sensor map, e.g. to export)."""
    saved = Trajectories.load(path)
    cfg = dict(saved.config)
    perturbations = cfg.pop("perturbations", [])
    for k in ("connectome", "brain_dt_s", "start_x_m", "start_y_m"):
        cfg.pop(k, None)
    cfg["brain_dt_s"] = saved.config.get("brain_dt_s")
    cfg["physics_dt_s"] = saved.config.get("physics_dt_s")
    if perturbations:
        raise ConfigError(f"{path}: this run has perturbations ({perturbations[0]}, ...); replay it with `worminator experiment`")
    return saved, ClosedLoop(LoopConfig.from_dict(cfg, where=str(path)))
