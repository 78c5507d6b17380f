"""Leaky integrate-and-fire with exact exponential integration.

    tau_m dv/dt = (v_rest - v) + r_m * i_ext

Between ticks the membrane relaxes exactly towards v_inf = v_rest + r_m * i_ext:
v(t + dt) = v_inf + (v - v_inf) * exp(-dt / tau_m). Each tick, in the same order as Brian2's
schedule (groups, thresholds, synapses, resets), so the two can be compared spike for spike:

1. non-refractory cells integrate over dt_s;
2. a non-refractory cell whose integrated v exceeds v_threshold (strict) fires;
3. every fired cell (and every electrode-fired cell) adds ``weight_scale * w`` to v of its
   targets (delta synapses, no delay), refractory targets included;
4. fired cells are set to v_reset and are refractory for round(refractory_s / dt_s) - 1
   following ticks (held, not integrated, cannot fire), as Brian2's ``unless refractory``.

Units: v in mV, i_ext in nA, r_m in MOhm (MOhm * nA = mV), times in seconds.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numba as nb
import numpy as np
from numba.cpython.unsafe.numbers import trailing_zeros

from worminator.errors import ConfigError
from worminator.models.base import NeuronModel, per_cell, register_model
from worminator.models.electrode_sets import electrode_set
from worminator.models.lif_lanes import CHUNK, lif_integrate_cells, scatter_add


class LIFParams:
    """Defaults: a generic point neuron (Brian2/Dayan-Abbott style values)."""

    dt_s = 1e-3
    tau_m_s = 10e-3
    v_rest_mv = -65.0
    v_reset_mv = -65.0
    v_threshold_mv = -50.0
    r_m_mohm = 10.0
    refractory_s = 2e-3
    #: mV added to a target's v per unit of connectome weight.
    weight_scale_mv = 1.0


_FLOAT_PARAMS = ("tau_m_s", "v_rest_mv", "v_reset_mv", "v_threshold_mv", "r_m_mohm", "refractory_s", "weight_scale_mv")


class LIFModel(NeuronModel):
    """lif: leaky integrate-and-fire, exact exponential integration, refractory period."""

    name: ClassVar[str] = "lif"
    primary: ClassVar[str] = "v"
    primary_dtype: ClassVar[Any] = np.float64
    #: nA per unit weight from a graded cell at full activation (1 mV of v_inf at 10 MOhm)
    graded_input_scale: ClassVar[float | None] = 0.1
    step_kernels: ClassVar[str | None] = "lif"  # Simulation.step runs run_lif / run_lif_lanes
    #: integrates over its dt_s parameter (compile_network passes each population's step)
    time_step: ClassVar[str] = "dt_s"
    state_unit: ClassVar[tuple[str, str] | None] = ("mV", "leaky integrate-and-fire membrane potential v")

    def params(self, cells, overrides=None):
        overrides = dict(overrides or {})
        n = len(cells)
        dt_s = float(overrides.pop("dt_s", LIFParams.dt_s))
        if not dt_s > 0:
            raise ConfigError(f"lif: dt_s must be positive, got {dt_s}")
        p = {k: per_cell(overrides.pop(k, getattr(LIFParams, k)), n, np.float64, k) for k in _FLOAT_PARAMS}
        if overrides:
            raise ConfigError(f"unknown lif parameter(s): {', '.join(sorted(overrides))}")
        if np.any(p["tau_m_s"] <= 0):
            raise ConfigError("lif: tau_m_s must be positive")
        if np.any(p["refractory_s"] < 0):
            raise ConfigError("lif: refractory_s must be >= 0")
        p["dt_s"] = np.full(n, dt_s)
        p["decay"] = np.exp(-dt_s / p["tau_m_s"])
        p["refractory_ticks"] = np.rint(p["refractory_s"] / dt_s).astype(np.int64)
        return p

    def init_state(self, params, n_instances):
        n = params["decay"].size
        return {
            "v": np.tile(params["v_rest_mv"], (n_instances, 1)),
            "i_ext": np.zeros((n_instances, n)),
            "refractory_left": np.zeros((n_instances, n), dtype=np.int64),
            "v_integrated": np.zeros((n_instances, n)),  # scratch: phase 1 result
        }

    def randomize(self, params, state, rng):
        """v uniform in [v_reset, v_threshold)."""
        lo, hi = params["v_reset_mv"], params["v_threshold_mv"]
        state["v"][...] = lo + (hi - lo) * rng.random(state["v"].shape)

    def silenced(self, params, local_index):
        out = dict(params)
        out["v_threshold_mv"] = params["v_threshold_mv"].copy()
        out["v_threshold_mv"][local_index] = np.inf
        return out

    def activity(self, params, state):
        """(v - v_rest) / (v_threshold - v_rest), clipped to [0, 1]."""
        span = params["v_threshold_mv"] - params["v_rest_mv"]
        return np.clip((state["v"] - params["v_rest_mv"]) / span, 0.0, 1.0).astype(np.float32)

    def fired(self, params, state):
        active = state["refractory_left"] <= 0
        v_inf = params["v_rest_mv"] + params["r_m_mohm"] * state["i_ext"]
        v_int = np.where(active, v_inf + (state["v"] - v_inf) * params["decay"], state["v"])
        state["v_integrated"][...] = v_int
        return active & (v_int > params["v_threshold_mv"])

    def update(self, params, state, fired, syn_total, syn_after, stim):
        v = state["v_integrated"] + params["weight_scale_mv"] * (syn_total + stim)
        v = np.where(fired, params["v_reset_mv"], v)
        ref = state["refractory_left"]
        ref[...] = np.where(fired, params["refractory_ticks"] - 1, ref - 1)
        state["v"][...] = v

    def inject(self, params, state, local_index, amount, instances=None):
        """Electrode current injection: add ``amount`` nA to the cells' external current."""
        rows = slice(None) if instances is None else instances
        state["i_ext"][rows, local_index] += amount

    def period_call(self, params, rows, network, left, right, spike_count, max_ticks, *, lanes=False):
        """The range kernel step() runs, its arguments named (:mod:`worminator.models.lif_period`)."""
        from worminator.models.lif_period import period_call

        return period_call(params, rows, network, left, right, spike_count, lanes)


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _run_lif_range(
    b_lo,  # instances b_lo..b_hi-1
    b_hi,
    v,  # (B, N) float64 in/out
    i_ext,  # (B, N) float64
    refractory_left,  # (B, N) int64 in/out
    decay,  # (N,)
    v_rest,  # (N,)
    r_m,  # (N,)
    v_threshold,  # (N,)
    v_reset,  # (N,)
    refractory_ticks,  # (N,) int64
    weight_scale,  # (N,) mV per weight unit, of the target cell
    indptr,  # (N+1,) CSR by pre
    post,  # (E,)
    weight,  # (E,) float64
    shared_ptr,  # (T+1,) electrode-fired cells per tick, all instances
    shared_cell,
    inst_ptr,  # (T*B+1,) per (tick, instance), or length 1
    inst_cell,
    rec_cells,  # (R,) int64 cells whose v is recorded
    rec_v,  # (T, B, R) float64 or (0, 0, 0)
    rec_spikes,  # (T, B, N) bool or (0, 0, 0)
    spike_count,  # (B, N) int64 out: spikes per cell over the run
    left,  # (nl,) int64 motor readout cells
    right,  # (nr,) int64
    motor,  # (T, B, 2) float64 out or (0, 0, 0): fired cells of left / right per tick
    active,  # (T, B) bool: instances that tick (the others keep their state), or (0, 0): all
):
    """Fused multi-tick LIF for networks that are entirely lif (see module docstring), one
    instance at a time, event-driven delivery."""
    n_ticks = shared_ptr.shape[0] - 1
    n_inst, n_cells = v.shape
    side = np.zeros((n_cells, 2), dtype=np.int64)  # how often each cell is listed left / right
    for k in range(left.shape[0]):
        side[left[k], 0] += 1
    for k in range(right.shape[0]):
        side[right[k], 1] += 1
    # the amount each delivery adds (the product is the same every time it is formed)
    amount = np.empty(post.shape[0], dtype=np.float64)
    for e in range(post.shape[0]):
        amount[e] = weight_scale[post[e]] * weight[e]
    # one instance's state in padded local rows (a multiple of CHUNK cells, in L1): pad cells
    # have v = v_inf = 0, decay 1 and an infinite threshold, so they never fire
    n_pad = (n_cells + CHUNK - 1) // CHUNK * CHUNK
    vb = np.zeros(n_pad, dtype=np.float64)
    rb = np.zeros(n_pad, dtype=np.int64)
    v_inf = np.zeros(n_pad, dtype=np.float64)
    dec = np.ones(n_pad, dtype=np.float64)
    thr = np.full(n_pad, np.inf)
    dec[:n_cells] = decay
    thr[:n_cells] = v_threshold
    words = np.zeros((n_pad + 63) // 64, dtype=np.int64)  # fired cells as bits, 64 per word
    # unsigned cell numbers: numba adds negative-index wraparound to every signed index
    fired_list = np.empty(n_cells, dtype=np.uint64)
    stim_mark = np.zeros(n_cells, dtype=np.bool_)
    stim_list = np.empty(n_cells, dtype=np.int64)
    for b in range(b_lo, b_hi):
        for i in range(n_cells):  # i_ext is constant during a fused run
            vb[i] = v[b, i]
            rb[i] = refractory_left[b, i]
            v_inf[i] = v_rest[i] + r_m[i] * i_ext[b, i]
        for t in range(n_ticks):
            if active.shape[0] > 0 and not active[t, b]:
                if motor.shape[0] > 0:
                    motor[t, b, 0] = 0
                    motor[t, b, 1] = 0
                if rec_v.shape[0] > 0:
                    for r in range(rec_cells.shape[0]):
                        rec_v[t, b, r] = vb[rec_cells[r]]
                continue
            # 1-2. integrate (held while refractory), threshold: branch-free, CHUNK cells at a time
            # (a word is built in a register and stored once: "words[w] |= ..." per chunk made
            # a store-to-load chain through memory)
            acc = np.int64(0)
            for i0 in range(0, n_pad, CHUNK):
                acc |= lif_integrate_cells(vb, rb, v_inf, dec, thr, i0) << (i0 & 63)
                if (i0 & 63) == 64 - CHUNK or i0 + CHUNK == n_pad:
                    words[i0 >> 6] = acc
                    acc = 0
            n_fired = 0  # fired cells ascending
            for w in range(words.shape[0]):
                bits = words[w]
                while bits != 0:
                    fired_list[n_fired] = (w << 6) + trailing_zeros(bits)
                    n_fired += 1
                    bits &= bits - 1
            # 3. fired cells deliver, then electrode-fired ones (a set: a cell named twice counts once)
            for k in range(n_fired):
                j = fired_list[k]
                scatter_add(vb, post, amount, indptr[j], indptr[j + np.uint64(1)])
            n_stim = electrode_set(t, b, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, stim_mark, stim_list)
            for k in range(n_stim):
                s = stim_list[k]
                scatter_add(vb, post, amount, indptr[s], indptr[s + 1])
            # 4. reset, refractory period, counts and readout
            n_left = 0
            n_right = 0
            for k in range(n_fired):
                j = fired_list[k]
                vb[j] = v_reset[j]
                rb[j] = refractory_ticks[j] - 1
                spike_count[b, j] += 1
                n_left += side[j, 0]
                n_right += side[j, 1]
                if rec_spikes.shape[0] > 0:
                    rec_spikes[t, b, j] = True
            if motor.shape[0] > 0:
                motor[t, b, 0] = n_left
                motor[t, b, 1] = n_right
            if rec_v.shape[0] > 0:
                for r in range(rec_cells.shape[0]):
                    rec_v[t, b, r] = vb[rec_cells[r]]
        for i in range(n_cells):
            v[b, i] = vb[i]
            refractory_left[b, i] = rb[i]


def run_lif(v, *args):
    """:func:`_run_lif_range` over all instances; wide batches split over threads (GIL-free
    kernel; numba's ``parallel=True`` costs a thread start per call, and cannot be cached
    around a call into another kernel)."""
    from worminator.models.simd import thread_pool as _thread_pool

    n = v.shape[0]
    k = min(n, nb.get_num_threads())
    if k <= 1 or n * (args[12].shape[0] - 1) < 4096:  # args[12]: shared_ptr (T+1,)
        _run_lif_range(0, n, v, *args)
        return
    pool = _thread_pool()
    futures = [pool.submit(_run_lif_range, c * n // k, (c + 1) * n // k, v, *args) for c in range(k)]
    for f in futures:
        f.result()


register_model(LIFModel())


def _guard_kernel_cache() -> None:
    # the kernel compiles in electrode_sets' helper and lif_lanes' (simd's) vector code; numba's
    # cache keys on this file only
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("models.lif", "models.electrode_sets", "models.lif_lanes",
                                                      "models.simd")]
    kernel_cache.refresh([_run_lif_range], sources, ("lif",), "lif")


_guard_kernel_cache()
