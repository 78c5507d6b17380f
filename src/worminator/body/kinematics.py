"""Exact unicycle kinematics with velocity/acceleration limits and exact wall contact.

Motion model (per robot, world frame, REP 103): pose (x, y, heading), body velocity
(v forward, omega counter-clockwise). Over a time ``t`` at constant (v, omega) the robot
follows the exact arc

    x(t) = x + v t sinc(omega t / 2) cos(heading + omega t / 2)
    y(t) = y + v t sinc(omega t / 2) sin(heading + omega t / 2),   heading(t) = heading + omega t

(a straight line when omega = 0; the sinc form has no 0/0 at omega -> 0).

Limits: a command is clipped to |v| <= max_linear_mps and |omega| <= max_angular_radps
(each alone, as turtlebot3_teleop and the Gazebo diff-drive plugin do). Velocity then moves
toward the command at the profile's acceleration limits (linear ramps; ``inf`` = instant).
While a ramp runs, time is cut into sub-steps (and at the instants a ramp ends), each
driven at the sub-step's exact mean velocity as one arc: heading and path length are then
exact, and the position error of a sub-step of length h is (|v| alpha + a |omega|) h^3 / 12
(alpha, a: the angular and linear acceleration), so h is chosen to keep it below
``RAMP_TOLERANCE_M`` = 1e-5 m (a hundredth of the default actuation noise over
a 0.5 s segment). Ramps that only turn in place or only drive straight are
exact in one piece; at constant velocity one tick is one exact arc.

Contact: the robot is a disc of ``radius_m`` and every arena primitive is a wall it cannot
cross. Along each arc the first time the disc comes within ``CONTACT_GAP_M`` of a wall is
found in closed form: circle/arc and line/arc intersections are written in the robot's
frame with t = tan(kappa s / 2) (kappa = omega / v, s = path length), which turns both into
quadratics whose coefficients stay well conditioned from straight lines (kappa = 0) to
tight turns. Translation stops where the gap first reaches 2 * CONTACT_GAP_M (so a robot at
rest on a wall is between 1 and 2 nm from it: touching, never overlapping), forward speed
drops to 0 (the wall stopped it) and the heading keeps integrating omega until the end of the
physics step (the wheels turn it in place against the wall; the next step tries again, so
contacts are sampled at the physics step). Rotating in place is always free: the disc's
footprint does not change.

That is the ``stop`` contact model (the default, :data:`CONTACTS`). ``slide`` keeps the
tangential part of the motion instead (:func:`slide_along`): the wall blocks the normal
component of the commanded chord, and the tangential component is kept unless Coulomb
friction binds (|tangential| <= mu |normal, into the wall|; mu = :data:`WALL_FRICTION`); the
heading keeps following omega and the body velocity keeps following the command (the wheels
keep turning, slipping on the floor).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from worminator.body.arena import Arena, distance_to_walls, segment_distance
from worminator.body.robots import RobotProfile
from worminator.errors import ConfigError

#: a robot stopped by a wall ends between 1 and 2 of these from it (metres).
CONTACT_GAP_M = 1e-9
#: largest position error (metres) one sub-step of a velocity ramp may make.
RAMP_TOLERANCE_M = 1e-5
#: a pose must be at least this far (metres) from every wall (a robot left by a contact is
#: 1-2 nm away; closer than this counts as overlapping).
MIN_PLACEMENT_GAP_M = 1e-12
#: translations shorter than this (metres) are dropped.
MIN_TRAVEL_M = 1e-13
#: the contact models: ``stop`` (a wall stops translation until the end of the physics
#: step) and ``slide`` (the robot scrapes along the wall, see :func:`slide_along`).
CONTACTS = ("stop", "slide")
#: Coulomb friction between the robot's body and a wall under ``slide``. Gazebo (ODE) uses
#: the smaller of the two surfaces' mu (classic.gazebosim.org/tutorials?tut=friction);
#: turtlebot3_burger.gazebo.xacro sets mu1 = mu2 = 0.1 on the wheels only (their floor
#: contact), so the chassis, like the wall, has SDF's default mu = 1: min(1, 1) = 1.
WALL_FRICTION = 1.0
_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi
_TWO_PI = 2.0 * math.pi

#: layout of the ``limits`` array the kernels take (see :func:`limits_array`).
LIM_V, LIM_W, LIM_AV, LIM_AW, LIM_RADIUS = range(5)


def limits_array(robot: RobotProfile) -> np.ndarray:
    """(5,) float64 [max_linear, max_angular, linear accel, angular accel, radius]."""
    return np.array([robot.max_linear_mps, robot.max_angular_radps, robot.max_linear_accel_mps2,
                     robot.max_angular_accel_radps2, robot.radius_m], np.float64)


# -- arrays without a reference count ------------------------------------------------------
@intrinsic
def unowned(typingctx, arr):
    """A view of array ``arr`` (the same type, data, shape and strides) that holds no
    reference: its meminfo (and parent) are NULL, so numba's incref and decref of it are a
    null test instead of an atomic add. A compiled function that is not inlined and takes
    an array increfs it on entry and decrefs it on every exit (numba's refcount pruning
    keeps pairs with calls and loops between them), i.e. four atomic read-modify-writes per
    drive call for the arena's circles and segments; kernels pass such views to their
    per-robot callees instead. Only for a view that does not outlive ``arr`` (a local of
    the kernel whose argument ``arr`` is): nothing keeps the data alive through it."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        dst.nitems = src.nitems
        dst.itemsize = src.itemsize
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        return dst._getvalue()

    return arr(arr), codegen


