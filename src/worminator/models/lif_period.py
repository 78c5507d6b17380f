"""lif's side of the compiled closed loop's hook (:meth:`NeuronModel.period_call`).

lif's two range kernels (``lif._run_lif_range``, one instance at a time, event-driven;
``lif_lanes._run_lif_lanes_range``, blocks of instances on SIMD lanes) take 27 positional
arguments. :class:`LIFKernelArgs` names them, in the kernels' order, so that the hook builds
its :class:`~worminator.models.base.PeriodCall` by name and no caller counts positions
(tests/loop/test_period_hook.py checks the names against both kernels' signatures).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from worminator.models.base import PeriodCall


class LIFKernelArgs(NamedTuple):
    """The range kernels' arguments, in their order (shapes: B instances, N cells, E edges,
    T ticks). A PeriodCall's ``head`` is the fields before ``shared_ptr``, its ``middle``
    those from ``rec_cells`` to ``right``; the period loop supplies the electrode CSRs,
    ``motor`` and ``active`` per call."""

    b_lo: int  # instances b_lo..b_hi-1 of the views
    b_hi: int
    v: Any  # (B, N) float64 mV, in/out
    i_ext: Any  # (B, N) float64 nA
    refractory_left: Any  # (B, N) int64, in/out
    decay: Any  # (N,) exp(-dt / tau_m)
    v_rest: Any  # (N,) mV
    r_m: Any  # (N,) MOhm
    v_threshold: Any  # (N,) mV
    v_reset: Any  # (N,) mV
    refractory_ticks: Any  # (N,) int64
    weight_scale: Any  # (N,) mV per unit weight, of the target cell
    indptr: Any  # (N+1,) CSR by pre
    post: Any  # (E,)
    weight: Any  # (E,) float64
    shared_ptr: Any  # (T+1,) electrode-fired cells per tick, all instances
    shared_cell: Any
    inst_ptr: Any  # (T*B+1,) per (tick, instance), or length 1: none
    inst_cell: Any
    rec_cells: Any  # (R,) recorded cells
    rec_v: Any  # (T, B, R) or (0, 0, 0)
    rec_spikes: Any  # (T, B, N) bool or (0, 0, 0)
    spike_count: Any  # (B, N) int64, added to
    left: Any  # motor readout cells
    right: Any
    motor: Any  # (T, B, 2) float64 or (0, 0, 0)
    active: Any  # (T, B) bool, or (0, 0): all

    def batch(self) -> tuple:
        """The arguments of ``lif.run_lif`` / ``lif_lanes.run_lif_lanes``: the same, over
        all instances (no instance range)."""
        return tuple(self)[_BATCH_START:]


_BATCH_START = LIFKernelArgs._fields.index("v")
_HEAD_END = LIFKernelArgs._fields.index("shared_ptr")
_MIDDLE = slice(LIFKernelArgs._fields.index("rec_cells"), LIFKernelArgs._fields.index("motor"))


def period_call(params: dict[str, np.ndarray], rows: dict[str, np.ndarray], network, left: np.ndarray,
                right: np.ndarray, spike_count: np.ndarray, lanes: bool) -> PeriodCall:
    """The kernel ``Simulation.step`` runs for this batch (the lane kernel where ``lanes``,
    else the per-instance one) over the b instances of ``rows`` (row views), without
    electrodes' injections, recordings or fired masks; with ``lanes``, the per-instance
    kernel as ``sparse`` (bit-identical, tests/engine: lif kernels exact; its cost follows
    the ticking instances, the lane kernel's every lane of a block)."""
    from worminator.engine.kernels import empty3
    from worminator.models.lif import _run_lif_range
    from worminator.models.lif_lanes import _run_lif_lanes_range

    args = kernel_args(params, rows, network, 0, rows["v"].shape[0],
                       shared_ptr=None, shared_cell=None, inst_ptr=None, inst_cell=None,  # per call, the loop's
                       rec_cells=np.zeros(0, np.int64), rec_v=empty3(np.float64), rec_spikes=empty3(np.bool_),
                       spike_count=spike_count, left=left, right=right, motor=None, active=None)
    kernel = _run_lif_lanes_range if lanes else _run_lif_range
    return PeriodCall(kernel, tuple(args[:_HEAD_END]), tuple(args[_MIDDLE]), _run_lif_range if lanes else None)


def kernel_args(params: dict[str, np.ndarray], state: dict[str, np.ndarray], network, b_lo: int, b_hi: int,
                **per_call) -> LIFKernelArgs:
    """The kernels' arguments for instances b_lo..b_hi-1 of ``state`` (the population's
    ``v``, ``i_ext``, ``refractory_left``; row views or the whole batch) under ``params`` and
    ``network``'s CSR; ``per_call``: the fields from ``shared_ptr`` on, by name."""
    return LIFKernelArgs(
        b_lo=b_lo, b_hi=b_hi, v=state["v"], i_ext=state["i_ext"], refractory_left=state["refractory_left"],
        decay=params["decay"], v_rest=params["v_rest_mv"], r_m=params["r_m_mohm"],
        v_threshold=params["v_threshold_mv"], v_reset=params["v_reset_mv"],
        refractory_ticks=params["refractory_ticks"], weight_scale=params["weight_scale_mv"],
        indptr=network.indptr, post=network.post, weight=network.weight, **per_call)
