"""The neuron-model interface and the registry by name.

The engine runs every tick in three phases, over the whole batch at once:

1. ``fired = model.fired(params, state)``: which cells of the population fire this tick,
   decided from the state before the tick. (n_instances, n_pop) bool.
2. The engine delivers the weights of every fired cell (and of every cell fired by an
   electrode) along the network's edges. For each cell i it computes
   ``syn_total[i]`` = sum of w_ji over fired j,
   ``syn_after[i]`` = the same sum restricted to j later than i in update order (the
   connectome's cell order), and ``stim[i]`` = sum of w_si over electrode-fired s.
3. ``model.update(params, state, fired, syn_total, syn_after, stim)`` computes the new state
   in place.

Models that need no order semantics ignore ``syn_after``. Parameters are per cell, so one
population may hold heterogeneous values, and several populations with different models
share one network. A model may also provide a fused multi-tick kernel for networks that are
entirely its own (:meth:`NeuronModel.fused_kernel`); the engine uses it when it applies and
tests check both paths give identical results.

A model written to the contract (:mod:`worminator.models.contract`: state, parameters and
per-cell compiled functions declared in one file) gets all of this generated: its phases and
its fused kernel are composed from the spec (:mod:`worminator.engine.composer`).
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np

from worminator.errors import ConfigError


class PeriodCall(NamedTuple):
    """A brain's compiled multi-tick kernel as a compiled period loop calls it
    (:mod:`worminator.loop.contract_periods`), for one slice of b instances::

        kernel(*head, shared_ptr, shared_cell, inst_ptr, inst_cell, *middle, motor, active)

    advances the slice's state (views in ``head``) in place by T = len(shared_ptr) - 1
    ticks: electrode fire events as the fused kernels take them (shared per tick; per
    (tick, slice instance) CSR, or a length-1 ``inst_ptr``: none), ``motor`` (T, b, 2)
    float64 the motor readout per tick (0 for an idle instance), ``active`` (T, b) bool the
    instances that tick. ``kernel`` returns None and releases the GIL. Splitting a run of
    ticks over several calls must give the same numbers as one call (all state between
    ticks lives in ``head``'s arrays), and ``middle``'s per-tick arrays (injections,
    clamps) must hold at least as many ticks as any call asks. ``sparse``: a kernel with the
    same arguments and the same numbers whose cost follows the active instances (lif's
    per-instance kernel beside its lane kernel, which costs every lane of a block), called
    for a period where few instances tick; None: ``kernel`` is that already."""

    kernel: Any
    head: tuple
    middle: tuple
    sparse: Any = None


_REGISTRY: dict[str, NeuronModel] = {}
#: models known by name whose module is imported on first use: name -> module (importing it
#: registers the model), so that a run imports only the models it uses
_LAZY: dict[str, str] = {}


class NeuronModel(ABC):
    """A neuron model: pure functions over (params, state) arrays; no per-cell Python loops.

    ``state`` is a dict name -> array shaped (n_instances, n_pop). ``params`` is a dict
    name -> array shaped (n_pop,) (one value per cell of the population).
    """

    name: ClassVar[str]
    #: the state variable that recordings call "state" (busbice: the accumulator; lif: v).
    primary: ClassVar[str]
    #: dtype of the primary variable.
    primary_dtype: ClassVar[Any]
    #: current (in the unit of ``i_ext``) per unit weight that a cell takes from a graded cell
    #: of another population at full presynaptic activation (the default of its
    #: ``graded_in_scale``; :mod:`worminator.engine.graded_links`), or None: it takes no
    #: graded input (busbice's tick takes integer spike sums only)
    graded_input_scale: ClassVar[float | None] = None
    #: which compiled closed-loop period loop runs a network of this model alone (the hook;
    #: :meth:`worminator.engine.simulation.Simulation.period_loop` asks it):
    #: ``"contract"``: :mod:`worminator.loop.contract_periods` calls the kernel that
    #: :meth:`period_call` hands over (None there: no compiled loop, the default);
    #: ``"fused"``: :mod:`worminator.loop.fused` ticks the brain itself, once per period, from
    #: the simulation's tick plan (busbice's, :meth:`Simulation.busbice_plan`);
    #: None: none, :meth:`worminator.loop.runner.ClosedLoop.run` steps it from Python.
    period_loop: ClassVar[str | None] = "contract"
    #: whether a motor readout of this model's cells alone reads their primary state and
    #: resets it each tick (busbice: its muscles never fire, they accumulate); False: the
    #: readout counts the listed cells' firing (or a non-spiking model's ModelSpec.readout)
    readout_state: ClassVar[bool] = False
    #: which hand-written step() kernels :class:`~worminator.engine.simulation.Simulation`
    #: runs a network of this model alone with (when no electrode injects or clamps):
    #: ``"lif"`` (:func:`worminator.models.lif.run_lif` / ``run_lif_lanes``), or None: its
    #: :meth:`fused_kernel` or the general path. A subclass that changes the step says None.
    step_kernels: ClassVar[str | None] = None
    #: (unit, meaning) of the primary state variable: what recordings hold as a cell's state
    #: and NWB files write as its unit (worminator.export.nwb); None: not declared ("a.u.")
    state_unit: ClassVar[tuple[str, str] | None] = None

    # -- declarations the engine reads instead of the model's name (issue 10) --------------
    @property
    def integer_state(self) -> bool:
        """Whether the model's state is integer (busbice's accumulators): the engine then
        keeps the recorded state and the motor readout of a network of such models alone in
        int64, ablated cells rest at 0, and no finite check runs. Derived from
        :attr:`primary_dtype`; a model may declare it as a class attribute instead."""
        return np.dtype(self.primary_dtype).kind in "iu"

    @property
    def time_step(self) -> str:
        """How the model advances: ``"dt_s"``, it integrates over a ``dt_s`` parameter (lif,
        every contract model: compile_network passes each population's step in it), or
        ``"tick"``, one update per engine tick without a time constant (busbice: one tick per
        closed-loop period, by its definition). Derived from whether ``dt_s`` is among the
        model's parameters (:func:`param_names`); a model may declare it as a class
        attribute instead."""
        return "dt_s" if "dt_s" in param_names(self) else "tick"

    def options(self) -> dict[str, Any]:
        """name -> current value of each constructor option (the keyword arguments with a
        default of the model's ``__init__``, kept on the instance under the same name:
        busbice's ``order`` and ``dtype``). They are given like parameters,
        ``compile_network(params={NAME: {"order": "synchronous"}})``, and compile_network
        builds the configured instance (:meth:`with_options`)."""
        import inspect

        try:
            sig = inspect.signature(type(self).__init__)
        except (TypeError, ValueError):
            return {}
        kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        return {n: getattr(self, n, q.default) for n, q in list(sig.parameters.items())[1:]
                if q.kind in kinds and q.default is not inspect.Parameter.empty}

    def with_options(self, **given: Any) -> NeuronModel:
        """This model with the constructor options ``given`` (:meth:`options`): itself when
        they are its own already, else a new instance; ConfigError naming an unknown option."""
        current = self.options()
        unknown = sorted(set(given) - set(current))
        if unknown:
            listed = ", ".join(current) or "none"
            raise ConfigError(f"{self.name} has no option {unknown[0]!r}; its options: {listed}")
        if all(_same(current[k], v) for k, v in given.items()):
            return self
        return type(self)(**{**current, **given})

    @abstractmethod
    def params(self, cells: tuple[str, ...], overrides: dict[str, Any] | None = None) -> dict[str, np.ndarray]:
        """Per-cell parameter arrays for ``cells``, defaults updated by ``overrides``."""

    @abstractmethod
    def init_state(self, params: dict[str, np.ndarray], n_instances: int) -> dict[str, np.ndarray]:
        """State arrays (n_instances, n_pop) at rest."""

    @abstractmethod
    def fired(self, params: dict[str, np.ndarray], state: dict[str, np.ndarray]) -> np.ndarray:
        """(n_instances, n_pop) bool: the cells that fire this tick."""

    @abstractmethod
    def update(
        self,
        params: dict[str, np.ndarray],
        state: dict[str, np.ndarray],
        fired: np.ndarray,
        syn_total: np.ndarray,
        syn_after: np.ndarray,
        stim: np.ndarray,
    ) -> None:
        """Advance ``state`` by one tick, in place. Inputs are (n_instances, n_pop) arrays."""

    def inject(self, params: dict, state: dict, local_index: np.ndarray, amount: np.ndarray, instances=None) -> None:
        """Electrode injection: add ``amount`` to the primary variable of the given cells."""
        target = state[self.primary]
        rows = slice(None) if instances is None else instances
        target[rows, local_index] += np.asarray(amount, dtype=target.dtype)

    def clamp(self, params: dict, state: dict, local_index: np.ndarray, value: np.ndarray, instances=None) -> None:
        """Electrode clamp: set the primary variable of the given cells."""
        target = state[self.primary]
        rows = slice(None) if instances is None else instances
        target[rows, local_index] = np.asarray(value, dtype=target.dtype)

    def silenced(self, params: dict[str, np.ndarray], local_index: np.ndarray) -> dict[str, np.ndarray]:
        """New parameter arrays in which the cells ``local_index`` never fire (ablation).

        Never modifies ``params``: networks share them with the network they came from.
        """
        raise NotImplementedError(f"model {self.name!r} does not support ablation")

    def randomize(self, params: dict, state: dict, rng: np.random.Generator) -> None:
        """Draw a random sub-threshold initial state (a source of variation between instances).

        The default keeps the resting state; models override it.
        """
        return None

    def activity(self, params: dict, state: dict) -> np.ndarray:
        """(n_instances, n_pop) float32 in [0, 1] for display: how depolarised each cell is."""
        return np.zeros(state[self.primary].shape, np.float32)

    def fused_kernel(self):
        """The model's fused multi-tick kernel for networks that are entirely its own, or
        None (the general three-phase path runs it).

        Contract models return their composed kernels
        (:class:`worminator.engine.composer.ComposedKernels`). busbice and lif keep their
        hand-tuned kernels, which the engine picks by their own conditions
        (:meth:`worminator.engine.simulation.Simulation._fast_path`).
        """
        return None

    def period_call(self, params: dict[str, np.ndarray], rows: dict[str, np.ndarray], network, left: np.ndarray,
                    right: np.ndarray, spike_count: np.ndarray, max_ticks: int, *,
                    lanes: bool = False) -> PeriodCall | None:
        """The model's fused kernel as the ``"contract"`` period loop calls it
        (:attr:`period_loop`), or None (the loop then steps it from Python,
        :meth:`worminator.loop.runner.ClosedLoop.step`).

        rows: the state arrays of a slice of instances (row views, (b, n_pop)), updated in
        place; network: the Network (its CSR ``indptr``, ``post``, ``weight``); left, right:
        the motor readout cells; spike_count: (b, n_pop) int64 the kernel adds each cell's
        spikes to (the simulation's ``spike_count``); max_ticks: the most ticks one call will
        run; lanes: the simulation runs this batch on lane (SIMD across instances) kernels
        where a model has them (a model with both kinds hands over the one step() runs).
        Called only for a network that is entirely this model with no declared stimuli
        (where :meth:`Simulation.step` runs the same fused kernel), so the period loop gives
        step()'s numbers bit for bit.
        """
        return None

    def describe(self) -> str:
        return (self.__doc__ or self.name).strip().splitlines()[0]


def register_model(model: NeuronModel) -> NeuronModel:
    """Register ``model`` under ``model.name`` (a later registration replaces an earlier one)."""
    _REGISTRY[model.name] = model
    return model


def register_lazy(name: str, module: str) -> None:
    """Make ``name`` known as the model that importing ``module`` registers, imported by the
    first :func:`get_model` of it."""
    _LAZY[name] = module


def _same(a, b) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b


def step_kernels_of(model: NeuronModel) -> str | None:
    """Which hand-written step() kernels run a network of ``model`` alone: its declared
    :attr:`NeuronModel.step_kernels`, else ``"busbice"`` for a model whose compiled closed
    loop is the ``"fused"`` period loop (that loop ticks it from busbice's own tick plan,
    so such a model is busbice's step), else None."""
    if model.step_kernels is not None:
        return model.step_kernels
    return "busbice" if model.period_loop == "fused" else None


#: model files loaded by path: resolved path -> the models the file registered
_FILES: dict[str, tuple[NeuronModel, ...]] = {}


def is_model_file(name: object) -> bool:
    """Whether ``name`` names a model file (a path ending in ``.py``) rather than a model."""
    return isinstance(name, str) and name.endswith(".py")


def load_model_file(path: str | os.PathLike) -> tuple[NeuronModel, ...]:
    """Import the model file ``path`` (once per process) and return the models it
    registered (:func:`register_model`, or a contract spec's ``register_spec``); then they
    are known by name too. ConfigError, one line naming the file, when it is missing, fails
    to import, registers no model or re-registers a name another source registered."""
    import hashlib
    from pathlib import Path

    from worminator.kernel_codegen import import_file

    file = Path(path).expanduser()
    if file.suffix != ".py":
        raise ConfigError(f"model file {str(path)!r}: expected a Python file ending in .py")
    if not file.is_file():
        raise ConfigError(f"model file {str(path)!r}: no such file")
    key = str(file.resolve())
    if key in _FILES:
        return _FILES[key]
    before = dict(_REGISTRY)
    # a name stable across processes (hash() of a str is not): numba's cached kernels of
    # the file name their module, and a later process must import the same name
    module_name = "worminator_model_file_" + hashlib.sha1(key.encode()).hexdigest()[:16]
    try:
        import_file(file, module_name)
    except Exception as exc:  # the user's file: any error is told in one line, naming it
        _REGISTRY.clear()
        _REGISTRY.update(before)
        raise ConfigError(f"model file {str(path)!r} failed to import: {type(exc).__name__}: {exc}") from None
    new = tuple(m for n, m in _REGISTRY.items() if before.get(n) is not m)
    clash = sorted(m.name for m in new if m.name in before or m.name in _LAZY)
    if clash:
        _REGISTRY.clear()
        _REGISTRY.update(before)
        raise ConfigError(f"model file {str(path)!r} registers {clash[0]!r}, a model already known by that name; "
                          "give its model another name")
    if not new:
        raise ConfigError(f"model file {str(path)!r} registers no model (call register_model(...) or "
                          "register_spec(SPEC) in it; docs/models.md 'Writing a neuron model')")
    _FILES[key] = new
    return new


def get_model(name: str | NeuronModel) -> NeuronModel:
    """The registered model called ``name``, or the one model the file ``name`` (a path
    ending in ``.py``: :func:`load_model_file`) registers; a ConfigError listing the known
    ones otherwise."""
    if isinstance(name, NeuronModel):
        return name
    if is_model_file(name):
        models = load_model_file(name)
        if len(models) != 1:
            raise ConfigError(f"model file {name!r} registers {len(models)} models "
                              f"({', '.join(m.name for m in models)}); use one file per model")
        return models[0]
    if name not in _REGISTRY and name in _LAZY:
        import importlib

        importlib.import_module(_LAZY[name])
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(f"unknown neuron model {name!r}; available: {', '.join(available_models())}") from None


def available_models() -> list[str]:
    return sorted({*_REGISTRY, *_LAZY})


def param_defaults(model: NeuronModel) -> dict[str, Any]:
    """name -> default of each parameter that ``model.params`` takes as an override, as
    ``worminator models`` lists them: a contract model's spec parameters (its ``preset``
    and ``dt_s`` come on top: :func:`param_names`); a hand-written model's ``<Name>Params``
    class in its module (busbice: ``BusbiceParams``), whose names carry their units, or
    else its nearest base class's."""
    from worminator.models.contract import spec_of

    spec = spec_of(model)
    if spec is not None:
        return {q.name: q.default for q in spec.all_params}
    import sys

    # the first class of the model's MRO with a <Name>Params beside it: a subclass
    # (a renamed lif) takes its parent's parameters
    defaults = None
    for cls in type(model).__mro__:
        module = sys.modules.get(cls.__module__)
        defaults = getattr(module, cls.__name__.removesuffix("Model") + "Params", None) if module else None
        if defaults is not None:
            break
    return {name: value for name, value in (vars(defaults).items() if defaults is not None else ())
            if not name.startswith("_") and not callable(value)}


def param_names(model: NeuronModel) -> tuple[str, ...]:
    """Every override name ``model.params`` takes: :func:`param_defaults`' names, and for a
    contract model its ``preset`` and ``dt_s`` (:meth:`ContractModel.params`)."""
    from worminator.models.contract import spec_of

    extra = ("preset", "dt_s") if spec_of(model) is not None else ()
    return (*param_defaults(model), *extra)


def per_cell(value: Any, n: int, dtype, name: str) -> np.ndarray:
    """Broadcast a scalar or length-n sequence to an (n,) array; ConfigError otherwise."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ConfigError(f"parameter {name!r}: {value!r} is not a number") from None
    if arr.ndim == 0:
        return np.full(n, arr, dtype=dtype)
    if arr.shape != (n,):
        raise ConfigError(f"parameter {name!r}: expected a scalar or {n} values, got shape {arr.shape}")
    return arr.copy()
