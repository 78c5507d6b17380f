"""The closed loop compiled: many brain periods of a slice of the robots in one call.

:meth:`ClosedLoop.step` runs a period as kernel calls from Python: sense, the brain's tick,
act, then the bookkeeping. That suits a caller that intervenes every period (electrodes, a
Gymnasium agent, the live view), but in a plain run the Python between the kernels and the
thread hand-offs (about 100 us each on a small VM) cost more than the kernels themselves.
So :meth:`ClosedLoop.run` hands whole chunks of periods to :func:`run_periods`, one call per
thread, each over its own slice of the robots. That is exact, not an approximation: robots
do not interact (see :mod:`worminator.body.world`), each draws from its own random stream,
and the brain's lanes are independent, so every robot's rollout is bit for bit the one
``step()`` gives (``tests/loop`` compares the two).

Per period, for robots lo..hi-1, :func:`run_periods` does what ``step()`` does:

1. robots not busy with a motor program sense (``sense_kernel``);
2. their brains tick, firing the sensor map's electrode set: the per-instance
   (event-driven) kernel for a few brains; the lane kernel over just those brains
   (``tick_lanes``: their state columns mapped onto SIMD lanes) for a minority; the lane
   kernel over the whole slice in place, idle lanes masked, when many tick;
3. ``act_kernel`` starts their motor programs and drives every robot (then the physics
   sub-steps, if the physics step is finer than the brain's);
4. the trajectory row: pose, velocity, touch, ticked, action, motor sums, wheel odometry.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, types
from numba._dispatcher import compute_fingerprint

from worminator.body.motor_map import (
    BACKWARD,
    FORWARD,
    KIND_BUSBICE,
    MAX_SEGMENTS,
    P_NSEG,
    ROTATE_LEFT,
    ROTATE_RIGHT,
    SEG0,
)
from worminator.body.records import as_args
from worminator.body.world import act_kernel
from worminator.engine.kernels import chosen_sets_csr
from worminator.kernel_calls import address_of, call_none_at
from worminator.loop.trajectory import ACTION_CODE
from worminator.models.busbice import LANE_BLOCK, _lanes_blocks, _run_busbice_range, n_lane_blocks

#: fewer ticking brains than this in a slice: the per-instance kernel (a lane block costs
#: the same for 1 brain as for 64).
PER_INSTANCE_MAX = 8

#: at least this fraction of a slice's brains ticking, while the slice's state is still
#: cells-major (no period of this call has gathered brains yet): the lane kernel runs on
#: the slice's state in place with the idle lanes masked. Else the ticking brains are
#: gathered into a block of their own from a robot-major copy of the slice's state, and
#: stay so for the rest of the call (:func:`run_periods`): moving the state back would
#: cost a transposition of the whole slice, and once robots have drifted apart few periods
#: tick this many (13% of the periods at 1024 robots after 10 minutes of the paper's set-up).
IN_PLACE_MIN_FRACTION = 0.35

#: slices of fewer robots than this tick every brain with the per-instance kernel: the lane
#: kernel is not called, so not compiled (about a third of a first run's compile, issue 10),
#: and for so few brains it saves microseconds per period at most.
LANES_MIN_SLICE = 16

#: the (address, tag) passed for a callee that is not called (a small slice's lane kernel)
NO_CALL = (0, 0)



#: the trajectory columns run_periods writes, in the order of its ``out`` tuple.
OUT_COLUMNS = ("x_m", "y_m", "heading_rad", "v_mps", "omega_radps", "touch", "ticked", "action", "motor_left",
               "motor_right", "x_odom_m", "y_odom_m", "heading_odom_rad")

_NONE, _DRIVE = ACTION_CODE["none"], ACTION_CODE["drive"]
_STOP, _FWD, _BWD = ACTION_CODE["stop"], ACTION_CODE["forward"], ACTION_CODE["backward"]
_LEFT, _RIGHT = ACTION_CODE["rotate_left"], ACTION_CODE["rotate_right"]


@njit(cache=True, nogil=True)
def program_action(prog, i):
    """Action code of robot i's program (a MotorExecutor.prog row): translation wins over
    rotation, else stop."""
    code = _STOP
    for k in range(min(int(prog[i, P_NSEG]), MAX_SEGMENTS)):
        s = int(prog[i, SEG0 + 4 * k])
        if s == BACKWARD:
            code = _BWD
        elif s == FORWARD and code != _BWD:
            code = _FWD
        elif s == ROTATE_LEFT and code == _STOP:
            code = _LEFT
        elif s == ROTATE_RIGHT and code == _STOP:
            code = _RIGHT
    return code


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def write_row(out, row, lo, tk, touch, touch_outcome, act_state, observed, oobs, ml, mr):
    """Trajectory row ``row`` of robots lo..lo+b-1 after a period, as ``step()`` records it
    (the one writer of :func:`run_periods` and ``contract_periods.run_contract_periods``).

    out: the trajectory arrays (n_ticks, B) in OUT_COLUMNS order; tk: (b,) which robots'
    brains ticked; touch: (b,) their last touch outcome, updated where ticked (the outcome
    is act_state.outcome == touch_outcome); observed (b, C) into oobs (n_ticks, B, C);
    ml, mr: (b,) the period's motor sums, of any dtype: recorded as int64 (a cast:
    truncation, as step() records float sums), 0 where the robot did not tick."""
    ox, oy, oh, ov, ow, otouch, oticked, oaction, oml, omr, oxo, oyo, oho = out
    kind = act_state.motor_kind
    outcome = act_state.outcome
    x, y, heading = act_state.x_m, act_state.y_m, act_state.heading_rad
    v, w = act_state.v_mps, act_state.omega_radps
    prog = act_state.prog
    x_odom, y_odom, heading_odom = act_state[23], act_state[24], act_state[25]
    for k in range(tk.shape[0]):
        col = lo + k
        ticked = tk[k]
        if ticked:
            touch[k] = outcome[k] == touch_outcome
        ox[row, col] = x[k]
        oy[row, col] = y[k]
        oh[row, col] = heading[k]
        ov[row, col] = v[k]
        ow[row, col] = w[k]
        otouch[row, col] = ticked and touch[k]
        oticked[row, col] = ticked
        if not ticked:
            oaction[row, col] = _NONE
            oml[row, col] = 0
            omr[row, col] = 0
        else:
            oaction[row, col] = program_action(prog, k) if kind == KIND_BUSBICE else _DRIVE
            oml[row, col] = np.int64(ml[k])
            omr[row, col] = np.int64(mr[k])
        oxo[row, col] = x_odom[k]
        oyo[row, col] = y_odom[k]
        oho[row, col] = heading_odom[k]
        for j in range(observed.shape[1]):
            oobs[row, col, j] = observed[k, j]


@njit(cache=True)
def classify_programs(prog, out):
    """out[i] = :func:`program_action` of every robot."""
    for i in range(prog.shape[0]):
        out[i] = program_action(prog, i)


@njit(cache=True, nogil=True, inline="always")
def _first_fault(overflow, n_rows):
    """The first of overflow's rows 0..n_rows-1 that reports an overflow, or -1."""
    for r in range(n_rows):
        if overflow[r, 0] >= 0:
            return r
    return -1


