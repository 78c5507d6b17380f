"""The body's acting kernel without the wheel odometry, for learning's compiled episodes.

:func:`worminator.body.world.act_kernel` also integrates each robot's wheel odometry
(what /odom publishes: the commands integrated without walls). Nothing in a learning
episode reads it: the sense kernels read the body's pose, and the measures
(:mod:`worminator.learning.episode_measures`) the poses, contacts, touches and programs.
While a robot presses on a wall (about 40% of a first chemotaxis generation's robot-ticks)
the odometry costs a second drive per piece. :func:`act_body` is ``act_kernel`` with the
same arguments and the same body, motor programs and random draws, bit for bit (the body's
drive is the same :func:`~worminator.body.kinematics.drive`; ``act_kernel``'s
:func:`~worminator.body.kinematics.drive_pair` is that drive with the odometry's own pose
carried through the same sub-steps), and leaves the odometry arrays
as they were. tests/learning/test_learning_episode_kernel.py checks compiled episodes
(this kernel) against the period loop (``act_kernel``) measure for measure.
"""

from __future__ import annotations

from numba import njit

from worminator.body.kinematics import drive, store_pose, unowned
from worminator.body.motor_map import P_IDX, P_NSEG, next_piece, start_noisy_program


@njit(cache=True, nogil=True)
def act_body(left, right, ticked, pause, pause_from_outcome, dt, kind, params, fv, fw, outcome, pause_outcome, limits,
             ramp_tol, circles, segments, x, y, heading, cos_h, sin_h, gap_lb, v, w, contact, streams, prog, busy,
             slide_mu, x_odom, y_odom, heading_odom, cos_odom, sin_odom, v_odom, w_odom):
    """:func:`worminator.body.world.act_kernel` less the odometry (x_odom .. w_odom are
    taken, so the arguments are the same, and left alone)."""
    vmax = limits[0]
    wmax = limits[1]
    av = limits[2]
    aw = limits[3]
    radius = limits[4]
    circles = unowned(circles)  # no atomic incref/decref per drive call (as act_kernel)
    segments = unowned(segments)
    streams = unowned(streams)
    prog = unowned(prog)
    params = unowned(params)
    for i in range(x.shape[0]):
        if ticked[i]:
            food = outcome[i] == pause_outcome if pause_from_outcome else pause[i]
            start_noisy_program(i, left[i], right[i], kind, params, fv, fw, food, streams, prog)
        xi = x[i]
        yi = y[i]
        th = heading[i]
        ch = cos_h[i]
        sh = sin_h[i]
        vi = v[i]
        wi = w[i]
        gap = gap_lb[i]
        hit_any = False
        t_left = dt
        while t_left > 0.0:
            vc, wc, d = next_piece(i, prog, t_left)
            xi, yi, th, ch, sh, vi, wi, hit, gap = drive(xi, yi, th, ch, sh, vi, wi, vc, wc, d, vmax, wmax, av, aw,
                                                         radius, circles, segments, gap, ramp_tol, slide_mu)
            hit_any = hit_any or hit
            t_left -= d
        store_pose(i, xi, yi, th, ch, sh, vi, wi, x, y, heading, cos_h, sin_h, v, w)  # as act_kernel does
        gap_lb[i] = gap
        contact[i] = hit_any
        busy[i] = prog[i, P_IDX] < prog[i, P_NSEG]


def _refresh_kernel_cache() -> None:
    # act_body compiles in the body's kinematics, motor programs, arena and streams; numba's
    # cache keys on this file only
    from worminator import kernel_cache

    sources = [kernel_cache.module_path("learning.act_kernel"), *kernel_cache.sources_of("body")]
    kernel_cache.refresh([act_body], sources, ("act_kernel",), "learning-act")


_refresh_kernel_cache()

__all__ = ["act_body"]