# -- exact arcs ---------------------------------------------------------------------------
@njit(cache=True, inline="always")
def sinc(x):
    """sin(x) / x, 1 at 0 (series below 1e-4, where it is exact to double precision)."""
    if abs(x) < 1e-4:
        x2 = x * x
        return 1.0 - x2 / 6.0 + x2 * x2 / 120.0
    return np.sin(x) / x


@njit(cache=True, inline="always")
def arc_displacement(v, w, heading, t):
    """(dx, dy) after ``t`` seconds at constant (v, w) from ``heading``: the exact arc."""
    h = 0.5 * w * t
    s = v * t * sinc(h)
    a = heading + h
    return s * np.cos(a), s * np.sin(a)


@njit(cache=True, inline="always")
def _half_turn(d):
    """(sin d, cos d, sin(d) / d) with Taylor polynomials for |d| <= 0.35 (truncation below
    1e-19, i.e. correctly rounded to about 1 ulp) and libm beyond."""
    if abs(d) <= 0.35:
        x2 = d * d
        sinc_d = 1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (
            1.0 / 362880.0 + x2 * (-1.0 / 39916800.0 + x2 * (1.0 / 6227020800.0))))))
        cos_d = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (
            -1.0 / 3628800.0 + x2 * (1.0 / 479001600.0 + x2 * (-1.0 / 87178291200.0)))))))
        return d * sinc_d, cos_d, sinc_d
    sd = np.sin(d)
    return sd, np.cos(d), sd / d


@njit(cache=True, inline="always")
def arc_step(v, w, t, ch, sh):
    """Exact arc from a heading given by its (cos, sin) = (ch, sh): returns
    (dx, dy, cos, sin of the new heading). No libm call for half-turns up to 0.35 rad."""
    sd, cd, sinc_d = _half_turn(0.5 * w * t)
    mx = ch * cd - sh * sd  # direction at mid-heading
    my = sh * cd + ch * sd
    length = v * t * sinc_d  # chord length
    c2 = cd * cd - sd * sd  # rotation by the full turn w t
    s2 = 2.0 * sd * cd
    return length * mx, length * my, ch * c2 - sh * s2, sh * c2 + ch * s2


@njit(cache=True)
def _unicycle_batch(x, y, heading, v, w, dt):
    for i in range(x.shape[0]):
        dx, dy, _c, _s = arc_step(v[i], w[i], dt, np.cos(heading[i]), np.sin(heading[i]))
        x[i] += dx
        y[i] += dy
        heading[i] += w[i] * dt


def unicycle_step(x_m, y_m, heading_rad, v_mps, omega_radps, dt_s: float):
    """New (x, y, heading) arrays after ``dt_s`` at constant (v, omega): the exact arc, no
    limits, no walls. All inputs (n,) (scalars broadcast); heading is not wrapped."""
    x, y, h, v, w = (np.array(a, np.float64, ndmin=1) for a in (x_m, y_m, heading_rad, v_mps, omega_radps))
    x, y, h, v, w = (np.ascontiguousarray(a) for a in np.broadcast_arrays(x, y, h, v, w))
    dt = _check_dt(dt_s)
    _unicycle_batch(x, y, h, v, w, dt)
    return x, y, h


# -- closed-form contact along an arc ------------------------------------------------------
# These helpers (and drive below) are plain compiled functions, not inline="always":
# numba inlines at the IR level once per call site and re-types every copy, and sweep
# reaches _circle_first six times (directly and through _segment_first), which made its
# first compile about 20 s of CPU (now 2 s). LLVM still inlines them where it pays.
@njit(cache=True)
def _sigma_to_time(sigma, kappa, v):
    """Time at which the path reaches local parameter sigma = (2 / kappa) tan(kappa s / 2)."""
    z = 0.5 * kappa * sigma
    if abs(z) < 1e-8:
        s = sigma
    else:
        s = sigma * np.arctan(z) / z
    return s / v


@njit(cache=True)
def _quad_roots(a, b, c):
    """(count, r1, r2) real roots of a x^2 + b x + c = 0, cancellation-free; a may be 0."""
    if a == 0.0:
        if b == 0.0:
            return 0, 0.0, 0.0
        return 1, -c / b, 0.0
    d = b * b - 4.0 * a * c
    if d < 0.0:
        return 0, 0.0, 0.0
    sq = np.sqrt(d)
    q = -0.5 * (b + sq) if b >= 0.0 else -0.5 * (b - sq)
    if q == 0.0:
        return 1, 0.0, 0.0
    return 2, q / a, c / q