@njit(cache=True, nogil=True, boundscheck=False)
def _load_rows(accT, lo, own, room):
    """own[k, i] = accT[i, lo + k]: the slice's state, robot-major. own: (b, N), of any
    integer dtype (a narrower one cuts). Returns whether every value v has |v| <= room.
    In tiles of 8 cells (8 accT rows read as streams, each own row written a line at a time)."""
    n_cells = accT.shape[0]
    lo_v, hi_v = room, -room
    for i0 in range(0, n_cells, 8):
        i1 = min(i0 + 8, n_cells)
        for k in range(own.shape[0]):
            for i in range(i0, i1):
                v = accT[i, lo + k]
                lo_v = min(lo_v, v)
                hi_v = max(hi_v, v)
                own[k, i] = v
    return -room <= lo_v and hi_v <= room


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _odd_lines(n, per_line):
    """n rounded up to an odd number of cache lines of per_line elements (64 bytes)."""
    lines = (n + per_line - 1) // per_line
    return per_line * (lines + 1 - lines % 2)


@njit(cache=True, nogil=True, boundscheck=False)
def _store_rows(own, accT, lo):
    """accT[i, lo + k] = own[k, i]: the inverse of :func:`_load_rows` (the same tiles)."""
    n_cells = accT.shape[0]
    for i0 in range(0, n_cells, 8):
        i1 = min(i0 + 8, n_cells)
        for k in range(own.shape[0]):
            for i in range(i0, i1):
                accT[i, lo + k] = own[k, i]


@njit(cache=True, nogil=True, boundscheck=False)
def _gather(own, lanes, lo, n_act, work):
    """work[i, q] = own[lanes[q] - lo, i] for the n_act ticking brains."""
    n_cells = own.shape[1]
    for q in range(n_act):
        k = lanes[q] - lo
        for i in range(n_cells):
            work[i, q] = own[k, i]


