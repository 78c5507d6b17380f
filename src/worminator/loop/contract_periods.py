"""The closed loop compiled for any brain whose model supplies a fused kernel through the
contract: many brain periods of a slice of the robots in one call.

:mod:`worminator.loop.fused` does this for busbice, whose brain ticks once per period and
whose kernels it calls with busbice's own arguments. Every other model that offers a fused
multi-tick kernel (a contract model's composed ``run_range``, lif's kernels) reaches this
loop through one hook, :meth:`worminator.engine.simulation.Simulation.period_call` (the
model's :meth:`~worminator.models.base.NeuronModel.period_call`), which hands over the
kernel with its arguments (:class:`~worminator.models.base.PeriodCall`): nothing here names
a model.

Per period, for robots lo..lo+b-1, :func:`run_contract_periods` does what
:meth:`ClosedLoop.step` does:

1. robots not busy with a motor program sense (the World's sensing kernel, by address);
2. their brains run the period's ``steps`` ticks, the others held (``active``): a first
   call of one tick fires each robot's electrode set (the sensor map's choice), then calls
   of at most ``chunk`` ticks without electrodes (the fused kernels keep all state between
   ticks in their arrays, so the split gives one call's numbers); the motor readout is
   summed over the ticks in tick order, as ``Simulation.step`` sums it;
3. the acting kernel starts the motor programs and drives every robot (then the physics
   sub-steps);
4. the trajectory row, exactly as :func:`worminator.loop.fused.run_periods` writes it.

Robots do not interact and each draws from its own stream, so slices run in threads and
every rollout is bit for bit the one ``step()`` gives (tests/loop/test_contract_closed_loop.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba._dispatcher import compute_fingerprint

from worminator.body.records import as_args
from worminator.engine.kernels import chosen_sets_csr
from worminator.kernel_calls import address_of, call_none_at
from worminator.loop.fused import write_row

#: the most brain ticks per kernel call after a period's first (bounds the scratch: a
#: period of hh at 0.025 ms is 8000 ticks)
CHUNK_TICKS = 256

#: fewer than this fraction of a slice's brains ticking in a period: the brain's ``sparse``
#: kernel (if it has one; its cost follows the ticking brains, a lane kernel's every lane)
SPARSE_MAX_FRACTION = 1 / 3

#: the (address, tag) passed for a callee that is not called
NO_CALL = (0, 0)


def tick_chunks(steps: int) -> tuple[int, int, int]:
    """(chunk, n_full, rest) of a period of ``steps`` ticks after its first one: n_full calls
    of ``chunk`` ticks, then one of ``rest`` (0: none)."""
    after = steps - 1
    chunk = min(CHUNK_TICKS, after)
    n_full = after // chunk if chunk else 0
    return chunk, n_full, after - n_full * chunk


def make_scratch(n_slice: int, steps: int, max_set: int, beam_buffer_size: int) -> tuple:
    """One thread's work arrays for :func:`run_contract_periods` over n_slice robots and
    periods of ``steps`` brain ticks."""
    b = n_slice
    chunk, _, rest = tick_chunks(steps)
    return (
        np.empty(beam_buffer_size),  # 0 the sensing kernel's beam buffer
        np.zeros(b, np.bool_),  # 1 ticked
        np.zeros(b, np.bool_),  # 2 all False: no tick / no pause
        np.zeros(b),  # 3 left muscle sums (float64, as act takes them)
        np.zeros(b),  # 4 right
        np.zeros(b),  # 5 zeros (sub-steps)
        np.zeros(b + 1, np.int64),  # 6 the first tick's electrode CSR pointers (per robot)
        np.zeros(b * max(max_set, 1), np.int64),  # 7 its cells
        np.zeros(1, np.int64),  # 8 a length-1 CSR: no per-robot electrodes
        np.zeros(0, np.int64),  # 9 no shared electrode cells
        np.zeros(2, np.int64),  # 10 shared CSR of one tick (empty)
        np.zeros(chunk + 1, np.int64),  # 11 of a chunk
        np.zeros(rest + 1, np.int64),  # 12 of the last chunk
        np.zeros((1, b, 2)),  # 13 motor readout of the first tick
        np.zeros((chunk, b, 2)),  # 14 of a chunk
        np.zeros((rest, b, 2)),  # 15 of the last chunk
        np.zeros((1, b), np.bool_),  # 16 active, first tick
        np.zeros((chunk, b), np.bool_),  # 17 a chunk
        np.zeros((rest, b), np.bool_),  # 18 the last chunk
    )


@njit(cache=True, nogil=True, inline="always")
def _set_active(active, tk):
    for t in range(active.shape[0]):
        for k in range(tk.shape[0]):
            active[t, k] = tk[k]


@njit(cache=True, nogil=True, inline="always")
def _add_motor(motor, lf, rf):
    # tick order, as numpy's sum over the ticks axis adds them
    for t in range(motor.shape[0]):
        for k in range(lf.shape[0]):
            lf[k] += motor[t, k, 0]
            rf[k] += motor[t, k, 1]


@njit(cache=True, nogil=True, boundscheck=False)
def run_contract_periods(n_periods, t0, lo, substeps, physics_dt, steps, head, middle, sense_state, act_state,
                         fire_ptr, fire_cells, touch, out, scratch, sensed, calls):
    """Run n_periods brain periods of robots lo..lo+b-1 (b = len(touch)) of ``steps`` brain
    ticks each; returns n_periods.

    head, middle: the brain's :class:`~worminator.models.base.PeriodCall` arguments for the
    slice; the other arguments as :func:`worminator.loop.fused.run_periods` takes them, with
    ``scratch`` from :func:`make_scratch`. calls: (sense, act, brain, the brain's sparse
    kernel or NO_CALL) addresses (:func:`kernel_calls.address_of`, made by
    :class:`ContractPeriods`).
    """
    (buf, tk, no, lf, rf, zeros, inst_ptr, inst_cell, no_inst, no_cell, sh1, sh_chunk, sh_rest, m1, m_chunk, m_rest,
     a1, a_chunk, a_rest) = scratch
    fire_choice, touch_outcome, observed, oobs = sensed
    busy = act_state.busy
    b = touch.shape[0]
    n_full = 0
    if m_chunk.shape[0] > 0:
        n_full = (steps - 1 - m_rest.shape[0]) // m_chunk.shape[0]
    for p in range(n_periods):
        # 1. sense
        for k in range(b):
            tk[k] = not busy[k]
        call_none_at(calls[0], (tk, buf) + as_args(sense_state))
        # 2. the brains of the robots that sensed: the electrode set at the first tick
        n_act = 0
        for k in range(b):
            n_act += tk[k]
        brain = calls[2]
        if calls[3][1] != NO_CALL[1] and n_act < SPARSE_MAX_FRACTION * b:
            brain = calls[3]
        _set_active(a1, tk)
        chosen_sets_csr(fire_ptr, fire_cells, fire_choice, inst_ptr, inst_cell)
        call_none_at(brain, head + (sh1, no_cell, inst_ptr, inst_cell) + middle + (m1, a1))
        for k in range(b):
            lf[k] = m1[0, k, 0]
            rf[k] = m1[0, k, 1]
        if n_full > 0:
            _set_active(a_chunk, tk)
            for _ in range(n_full):
                call_none_at(brain, head + (sh_chunk, no_cell, no_inst, no_cell) + middle + (m_chunk, a_chunk))
                _add_motor(m_chunk, lf, rf)
        if m_rest.shape[0] > 0:
            _set_active(a_rest, tk)
            call_none_at(brain, head + (sh_rest, no_cell, no_inst, no_cell) + middle + (m_rest, a_rest))
            _add_motor(m_rest, lf, rf)
        # 3. motor programs and physics
        call_none_at(calls[1], (lf, rf, tk, no, True, physics_dt) + as_args(act_state))
        for _ in range(substeps - 1):
            call_none_at(calls[1], (zeros, zeros, no, no, True, physics_dt) + as_args(act_state))
        # 4. the trajectory row
        write_row(out, t0 + p, lo, tk, touch, touch_outcome, act_state, observed, oobs, lf, rf)
    return n_periods


def brain_args(brain, scratch) -> tuple:
    """The brain kernel's arguments as the first tick's call passes them."""
    return (*brain.head, scratch[10], scratch[9], scratch[6], scratch[7], *brain.middle, scratch[13], scratch[16])


class ContractPeriods:
    """:func:`run_contract_periods` as the runner calls it: the (sense, act, brain)
    addresses it calls through are found from the arguments, once per set of argument
    types, and passed on."""

    def __init__(self, sense, act) -> None:
        self.sense, self.act = sense, act
        self.kernel = run_contract_periods
        self._calls: dict = {}

    def callees(self, physics_dt, brain, sense_state, act_state, scratch) -> list:
        """[(kernel, args)] of the (sense, act, brain, sparse brain) calls, as Python values;
        (None, None) for a brain without a sparse kernel."""
        tk, buf, lf, rf, no = scratch[1], scratch[0], scratch[3], scratch[4], scratch[2]
        args = brain_args(brain, scratch)
        return [(self.sense, (tk, buf, *sense_state)), (self.act, (lf, rf, tk, no, True, physics_dt, *act_state)),
                (brain.kernel, args), (None, None) if brain.sparse is None else (brain.sparse, args)]

    def __call__(self, n_periods, t0, lo, substeps, physics_dt, steps, brain, sense_state, act_state, fire_ptr,
                 fire_cells, touch, out, scratch, sensed):
        key = (brain.kernel, brain.sparse, _types_key((physics_dt, brain.head, brain.middle, sense_state, act_state, scratch)))
        calls = self._calls.get(key)
        if calls is None:
            calls = self._calls[key] = tuple(NO_CALL if k is None else address_of(k, a) for k, a in
                                             self.callees(physics_dt, brain, sense_state, act_state, scratch))
        return self.kernel(n_periods, t0, lo, substeps, physics_dt, steps, brain.head, brain.middle, sense_state,
                           act_state, fire_ptr, fire_cells, touch, out, scratch, sensed, calls)


def _types_key(values: tuple):
    """A key that changes whenever numba would type ``values`` differently (its own
    argument fingerprint; the types where the fingerprint does not cover a value)."""
    try:
        return compute_fingerprint(values)
    except NotImplementedError:
        import numba

        return tuple(numba.typeof(v) for v in values)


_PERIODS: dict = {}


def contract_periods_for(sense, act) -> ContractPeriods:
    """The :class:`ContractPeriods` calling ``sense`` and ``act`` (a World's ``sense_entry``
    and ``act_entry``)."""
    periods = _PERIODS.get((sense, act))
    if periods is None:
        periods = _PERIODS[(sense, act)] = ContractPeriods(sense, act)
    return periods


def _refresh_kernel_cache() -> None:
    from worminator import kernel_cache

    # compiled in: the records' field access, the electrode CSR kernel, the by-address call,
    # the action codes (program_action from loop.fused), this file
    sources = [kernel_cache.module_path(m) for m in ("body.records", "body.motor_map", "engine.kernels",
                                                      "kernel_calls", "loop.trajectory", "loop.fused",
                                                      "loop.contract_periods")]
    kernel_cache.refresh([run_contract_periods], sources, ("contract_periods",), "contract_periods")


_refresh_kernel_cache()