@njit(cache=True)
def _circle_first(px, py, ch, sh, kappa, v, t_max, cx, cy, rho):
    """First time in [0, t_max] the arc from (px, py) crosses the circle (cx, cy, rho); inf.

    In the robot frame (q = circle center) the crossing condition
    |P(s) - q|^2 = rho^2 becomes (1 - kappa q_y + kappa^2 c / 4) sigma^2 - 2 q_x sigma + c = 0,
    c = |q|^2 - rho^2 (computed as (|q| - rho)(|q| + rho), accurate near contact).
    """
    dx = cx - px
    dy = cy - py
    qx = ch * dx + sh * dy
    qy = -sh * dx + ch * dy
    dist = np.sqrt(dx * dx + dy * dy)
    c = (dist - rho) * (dist + rho)
    a = 1.0 - kappa * qy + 0.25 * kappa * kappa * c
    n, r1, r2 = _quad_roots(a, -2.0 * qx, c)
    best = np.inf
    if n >= 1:
        t = _sigma_to_time(r1, kappa, v)
        if 0.0 <= t <= t_max:
            best = t
    if n == 2:
        t = _sigma_to_time(r2, kappa, v)
        if 0.0 <= t <= t_max and t < best:
            best = t
    return best


@njit(cache=True)
def _line_first(px, py, ch, sh, kappa, v, t_max, ax, ay, tx, ty, length, offset):
    """First time in [0, t_max] the arc crosses the line n.(p - A) = offset (n = (-ty, tx))
    at a point whose projection on the segment lies in [0, length]; inf if none.

    In the robot frame the line m.P = k becomes
    (m_y kappa / 2 - k kappa^2 / 4) sigma^2 + m_x sigma - k = 0.
    """
    nx = -ty
    ny = tx
    mx = ch * nx + sh * ny
    my = -sh * nx + ch * ny
    wx = px - ax
    wy = py - ay
    k = offset - (nx * wx + ny * wy)
    n, r1, r2 = _quad_roots(0.5 * my * kappa - 0.25 * k * kappa * kappa, mx, -k)
    best = np.inf
    u0 = tx * wx + ty * wy
    ux = ch * tx + sh * ty  # segment direction in the robot frame
    uy = -sh * tx + ch * ty
    for j in range(n):
        sig = r1 if j == 0 else r2
        t = _sigma_to_time(sig, kappa, v)
        if 0.0 <= t <= t_max and t < best:
            tau = 0.5 * kappa * sig
            den = 1.0 + tau * tau
            u = u0 + (sig * ux + tau * sig * uy) / den
            if 0.0 <= u <= length:
                best = t
    return best


@njit(cache=True)
def _segment_first(px, py, ch, sh, kappa, v, t_max, ax, ay, bx, by, rho):
    """First time the arc enters the capsule of radius rho around segment AB: its two end
    discs and the two long sides (the short ends lie inside the end discs)."""
    ex = bx - ax
    ey = by - ay
    length = np.sqrt(ex * ex + ey * ey)
    tx = ex / length
    ty = ey / length
    t = _circle_first(px, py, ch, sh, kappa, v, t_max, ax, ay, rho)
    t = min(t, _circle_first(px, py, ch, sh, kappa, v, t_max, bx, by, rho))
    t = min(t, _line_first(px, py, ch, sh, kappa, v, t_max, ax, ay, tx, ty, length, rho))
    t = min(t, _line_first(px, py, ch, sh, kappa, v, t_max, ax, ay, tx, ty, length, -rho))
    return t


@njit(cache=True)
def sweep(px, py, heading, v, w, t_max, radius, circles, segments):
    """(t_stop, hit): how long the disc may drive the arc (v, w) from (px, py, heading).

    ``hit`` is True when the disc would come within CONTACT_GAP_M of a wall before
    ``t_max``; then ``t_stop`` is when its gap to that wall first reaches 2 CONTACT_GAP_M
    (0 if it already is closer). Requires |w| t_max <= pi / 2 and a start gap of at
    least CONTACT_GAP_M (the kernels keep both invariants)."""
    travel = abs(v) * t_max
    if travel <= MIN_TRAVEL_M:
        return t_max, False
    ch = np.cos(heading)
    sh = np.sin(heading)
    kappa = w / v
    reach = travel + 2.0 * CONTACT_GAP_M
    best = np.inf
    kind = -1
    idx = -1
    for k in range(circles.shape[0]):
        cx = circles[k, 0]
        cy = circles[k, 1]
        rc = circles[k, 2]
        dist = np.sqrt((px - cx) * (px - cx) + (py - cy) * (py - cy))
        inside = dist < rc
        gap = (rc - dist if inside else dist - rc) - radius
        if gap > reach or gap <= 0.0:
            continue  # cannot get there within this arc (or already overlapping: invalid)
        # Contact level: CONTACT_GAP_M; only if rounding has left the robot at or inside that
        # level, half its gap, so the start is always strictly outside the level crossed.
        lvl = CONTACT_GAP_M if gap > CONTACT_GAP_M else 0.5 * gap
        rho = rc - radius - lvl if inside else rc + radius + lvl
        t = _circle_first(px, py, ch, sh, kappa, v, t_max, cx, cy, rho)
        if t < best:
            best = t
            kind = 0
            idx = k
    for k in range(segments.shape[0]):
        ax = segments[k, 0]
        ay = segments[k, 1]
        bx = segments[k, 2]
        by = segments[k, 3]
        gap = segment_distance(px, py, ax, ay, bx, by) - radius
        if gap > reach or gap <= 0.0:
            continue
        lvl = CONTACT_GAP_M if gap > CONTACT_GAP_M else 0.5 * gap
        t = _segment_first(px, py, ch, sh, kappa, v, t_max, ax, ay, bx, by, radius + lvl)
        if t < best:
            best = t
            kind = 1
            idx = k
    if not best <= t_max:
        return t_max, False
    # Where to stop: the first time the gap to the same wall reaches 2 CONTACT_GAP_M.
    t_stop = 0.0
    if kind == 0:
        cx = circles[idx, 0]
        cy = circles[idx, 1]
        rc = circles[idx, 2]
        dist = np.sqrt((px - cx) * (px - cx) + (py - cy) * (py - cy))
        inside = dist < rc
        gap = (rc - dist if inside else dist - rc) - radius
        if gap >= 2.0 * CONTACT_GAP_M:
            rho = rc - radius - 2.0 * CONTACT_GAP_M if inside else rc + radius + 2.0 * CONTACT_GAP_M
            t_stop = _circle_first(px, py, ch, sh, kappa, v, t_max, cx, cy, rho)
    else:
        ax = segments[idx, 0]
        ay = segments[idx, 1]
        bx = segments[idx, 2]
        by = segments[idx, 3]
        gap = segment_distance(px, py, ax, ay, bx, by) - radius
        if gap >= 2.0 * CONTACT_GAP_M:
            t_stop = _segment_first(px, py, ch, sh, kappa, v, t_max, ax, ay, bx, by,
                                    radius + 2.0 * CONTACT_GAP_M)
    if not t_stop <= best:  # a rounding miss (or inf): staying put is always safe
        t_stop = 0.0
    return t_stop, True