@njit(cache=True, nogil=True, boundscheck=False)
def _lanes_fit(work, n_act, room):
    """Whether every value v of lanes 0..n_act-1 of work (N, >= n_act) has |v| <= room. The
    running bounds in work's own dtype, each row's lanes contiguous: SIMD min/max (kept in
    the gather's loop, as int64 and a scalar chain across strided stores, they made the
    gather 3x slower)."""
    lo_v = work[0, 0]
    hi_v = work[0, 0]
    for i in range(work.shape[0]):
        row = work[i]
        for q in range(n_act):
            lo_v = min(lo_v, row[q])
            hi_v = max(hi_v, row[q])
    return -room <= lo_v and hi_v <= room


@njit(cache=True, nogil=True, boundscheck=False)
def _scatter(work, lanes, lo, n_act, own):
    """own[lanes[q] - lo, i] = work[i, q]: the inverse of :func:`_gather`."""
    n_cells = own.shape[1]
    for q in range(n_act):
        k = lanes[q] - lo
        for i in range(n_cells):
            own[k, i] = work[i, q]


@njit(cache=True, nogil=True, boundscheck=False)
def tick_narrow(brain, narrow_at, own16, work16_flat, lanes, lo, n_act, n_lanes, n, room16, g_active, g_ptr, g_motor,
                inst_cell, overflow, fit):
    """Tick the n_act gathered brains of a slice in run_periods' narrow layout: gather their
    rows of own16 (b, N) int16 into a work block of n_lanes lanes (from work16_flat), and,
    if every gathered value v has |v| <= room16 (``fit[0]`` says), tick the block with the
    int16 lane kernel at ``(narrow_at[0], narrow_at[1])`` and scatter it back into own16;
    else leave own16 as it was (run_periods goes back to int64). g_active, g_ptr (their
    electrode sets: n entries of inst_cell), g_motor, overflow: as run_periods passes the
    int64 lane kernel. A kernel of its own, called by address (issue 10): the int16 call
    site and the int16 gather/fit/scatter compile only for a slice with a lane kernel,
    not into every first run's period loop."""
    (_, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left_cells,
     right_cells, reset_cells, headroom, _) = brain
    n_cells = own16.shape[1]
    stride16 = _odd_lines(n_lanes, 32)
    work16 = work16_flat[:n_cells * stride16].reshape((n_cells, stride16))
    _gather(own16, lanes, lo, n_act, work16)
    fit[0] = _lanes_fit(work16, n_act, room16)
    if not fit[0]:
        return
    z1 = np.zeros(2, np.int64)
    e = np.zeros(0, np.int64)
    ev16 = np.zeros(0, np.int16)
    e3_16 = np.zeros((0, 0, 0), np.int16)
    e3b = np.zeros((0, 0, 0), np.bool_)
    call_none_at((narrow_at[0], narrow_at[1]),
                 (0, n_lane_blocks(n_lanes), work16[:, :n_lanes], e, threshold, can_fire, in_ptr, in_pre, in_w,
                  in_split, out_ptr, out_post, out_w, synchronous, left_cells, right_cells, reset_cells,
                  g_active[:, :n_lanes], z1, e, g_ptr[:n_lanes + 1], inst_cell[:n], z1, e, ev16, e, ev16, headroom,
                  e, e3_16, e3b, g_motor[:, :n_lanes], overflow))
    _scatter(work16, lanes, lo, n_act, own16)


#: the layouts of a slice's brain state during a run_periods call (see there)
_IN_ACC, _OWN, _OWN_NARROW = 0, 1, 2


@njit(cache=True, nogil=True, boundscheck=False)
def narrow_rows(to_narrow, accT, lo, own16, room16, fit):
    """The int16 layout's moves, called by address from run_periods so that a slice without
    the int16 path (a first run's small slices) never compiles the int16 copies: to_narrow:
    ``fit[0]`` = :func:`_load_rows` (accT -> own16, whether every value fits room16); else
    :func:`_store_rows` (own16 -> accT)."""
    if to_narrow:
        fit[0] = _load_rows(accT, lo, own16, room16)
    else:
        _store_rows(own16, accT, lo)


@njit(cache=True, nogil=True, boundscheck=False)
def _put_back(layout, own, own16, accT, lo, rows16, room16, fit):
    """The slice's state back into accT (N, B) from where run_periods keeps it (``layout``):
    own (int64, robot-major) directly, own16 through :func:`narrow_rows` by address (rows16);
    at the end of a call and at a fault."""
    if layout == _OWN:
        _store_rows(own, accT, lo)
    elif layout == _OWN_NARROW:
        call_none_at(rows16, (False, accT, lo, own16, room16, fit))


