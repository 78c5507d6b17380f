"""A learning episode compiled: every brain period of one world's robots in one numba call.

:func:`worminator.learning.evaluate.rollout` used to step an episode period by period from
Python (sense kernel, brain kernel, act kernel, then the records, 750 times for a 150 s
chemotaxis episode); the Python and the call overhead between the kernels were about a
tenth of a generation, and the GIL was taken and given back three times a period, so two
slices on threads waited on each other. :func:`run_episode` runs periods t0..t1-1 of one
world's robots with no Python at all and without the GIL, doing per period exactly what
``evaluate._step_episode`` does (and so what ``ClosedLoop.step`` does):

1. robots whose motor program is done sense (the world's ``sense_entry``);
2. their brains tick with the electrode set the sensor map chose
   (:func:`worminator.learning.brains.tick_lanes`, each candidate's weights);
3. the motor map starts their programs and physics moves every robot (``act_entry``);
4. the records the measures are computed from: pose, contact, touch, backward programs.

The three kernels are called through their addresses
(:func:`worminator.kernel_calls.call_none_at`, as :mod:`worminator.loop.fused` calls
them): the world's sensing and acting kernels depend on its sensor and motor maps
(composed kernels in generated modules), and a dispatcher passed as an argument would make
numba miss its cache in every process. Their code is compiled (or loaded) once, on its own.
"""

from __future__ import annotations

from numba import njit

from worminator.body.records import as_args
from worminator.kernel_calls import call_none_at
from worminator.loop.fused import program_action
from worminator.loop.trajectory import ACTION_CODE

_BACKWARD = ACTION_CODE["backward"]


@njit(cache=True, nogil=True, boundscheck=False)
def run_episode(t0, t1, dt_s, busbice_motor, touch_outcome, brain, choice, sense_state, act_state, scratch, records,
                calls):
    """Periods t0..t1-1 of one world's b robots, in place.

    brain: :meth:`PopulationBrain.lane_args` (tick_lanes' arguments before and after
    ``active``, ``choice``; its instances are these robots, in order). choice (b,) int64:
    the world's ``fire_choice`` (the sense kernel writes it). sense_state / act_state:
    ``World.sense_state()`` / ``World.act_state()`` (records or tuples, passed on with
    ``as_args``). scratch: (beam buffer, ticked (b,) bool, no_pause (b,) bool all False,
    left (b,), right (b,) float64, last_touch (b,) bool). records: (xs, ys) (T+1, b)
    float64, written at rows t+1; (contact, touch, backward) (T, b) bool, rows t.
    touch_outcome: the outcome recorded as touch (-2: none). calls: the addresses of
    (sense, brain, act) (:func:`worminator.kernel_calls.address_of`).
    """
    (state, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous, left_cells, right_cells,
     reset_cells, set_ptr, set_cells, fmask, smask, union, mark, stim_list, bscratch, motor) = brain
    buf, ticked, no_pause, left, right, last_touch = scratch
    xs, ys, contact_rec, touch_rec, backward_rec = records
    outcome = act_state.outcome
    busy = act_state.busy
    x, y, contact, prog = act_state.x_m, act_state.y_m, act_state.contact, act_state.prog
    b = ticked.shape[0]
    for t in range(t0, t1):
        for k in range(b):
            ticked[k] = not busy[k]
        call_none_at(calls[0], (ticked, buf) + as_args(sense_state))
        if touch_outcome == 0:
            for k in range(b):
                if ticked[k]:
                    last_touch[k] = outcome[k] == 0
        call_none_at(calls[1], (state, block_cand, lane_inst, weight, threshold, fireable, indptr, post, synchronous,
                                left_cells, right_cells, reset_cells, ticked, set_ptr, set_cells, choice, fmask,
                                smask, union, mark, stim_list, bscratch, motor))
        for k in range(b):
            left[k] = motor[k, 0]
            right[k] = motor[k, 1]
        call_none_at(calls[2], (left, right, ticked, no_pause, True, dt_s) + as_args(act_state))
        for k in range(b):
            xs[t + 1, k] = x[k]
            ys[t + 1, k] = y[k]
            contact_rec[t, k] = contact[k]
            touch_rec[t, k] = ticked[k] and last_touch[k]
            if busbice_motor:
                backward_rec[t, k] = ticked[k] and program_action(prog, k) == _BACKWARD


def _refresh_kernel_cache() -> None:
    # run_episode's cache keys on this file only; what it compiles in (program_action, the
    # records' as_args, the by-address call) lives in other files
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("learning.episode_kernel", "loop.fused", "body.records",
                                                     "kernel_calls", "loop.trajectory", "body.motor_map")]
    kernel_cache.refresh([run_episode], sources, ("episode_kernel",), "learning-episode")


_refresh_kernel_cache()

__all__ = ["run_episode"]