# -- sliding along a wall (the ``slide`` contact model) -----------------------------------
@njit(cache=True)
def _wall_normal(px, py, radius, circles, segments):
    """(nx, ny, concave, cx, cy, dist) of the wall nearest the disc at (px, py): the unit
    normal from the wall toward the robot's centre; concave is True for the inside of a
    circle, whose centre (cx, cy) is ``dist`` from the robot's (the robot then slides on
    the circle of that radius); False for a segment (its sides or end discs) or the outside
    of a circle, along which the robot slides on the tangent line."""
    best = np.inf
    nx = 1.0
    ny = 0.0
    concave = False
    ccx = 0.0
    ccy = 0.0
    cdist = 0.0
    for k in range(circles.shape[0]):
        cx = circles[k, 0]
        cy = circles[k, 1]
        rc = circles[k, 2]
        dx = px - cx
        dy = py - cy
        dist = np.sqrt(dx * dx + dy * dy)
        inside = dist < rc
        gap = (rc - dist if inside else dist - rc) - radius
        if gap < best and dist > 0.0:
            best = gap
            sgn = -1.0 if inside else 1.0
            nx = sgn * dx / dist
            ny = sgn * dy / dist
            concave = inside
            ccx = cx
            ccy = cy
            cdist = dist
    for k in range(segments.shape[0]):
        ax = segments[k, 0]
        ay = segments[k, 1]
        ex = segments[k, 2] - ax
        ey = segments[k, 3] - ay
        ee = ex * ex + ey * ey
        u = 0.0 if ee == 0.0 else min(max(((px - ax) * ex + (py - ay) * ey) / ee, 0.0), 1.0)
        dx = px - (ax + u * ex)
        dy = py - (ay + u * ey)
        dist = np.sqrt(dx * dx + dy * dy)
        if dist - radius < best and dist > 0.0:
            best = dist - radius
            nx = dx / dist
            ny = dy / dist
            concave = False
    return nx, ny, concave, ccx, ccy, cdist


@njit(cache=True)
def slide_along(px, py, ch, sh, vm, wm, t, radius, circles, segments, mu):
    """(x, y) after sliding for ``t`` s along the wall the disc at (px, py) touches.

    The commanded motion is the arc (vm, wm) from the heading (ch, sh) = (cos, sin); its
    chord d over t is split on the wall's normal n (toward the robot) and tangent:
    d_n = d.n, d_t = d.(-n_y, n_x). The wall blocks d_n; the robot moves |d_t| along the
    wall in the direction of d_t, unless Coulomb friction binds: |d_t| <= mu max(-d_n, 0)
    (a push into the wall of force F cos(phi) holds a tangential push F sin(phi) while
    tan(phi) <= mu; the force cancels). On a straight wall the path is the line parallel
    to it, inside a ring the concentric circle (length capped at an eighth of a turn),
    elsewhere the tangent line; each is swept against every wall (:func:`sweep`), so the
    slide stops at a corner and never crosses a wall.
    """
    if t <= 0.0:
        return px, py
    ddx, ddy, _c, _s = arc_step(vm, wm, t, ch, sh)
    nx, ny, concave, cx, cy, dist = _wall_normal(px, py, radius, circles, segments)
    dn = ddx * nx + ddy * ny
    tx = -ny
    ty = nx
    st = ddx * tx + ddy * ty
    if abs(st) <= mu * max(-dn, 0.0) or abs(st) <= MIN_TRAVEL_M:
        return px, py  # friction holds it (or nothing to slide)
    length = abs(st)
    ux = tx if st > 0.0 else -tx
    uy = ty if st > 0.0 else -ty
    ws = 0.0
    if concave:
        length = min(length, _QUARTER_PI * dist)
        # turn toward the centre: counter-clockwise when it lies left of the direction u
        left = -uy * (cx - px) + ux * (cy - py)
        ws = 1.0 / dist if left > 0.0 else -1.0 / dist
    vs = length / t
    ws *= vs
    t_go, hit = sweep(px, py, np.arctan2(uy, ux), vs, ws, t, radius, circles, segments)
    if hit and t_go <= 0.0:
        return px, py
    dx, dy, _c, _s = arc_step(vs, ws, t_go, ux, uy)
    return px + dx, py + dy