def make_scratch(n_robots_total: int, n_slice: int, max_set: int, beam_buffer_size: int) -> tuple:
    """One thread's work arrays for :func:`run_periods` over a slice of n_slice robots."""
    b, B = n_slice, n_robots_total
    return (
        np.empty(beam_buffer_size),  # 0 sense_kernel's beam buffer
        np.zeros(b, np.bool_),  # 1 ticked
        np.zeros(b, np.bool_),  # 2 all False: no tick / no pause
        np.zeros(b),  # 3 left muscle sums (float64, as act takes them)
        np.zeros(b),  # 4 right
        np.zeros(b),  # 5 zeros (sub-steps)
        np.zeros(b, np.int64),  # 6 lanes: absolute robot index of each ticking brain
        np.zeros(b, np.int64),  # 7 their electrode set
        # the per-instance kernel indexes these by absolute robot index (B >= b rows)
        np.zeros(B + 1, np.int64),  # 8 electrode CSR pointers (per lane, or per robot)
        np.zeros(b * max(max_set, 1), np.int64),  # 9 electrode CSR cells
        np.ones((1, B), np.bool_),  # 10 active (all True)
        np.zeros((1, B, 2), np.int64),  # 11 motor sums out
        np.zeros((B, 3), np.int64),  # 12 overflow out (B >= the slice's lane blocks)
        np.zeros(b, np.int64),  # 13 left sums (int64, as recorded)
        np.zeros(b, np.int64),  # 14 right
        np.zeros((1, b), np.bool_),  # 15 ticked, as the lane kernel's active mask
        # 16 the (address, tag) of the lane kernel on int16 state (run_periods' narrow
        # layout), of :func:`tick_narrow` and of :func:`narrow_rows`, or NO_CALL three
        # times: set by Periods at each call,
        # beside ``calls`` (whose four entries the runner's compile of the period loop in a
        # child process also types)
        np.zeros(6, np.int64),
    )


