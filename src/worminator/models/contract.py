"""The neuron-model contract: a model declared as data plus small compiled per-cell functions.

A model is one file that builds a :class:`ModelSpec` and registers it with
:func:`register_spec`. Nothing else in the tree names it: :mod:`worminator.engine.composer`
generates its batched kernels, and :class:`ContractModel` makes it a
:class:`~worminator.models.base.NeuronModel`, so mixtures per population, electrodes,
perturbations, the closed loop, the live view and the ROS brain run it unchanged.

A spec declares:

- ``state``: :class:`StateVar` (name with its unit, unit, rest value), the model's own
  variables. The engine adds ``i_ext`` (the electrode-injected current, in the model's
  current unit, held between ticks) and the state of the input kind (``i_syn``, ``g_syn``...).
- ``params``: :class:`Param` (name, unit, default), one value per cell.
- ``step(*state, i_in, *params, dt_ms) -> tuple(state)``: one time step of one cell, an
  ``@njit`` function over scalars (``i_in``: total input current of the tick).
- ``spiking``: :class:`Spiking` (optional): ``threshold(*state, *params) -> bool`` and
  ``reset(*state, *params) -> tuple(state)``, and the name of a refractory-period parameter
  (ms) during which the model's state is held and the cell cannot fire.
- ``synapse``: how a delivered weight arrives: :class:`DeltaInput` (a jump on a state
  variable), :class:`ExpCurrent`, :class:`AlphaCurrent`, :class:`Conductance` (exponential
  conductance with a reversal potential). Graded transmission and gap junctions will be
  further kinds (:data:`INPUT_KINDS`).
- ``gap``: :class:`GapJunctions` (optional): the coupling current of the network's
  electrical edges, ``g_gap * sum_j w_ij (V_j - V_i)`` (V: the primary variable), in ``i_in``.
- ``graded``: :class:`GradedSynapses` (optional): continuous transmission along the edges
  of the named classes, ``graded_scale * sum_j w_ij s(V_j)`` with the sigmoid
  ``s(V) = 1 / (1 + exp((graded_v_th_mv - V) / graded_delta_mv))`` (per presynaptic cell),
  in ``i_in``.
- ``delays``: transmission delays: a ``delay_ms`` parameter per postsynaptic cell; what is
  delivered to a cell arrives round(delay_ms / dt_ms) ticks later (a ring of delivered
  amounts per cell).
- ``readout``: for a non-spiking model, ``readout(*state, *params, dt_ms) -> float``, the
  cell's spike equivalents in one tick (the motor readout sums it where spiking models count
  spikes; docs/models.md "How model families meet").

Every tick, for each cell (the order of lif and Brian2's schedule):

1. the input current ``i_in = i_ext + synaptic current`` is formed from the state before
   the tick, the synaptic state decays over dt, and (unless refractory) ``step`` runs;
2. a cell that may fire (not refractory, not ablated) fires where ``threshold`` holds;
3. every fired cell, and every cell fired by electrode, delivers its weights: each target
   receives ``weight_scale * (sum of arriving weights)`` on its input (the fired cells'
   sum and the electrodes' sum added first, in the engine's delivery order);
4. fired cells ``reset`` and are refractory for round(refractory_ms / dt_ms) - 1 ticks.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from worminator.errors import ConfigError
from worminator.models.base import NeuronModel, PeriodCall, per_cell, register_model


@dataclass(frozen=True)
class StateVar:
    """A state variable: ``rest`` is a number or a function of the per-cell parameter
    dict giving (n_pop,) values (e.g. Izhikevich's u = b * v)."""

    name: str
    unit: str
    rest: float | Callable[[Mapping[str, np.ndarray]], np.ndarray] = 0.0
    doc: str = ""


@dataclass(frozen=True)
class Param:
    """A per-cell parameter with its unit and default (a float)."""

    name: str
    unit: str
    default: float
    doc: str = ""


@dataclass(frozen=True)
class Stage:
    """A stage of a model's step (``ModelSpec.step_stages``): ``fn`` (``@njit``, step's
    arguments and result) and ``writes``, the state variables it changes; it must return
    every other one as it got it (the composer stores and reloads only what a stage writes)."""

    fn: Callable
    writes: tuple[str, ...]


@dataclass(frozen=True)
class Spiking:
    """Threshold and reset (``@njit`` over one cell's scalars); ``refractory`` names the
    parameter (ms) of the refractory period, or None for none."""

    threshold: Callable
    reset: Callable
    refractory: str | None = None


@dataclass(frozen=True)
class DeltaInput:
    """A delivered weight w jumps ``var`` by ``weight_scale * w`` (no delay, no kinetics)."""

    var: str = "v"
    weight_scale: float = 1.0
    unit: str = "mV"

    kind: ClassVar[str] = "delta"

    def extra_state(self) -> tuple[StateVar, ...]:
        return ()

    def extra_params(self) -> tuple[Param, ...]:
        return (Param("weight_scale", f"{self.unit} per unit weight", self.weight_scale,
                      f"jump of {self.var} per unit of connectome weight"),)


@dataclass(frozen=True)
class ExpCurrent:
    """A delivered weight adds ``weight_scale * w`` to the current ``i_syn``, which decays
    exactly with ``tau_syn_ms``; ``i_syn`` is part of ``i_in``."""

    tau_syn_ms: float = 5.0
    weight_scale: float = 1.0
    unit: str = "pA"

    kind: ClassVar[str] = "exp"

    def extra_state(self) -> tuple[StateVar, ...]:
        return (StateVar("i_syn", self.unit, 0.0, "synaptic current"),)

    def extra_params(self) -> tuple[Param, ...]:
        return (Param("tau_syn_ms", "ms", self.tau_syn_ms, "synaptic current decay time constant"),
                Param("weight_scale", f"{self.unit} per unit weight", self.weight_scale,
                      "current jump per unit of connectome weight"))


@dataclass(frozen=True)
class AlphaCurrent:
    """Alpha-shaped current: a delivered weight adds ``weight_scale * w`` to ``h_syn``;
    ``i_syn`` follows (t / tau) exp(1 - t / tau) per unit jump (peak 1 at t = tau),
    integrated exactly; ``i_syn`` is part of ``i_in``."""

    tau_syn_ms: float = 5.0
    weight_scale: float = 1.0
    unit: str = "pA"

    kind: ClassVar[str] = "alpha"

    def extra_state(self) -> tuple[StateVar, ...]:
        return (StateVar("i_syn", self.unit, 0.0, "synaptic current"),
                StateVar("h_syn", self.unit, 0.0, "alpha kernel's rising component"))

    def extra_params(self) -> tuple[Param, ...]:
        return (Param("tau_syn_ms", "ms", self.tau_syn_ms, "alpha time constant (time to peak)"),
                Param("weight_scale", f"{self.unit} per unit weight", self.weight_scale,
                      "peak current per unit of connectome weight"))


@dataclass(frozen=True)
class Conductance:
    """A delivered weight adds ``weight_scale * w`` to ``g_syn``, which decays exactly with
    ``tau_syn_ms``; the current ``g_syn * (e_rev_mV - var)`` (from the state before the
    tick) is part of ``i_in``. Units: g in (current unit) / mV.

    With ``e_rev_inh_mv`` set, the sign of the weight picks the channel (connectome weights
    are signed; a negative conductance is not physical): a tick's net arriving weight w
    adds ``weight_scale * w`` to ``g_syn`` (reversal ``e_rev_mv``) when w > 0, and
    ``weight_scale * -w`` to ``g_inh`` (reversal ``e_rev_inh_mv``) when w < 0; both decay
    with ``tau_syn_ms``. The split is of the tick's sum per cell (the engine delivers one
    sum), so excitation and inhibition arriving at one cell in the same tick cancel first."""

    var: str = "v"
    tau_syn_ms: float = 5.0
    e_rev_mv: float = 0.0
    weight_scale: float = 1.0
    unit: str = "nS"
    e_rev_inh_mv: float | None = None

    kind: ClassVar[str] = "conductance"

    @property
    def signed(self) -> bool:
        """Whether negative weights open the inhibitory channel ``g_inh``."""
        return self.e_rev_inh_mv is not None

    def extra_state(self) -> tuple[StateVar, ...]:
        own = (StateVar("g_syn", self.unit, 0.0, "synaptic conductance"),)
        if self.signed:
            own += (StateVar("g_inh", self.unit, 0.0, "inhibitory synaptic conductance"),)
        return own

    def extra_params(self) -> tuple[Param, ...]:
        own = (Param("tau_syn_ms", "ms", self.tau_syn_ms, "conductance decay time constant"),
               Param("e_rev_mv", "mV", self.e_rev_mv, "synaptic reversal potential"))
        if self.signed:
            own += (Param("e_rev_inh_mv", "mV", self.e_rev_inh_mv,
                          "reversal potential of the inhibitory channel (negative weights)"),)
        return own + (Param("weight_scale", f"{self.unit} per unit weight", self.weight_scale,
                            "conductance jump per unit of connectome weight"),)


@dataclass(frozen=True)
class GapJunctions:
    """Gap junctions: ``i_gap_i = g_gap_i * sum_j w_ij (V_j - V_i)`` over the network's
    symmetric electrical CSR (:attr:`worminator.engine.network.Network.gap_indptr`), from the
    state before the tick; ``g_gap`` in (current unit) / mV per unit of electrical weight."""

    g_gap: float = 1.0
    unit: str = "nS"

    kind: ClassVar[str] = "gap"

    def extra_params(self) -> tuple[Param, ...]:
        return (Param("g_gap", f"{self.unit} per unit electrical weight", self.g_gap,
                      "gap-junction conductance per unit of connectome weight"),)


@dataclass(frozen=True)
class GradedSynapses:
    """Graded (non-spiking) transmission along the edges of ``classes``:
    ``i_graded_i = graded_scale_i * sum_j w_ij s(V_j)``, ``s(V) = 1 / (1 + exp((v_th - V) /
    delta))`` with v_th, delta of the presynaptic cell (Wicks, Roehrig and Rankin 1996; the
    sigmoid of c302's GradedSynapse). The current's sign is the weight's: a negative weight
    inhibits (a current form; no reversal potential). Instantaneous in V_pre."""

    classes: tuple[str, ...] = ("chemical", "graded")
    v_th_mv: float = -45.0
    delta_mv: float = 5.0
    weight_scale: float = 1.0
    unit: str = "pA"

    kind: ClassVar[str] = "graded"

    def extra_params(self) -> tuple[Param, ...]:
        return (Param("graded_v_th_mv", "mV", self.v_th_mv, "presynaptic half-activation voltage"),
                Param("graded_delta_mv", "mV", self.delta_mv, "presynaptic sigmoid slope"),
                Param("graded_scale", f"{self.unit} per unit weight", self.weight_scale,
                      "graded current at full presynaptic activation per unit weight"))


#: per-cell arrays the network fills in (CSR by postsynaptic cell, population-local indices)
COUPLING_ARRAYS = ("gap_ptr", "gap_pre", "gap_w", "grd_ptr", "grd_pre", "grd_w")


#: input kinds the composer knows; graded transmission and gap-junction currents are the
#: hooks to add (a kind with its own state, parameters and a template in the composer).
INPUT_KINDS = {k.kind: k for k in (DeltaInput, ExpCurrent, AlphaCurrent, Conductance)}


@dataclass(frozen=True)
class ModelSpec:
    """A whole neuron model (see the module docstring).

    presets: named parameter sets (name -> {param: value}), chosen by the ``preset``
        parameter (one name, or one per cell); explicit parameters override a preset.
    display_range: (lo, hi) of the primary variable mapped to activity 0..1 (the live view).
    random_range: (lo, hi) from which ``random_initial_state`` draws the primary variable
        uniformly, or None to start at rest.
    """

    name: str
    doc: str
    state: tuple[StateVar, ...]
    params: tuple[Param, ...]
    step: Callable
    synapse: DeltaInput | ExpCurrent | AlphaCurrent | Conductance = DeltaInput()
    spiking: Spiking | None = None
    primary: str = ""
    presets: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    default_preset: str | None = None
    display_range: tuple[float, float] = (0.0, 1.0)
    random_range: tuple[float, float] | None = None
    source: str = ""
    #: the unit of ``i_in`` and of the injected current ``i_ext``
    current_unit: str = "a.u."
    #: the network's tick when this model sets it (None: 1 ms; see compile_network)
    default_dt_s: float | None = None
    #: gap-junction currents from the network's electrical edges (None: the edges are
    #: delivered like chemical ones, as before)
    gap: GapJunctions | None = None
    #: graded transmission (None: none)
    graded: GradedSynapses | None = None
    #: transmission delays (a ``delay_ms`` parameter)
    delays: bool = False
    #: the ``delay_ms`` default where ``delays``
    default_delay_ms: float = 0.0
    #: spike equivalents per tick of a non-spiking cell, for the motor readout
    readout: Callable | None = None
    #: current (``current_unit``) per unit weight from a graded cell of another population at
    #: full activation, into ``i_ext`` for the tick (None: the model takes no graded input;
    #: a graded model uses its own ``graded_scale``): :mod:`worminator.engine.graded_links`
    graded_input_scale: float | None = 1.0
    #: how many vectors of cells the composed cell loops keep in flight (LLVM's interleave
    #: count; 0: LLVM's own choice). A step that is one long dependency chain per cell (hh:
    #: three vexp in series) waits on latency, and two independent vectors per iteration
    #: hide it; each element's operations are unchanged, so the numbers are the same bits.
    #: A short step (izhikevich) runs slower with 2 (register spills), so it is per model.
    vector_interleave: int = 0
    #: ``step`` cut into :class:`Stage`\ s (each ``@njit`` with step's arguments and result,
    #: the state after the stage), whose composition is ``step``'s operations in ``step``'s
    #: order (a model writes ``step`` as the calls of its stages, so they are the same by
    #: construction); () for none. Where no cell can be refractory the composed fused kernel
    #: runs each stage as its own loop over a row of cells: a long dependency chain per cell
    #: (izhikevich: two quadratic half steps then u, ~20 dependent operations) is then a few
    #: shorter ones, and more cells' chains fit in the CPU's scheduler at once. Same
    #: operations on the same values, so the same numbers.
    step_stages: tuple[Stage, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.step_stages, tuple) or not all(isinstance(g, Stage) for g in self.step_stages):
            raise ConfigError(f"model {self.name!r}: step_stages must be a tuple of Stage")
        if not isinstance(self.vector_interleave, int) or not 0 <= self.vector_interleave <= 8:
            raise ConfigError(f"model {self.name!r}: vector_interleave must be an integer from 0 to 8, "
                              f"not {self.vector_interleave!r}")
        names = [s.name for s in self.state]
        if not names:
            raise ConfigError(f"model {self.name!r}: declares no state variables")
        if not self.primary:
            object.__setattr__(self, "primary", names[0])
        reserved = {"i_ext", "refractory_left", "dt_s", "preset", "can_fire", "delay_ring", *COUPLING_ARRAYS}
        every = names + [s.name for s in self.synapse.extra_state()] + [p.name for p in self.all_params]
        clash = sorted({n for n in every if n in reserved or every.count(n) > 1})
        if clash:
            raise ConfigError(f"model {self.name!r}: name(s) {', '.join(clash)} are reserved or declared twice")
        if self.primary not in names:
            raise ConfigError(f"model {self.name!r}: primary {self.primary!r} is not one of its state variables")
        target = getattr(self.synapse, "var", None)
        for g in self.step_stages:
            if not set(g.writes) <= set(names):
                raise ConfigError(f"model {self.name!r}: a step stage writes {sorted(set(g.writes) - set(names))}, "
                                  "not state variables")
        if target is not None and target not in names:
            raise ConfigError(f"model {self.name!r}: synapse acts on {target!r}, not a state variable")
        if self.spiking and self.spiking.refractory and self.spiking.refractory not in [p.name for p in self.params]:
            raise ConfigError(f"model {self.name!r}: refractory parameter {self.spiking.refractory!r} is not declared")
        for preset, values in self.presets.items():
            bad = set(values) - {p.name for p in self.params}
            if bad:
                raise ConfigError(f"model {self.name!r}: preset {preset!r} sets unknown {sorted(bad)}")

    @property
    def all_params(self) -> tuple[Param, ...]:
        """The model's parameters, then its input kind's."""
        extra = self.synapse.extra_params()
        if self.gap is not None:
            extra += self.gap.extra_params()
        if self.graded is not None:
            extra += self.graded.extra_params()
        if self.delays:
            extra += (Param("delay_ms", "ms", self.default_delay_ms, "transmission delay onto the cell (0: none)"),)
        return self.params + extra

    @property
    def all_state(self) -> tuple[StateVar, ...]:
        """The model's state, then ``i_ext``, then its input kind's."""
        return self.state + (StateVar("i_ext", self.current_unit, 0.0, "electrode-injected current"),) + \
            self.synapse.extra_state()

    def functions(self) -> dict[str, Callable]:
        """The compiled functions that go into its kernels, by role."""
        out = {"step": self.step}
        if self.spiking is not None:
            out["threshold"] = self.spiking.threshold
            out["reset"] = self.spiking.reset
        if self.readout is not None:
            out["readout"] = self.readout
        for k, g in enumerate(self.step_stages):
            out[f"stage{k}"] = g.fn
        return out

    def source_text(self) -> str:
        """Everything its machine code depends on from the model's side (the files the
        functions are defined in), for the composer's cache key."""
        parts = []
        for fn in self.functions().values():
            py = getattr(fn, "py_func", fn)
            try:
                parts.append(inspect.getsource(inspect.getmodule(py)))
            except (OSError, TypeError):
                parts.append(inspect.getsource(py))
        return "\n".join(parts)

    def describe(self) -> dict[str, Any]:
        """A JSON-able description (``worminator models --json``)."""
        return {
            "name": self.name, "doc": self.doc, "source": self.source, "primary": self.primary,
            "spiking": self.spiking is not None, "input": self.synapse.kind,
            "gap_junctions": self.gap is not None, "graded": self.graded is not None, "delays": self.delays,
            "graded_input_scale": self.graded_input_scale,
            "state": [{"name": s.name, "unit": s.unit, "doc": s.doc} for s in self.all_state],
            "params": [{"name": p.name, "unit": p.unit, "default": p.default, "doc": p.doc}
                       for p in self.all_params],
            "presets": {k: dict(v) for k, v in self.presets.items()},
            "default_preset": self.default_preset,
        }


class ContractModel(NeuronModel):
    """A :class:`ModelSpec` as a NeuronModel: the three phases of the general engine path
    and the composed fused kernel, both generated from the spec (bit-identical)."""

    primary_dtype: ClassVar[Any] = np.float64

    def __init__(self, spec: ModelSpec) -> None:
        self.spec = spec
        self.name = spec.name  # type: ignore[misc]  # per instance: one class serves all specs
        self.primary = spec.primary  # type: ignore[misc]
        self.graded_input_scale = spec.graded_input_scale  # type: ignore[misc]
        var = next(s for s in spec.state if s.name == spec.primary)
        self.state_unit = (var.unit, f"{spec.name} {var.name}: {var.doc or 'the primary state variable'}")  # type: ignore[misc]
        self.__doc__ = f"{spec.name}: {spec.doc}"
        self._kernels = None

    @property
    def kernels(self):
        """The composed kernels (:class:`worminator.engine.composer.ComposedKernels`)."""
        if self._kernels is None:
            from worminator.engine.composer import compose

            self._kernels = compose(self.spec)
        return self._kernels

    def fused_kernel(self):
        return self.kernels

    def period_call(self, params, rows, network, left, right, spike_count, max_ticks, *, lanes=False):
        """The composed ``run_range`` over the slice's rows (instances 0..b-1 of the views),
        without injections, clamps or recordings (:class:`~worminator.models.base.PeriodCall`)."""
        k = self.kernels
        n = rows["refractory_left"].shape[0]
        ticks = np.zeros(max_ticks + 1, np.int64)  # no injections or clamps at any tick
        cells, values = np.zeros(0, np.int64), np.zeros(0)
        head = (0, n, *k.state_args(rows), *k.param_args(params), network.indptr, network.post, network.weight)
        middle = (ticks, cells, values, ticks, cells, values, cells, np.zeros((0, 0, 0)),
                  np.zeros((0, 0, 0), np.bool_), spike_count, left, right)
        return PeriodCall(k.run_range, head, middle)

    # -- parameters and state --------------------------------------------------------------
    def params(self, cells, overrides=None):
        spec = self.spec
        overrides = dict(overrides or {})
        n = len(cells)
        dt_s = float(overrides.pop("dt_s", 1e-3))
        if not dt_s > 0:
            raise ConfigError(f"{spec.name}: dt_s must be positive, got {dt_s}")
        preset = overrides.pop("preset", spec.default_preset)
        base = self._preset_values(preset, n)
        p = {}
        for q in spec.all_params:
            value = overrides.pop(q.name, base.get(q.name, q.default))
            p[q.name] = per_cell(value, n, np.float64, f"{spec.name} {q.name}")
            if not np.all(np.isfinite(p[q.name])):
                raise ConfigError(f"{spec.name}: parameter {q.name!r} must be finite")
        if overrides:
            known = ", ".join(q.name for q in spec.all_params)
            raise ConfigError(f"unknown {spec.name} parameter(s): {', '.join(sorted(overrides))} (known: {known}, "
                              "preset, dt_s)")
        for key in ("tau_syn_ms",):
            if key in p and np.any(p[key] <= 0):
                raise ConfigError(f"{spec.name}: {key} must be positive")
        p["dt_s"] = np.full(n, dt_s)
        if "tau_syn_ms" in p:
            # exact decay of the synaptic state over one step (and the alpha kernel's gain),
            # formed once so that every kernel uses the same numbers
            p["syn_decay"] = np.exp(-dt_s * 1e3 / p["tau_syn_ms"])
            p["syn_gain"] = np.e * dt_s * 1e3 / p["tau_syn_ms"]
        p["can_fire"] = np.ones(n, dtype=np.bool_)
        if spec.delays:
            d = p["delay_ms"] / (dt_s * 1e3)
            ticks = np.rint(d).astype(np.int64)
            if np.any(p["delay_ms"] < 0) or np.any((p["delay_ms"] > 0) & (ticks < 1)):
                raise ConfigError(f"{spec.name}: delay_ms must be 0 or at least one step of {dt_s * 1e3:g} ms")
            p["delay_ticks"] = ticks
        # no couplings until the network attaches its CSRs (compile_network)
        for key in COUPLING_ARRAYS:
            p[key] = np.zeros(n + 1, np.int64) if key.endswith("_ptr") else \
                np.zeros(0, np.float64 if key.endswith("_w") else np.int64)
        if spec.spiking is not None and spec.spiking.refractory:
            ref = p[spec.spiking.refractory]
            if np.any(ref < 0):
                raise ConfigError(f"{spec.name}: {spec.spiking.refractory} must be >= 0")
            p["refractory_ticks"] = np.rint(ref / (dt_s * 1e3)).astype(np.int64)
        else:
            p["refractory_ticks"] = np.zeros(n, np.int64)
        return p

    def _preset_values(self, preset, n: int) -> dict[str, np.ndarray]:
        spec = self.spec
        if preset is None:
            return {}
        names = [preset] * n if isinstance(preset, str) else list(preset)
        if len(names) != n:
            raise ConfigError(f"{spec.name}: preset: expected one name or {n} names, got {len(names)}")
        unknown = sorted({str(x) for x in names if x not in spec.presets})
        if unknown:
            raise ConfigError(f"{spec.name}: unknown preset {unknown[0]!r}; available: {', '.join(spec.presets)}")
        out = {}
        for q in spec.params:
            if any(q.name in spec.presets[x] for x in names):
                out[q.name] = np.array([spec.presets[x].get(q.name, q.default) for x in names], np.float64)
        return out

    def init_state(self, params, n_instances):
        n = params["dt_s"].size
        out = {}
        for s in self.spec.all_state:
            rest = s.rest(params) if callable(s.rest) else s.rest
            out[s.name] = np.tile(np.broadcast_to(np.asarray(rest, np.float64), (n,)), (n_instances, 1))
        out["refractory_left"] = np.zeros((n_instances, n), np.int64)
        if self.spec.delays:
            # what each cell has still to receive: slot k of cell i arrives in k + 1 ticks
            width = max(1, int(params["delay_ticks"].max(initial=0)))
            out["delay_ring"] = np.zeros((n_instances, n * width))
        return out

    def randomize(self, params, state, rng):
        """The primary variable uniform in the spec's ``random_range`` (if any)."""
        if self.spec.random_range is None:
            return
        lo, hi = self.spec.random_range
        x = state[self.primary]
        x[...] = lo + (hi - lo) * rng.random(x.shape)

    def silenced(self, params, local_index):
        out = dict(params)
        out["can_fire"] = params["can_fire"].copy()
        out["can_fire"][local_index] = False
        return out

    def activity(self, params, state):
        lo, hi = self.spec.display_range
        return np.clip((state[self.primary] - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)

    def inject(self, params, state, local_index, amount, instances=None):
        """Electrode current injection: add ``amount`` to the cells' held external current."""
        rows = slice(None) if instances is None else instances
        state["i_ext"][rows, local_index] += amount

    # -- the general path's phases (same per-cell code as the fused kernel) -----------------
    def fired(self, params, state):
        k = self.kernels
        fires = np.zeros(state["i_ext"].shape, np.bool_)
        scratch = state.setdefault("~next", {})
        for s in self.spec.all_state:
            scratch[s.name] = state[s.name].copy()
        scratch["refractory_left"] = state["refractory_left"].copy()
        if "delay_ring" in state:
            scratch["delay_ring"] = state["delay_ring"].copy()
        k.phase_fire(*k.state_args(scratch), *k.param_args(params), fires)
        return fires

    def update(self, params, state, fired, syn_total, syn_after, stim):
        k = self.kernels
        scratch = state.pop("~next")
        k.phase_update(*k.state_args(scratch), *k.param_args(params), np.ascontiguousarray(fired),
                       np.ascontiguousarray(syn_total), np.ascontiguousarray(stim))
        for name, arr in scratch.items():
            state[name][...] = arr


    def readout_values(self, params, state):
        """(B, n_pop) spike equivalents of each cell this tick (non-spiking models with a
        ``readout``), or None: the motor readout then counts fired cells."""
        if self.spec.readout is None:
            return None
        k = self.kernels
        out = np.zeros(state["i_ext"].shape)
        k.phase_readout(*k.state_args(state), *k.param_args(params), out)
        return out


def register_spec(spec: ModelSpec) -> ContractModel:
    """Register a spec as a model by its name (all the engine needs to run it)."""
    model = ContractModel(spec)
    register_model(model)
    return model


def spec_of(model: NeuronModel) -> ModelSpec | None:
    """The spec of a contract model, None for a hand-written one."""
    return model.spec if isinstance(model, ContractModel) else None