# -- driving under limits ----------------------------------------------------------------
@njit(cache=True, inline="always")
def _ramp_step(rate, tol):
    """Longest sub-step whose arc error rate * h^3 / 12 stays within ``tol`` metres."""
    if rate <= 0.0:
        return np.inf
    return np.cbrt(12.0 * tol / rate)


@njit(cache=True, inline="always")
def _toward(v0, target, accel, h):
    """Velocity after ``h`` seconds ramping from v0 toward target at ``accel`` (inf: jump)."""
    if accel == np.inf:
        return target
    step = accel * h
    if abs(target - v0) <= step:
        return target
    return v0 + step if target > v0 else v0 - step


@njit(cache=True)
def drive(x, y, th, ch, sh, v, w, v_cmd, w_cmd, duration, vmax, wmax, av, aw, radius, circles, segments,
          gap_lb, ramp_tol, slide_mu):
    """Drive one robot for ``duration`` s toward the command (v_cmd, w_cmd).

    Scalars in and out: pose (x, y, th) with (ch, sh) = (cos th, sin th), carried by exact
    rotations so no libm call is needed per piece (callers keep the pair with the heading);
    body velocity (v, w); limits |v| <= vmax, |w| <= wmax, accelerations av, aw (inf:
    instant) and the disc radius. ``gap_lb`` is a lower bound on the current gap to the
    walls (inf without walls): while the path is shorter than it no contact test is
    needed. ``ramp_tol``: position error allowed per ramp sub-step (RAMP_TOLERANCE_M).
    ``slide_mu``: the contact model: negative for ``stop``, else ``slide`` with this wall
    friction (:func:`slide_along`).

    Under ``stop``, once a wall stops the robot it stays stopped (v = 0) for the rest of
    this call; under ``slide`` the rest of each piece that meets a wall slides along it and
    v keeps following the command (the wheels' speed). The heading keeps following omega
    in both. Returns (x, y, th, ch, sh, v, w, contact, gap_lb); th is not wrapped.
    """
    vc = min(max(v_cmd, -vmax), vmax)
    wc = min(max(w_cmd, -wmax), wmax)
    h_both, h_turn, h_line = _ramp_steps(v, w, vc, wc, av, aw)
    # (contact: a bool, not the literal False, or _drive_rest would compile once per literal)
    return _drive_rest(x, y, th, ch, sh, v, w, vc, wc, duration, np.bool_(False), h_both, h_turn, h_line, av, aw,
                       radius, circles, segments, gap_lb, ramp_tol, slide_mu)


@njit(cache=True, inline="always")
def _ramp_steps(v, w, vc, wc, av, aw):
    """(h_both, h_turn, h_line) of a drive from (v, w) toward (vc, wc): the sub-step
    lengths for the three ramp kinds, from |v| <= v_bound, |omega| <= w_bound (ramps are
    monotonic) at the call's start, each as -rate until :func:`_sub_step` first needs it
    (then ``_ramp_step(rate, tol)``: a cube root, the same number as if taken here; most
    calls need one kind or none, and the three cube roots were ~10% of act), inf where
    the rate is 0 or the call starts at its command (it cannot ramp then: a contact sets v
    to its new target, 0)."""
    if v == vc and w == wc:
        return np.inf, np.inf, np.inf
    v_bound = max(abs(v), abs(vc))
    w_bound = max(abs(w), abs(wc))
    return _pending(v_bound * aw + w_bound * av), _pending(v_bound * aw), _pending(w_bound * av)


@njit(cache=True, inline="always")
def _pending(rate):
    """A ramp step not taken yet: -rate (inf for a rate <= 0, as _ramp_step gives)."""
    return np.inf if rate <= 0.0 else -rate


@njit(cache=True, inline="always")
def _sub_step(v, w, vc, wc, av, aw, t_left, h_both, h_turn, h_line, ramp_tol):
    """The next sub-step of a drive: (h, v, w, v1, w1, vm, wm, h_both, h_turn, h_line):
    its length, the velocity at its start (set to the command where that is reached), at
    its end, the mean it is driven at, and the ramp steps (:func:`_ramp_steps`; the one
    used here taken now if still pending). The same numbers for the body and for the
    odometry while they share their velocity and command (:func:`drive_pair`)."""
    h = t_left
    if v == vc and w == wc:
        v1 = v  # the common case: at the command, one exact arc
        w1 = w
    else:
        tv = abs(vc - v) / av
        tw = abs(wc - w) / aw
        if tv == 0.0:
            v = vc  # reached, or an instant change (infinite acceleration)
        if tw == 0.0:
            w = wc
        # Sub-step error of a mean-velocity arc: (|v| alpha + a |omega|) h^3 / 12; pure
        # rotation and straight ramps are exact in one piece (their h_* are inf).
        if tv > 0.0 and tw > 0.0:
            if h_both < 0.0:
                h_both = _ramp_step(-h_both, ramp_tol)
            h = min(h, tv, tw, h_both)
        elif tw > 0.0:
            if h_turn < 0.0:
                h_turn = _ramp_step(-h_turn, ramp_tol)
            h = min(h, tw, h_turn)
        elif tv > 0.0:
            if h_line < 0.0:
                h_line = _ramp_step(-h_line, ramp_tol)
            h = min(h, tv, h_line)
        v1 = _toward(v, vc, av, h)
        w1 = _toward(w, wc, aw, h)
    vm = 0.5 * (v + v1)
    wm = 0.5 * (w + w1)
    if vm != 0.0 and abs(wm) * h > _HALF_PI:
        # keep each swept arc under a quarter turn (the contact parametrisation's range)
        h = _HALF_PI / abs(wm)
        v1 = _toward(v, vc, av, h)
        w1 = _toward(w, wc, aw, h)
        vm = 0.5 * (v + v1)
        wm = 0.5 * (w + w1)
    return h, v, w, v1, w1, vm, wm, h_both, h_turn, h_line