@njit(cache=True, nogil=True, boundscheck=False)
def run_periods(n_periods, t0, lo, substeps, physics_dt, brain, sense_state, act_state, fire_ptr, fire_cells, touch,
                out, scratch, fault, sensed, calls):
    """Run n_periods brain periods of robots lo..lo+b-1 (b = len(touch)); returns how many
    ran (fewer only on a brain overflow, whose (period, cell, robot) is put in ``fault``).

    brain: :meth:`Simulation.busbice_plan` (the whole batch's state). sense_state,
    act_state: :meth:`World.sense_state` / :meth:`World.act_state` of the slice (named
    records, :mod:`worminator.body.records`; read by field, passed on with ``as_args``). fire_ptr,
    fire_cells: the sensor map's outcome -> electrode cells (CSR). touch: (b,) bool, the
    slice's last touch outcome (updated). out: the trajectory arrays (n_ticks, B) in
    OUT_COLUMNS order, written at rows t0.. and columns lo..; scratch: :func:`make_scratch`.
    sensed: (fire_choice (b,) the electrode set each robot's sense chose, touch_outcome the
    outcome recorded as touch, observed (b, C) what the sensors read, out_observed
    (n_ticks, B, C) its trajectory columns), from :meth:`World.sense_state`'s arrays.
    The sense call is the World's ``sense_entry`` (``sense_kernel`` or a composed kernel),
    through its address.

    calls: (sense, act, per-instance brain, lane brain) addresses of the kernels this one
    calls (:func:`kernel_calls.address_of`, made by :class:`Periods`): called through them,
    their code is not compiled into this kernel's again (issue 10: that re-optimisation
    was the largest compile of a first run).
    """
    (accT, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous, left_cells,
     right_cells, reset_cells, headroom, weight) = brain
    (buf, tk, no, lf, rf, zeros, lanes, choice, inst_ptr, inst_cell, active, motor, overflow, ml, mr, mask,
     narrow_at) = scratch
    tick16 = (narrow_at[2], narrow_at[3])
    rows16 = (narrow_at[4], narrow_at[5])
    fire_choice, touch_outcome, observed, oobs = sensed
    busy = act_state.busy
    acc = accT.T  # (B, N): the per-instance kernel's view
    b = touch.shape[0]
    z1 = np.zeros(2, np.int64)
    e = np.zeros(0, np.int64)
    ev = np.zeros(0, accT.dtype)
    e3 = np.zeros((0, 0, 0), accT.dtype)
    e3b = np.zeros((0, 0, 0), np.bool_)
    # The slice's brain state lives in one of three layouts during this call (``layout``).
    # _IN_ACC: accT (N, B), cells-major: the lane kernel ticks a block of 64 consecutive
    # robots there in place, but a scattered set of ticking robots is 64 columns per cell
    # row, a cache line each. _OWN: ``own`` (b, N), robot-major: gathering a ticking brain
    # into the ``work`` block is one contiguous row (about 4x less memory traffic than the
    # columns, and it streams). _OWN_NARROW: the same in int16 (``own16``, ``work16``),
    # while every value is small enough that a tick cannot leave int16 (below): a quarter
    # of the int64 traffic, a slice's whole state (b = 512: 400 KB) in a core's L2, and
    # the lane kernel's vectors a quarter as wide (a block ticks about 2.5x faster).
    # A brain's numbers depend neither on its lane or block (the lanes are independent)
    # nor on the state's width while no value wraps, so where the state lives changes no
    # result.
    n_cells = accT.shape[0]
    own = np.empty((b, n_cells), accT.dtype)
    # whole blocks, idle lanes masked: the lane kernel ticks every block in place (a last,
    # partial block would be copied into a padded block and back, per period)
    n_pad_max = n_lane_blocks(b) * LANE_BLOCK
    # the gathered block's rows: an odd number of cache lines apart (a row stride of a
    # multiple of 4 KiB, b = 512 int64 lanes, put every row of a column in one L1 set);
    # zeroed once: the padding lanes are read (never kept) by the lane kernel
    work_flat = np.zeros(n_cells * _odd_lines(n_pad_max, 8), accT.dtype)
    g_active = np.zeros((1, n_pad_max), np.bool_)  # the gathered lanes that tick
    g_ptr = np.zeros(n_pad_max + 1, np.int64)  # their electrode sets (padding: empty)
    g_motor = np.zeros((1, n_pad_max, 2), np.int64)
    # The narrow layout is used while every value v of the slice has |v| <= room16: a tick
    # adds less than max_in in magnitude to a cell (the plan's headroom is the state
    # dtype's maximum less max_in; the lane kernel sums in int16 then, so its arithmetic is
    # the same at either width), so the ticked value still fits int16 and nothing wraps;
    # a gathered brain past room16 sends the slice back to the int64 layout. The narrow lane
    # kernel is passed where the plan sums in 16 bits or fewer and the slice has one.
    has_narrow = narrow_at[0] != 0
    room16 = max(np.int64(32767) - (np.int64(np.iinfo(accT.dtype).max) - np.int64(headroom)), np.int64(-1))
    own16 = np.empty((b if has_narrow else 0, n_cells), np.int16)
    work16_flat = np.zeros(n_cells * _odd_lines(n_pad_max, 32) if has_narrow else 0, np.int16)
    fit = np.zeros(1, np.bool_)
    layout = np.int64(_IN_ACC)  # not a literal: callees would compile for Literal[int](0) too
    # a slice under LANES_MIN_SLICE robots has no lane kernel (Periods passes NO_CALL for it)
    has_lane_kernel = calls[3] != NO_CALL
    fault[0] = -1
    for p in range(n_periods):
        # 1. sense
        for k in range(b):
            tk[k] = not busy[k]
        call_none_at(calls[0], (tk, buf) + as_args(sense_state))
        # 2. the brains of the robots that sensed
        n_act = np.int64(0)  # not the literal 0: callees would compile for Literal[int](0) too
        for k in range(b):
            ml[k] = 0
            mr[k] = 0
            if tk[k]:
                lanes[n_act] = lo + k
                choice[n_act] = fire_choice[k]
                n_act += 1
        if 0 < n_act and (n_act < PER_INSTANCE_MAX or not has_lane_kernel):
            if layout == _OWN_NARROW:
                # the per-instance kernel ticks in int64: its result must fit own16 again
                small = True
                for q in range(n_act):
                    k = lanes[q] - lo
                    for i in range(n_cells):
                        vi = own16[k, i]
                        small &= -room16 <= vi and vi <= room16
                if not small:
                    call_none_at(rows16, (False, accT, lo, own16, room16, fit))
                    _load_rows(accT, lo, own, 0)
                    layout = _OWN
            for q in range(n_act):
                r = lanes[q]
                k = r - lo
                # the per-instance kernel reads robot r's column of accT
                if layout == _OWN:
                    for i in range(n_cells):
                        accT[i, r] = own[k, i]
                elif layout == _OWN_NARROW:
                    for i in range(n_cells):
                        accT[i, r] = own16[k, i]
                # robot r's electrode set at inst_ptr[r:r+2], the entries its kernel reads
                n = chosen_sets_csr(fire_ptr, fire_cells, choice[q:q + 1], inst_ptr[r:r + 2], inst_cell)
                call_none_at(calls[2],
                         (r, r + 1, acc, threshold, can_fire, out_ptr, out_post, weight, synchronous, left_cells,
                         right_cells, reset_cells, active, z1, e, inst_ptr, inst_cell[:n], z1, e, ev, e, ev,
                         headroom, e, e3, e3b, motor, overflow))
                if layout == _OWN:
                    for i in range(n_cells):
                        own[k, i] = accT[i, r]
                elif layout == _OWN_NARROW:
                    for i in range(n_cells):
                        own16[k, i] = accT[i, r]
                if overflow[r, 0] >= 0:
                    fault[0], fault[1], fault[2] = p, overflow[r, 1], r
                    _put_back(layout, own, own16, accT, lo, rows16, room16, fit)
                    return p
                ml[r - lo] = motor[0, r, 0]
                mr[r - lo] = motor[0, r, 1]
        elif n_act > 0:
            # the lane kernel: over the whole slice in place (idle lanes masked) when many
            # tick, else over just the ticking brains, gathered into a work block (padding
            # lanes idle) and put back after. One call site per state width, with arguments
            # of the same types (strided 'A' views of the state and the mask): the lane
            # kernel compiles once per width.
            in_place = layout == _IN_ACC and n_act >= IN_PLACE_MIN_FRACTION * b
            narrow = False
            # the int64 call's arguments: the slice in place (below: or the gathered block)
            state, lane_active, lane_ptr, lane_motor = accT[:, lo:lo + b], mask[:, :b], inst_ptr[:b + 1], motor[:, :b]
            if in_place:
                for k in range(b):
                    mask[0, k] = tk[k]
                n_lanes = b
                n = chosen_sets_csr(fire_ptr, fire_cells, fire_choice, inst_ptr[:b + 1], inst_cell)
            else:
                if layout == _IN_ACC:
                    layout = _OWN
                    fit[0] = False
                    if has_narrow:
                        call_none_at(rows16, (True, accT, lo, own16, room16, fit))
                    if fit[0]:
                        layout = _OWN_NARROW
                    else:
                        _load_rows(accT, lo, own, 0)
                n_lanes = n_lane_blocks(n_act) * LANE_BLOCK
                for q in range(n_lanes):
                    g_active[0, q] = q < n_act
                n = chosen_sets_csr(fire_ptr, fire_cells, choice[:n_act], g_ptr[:n_act + 1], inst_cell)
                for q in range(n_act + 1, n_lanes + 1):
                    g_ptr[q] = g_ptr[n_act]
                lane_active, lane_ptr, lane_motor = g_active[:, :n_lanes], g_ptr[:n_lanes + 1], g_motor[:, :n_lanes]
                if layout == _OWN_NARROW:
                    # gathers, and ticks if the gathered values fit (tick_narrow's fit)
                    call_none_at(tick16, (brain, narrow_at, own16, work16_flat, lanes, lo, n_act, n_lanes, n, room16,
                                          g_active, g_ptr, g_motor, inst_cell, overflow, fit))
                    narrow = fit[0]
                    if not narrow:  # a value past room16: the int64 layout from here on
                        call_none_at(rows16, (False, accT, lo, own16, room16, fit))
                        _load_rows(accT, lo, own, 0)
                        layout = _OWN
                if not narrow:
                    stride = _odd_lines(n_lanes, 8)
                    work = work_flat[:n_cells * stride].reshape((n_cells, stride))
                    _gather(own, lanes, lo, n_act, work)
                    state = work[:, :n_lanes]
            # one int64 call site (a call site of ~35 arguments is costly to compile: see
            # issue 10), with arguments of the same types on every path; the int16 one is
            # tick_narrow's (done above when ``narrow``)
            if not narrow:
                call_none_at(calls[3],
                         (0, n_lane_blocks(n_lanes), state, e, threshold, can_fire, in_ptr, in_pre, in_w, in_split,
                         out_ptr, out_post, out_w, synchronous, left_cells, right_cells, reset_cells, lane_active,
                         z1, e, lane_ptr, inst_cell[:n], z1, e, ev, e, ev, headroom, e, e3, e3b, lane_motor,
                         overflow))
                if not in_place:
                    _scatter(state, lanes, lo, n_act, own)
            f = _first_fault(overflow, n_lane_blocks(n_lanes))
            if f >= 0:
                fault[0], fault[1] = p, overflow[f, 1]
                fault[2] = lo + overflow[f, 2] if in_place else lanes[overflow[f, 2]]
                _put_back(layout, own, own16, accT, lo, rows16, room16, fit)
                return p
            if in_place:
                for k in range(b):
                    if tk[k]:
                        ml[k] = motor[0, k, 0]
                        mr[k] = motor[0, k, 1]
            else:
                for q in range(n_act):
                    k = lanes[q] - lo
                    ml[k] = g_motor[0, q, 0]
                    mr[k] = g_motor[0, q, 1]
        # 3. motor programs and physics
        for k in range(b):
            lf[k] = ml[k]
            rf[k] = mr[k]
        call_none_at(calls[1], (lf, rf, tk, no, True, physics_dt) + as_args(act_state))
        for _ in range(substeps - 1):
            call_none_at(calls[1], (zeros, zeros, no, no, True, physics_dt) + as_args(act_state))
        # 4. the trajectory row
        write_row(out, t0 + p, lo, tk, touch, touch_outcome, act_state, observed, oobs, ml, mr)
    _put_back(layout, own, own16, accT, lo, rows16, room16, fit)
    return n_periods


