"""The batched simulation: state for n_instances copies of one Network, electrodes, runs.

State is (n_instances, n_cells): one row per instance (a robot's brain, a trial), all
sharing the network. A Simulation is stepped one tick at a time (closed loop) or run for
many ticks (open loop); networks that are entirely one model run in its fused multi-tick
numba kernel (busbice's and lif's hand-tuned ones, a contract model's composed one:
:meth:`Simulation._fast_path` picks), mixed networks through the general three-phase path
(``worminator.models.base``). Both give identical results (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worminator.engine.composer import FireCSR, Outputs, TickValues
from worminator.engine.electrodes import Record, Schedule, Stimulus, fire_csr
from worminator.engine.fire_pack import pack_fire_events
from worminator.engine.graded_links import GradedLinks
from worminator.engine.kernels import (
    chosen_sets_csr,
    deliver,
    deliver_serial,
    empty3,
)
from worminator.engine.network import Network
from worminator.engine.recording import Recording
from worminator.errors import ConfigError, SimulationError
from worminator.models.base import PeriodCall, step_kernels_of
from worminator.models.busbice import (
    LANE_BLOCK,
    run_busbice,
    run_busbice_lanes,
    run_busbice_lanes_serial,
    run_busbice_serial,
    sums_fit_int16,
)
from worminator.models.lif import run_lif
from worminator.models.lif_lanes import run_lif_lanes
from worminator.models.lif_period import kernel_args as lif_kernel_args

#: batches at least this wide use the lane-parallel (SIMD across instances) busbice kernel.
LANE_KERNEL_MIN_BATCH = 16
#: below this many instances x ticks of work, kernels run on the calling thread: starting
#: threads costs more than it saves (and much more on a loaded machine).
PARALLEL_MIN_WORK = 4096


@dataclass
class TickResult:
    """What one tick produced: fired (B, N) bool (None on the fused path unless asked),
    motor_left / motor_right (B,) (zeros without a readout)."""

    fired: np.ndarray | None
    motor_left: np.ndarray
    motor_right: np.ndarray


class Simulation:
    """n_instances copies of ``network`` with their own state.

    Args:
        network: a compiled Network.
        n_instances: batch size B.
        seed: seeds ``self.rng`` (random initial state and anything stochastic).
        random_initial_state: draw each instance's initial state at random (sub-threshold).
        fused: use the fused kernel when the network allows it (False forces the general path).

    ``spike_count``: (B, N) int64, each cell's spikes in each instance over the last call of
    :meth:`step` or :meth:`run` (a closed loop's: its last period, compiled or stepped), on
    the paths that count them (lif's kernels, a contract model's composed one); None where
    that call's path does not (busbice's kernels, the general path) and before any call.
    """

    def __init__(self, network: Network, n_instances: int = 1, *, seed=None,
                 random_initial_state: bool = False, fused: bool = True) -> None:
        if n_instances < 1:
            raise ConfigError(f"n_instances must be >= 1, got {n_instances}")
        self.n_instances = int(n_instances)
        self.rng = np.random.default_rng(seed)
        self.stimuli: list[Stimulus] = []
        self.records: list[Record] = []
        self._allow_fused = fused
        self._scratch = None
        #: use the lane-parallel busbice kernel for wide batches (False: always per-instance rows).
        self.lane_kernel = True
        #: stop with a SimulationError when a float state variable turns NaN or inf
        #: (:meth:`check_finite`). False: a caller that handles diverged instances itself (the
        #: atlas validation scores a diverged pair as no response and reports the count).
        self.stop_on_non_finite = True
        self._random_initial_state = random_initial_state
        self._set_network(network)
        self.reset()

    # -- network and state ----------------------------------------------------------------
    def _set_network(self, network: Network) -> None:
        self.network = network
        self._scratch = None
        self._plan = None
        model = network.single_model
        # busbice's fused kernels, for a model that runs on them (its declared step kernels:
        # models.base.step_kernels_of), read the motor lists' state; a "fired" readout (motor
        # neurons) takes the general path
        self._fused_busbice = (
            self._allow_fused and model is not None and step_kernels_of(model) == "busbice"
            and network.integer_weights() and (network.readout is None or network.readout.variable == "state")
        )
        # integer state (NeuronModel.integer_state): int64 recordings and readout, no finite check
        self._is_integer = all(p.model.integer_state for p in network.populations)
        # a model-supplied fused kernel (contract models: composed from their spec)
        self._fused_kernel = model.fused_kernel() if self._allow_fused and model is not None else None
        if self._fused_busbice:
            self._w_int = np.rint(network.weight).astype(np.int64)
            in_abs = np.bincount(network.post, weights=np.abs(network.weight), minlength=network.n_cells)
            self._max_in = int(2 * in_abs.max(initial=0)) + 1
            self._csc = _csc_arrays(network, model.dtype)
        # graded cells' currents into other populations' cells (the general path's)
        self._graded_links = GradedLinks.of(network) if len(network.populations) > 1 else None
        ro = network.readout
        self._left = ro.left if ro is not None else np.zeros(0, np.int64)
        self._right = ro.right if ro is not None else np.zeros(0, np.int64)
        self._reset_cells = ro.reset_cells if ro is not None and ro.reset else np.zeros(0, np.int64)

    def set_network(self, network: Network) -> None:
        """Swap in a perturbed network over the same cells, keeping the current state."""
        if network.cells != self.network.cells:
            raise ConfigError("set_network: the new network must have the same cells in the same order")
        old = [(p.model.name, p.cells.tobytes()) for p in self.network.populations]
        new = [(p.model.name, p.cells.tobytes()) for p in network.populations]
        self._set_network(network)
        if old != new:
            self.reset()
        self._apply_removed()

    def reset(self) -> None:
        """Back to tick 0 and the initial state (random if asked, from ``self.rng``)."""
        self.tick = 0
        self._held = None
        self.spike_count: np.ndarray | None = None
        self._state = [p.model.init_state(p.params, self.n_instances) for p in self.network.populations]
        if self._random_initial_state:
            for p, s in zip(self.network.populations, self._state, strict=True):
                p.model.randomize(p.params, s, self.rng)
        self._apply_removed()

    def _apply_removed(self) -> None:
        """Ablated cells rest at zero (their parameters already keep them from firing)."""
        removed = self.network.removed
        if not removed.any():
            return
        for p, s in zip(self.network.populations, self._state, strict=True):
            local = np.flatnonzero(removed[p.cells])
            if local.size and self._is_integer:
                s[p.model.primary][:, local] = 0

    @property
    def state(self) -> np.ndarray:
        """(B, N) copy of every cell's primary state (int64 where every population's model
        has integer state, as busbice's, float64 otherwise)."""
        dtype = np.int64 if self._is_integer else np.float64
        out = np.zeros((self.n_instances, self.network.n_cells), dtype=dtype)
        for p, s in zip(self.network.populations, self._state, strict=True):
            out[:, p.cells] = s[p.model.primary]
        return out

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value)
        if value.shape != (self.n_instances, self.network.n_cells):
            raise ConfigError(f"state must have shape {(self.n_instances, self.network.n_cells)}, got {value.shape}")
        for p, s in zip(self.network.populations, self._state, strict=True):
            s[p.model.primary][...] = value[:, p.cells]

    def population_state(self, k: int = 0) -> dict[str, np.ndarray]:
        """The state arrays of population k (live, not a copy)."""
        return self._state[k]

    # -- electrodes -----------------------------------------------------------------------
    def stimulate(self, cells, mode: str = "fire", value: float = 0.0, ticks=None, instances=None) -> Stimulus:
        """Declare a stimulating electrode (see ``electrodes.Stimulus``); returns it."""
        idx = self.network.select(cells)
        stim = Stimulus(
            idx, mode, float(value),
            None if ticks is None else np.atleast_1d(np.asarray(ticks, dtype=np.int64)),
            None if instances is None else np.atleast_1d(np.asarray(instances, dtype=np.int64)),
        )
        if stim.instances is not None and (stim.instances.min() < 0 or stim.instances.max() >= self.n_instances):
            raise ConfigError(f"electrode instances must lie in 0..{self.n_instances - 1}")
        self.stimuli.append(stim)
        return stim

    def record(self, cells=None) -> Record:
        """Declare a recording electrode on ``cells`` (None: every cell); returns it."""
        idx = np.arange(self.network.n_cells) if cells is None else self.network.select(cells)
        rec = Record(idx)
        self.records.append(rec)
        return rec

    def remove_electrode(self, electrode) -> None:
        for lst in (self.stimuli, self.records):
            for k, e in enumerate(lst):
                if e is electrode:
                    del lst[k]
                    return
        raise ConfigError("remove_electrode: that electrode is not attached")

    def _recorded_cells(self) -> np.ndarray:
        if not self.records:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate([r.cells for r in self.records]))

    # -- stepping -------------------------------------------------------------------------
    def step(self, fire: np.ndarray | None = None, active: np.ndarray | None = None, *,
             fire_sets: tuple[np.ndarray, np.ndarray] | None = None, fire_choice: np.ndarray | None = None,
             want_fired: bool = True, n_ticks: int = 1) -> TickResult:
        """Advance one tick, or ``n_ticks`` ticks as one closed-loop period.

        fire: (B, N) bool, cells fired by electrode this tick in each instance (added to the
        declared electrodes). Or, cheaper for a closed loop, ``fire_sets`` = (ptr (K+1,),
        cells) K electrode sets in CSR form and ``fire_choice`` (B,) int: the set each
        instance fires this tick (-1: none). active: (B,) bool, instances that tick (others
        keep their state). want_fired: return the fired mask (costs a (B, N) array).
        n_ticks: ticks to advance in one call (a lif brain's period,
        :meth:`Network.steps_per_period`): ``fire`` and the chosen sets fire at the first
        tick only (an electrode event, not a drive per dt), declared electrodes follow their
        own ticks, ``active`` holds for every tick; the result's motor readout is summed
        over the ticks and ``fired`` says which cells fired at any of them.
        """
        B, N = self.n_instances, self.network.n_cells
        if n_ticks < 1:
            raise ConfigError(f"n_ticks must be >= 1, got {n_ticks}")
        if (fire is None and fire_sets is not None and fire_choice is not None and not want_fired
                and not self.stimuli and self._fused_busbice and n_ticks == 1):
            return self._step_busbice_sets(fire_sets, fire_choice, active)
        events = []
        if fire is not None:
            fire = np.asarray(fire, dtype=bool)
            if fire.shape != (B, N):
                raise ConfigError(f"fire mask must have shape {(B, N)}, got {fire.shape}")
            b, c = np.nonzero(fire)
            events.append((np.zeros(b.size, np.int64), c.astype(np.int64), b.astype(np.int64)))
        if fire_sets is not None and fire_choice is not None:
            events.append(_chosen_sets(fire_sets, np.asarray(fire_choice, np.int64), B))
        res = self._advance(int(n_ticks), events, None if active is None else np.asarray(active, bool).reshape(1, B),
                            record_cells=None, want_fired=want_fired)
        if n_ticks == 1:
            fired = res["fired"][0] if res["fired"] is not None else None
            return TickResult(fired, res["motor"][0, :, 0], res["motor"][0, :, 1])
        # a period's readout: spike counts (lif) or muscle sums over all of its ticks
        fired = res["fired"].any(axis=0) if res["fired"] is not None else None
        motor = res["motor"].sum(axis=0)
        return TickResult(fired, motor[:, 0], motor[:, 1])

    def _step_busbice_sets(self, fire_sets, fire_choice, active) -> TickResult:
        """The closed loop's tick: one tick, per-instance electrode sets, no recording.

        Same kernels as ``run``; only the per-call set-up is trimmed (one robot-hour is
        18000 such calls).
        """
        B = self.n_instances
        ptr, cells = fire_sets
        choice = np.asarray(fire_choice, np.int64)
        if choice.shape != (B,) or (choice.size and choice.max() >= ptr.size - 1):
            return self.step(None, active, fire_sets=fire_sets, fire_choice=fire_choice, want_fired=True)
        self.spike_count = None  # busbice's kernels count no spikes
        acc = self._state[0]["acc"]
        if active is not None and np.all(active):
            active = None
        if active is not None and B >= LANE_KERNEL_MIN_BATCH and self.lane_kernel and np.count_nonzero(active) * 2 < B:
            # Busy robots' brains do not tick: run the lane kernel on the active instances
            # only (mapped onto lanes), so the cost follows the active count (when fewer
            # than half tick; otherwise masked lanes are cheaper than the mapping).
            idx = np.flatnonzero(active)
            left = np.zeros(B, np.int64)
            right = np.zeros(B, np.int64)
            if idx.size:
                ml, mr = self._tick_busbice_sets(acc, ptr, cells, choice[idx], None, lanes=idx)
                left[idx], right[idx] = ml, mr
            self.tick += 1
            return TickResult(None, left, right)
        ml, mr = self._tick_busbice_sets(acc, ptr, cells, choice, active)
        self.tick += 1
        return TickResult(None, ml, mr)

    def _tick_busbice_sets(self, acc, ptr, cells, choice, active, lanes=None):
        """One tick of ``acc`` (B, N), or of its instances ``lanes`` (the lane kernel only);
        returns (L, R) (n,) for the n instances ticked."""
        B = acc.shape[0] if lanes is None else lanes.shape[0]
        key = (B, id(self.network))
        c = self._scratch.get(key) if self._scratch else None
        # the electrode cells of this tick fit B copies of its largest set; a later call may
        # bring larger sets than the one that sized the scratch (chosen_sets_csr does not
        # check bounds), so the capacity is checked every call and grown when short
        ptr = np.asarray(ptr, np.int64)
        max_set = int((ptr[1:] - ptr[:-1]).max(initial=0))
        if c is not None and c["inst_cell"].size < B * max_set:
            c = None
        if c is None:
            c = {
                "z1": np.zeros(2, np.int64), "e": np.zeros(0, np.int64),
                "ev": np.zeros(0, acc.dtype), "inst_ptr": np.zeros(B + 1, np.int64),
                "inst_cell": np.zeros(B * max(max_set, 1), np.int64), "motor": np.zeros((1, B, 2), np.int64),
                "act": np.ones((1, B), bool), "e3": empty3(acc.dtype), "e3b": empty3(np.bool_),
                "headroom": int(np.iinfo(acc.dtype).max) - self._max_in,
            }
            if not self._scratch or len(self._scratch) > 64:
                self._scratch = {}
            self._scratch[key] = c
        n = chosen_sets_csr(ptr, np.asarray(cells, np.int64), choice, c["inst_ptr"], c["inst_cell"])
        act = c["act"]
        act[0] = True if active is None else active
        pop = self.network.populations[0]
        synchronous = pop.model.order == "synchronous"
        e, z1, ev = c["e"], c["z1"], c["ev"]
        common = (self._left, self._right, self._reset_cells, act, z1, e, c["inst_ptr"], c["inst_cell"][:n],
                  z1, e, ev, e, ev, c["headroom"], e, c["e3"], c["e3b"], c["motor"])
        if B >= LANE_KERNEL_MIN_BATCH and self.lane_kernel or lanes is not None:
            in_ptr, in_pre, in_w, in_split, out_w = self._csc
            overflow = np.zeros(((B + LANE_BLOCK - 1) // LANE_BLOCK, 3), np.int64)
            kernel = run_busbice_lanes if B > LANE_BLOCK and B >= PARALLEL_MIN_WORK // 8 else run_busbice_lanes_serial
            kernel(acc.T, e if lanes is None else lanes, pop.params["threshold"], pop.params["can_fire"], in_ptr,
                   in_pre, in_w, in_split, self.network.indptr, self.network.post, out_w, synchronous, *common,
                   overflow)
            if lanes is not None and overflow[:, 0].max() >= 0:
                overflow[:, 2] = lanes[overflow[:, 2]]
        else:
            overflow = np.zeros((B, 3), np.int64)
            kernel = run_busbice if B > 1 and B >= PARALLEL_MIN_WORK // 8 else run_busbice_serial
            kernel(acc, pop.params["threshold"], pop.params["can_fire"], self.network.indptr, self.network.post,
                   self._w_int, synchronous, *common, overflow)
            overflow[:, 2] = np.arange(B)
        self._raise_overflow(overflow, 0, acc.dtype)
        m = c["motor"][0]
        return m[:, 0].copy(), m[:, 1].copy()

    def busbice_plan(self) -> tuple | None:
        """The busbice brain as flat arrays for compiled callers that tick it themselves
        (:mod:`worminator.loop.fused`), or None where this simulation has no fused busbice
        path (another model, non-integer weights, declared stimuli, the lane kernel off).

        (accT, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post,
        out_w, synchronous, left, right, reset_cells, headroom, weight): accT is the (N, B)
        state itself (updated in place); in_w/out_w are in the lane kernel's sum dtype
        (:func:`~worminator.models.busbice.tick_lanes`); weight is the CSR int64 weights
        of the per-instance kernel. Valid until the next reset or set_network.
        """
        if not self.has_busbice_plan:
            return None
        acc = self._state[0]["acc"]
        if self._plan is None or self._plan[0] is not acc:
            pop = self.network.populations[0]
            in_ptr, in_pre, in_w, in_split, out_w = self._csc
            dt = np.int16 if sums_fit_int16(in_ptr, in_w) else acc.dtype
            plan = (acc.T, pop.params["threshold"], pop.params["can_fire"], in_ptr, in_pre, in_w.astype(dt), in_split,
                    self.network.indptr, self.network.post, out_w.astype(dt), pop.model.order == "synchronous",
                    self._left, self._right, self._reset_cells, int(np.iinfo(acc.dtype).max) - self._max_in,
                    self._w_int)
            self._plan = (acc, plan)  # valid for this network (set_network clears it) and state array
        return self._plan[1]

    def fused_plan(self) -> tuple | None:
        """The brain that the ``"fused"`` period loop (:mod:`worminator.loop.fused`) ticks:
        :meth:`busbice_plan` (the model that says ``period_loop = "fused"``), or None."""
        return self.busbice_plan()

    @property
    def has_busbice_plan(self) -> bool:
        """Whether :meth:`busbice_plan` gives a plan (cheap)."""
        return bool(self._fused_busbice and not self.stimuli and self.lane_kernel)

    def period_loop(self, steps_per_period: int) -> str | None:
        """Which compiled period loop runs this simulation's closed-loop periods of
        ``steps_per_period`` ticks as :meth:`step` would (the hook: the model's
        :attr:`~worminator.models.base.NeuronModel.period_loop`, where it applies): ``"fused"``
        (:mod:`worminator.loop.fused`, one tick per period from :meth:`busbice_plan`),
        ``"contract"`` (:mod:`worminator.loop.contract_periods`, the kernel of
        :meth:`period_call`), or None: step() by step() (a mixed network, declared stimuli,
        a model that offers neither)."""
        model = self.network.single_model
        kind = None if model is None else model.period_loop
        if kind == "fused":
            return kind if steps_per_period == 1 and self.has_busbice_plan else None
        if kind == "contract":
            return kind if self.has_period_call else None
        return None

    def period_call(self, lo: int, hi: int, max_ticks: int) -> PeriodCall | None:
        """The fused kernel that :meth:`step` runs, as a compiled closed loop calls it for
        instances lo..hi-1: the model's
        :meth:`~worminator.models.base.NeuronModel.period_call` (a
        :class:`~worminator.models.base.PeriodCall`), or None where step() takes another path
        (a mixed network, declared stimuli) or the model offers none. Its kernel adds the
        slice's spikes to rows lo..hi-1 of the period counts (:meth:`clear_period_spikes`,
        :meth:`periods_done`). Its views are valid until the next reset or set_network."""
        if self.stimuli or self._fast_path(1, [], []) not in ("lif", "composed"):
            return None
        pop, st = self.network.populations[0], self._state[0]
        rows = {name: a[lo:hi] for name, a in st.items() if isinstance(a, np.ndarray)}
        shape = (self.n_instances, pop.cells.size)
        if getattr(self, "_period_spikes", None) is None or self._period_spikes.shape != shape:
            self._period_spikes = np.zeros(shape, np.int64)
        # the kernel step() runs for this batch: a lane kernel where step() takes one
        lanes = self.n_instances >= LANE_KERNEL_MIN_BATCH and self.lane_kernel
        return pop.model.period_call(pop.params, rows, self.network, self._left, self._right,
                                     self._period_spikes[lo:hi], max_ticks, lanes=lanes)

    @property
    def has_period_call(self) -> bool:
        """Whether :meth:`period_call` gives a call (cheap)."""
        return self.period_call(0, min(1, self.n_instances), 1) is not None

    def clear_period_spikes(self, lo: int, hi: int) -> None:
        """Zero the period counts of instances lo..hi-1 (before a closed loop's last period
        of a call: ``spike_count`` is a call's, so the loop's is its last period's)."""
        self._period_spikes[lo:hi] = 0

    def periods_done(self, n_ticks: int, counted: bool) -> None:
        """After a compiled period loop advanced the state by ``n_ticks`` ticks: the tick
        counter and ``spike_count`` as the step() calls would leave them (``counted``: the
        loop's kernels counted spikes into the period counts since
        :meth:`clear_period_spikes`; else none: busbice's)."""
        self.tick += n_ticks
        self.spike_count = self._period_spikes.copy() if counted else None

    def raise_overflow(self, overflow, tick_offset: int = 0) -> None:
        """SimulationError for the first detected overflow in ``overflow`` (rows of tick,
        cell, instance; tick -1: none), ticks counted from ``self.tick + tick_offset``."""
        self._raise_overflow(overflow, tick_offset, self._state[0]["acc"].dtype)

    def _raise_overflow(self, overflow, tick_offset, dtype) -> None:
        if overflow[:, 0].max() >= 0:
            bad = np.flatnonzero(overflow[:, 0] >= 0)
            t, i, b = (int(x) for x in overflow[bad[0]])
            raise SimulationError(
                f"busbice accumulator of {self.network.cells[i]} in instance {b} left the safe {dtype} range "
                f"{self.tick + tick_offset + t} ticks in: the next tick could overflow, so the run stopped "
                f"(reset the simulation{'; use dtype int64' if dtype == np.int32 else ''})"
            )

    def activity(self) -> np.ndarray:
        """(B, N) float32 in [0, 1]: each cell's depolarisation for display (model-defined)."""
        out = np.zeros((self.n_instances, self.network.n_cells), np.float32)
        for p, st in zip(self.network.populations, self._state, strict=True):
            out[:, p.cells] = p.model.activity(p.params, st)
        return out

    def run(self, n_ticks: int, schedule: Schedule | None = None, *, record: bool = True) -> Recording:
        """Advance ``n_ticks`` ticks; ``schedule`` ticks are absolute (from tick 0).

        Returns a Recording of the recorded cells (every cell when none were declared and
        ``record`` is true), with fired, state and motor readout per tick.
        """
        if n_ticks < 0:
            raise ConfigError("n_ticks must be >= 0")
        events = []
        if schedule is not None and schedule.tick.size:
            events.append((schedule.tick - self.tick, schedule.cell, schedule.instance))
        rec_cells = self._recorded_cells() if self.records else (np.arange(self.network.n_cells) if record else None)
        start = self.tick
        res = self._advance(n_ticks, events, None, record_cells=rec_cells, want_fired=record)
        ticks = np.arange(start, start + n_ticks)
        names = tuple(self.network.cells[i] for i in (rec_cells if rec_cells is not None else []))
        fired = None
        if res["fired"] is not None and rec_cells is not None:
            fired = res["fired"][:, :, rec_cells]
        rec = Recording(
            cells=names, tick=ticks, time_s=(ticks + 1) * self.network.dt_s,
            state=res["state"], fired=fired,
            motor_left=res["motor"][:, :, 0] if self.network.readout is not None else None,
            motor_right=res["motor"][:, :, 1] if self.network.readout is not None else None,
            meta={"dt_s": self.network.dt_s, "perturbations": list(self.network.perturbations)},
        )
        return rec

    # -- the two paths --------------------------------------------------------------------
    def _stimulus_events(self, n_ticks: int):
        """Declared electrodes -> fire events, per-tick injections, clamps."""
        fire_events, inject, clamps = [], [], []
        rel = np.arange(n_ticks, dtype=np.int64)
        for s in self.stimuli:
            on = rel if s.ticks is None else np.intersect1d(s.ticks - self.tick, rel)
            if s.mode == "fire":
                inst = np.array([-1]) if s.instances is None else s.instances
                t = np.repeat(on, s.cells.size * inst.size)
                c = np.tile(np.repeat(s.cells, inst.size), on.size)
                b = np.tile(inst, on.size * s.cells.size)
                fire_events.append((t, c, b))
            elif s.mode == "inject":
                inject.append((on, s))
            else:
                clamps.append((on, s))
        return fire_events, inject, clamps

    def _fast_path(self, n_ticks, inject, clamps) -> str:
        """The one policy that picks how ``n_ticks`` ticks run: "busbice", "lif",
        "composed" (a model-supplied fused kernel) or "general" (the three-phase path,
        which runs everything). The reasons:

        - busbice's fused kernels take electrode injections and clamps of every instance,
          clamps only when they hold for the whole call (the kernel sets them each tick);
        - lif's hand-tuned kernels take neither (its injected current is constant in them);
        - a composed kernel takes injections and clamps of every instance, per tick;
        - electrodes on some instances only, or a mixed network: the general path.
        """
        per_instance = any(s.instances is not None for _, s in inject + clamps)
        if self._fused_busbice and not per_instance:
            if not clamps or all(on.size == n_ticks for on, _ in clamps):
                return "busbice"
        model = self.network.single_model
        if self._allow_fused and model is not None and model.step_kernels == "lif" and not inject and not clamps:
            return "lif"
        if self._fused_kernel is not None and not per_instance:
            return "composed"
        return "general"

    def _advance(self, n_ticks, events, active, record_cells, want_fired):
        fire_events, inject, clamps = self._stimulus_events(n_ticks)
        fire_events = fire_events + events
        path = self._fast_path(n_ticks, inject, clamps)
        start = self.tick
        self.spike_count = None  # the lif and composed paths set it; the others count no spikes
        if path == "busbice":
            return self._advance_fused_busbice(n_ticks, fire_events, inject, clamps, active, record_cells, want_fired)
        if path == "lif":
            res = self._advance_fused_lif(n_ticks, fire_events, record_cells, want_fired, active)
        elif path == "composed":
            res = self._advance_composed(n_ticks, fire_events, inject, clamps, active, record_cells, want_fired)
        else:
            res = self._advance_general(n_ticks, fire_events, inject, clamps, active, record_cells, want_fired)
        if self._is_integer or not self.stop_on_non_finite:
            return res
        when = f"ticks {start}..{self.tick - 1}" if n_ticks > 1 else f"tick {start}"
        first = None
        rec = res.get("state")
        if rec is not None and record_cells is not None and rec.size and not np.isfinite(rec).all():
            # a recorded run says where it began: the first tick (and cell) seen non-finite
            t, b, k = (int(x) for x in np.argwhere(~np.isfinite(rec))[0])
            first = (start + t, self.network.cells[int(record_cells[k])], b)
        self.check_finite(when, first)
        return res

    def check_finite(self, when: str, first: tuple[int, str, int] | None = None) -> None:
        """SimulationError if a float state variable of any population is NaN or infinite
        (a diverged integration: such a cell would never fire again, silently). ``when``
        says where in the run, e.g. "ticks 0..199"; ``first`` (tick, cell, instance), where
        a recording saw it, where it began. Cheap (np.isfinite over (B, n) arrays), so it
        runs after every call of a kernel, not per tick."""
        for p, st in zip(self.network.populations, self._state, strict=True):
            for name, arr in st.items():
                if not isinstance(arr, np.ndarray) or arr.dtype.kind != "f":
                    continue
                # a finite sum says every value is finite (NaN and inf propagate) without a (B, n)
                # mask; a sum that overflowed from finite values takes the exact test
                if np.isfinite(arr.sum()) or np.isfinite(arr).all():
                    continue
                bad = np.argwhere(~np.isfinite(arr))
                at = tuple(int(x) for x in bad[0])  # (instance, cell) for a (B, n) variable
                i = at[1] if len(at) > 1 else -1
                cell = self.network.cells[int(p.cells[i])] if 0 <= i < p.cells.size else "(no cell)"
                if first is not None:
                    where = f"cell {first[1]} in instance {first[2]} at tick {first[0]} (first recorded)"
                else:
                    where = f"cell {cell} in instance {at[0]} within {when}"
                scale = "weight_scale" if "weight_scale" in p.params else "input weights"
                raise SimulationError(
                    f"{p.model.name} state {name!r} became non-finite in {where} ({bad.shape[0]} value(s) "
                    f"NaN or inf at the end of {when}): the integration diverged, so the run stopped "
                    f"(lower the model's {scale} or the injected current, or use a smaller dt)"
                )

    def _advance_composed(self, n_ticks, fire_events, inject, clamps, active, record_cells, want_fired):
        """A network of one contract model: its composed kernel (bit for bit the general path)."""
        B, N = self.n_instances, self.network.n_cells
        pop, st = self.network.populations[0], self._state[0]
        fire = FireCSR(*pack_fire_events(n_ticks, B, fire_events))
        rec = record_cells if record_cells is not None else np.zeros(0, np.int64)
        out = Outputs(
            rec_cells=rec,
            rec_state=np.zeros((n_ticks, B, rec.size)) if record_cells is not None else empty3(np.float64),
            rec_spikes=np.zeros((n_ticks, B, N), bool) if want_fired else empty3(np.bool_),
            spike_count=np.zeros((B, N), np.int64),
            left=self._left, right=self._right,
            motor=np.zeros((n_ticks, B, 2)),
        )
        act = np.zeros((0, 0), bool) if active is None else np.broadcast_to(active, (n_ticks, B)).astype(bool)
        self._fused_kernel.run(st, pop.params, self.network.indptr, self.network.post, self.network.weight, fire,
                               _tick_values(n_ticks, inject), _tick_values(n_ticks, clamps), out, act)
        self.spike_count = out.spike_count
        self.tick += n_ticks
        return {"state": out.rec_state if record_cells is not None else None,
                "fired": out.rec_spikes if want_fired else None, "motor": out.motor}

    def _advance_fused_lif(self, n_ticks, fire_events, record_cells, want_fired, active=None):
        B, N = self.n_instances, self.network.n_cells
        p, st = self.network.populations[0].params, self._state[0]
        shared_ptr, shared_cell, inst_ptr, inst_cell = pack_fire_events(n_ticks, B, fire_events)
        rec = record_cells if record_cells is not None else np.zeros(0, np.int64)
        rec_v = np.zeros((n_ticks, B, rec.size)) if record_cells is not None else empty3(np.float64)
        rec_spikes = np.zeros((n_ticks, B, N), bool) if want_fired else empty3(np.bool_)
        counts = np.zeros((B, N), np.int64)
        # the readout (fired cells of each list per tick) is counted in the kernel
        motor = np.zeros((n_ticks, B, 2))
        kernel = run_lif_lanes if B >= LANE_KERNEL_MIN_BATCH and self.lane_kernel else run_lif
        # the kernels' arguments by name (models/lif_period.py), over every instance
        args = lif_kernel_args(
            p, st, self.network, 0, B, shared_ptr=shared_ptr, shared_cell=shared_cell, inst_ptr=inst_ptr,
            inst_cell=inst_cell, rec_cells=rec, rec_v=rec_v, rec_spikes=rec_spikes, spike_count=counts,
            left=self._left, right=self._right,
            motor=motor if self.network.readout is not None else empty3(np.float64),
            active=np.zeros((0, 0), bool) if active is None else np.broadcast_to(active, (n_ticks, B)).astype(bool))
        kernel(*args.batch())
        self.spike_count = counts
        self.tick += n_ticks
        return {"state": rec_v if record_cells is not None else None,
                "fired": rec_spikes if want_fired else None, "motor": motor}

    def _advance_fused_busbice(self, n_ticks, fire_events, inject, clamps, active, record_cells, want_fired):
        B, N = self.n_instances, self.network.n_cells
        pop = self.network.populations[0]
        model = pop.model  # one whose step kernels are busbice's (step_kernels_of)
        acc = self._state[0]["acc"]
        shared_ptr, shared_cell, inst_ptr, inst_cell = pack_fire_events(n_ticks, B, fire_events)
        inj_t = [np.repeat(on, s.cells.size) for on, s in inject]
        inj_c = [np.tile(s.cells, on.size) for on, s in inject]
        inj_v = [np.full(on.size * s.cells.size, int(round(s.value)), np.int64) for on, s in inject]
        if inj_t:
            t = np.concatenate(inj_t)
            o = np.argsort(t, kind="stable")
            inj_cell, inj_val = np.concatenate(inj_c)[o], np.concatenate(inj_v)[o]
            inj_ptr = np.zeros(n_ticks + 1, np.int64)
            np.cumsum(np.bincount(t, minlength=n_ticks), out=inj_ptr[1:])
        else:
            inj_ptr, inj_cell, inj_val = np.zeros(n_ticks + 1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
        clamp_cell = np.concatenate([s.cells for _, s in clamps]) if clamps else np.zeros(0, np.int64)
        clamp_val = (np.concatenate([np.full(s.cells.size, int(round(s.value)), np.int64) for _, s in clamps])
                     if clamps else np.zeros(0, np.int64))
        info = np.iinfo(acc.dtype)
        max_inject = int(np.abs(inj_val).max(initial=0))
        headroom = int(info.max) - self._max_in - max_inject
        rec = record_cells if record_cells is not None else np.zeros(0, np.int64)
        rec_state = np.zeros((n_ticks, B, rec.size), acc.dtype) if record_cells is not None else empty3(acc.dtype)
        rec_fired = np.zeros((n_ticks, B, N), bool) if want_fired else empty3(np.bool_)
        motor = np.zeros((n_ticks, B, 2), np.int64)
        act = np.ones((n_ticks, B), bool) if active is None else np.broadcast_to(active, (n_ticks, B)).copy()
        common = (self._left, self._right, self._reset_cells, act, shared_ptr, shared_cell, inst_ptr, inst_cell,
                  inj_ptr, inj_cell, inj_val.astype(acc.dtype), clamp_cell, clamp_val.astype(acc.dtype), headroom,
                  rec, rec_state, rec_fired, motor)
        synchronous = model.order == "synchronous"
        if B >= LANE_KERNEL_MIN_BATCH and self.lane_kernel:
            in_ptr, in_pre, in_w, in_split, out_w = self._csc
            overflow = np.zeros(((B + LANE_BLOCK - 1) // LANE_BLOCK, 3), np.int64)
            kernel = run_busbice_lanes if B > LANE_BLOCK and B * n_ticks >= PARALLEL_MIN_WORK else run_busbice_lanes_serial
            kernel(acc.T, np.zeros(0, np.int64), pop.params["threshold"], pop.params["can_fire"], in_ptr, in_pre, in_w,
                   in_split, self.network.indptr, self.network.post, out_w, synchronous, *common, overflow)
        else:
            overflow = np.zeros((B, 3), np.int64)
            kernel = run_busbice if B > 1 and B * n_ticks >= PARALLEL_MIN_WORK else run_busbice_serial
            kernel(acc, pop.params["threshold"], pop.params["can_fire"], self.network.indptr,
                        self.network.post, self._w_int, synchronous, *common, overflow)
            overflow[:, 2] = np.arange(B)
        self._raise_overflow(overflow, 0, acc.dtype)
        self.tick += n_ticks
        return {"state": rec_state if record_cells is not None else None,
                "fired": rec_fired if want_fired else None, "motor": motor}

    def _held_inputs(self) -> dict[int, dict[str, np.ndarray]]:
        """Per population stepping every k > 1 ticks: what has been delivered to it since its
        last step ((B, n_pop) sums), kept across calls and across a perturbed network over
        the same populations (set_network keeps the state too)."""
        key = tuple((p.model.name, p.cells.tobytes(), p.every) for p in self.network.populations)
        held = getattr(self, "_held", None)
        if held is None or held[0] != key:
            held = (key, {k: _held_arrays(self.n_instances, p.cells.size)
                          for k, p in enumerate(self.network.populations) if p.every > 1})
            self._held = held
        return held[1]

    def _add_graded_currents(self, steps: list[bool]) -> dict[int, np.ndarray]:
        """Add the graded cells' currents (from the state before the tick) to the held input
        current of the cells they reach in populations that step this tick; returns those
        populations' i_ext as it was, to be put back after the tick."""
        links = self._graded_links
        if links is None or not any(steps[k] for k in links.targets):
            return {}
        current = links.currents(self.state.astype(np.float64))
        saved = {}
        for k, (cells, local) in links.targets.items():
            if steps[k]:
                i_ext = self._state[k]["i_ext"]
                saved[k] = i_ext.copy()
                i_ext[:, local] += current[:, cells]
        return saved

    def _advance_general(self, n_ticks, fire_events, inject, clamps, active, record_cells, want_fired):
        net = self.network
        B, N = self.n_instances, net.n_cells
        shared_ptr, shared_cell, inst_ptr, inst_cell = fire_csr(n_ticks, B, fire_events)
        owner = net.population_of()
        local = np.empty(N, np.int64)
        for p in net.populations:
            local[p.cells] = np.arange(p.cells.size)
        rec = record_cells
        state_dtype = np.int64 if self._is_integer else np.float64
        rec_state = np.zeros((n_ticks, B, rec.size), state_dtype) if rec is not None else None
        rec_fired = np.zeros((n_ticks, B, N), bool) if want_fired else None
        motor = np.zeros((n_ticks, B, 2), np.float64 if not self._is_integer else np.int64)
        fired = np.zeros((B, N), bool)
        stim_fire = np.zeros((B, N), bool)
        syn_total, syn_after, stim = (np.zeros((B, N)) for _ in range(3))
        # a population stepping every k > 1 ticks takes, at its step, what was delivered to
        # it over its k ticks (docs/models.md "Time"): held here between its steps
        held = self._held_inputs()

        def apply(kind, t):
            for on, s in kind:
                if t in on:
                    for k in np.unique(owner[s.cells]):
                        p, st = net.populations[k], self._state[k]
                        cells = s.cells[owner[s.cells] == k]
                        fn = p.model.inject if kind is inject else p.model.clamp
                        fn(p.params, st, local[cells], s.value, s.instances)

        for t in range(n_ticks):
            keep = None
            if active is not None and not active[min(t, active.shape[0] - 1)].all():
                keep = [{k: v.copy() for k, v in st.items()} for st in self._state]
                keep_held = {k: {n: a.copy() for n, a in acc.items()} for k, acc in held.items()}
            apply(inject, t)
            apply(clamps, t)
            tick = self.tick
            steps = [(tick + 1) % p.every == 0 for p in net.populations]
            held_ext = self._add_graded_currents(steps)
            for p, st, on in zip(net.populations, self._state, steps, strict=True):
                fired[:, p.cells] = p.model.fired(p.params, st) if on else False
            stim_fire[...] = False
            stim_fire[:, shared_cell[shared_ptr[t]:shared_ptr[t + 1]]] = True
            if inst_ptr.size > 1:
                for b in range(B):
                    q = t * B + b
                    stim_fire[b, inst_cell[inst_ptr[q]:inst_ptr[q + 1]]] = True
            (deliver if B * N >= 64 * PARALLEL_MIN_WORK else deliver_serial)(fired, stim_fire, net.indptr, net.post, net.weight, syn_total, syn_after, stim)
            for k, (p, st, on) in enumerate(zip(net.populations, self._state, steps, strict=True)):
                c = p.cells
                if k not in held:
                    p.model.update(p.params, st, fired[:, c], syn_total[:, c], syn_after[:, c], stim[:, c])
                    continue
                acc = held[k]
                for name, arr in (("syn_total", syn_total), ("syn_after", syn_after), ("stim", stim)):
                    acc[name] += arr[:, c]
                if on:
                    p.model.update(p.params, st, fired[:, c], acc["syn_total"], acc["syn_after"], acc["stim"])
                    for arr in acc.values():
                        arr[...] = 0.0
            for k, i_ext in held_ext.items():  # the graded currents held for this tick only
                self._state[k]["i_ext"][...] = i_ext
            apply(clamps, t)
            full = self.state
            if net.readout is not None:
                if net.readout.variable == "state":
                    motor[t, :, 0] = full[:, self._left].sum(axis=1)
                    motor[t, :, 1] = full[:, self._right].sum(axis=1)
                elif net.readout.variable == "graded":
                    # non-spiking cells' spike equivalents, summed in list order as the
                    # composed kernel sums them (cumsum is sequential)
                    val = fired.astype(np.float64)
                    for p, st, on in zip(net.populations, self._state, steps, strict=True):
                        own = getattr(p.model, "readout_values", lambda *_: None)(p.params, st)
                        if own is not None:
                            # a cell's equivalents of one of its own steps, counted at the step
                            val[:, p.cells] = own if on else 0.0
                    for side, cells in ((0, self._left), (1, self._right)):
                        motor[t, :, side] = np.cumsum(val[:, cells], axis=1)[:, -1] if cells.size else 0.0
                else:
                    motor[t, :, 0] = fired[:, self._left].sum(axis=1)
                    motor[t, :, 1] = fired[:, self._right].sum(axis=1)
                if self._reset_cells.size:
                    full[:, self._reset_cells] = 0
                    self.state = full
            if keep is not None:
                idle = ~active[min(t, active.shape[0] - 1)]
                for st, old in zip(self._state, keep, strict=True):
                    for k in st:
                        st[k][idle] = old[k][idle]
                for k, acc in held.items():  # idle instances receive nothing either
                    for n, a in acc.items():
                        a[idle] = keep_held[k][n][idle]
                full = self.state
                motor[t, idle] = 0
                fired[idle] = False
            if rec_state is not None:
                rec_state[t] = full[:, rec]
            if rec_fired is not None:
                rec_fired[t] = fired
            self.tick += 1
        return {"state": rec_state, "fired": rec_fired, "motor": motor}


def _held_arrays(n_instances: int, n_pop: int) -> dict[str, np.ndarray]:
    return {name: np.zeros((n_instances, n_pop)) for name in ("syn_total", "syn_after", "stim")}


def _csc_arrays(network: Network, dtype):
    """In-edges by post cell, pre sorted; ``split[i]`` = first in-edge with pre > i."""
    order = np.lexsort((network.pre, network.post))
    post_sorted = network.post[order]
    in_pre = network.pre[order]
    w = np.rint(network.weight).astype(dtype)
    n = network.n_cells
    in_ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(post_sorted, minlength=n), out=in_ptr[1:])
    not_after = in_pre <= post_sorted
    split = in_ptr[:-1] + np.bincount(post_sorted[not_after], minlength=n)
    return in_ptr, in_pre, w[order], split.astype(np.int64), w


def _tick_values(n_ticks: int, items) -> TickValues:
    """Injections or clamps [(ticks, Stimulus), ...] of every instance as per-tick CSR, in
    the order the general path applies them (electrodes in order, then their cells)."""
    if not items:
        return TickValues.empty(n_ticks)
    t = np.concatenate([np.repeat(on, s.cells.size) for on, s in items]).astype(np.int64)
    c = np.concatenate([np.tile(s.cells, on.size) for on, s in items]).astype(np.int64)
    v = np.concatenate([np.full(on.size * s.cells.size, float(s.value)) for on, s in items])
    order = np.argsort(t, kind="stable")
    ptr = np.zeros(n_ticks + 1, np.int64)
    np.cumsum(np.bincount(t, minlength=n_ticks), out=ptr[1:])
    return TickValues(ptr, c[order], v[order])


def _chosen_sets(fire_sets, choice: np.ndarray, n_instances: int):
    """Fire events (tick 0, cell, instance) for instance b firing set ``choice[b]``."""
    ptr, cells = fire_sets
    ptr = np.asarray(ptr, np.int64)
    if choice.shape != (n_instances,):
        raise ConfigError(f"fire_choice must have shape ({n_instances},), got {choice.shape}")
    if choice.size and choice.max() >= ptr.size - 1:
        raise ConfigError(f"fire_choice names set {int(choice.max())}; only {ptr.size - 1} sets given")
    chosen = choice >= 0
    c = np.where(chosen, choice, 0)
    counts = np.where(chosen, ptr[c + 1] - ptr[c], 0)
    total = int(counts.sum())
    starts = np.repeat(ptr[c], counts)
    offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    inst = np.repeat(np.arange(n_instances, dtype=np.int64), counts)
    return np.zeros(total, np.int64), np.asarray(cells, np.int64)[starts + offsets], inst