@njit(cache=True, inline="always")
def _walled_step(x, y, th, ch, sh, vm, wm, h, dx, dy, radius, circles, segments, gap_lb, slide_mu):
    """The body's translation over one sub-step (the arc (dx, dy) at (vm, wm) for h s)
    against the walls: (x, y, hit, gap_lb). No contact test while the path is shorter than
    the gap's lower bound; on a hit, ``stop`` moves to the stop point and ``slide`` slides
    the rest of the sub-step along the wall."""
    hit = False
    travel = abs(vm) * h
    if travel > MIN_TRAVEL_M:
        if travel + 2.0 * CONTACT_GAP_M < gap_lb:
            x += dx
            y += dy
            gap_lb -= travel
        else:
            t_stop, hit = sweep(x, y, th, vm, wm, h, radius, circles, segments)
            if hit:
                if slide_mu < 0.0:
                    if t_stop > 0.0:
                        dx1, dy1, _c, _s = arc_step(vm, wm, t_stop, ch, sh)
                        x += dx1
                        y += dy1
                else:
                    dx1, dy1, cc, sc = arc_step(vm, wm, t_stop, ch, sh)
                    x, y = slide_along(x + dx1, y + dy1, cc, sc, vm, wm, h - t_stop, radius, circles, segments,
                                       slide_mu)
            else:
                x += dx
                y += dy
            gap_lb = distance_to_walls(x, y, circles, segments) - radius
    return x, y, hit, gap_lb


@njit(cache=True)
def _drive_rest(x, y, th, ch, sh, v, w, vc, wc, t_left, contact, h_both, h_turn, h_line, av, aw, radius, circles,
                segments, gap_lb, ramp_tol, slide_mu):
    """The rest (t_left s) of a drive toward the clipped command (vc, wc), from a state
    where ``contact`` says whether a wall has stopped the robot in this call already (see
    :func:`drive`; h_*: :func:`_ramp_steps` of the call's start). An arena without walls
    (empty circles and segments, gap_lb = inf) is the wheel odometry's drive."""
    while t_left > 0.0:
        if contact and slide_mu < 0.0:
            vc = 0.0  # stopped by a wall: only turning until the end of the step
        h, v, w, v1, w1, vm, wm, h_both, h_turn, h_line = _sub_step(v, w, vc, wc, av, aw, t_left, h_both, h_turn,
                                                                    h_line, ramp_tol)
        dx, dy, ch1, sh1 = arc_step(vm, wm, h, ch, sh)
        x, y, hit, gap_lb = _walled_step(x, y, th, ch, sh, vm, wm, h, dx, dy, radius, circles, segments, gap_lb,
                                         slide_mu)
        if hit:
            contact = True
            if slide_mu < 0.0:
                v1 = 0.0
        th += wm * h
        ch = ch1
        sh = sh1
        v = v1
        w = w1
        t_left -= h
    return x, y, th, ch, sh, v, w, contact, gap_lb