def _transposed(a: np.ndarray) -> types.Array:
    """The type numba gives ``a.T`` inside a kernel: the layout flips (C <-> F). Not
    ``typeof(a.T)``: a (1, N) array's transpose is both C- and F-contiguous, and numba types
    that value C, so with one robot the address would be for another signature."""
    t = numba.typeof(a)
    return types.Array(t.dtype, t.ndim, {"C": "F", "F": "C"}.get(t.layout, "A"))


def _strided(a: np.ndarray) -> types.Array:
    """The type of a strided view of ``a`` (what slicing all but the last axis makes)."""
    return types.Array(numba.from_dtype(a.dtype), a.ndim, "A")


class Periods:
    """:func:`run_periods` called as the runner calls it: the addresses of the kernels it calls by address (its ``calls``) are found
    from the arguments, once per set of argument types, and passed on."""

    def __init__(self, kernel, sense, act=act_kernel) -> None:
        self.kernel, self.sense, self.act = kernel, sense, act
        self._calls: dict = {}

    def addresses(self, physics_dt, brain, sense_state, act_state, scratch) -> tuple:
        """(sense, act, per-instance brain, lane brain) addresses for these arguments, and
        the narrow lane brain's (run_periods reads it from scratch[16])."""
        callees = self.callees(physics_dt, brain, sense_state, act_state, scratch)
        narrow = self.narrow_callee(brain, scratch)
        found = tuple(NO_CALL if k is None else address_of(k, a) for k, a in callees)
        lane16 = NO_CALL if narrow[0] is None else address_of(*narrow)
        tick16 = NO_CALL if narrow[0] is None else address_of(tick_narrow, self.tick_narrow_args(brain, scratch))
        rows16 = NO_CALL if narrow[0] is None else address_of(narrow_rows, self.narrow_rows_args(brain))
        return found, lane16 + tick16 + rows16

    @staticmethod
    def narrow_rows_args(brain) -> tuple:
        """The types run_periods passes :func:`narrow_rows`."""
        i64 = types.int64
        return (types.boolean, brain[0], i64, types.Array(types.int16, 2, "C"), i64, types.Array(types.bool_, 1, "C"))

    @staticmethod
    def tick_narrow_args(brain, scratch) -> tuple:
        """The types run_periods passes :func:`tick_narrow` (its own arrays as types)."""
        narrow_at, lanes, inst_cell, overflow = (scratch[i] for i in (16, 6, 9, 12))
        i64 = types.int64
        own16, g_motor = types.Array(types.int16, 2, "C"), types.Array(types.int64, 3, "C")
        return (brain, narrow_at, own16, types.Array(types.int16, 1, "C"), lanes, i64, i64, i64, i64, i64,
                types.Array(types.bool_, 2, "C"), types.Array(types.int64, 1, "C"), g_motor, inst_cell, overflow,
                types.Array(types.bool_, 1, "C"))

    @staticmethod
    def narrow_callee(brain, scratch) -> tuple:
        """(kernel, args) of the lane kernel on int16 state (run_periods' narrow layout),
        or (None, None) where run_periods cannot use it: no lane kernel (a small slice),
        sums wider than int16 (the plan's in_w), or a state already that narrow."""
        accT, in_w = brain[0], brain[5]
        tk, inst_ptr, inst_cell, motor, overflow, mask = (scratch[i] for i in (1, 8, 9, 11, 12, 15))
        lanes = scratch[6]
        if tk.shape[0] < LANES_MIN_SLICE or in_w.dtype.itemsize > 2 or accT.dtype.itemsize <= 2:
            return (None, None)
        (_, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous,
         left_cells, right_cells, reset_cells, headroom, weight) = brain
        z1, e = np.zeros(2, np.int64), np.zeros(0, np.int64)
        ev = np.zeros(0, np.int16)
        e3, e3b = np.zeros((0, 0, 0), np.int16), np.zeros((0, 0, 0), np.bool_)
        state = types.Array(types.int16, 2, "A")
        return (_lanes_blocks, (0, 1, state, lanes, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr,
                                out_post, out_w, synchronous, left_cells, right_cells, reset_cells, _strided(mask), z1,
                                e, inst_ptr, inst_cell, z1, e, ev, e, ev, headroom, e, e3, e3b, _strided(motor),
                                overflow))

    def callees(self, physics_dt, brain, sense_state, act_state, scratch) -> list:
        """[(kernel, args)] of the (sense, act, per-instance brain, lane brain) calls: the
        values run_periods passes each kernel, as Python values or, for its views, types
        (what :func:`address_of` takes; the runner compiles some in a child process first).
        The lane brain is (None, None) for a slice under LANES_MIN_SLICE robots (not called)."""
        (accT, threshold, can_fire, in_ptr, in_pre, in_w, in_split, out_ptr, out_post, out_w, synchronous,
         left_cells, right_cells, reset_cells, headroom, weight) = brain
        (buf, tk, no, lf, rf, zeros, lanes, choice, inst_ptr, inst_cell, active, motor, overflow, ml, mr,
         mask) = scratch[:16]
        z1, e = np.zeros(2, np.int64), np.zeros(0, np.int64)
        ev = np.zeros(0, accT.dtype)
        e3, e3b = np.zeros((0, 0, 0), accT.dtype), np.zeros((0, 0, 0), np.bool_)
        sense = (self.sense, (tk, buf, *sense_state))
        act = (self.act, (lf, rf, tk, no, True, physics_dt, *act_state))
        one = (_run_busbice_range, (0, 1, _transposed(accT), threshold, can_fire, out_ptr, out_post, weight, synchronous,
                                   left_cells, right_cells, reset_cells, active, z1, e, inst_ptr, inst_cell,
                                   z1, e, ev, e, ev, headroom, e, e3, e3b, motor, overflow))
        lane = (_lanes_blocks, (0, 1, _strided(accT), lanes, threshold, can_fire, in_ptr, in_pre, in_w,
                                in_split, out_ptr, out_post, out_w, synchronous, left_cells, right_cells,
                                reset_cells, _strided(mask), z1, e, inst_ptr, inst_cell, z1, e, ev, e, ev,
                                headroom, e, e3, e3b, _strided(motor), overflow))
        if tk.shape[0] < LANES_MIN_SLICE:
            lane = (None, None)
        return [sense, act, one, lane]

    def __call__(self, n_periods, t0, lo, substeps, physics_dt, brain, sense_state, act_state, fire_ptr, fire_cells,
                 touch, out, scratch, fault, sensed):
        key = _types_key((physics_dt, brain, sense_state, act_state, scratch))
        found = self._calls.get(key)
        if found is None:
            found = self._calls[key] = self.addresses(physics_dt, brain, sense_state, act_state, scratch)
        calls, scratch[16][:] = found
        return self.kernel(n_periods, t0, lo, substeps, physics_dt, brain, sense_state, act_state, fire_ptr,
                           fire_cells, touch, out, scratch, fault, sensed, calls)