@njit(cache=True)
def drive_pair(x, y, th, ch, sh, v, w, xo, yo, tho, cho, sho, v_cmd, w_cmd, duration, vmax, wmax, av, aw, radius,
               circles, segments, gap_lb, ramp_tol, slide_mu):
    """The body's :func:`drive` and the wheel odometry's (the same drive without walls,
    from the odometry's pose (xo, yo, tho) with (cho, sho) its cos and sin) in one, for
    an odometry whose velocity is the body's (v, w): until a wall first meets the body,
    both take the same sub-steps at the same velocities (the schedule depends only on the
    velocity, the command and the time left), so each sub-step's ramp and half-turn are
    computed once and only the two headings' rotations differ; after a contact each goes
    on alone. Bit for bit the two separate drives (the same operations on the same
    values), for about the cost of one. Returns the body's (x, y, th, ch, sh, v, w,
    contact, gap_lb) and the odometry's (xo, yo, tho, cho, sho, v, w)."""
    vc = min(max(v_cmd, -vmax), vmax)
    wc = min(max(w_cmd, -wmax), wmax)
    h_both, h_turn, h_line = _ramp_steps(v, w, vc, wc, av, aw)
    t_left = duration
    contact = False
    while t_left > 0.0:
        h, v, w, v1, w1, vm, wm, h_both, h_turn, h_line = _sub_step(v, w, vc, wc, av, aw, t_left, h_both, h_turn,
                                                                    h_line, ramp_tol)
        dx, dy, ch1, sh1 = arc_step(vm, wm, h, ch, sh)
        dxo, dyo, cho1, sho1 = arc_step(vm, wm, h, cho, sho)
        if abs(vm) * h > MIN_TRAVEL_M:
            xo += dxo
            yo += dyo
        x, y, contact, gap_lb = _walled_step(x, y, th, ch, sh, vm, wm, h, dx, dy, radius, circles, segments,
                                             gap_lb, slide_mu)
        th += wm * h
        ch = ch1
        sh = sh1
        tho += wm * h
        cho = cho1
        sho = sho1
        t_left -= h
        w = w1
        if contact:
            # the wall parts them: each drives the rest of the call on its own
            vo = v1
            if slide_mu < 0.0:
                v1 = 0.0
            x, y, th, ch, sh, v, w, contact, gap_lb = _drive_rest(
                x, y, th, ch, sh, v1, w1, vc, wc, t_left, contact, h_both, h_turn, h_line, av, aw, radius, circles,
                segments, gap_lb, ramp_tol, slide_mu)
            xo, yo, tho, cho, sho, vo, wo, _c, _g = _drive_rest(
                xo, yo, tho, cho, sho, vo, w1, vc, wc, t_left, not contact, h_both, h_turn, h_line, av, aw, radius,
                circles[:0], segments[:0], np.inf, ramp_tol, slide_mu)
            return x, y, th, ch, sh, v, w, True, gap_lb, xo, yo, tho, cho, sho, vo, wo
        v = v1
    return x, y, th, ch, sh, v, w, False, gap_lb, xo, yo, tho, cho, sho, v, w


@njit(cache=True)
def drive_shadow(x, y, th, ch, sh, v, w, xo, yo, v_cmd, w_cmd, duration, vmax, wmax, av, aw, radius, circles,
                 segments, gap_lb, ramp_tol, slide_mu):
    """:func:`drive_pair` for an odometry whose heading is the body's as well as its
    velocity (its heading th, cos ch and sin sh the same values: so it is until a wall first
    stops the robot, ~20% of the robots after 600 s of the paper's set-up): then each
    sub-step's arc is the same for both too (the same operations on the same values), so it
    is taken once and the odometry's position (xo, yo) moves by the body's increments; after
    a contact each goes on alone as in drive_pair. Bit for bit drive_pair with
    (tho, cho, sho) = (th, ch, sh), for one arc per sub-step instead of two. Returns what
    drive_pair returns."""
    vc = min(max(v_cmd, -vmax), vmax)
    wc = min(max(w_cmd, -wmax), wmax)
    h_both, h_turn, h_line = _ramp_steps(v, w, vc, wc, av, aw)
    t_left = duration
    contact = False
    while t_left > 0.0:
        h, v, w, v1, w1, vm, wm, h_both, h_turn, h_line = _sub_step(v, w, vc, wc, av, aw, t_left, h_both, h_turn,
                                                                    h_line, ramp_tol)
        dx, dy, ch1, sh1 = arc_step(vm, wm, h, ch, sh)
        if abs(vm) * h > MIN_TRAVEL_M:
            xo += dx
            yo += dy
        x, y, contact, gap_lb = _walled_step(x, y, th, ch, sh, vm, wm, h, dx, dy, radius, circles, segments,
                                             gap_lb, slide_mu)
        th += wm * h
        ch = ch1
        sh = sh1
        t_left -= h
        w = w1
        if contact:
            # the wall parts them: each drives the rest of the call on its own
            vo = v1
            if slide_mu < 0.0:
                v1 = 0.0
            tho = th
            cho = ch
            sho = sh
            x, y, th, ch, sh, v, w, contact, gap_lb = _drive_rest(
                x, y, th, ch, sh, v1, w1, vc, wc, t_left, contact, h_both, h_turn, h_line, av, aw, radius, circles,
                segments, gap_lb, ramp_tol, slide_mu)
            xo, yo, tho, cho, sho, vo, wo, _c, _g = _drive_rest(
                xo, yo, tho, cho, sho, vo, w1, vc, wc, t_left, not contact, h_both, h_turn, h_line, av, aw, radius,
                circles[:0], segments[:0], np.inf, ramp_tol, slide_mu)
            return x, y, th, ch, sh, v, w, True, gap_lb, xo, yo, tho, cho, sho, vo, wo
        v = v1
    return x, y, th, ch, sh, v, w, False, gap_lb, xo, yo, th, ch, sh, v, w


@njit(cache=True, inline="always")
def same_float(a, b):
    """a and b the same float64 value, signed zeros told apart (a == b alone takes -0.0 for
    0.0; the kernels' results would then differ in a zero's sign)."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@njit(cache=True, inline="always")
def wrap_angle(a):
    """a wrapped into [-pi, pi)."""
    if -np.pi <= a < np.pi:
        return a
    return (a + np.pi) % _TWO_PI - np.pi


@njit(cache=True, inline="always")
def store_pose(i, x, y, th, ch, sh, v, w, x_out, y_out, heading_out, cos_out, sin_out, v_out, w_out):
    """Robot i's driven pose and velocity into the (n,) state arrays: the heading wrapped
    into [-pi, pi) and the carried (cos, sin) pair renormalised (rotations keep its norm to
    ~1 ulp each; dividing once per period keeps it from drifting). The body's pose and the
    wheel odometry's, in both physics, are stored the same way."""
    norm = np.sqrt(ch * ch + sh * sh)
    x_out[i] = x
    y_out[i] = y
    heading_out[i] = wrap_angle(th)
    cos_out[i] = ch / norm
    sin_out[i] = sh / norm
    v_out[i] = v
    w_out[i] = w


@njit(cache=True)
def _drive_batch(x, y, heading, v, w, v_cmd, w_cmd, dt, limits, circles, segments, contact, ramp_tol, slide_mu):
    for i in range(x.shape[0]):
        gap = distance_to_walls(x[i], y[i], circles, segments) - limits[4]
        th = heading[i]
        xi, yi, th, _c, _s, vi, wi, hit, gap = drive(x[i], y[i], th, np.cos(th), np.sin(th), v[i], w[i],
                                                     v_cmd[i], w_cmd[i], dt, limits[0], limits[1], limits[2],
                                                     limits[3], limits[4], circles, segments, gap, ramp_tol,
                                                     slide_mu)
        x[i] = xi
        y[i] = yi
        heading[i] = wrap_angle(th)
        v[i] = vi
        w[i] = wi
        contact[i] = hit


def integrate(
    robot: RobotProfile,
    x_m,
    y_m,
    heading_rad,
    v_mps,
    omega_radps,
    v_cmd_mps,
    omega_cmd_radps,
    dt_s: float,
    arena: Arena | None = None,
    ramp_tolerance_m: float = RAMP_TOLERANCE_M,
    contact: str = "stop",
    wall_friction: float = WALL_FRICTION,
):
    """Drive a batch for ``dt_s`` toward a command under the robot's limits and walls.

    Args: (n,) arrays (scalars broadcast): pose, current body velocity, command.
    ``arena=None``: no walls. ``ramp_tolerance_m``: position error allowed per sub-step of
    a velocity ramp (see the module docstring). ``contact``: ``stop`` or ``slide`` (with
    ``wall_friction``), see :data:`CONTACTS`.
    Returns new arrays (x_m, y_m, heading_rad in [-pi, pi), v_mps, omega_radps, contact bool).
    The inputs are not modified.
    """
    arrays = [np.array(a, np.float64, ndmin=1) for a in
              (x_m, y_m, heading_rad, v_mps, omega_radps, v_cmd_mps, omega_cmd_radps)]
    x, y, h, v, w, vc, wc = (np.ascontiguousarray(a) for a in np.broadcast_arrays(*arrays))
    dt = _check_dt(dt_s)
    arena = arena if arena is not None else Arena()
    if arena.n_primitives:
        arena.check_placement(x, y, robot.radius_m, MIN_PLACEMENT_GAP_M)
    slide_mu = slide_friction(contact, wall_friction)
    hit = np.zeros(x.shape[0], np.bool_)
    _drive_batch(x, y, h, v, w, vc, wc, dt, limits_array(robot), arena.circles, arena.segments, hit,
                 check_ramp_tolerance(ramp_tolerance_m), slide_mu)
    return x, y, h, v, w, hit


def slide_friction(contact, wall_friction=WALL_FRICTION) -> float:
    """The kernels' ``slide_mu`` for a contact model: -1 for ``stop``, the wall friction
    (>= 0) for ``slide``; ConfigError naming the bad value."""
    if contact not in CONTACTS:
        raise ConfigError(f"contact must be one of {', '.join(CONTACTS)}, got {contact!r}")
    if contact == "stop":
        return -1.0
    try:
        mu = float(wall_friction)
    except (TypeError, ValueError):
        raise ConfigError(f"wall_friction must be a number, got {wall_friction!r}") from None
    if not (mu >= 0.0 and math.isfinite(mu)):
        raise ConfigError(f"wall_friction must be >= 0 and finite, got {wall_friction!r}")
    return mu


def check_ramp_tolerance(tol) -> float:
    """``tol`` as a positive float (metres), or ConfigError."""
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise ConfigError(f"ramp_tolerance_m must be a distance in metres, got {tol!r}") from None
    if not (t > 0 and math.isfinite(t)):
        raise ConfigError(f"ramp_tolerance_m must be > 0 and finite, got {tol!r}")
    return t


def _check_dt(dt_s) -> float:
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        raise ConfigError(f"dt_s must be a number of seconds, got {dt_s!r}") from None
    if not (dt >= 0.0 and math.isfinite(dt)):
        raise ConfigError(f"dt_s must be finite and >= 0, got {dt_s!r}")
    return dt


__all__ = [
    "CONTACTS",
    "CONTACT_GAP_M",
    "WALL_FRICTION",
    "MIN_PLACEMENT_GAP_M",
    "RAMP_TOLERANCE_M",
    "arc_displacement",
    "arc_step",
    "drive",
    "drive_pair",
    "drive_shadow",
    "integrate",
    "limits_array",
    "same_float",
    "slide_along",
    "slide_friction",
    "sweep",
    "unicycle_step",
    "unowned",
    "wrap_angle",
]