def _types_key(values: tuple):
    """A key that changes whenever numba would type ``values`` differently: numba's own
    argument fingerprint (dtype, ndim, layout, writeable of every array, recursively; what
    its dispatcher keys on, computed in C), else the numba types. ``numba.typeof`` of the
    ~60 arrays in the arguments took about 20 ms per call, called once per chunk of 250
    periods: 7x the kernel's own time for one robot."""
    try:
        return compute_fingerprint(values)
    except NotImplementedError:  # a value numba's fingerprint does not cover
        return tuple(numba.typeof(v) for v in values)


_PERIODS: dict = {}


def run_periods_for(sense, act=act_kernel):
    """:class:`Periods` of :func:`run_periods` calling ``sense`` as its sensing kernel (a
    World's ``sense_entry``: :func:`~worminator.body.world.sense_kernel` or a composed one)
    and ``act`` as its acting one (a World's ``act_entry``: a motor law's composed act
    kernel, with act_kernel's arguments). run_periods calls both through their addresses
    (:func:`~worminator.kernel_calls.call_none_at`), so one compiled period loop serves
    every sensing and acting kernel; only the addresses differ."""
    periods = _PERIODS.get((sense, act))
    if periods is None:
        periods = _PERIODS[(sense, act)] = Periods(run_periods, sense, act)
    return periods


def _refresh_kernel_cache() -> None:
    from worminator import kernel_cache

    # the body kernels and the busbice kernels with everything they compile in (their own
    # guards list it; called by address now, their types still shape the calls), the
    # electrode CSR kernel, the by-address call, the action codes, this file
    sources = kernel_cache.sources_of("body", "busbice")
    sources += [kernel_cache.module_path(m) for m in ("engine.kernels", "kernel_calls", "loop.trajectory",
                                                      "loop.fused")]
    kernel_cache.refresh([run_periods], sources, ("fused",), "closed_loop")


_refresh_kernel_cache()
