"""Kinematics: closed-form arcs, acceleration ramps, exact wall contact, containment."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from worminator.body import (
    CONTACT_GAP_M,
    Arena,
    Box,
    Circle,
    Segment,
    integrate,
    load_arena,
    load_robot,
    unicycle_step,
)
from worminator.body.kinematics import RAMP_TOLERANCE_M
from worminator.errors import ConfigError

BURGER = load_robot("turtlebot3_burger")
#: the Burger without acceleration limits: commands take effect at once
INSTANT = dataclasses.replace(BURGER, max_linear_accel_mps2=math.inf, max_angular_accel_radps2=math.inf)
angles = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), th=angles, v=st.floats(-1, 1),
       w=st.floats(-5, 5).filter(lambda w: abs(w) > 1e-3), dt=st.floats(0, 3))
def test_constant_velocity_is_the_closed_form_arc(x, y, th, v, w, dt):
    x1, y1, h1 = unicycle_step(x, y, th, v, w, dt)
    r = v / w
    assert x1[0] == pytest.approx(x + r * (math.sin(th + w * dt) - math.sin(th)), abs=1e-9)
    assert y1[0] == pytest.approx(y - r * (math.cos(th + w * dt) - math.cos(th)), abs=1e-9)
    assert h1[0] == pytest.approx(th + w * dt, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), th=angles, v=st.floats(-1, 1), dt=st.floats(0, 10))
def test_zero_turn_rate_is_a_straight_line(x, y, th, v, dt):
    x1, y1, h1 = unicycle_step(x, y, th, v, 0.0, dt)
    assert x1[0] == pytest.approx(x + v * dt * math.cos(th), abs=1e-12)
    assert y1[0] == pytest.approx(y + v * dt * math.sin(th), abs=1e-12)
    assert h1[0] == th
    # a vanishing turn rate converges to the line (no 0/0 in the sinc form)
    x2, y2, _ = unicycle_step(x, y, th, v, 1e-13, dt)
    assert x2[0] == pytest.approx(x1[0], abs=1e-11) and y2[0] == pytest.approx(y1[0], abs=1e-11)


@settings(max_examples=100, deadline=None)
@given(th=angles, v=st.floats(-1, 1), w=st.floats(-5, 5), dt=st.floats(0, 2))
def test_two_half_steps_equal_one_step(th, v, w, dt):
    a = unicycle_step(0.3, -0.2, th, v, w, dt)
    h = unicycle_step(0.3, -0.2, th, v, w, dt / 2)
    b = unicycle_step(*h, v, w, dt / 2)
    for p, q in zip(a, b, strict=True):
        assert p[0] == pytest.approx(q[0], abs=1e-12)


def test_full_circle_returns_home_and_batches():
    w = np.array([1.0, -1.0, 2.0, -3.0])  # one, one, two and three full turns
    x, y, h = unicycle_step(np.zeros(4), np.zeros(4), np.zeros(4), 0.2, w, 2 * np.pi)
    np.testing.assert_allclose(x, 0, atol=1e-12)
    np.testing.assert_allclose(y, 0, atol=1e-12)


def test_integrate_without_limits_or_walls_is_the_arc():
    x, y, h, v, w, c = integrate(INSTANT, 1.0, 2.0, 0.4, 0.0, 0.0, 0.2, 1.5, 0.7)
    ex, ey, eh = unicycle_step(1.0, 2.0, 0.4, 0.2, 1.5, 0.7)
    assert x[0] == pytest.approx(ex[0], abs=1e-14) and y[0] == pytest.approx(ey[0], abs=1e-14)
    assert h[0] == pytest.approx(eh[0], abs=1e-14)
    assert (v[0], w[0], bool(c[0])) == (0.2, 1.5, False)


def test_commands_are_clipped_to_the_profile():
    _, _, _, v, w, _ = integrate(INSTANT, 0, 0, 0, 0, 0, [5.0, -5.0], [-50.0, 50.0], 0.1)
    np.testing.assert_array_equal(v, [0.22, -0.22])
    np.testing.assert_array_equal(w, [-2.84, 2.84])


@pytest.mark.parametrize("t", [0.03, 0.088, 0.2, 1.0])
def test_straight_acceleration_ramp_is_exact(t):
    """From rest at a = 2.5 m/s^2 toward 0.22 m/s: x = a t^2 / 2 until v = vmax at
    t1 = vmax / a, then x = vmax t - vmax^2 / (2 a)."""
    a, vmax = BURGER.max_linear_accel_mps2, BURGER.max_linear_mps
    x, y, h, v, w, _ = integrate(BURGER, 0, 0, 0, 0, 0, 1.0, 0.0, t)
    t1 = vmax / a
    ex = a * t * t / 2 if t <= t1 else vmax * t - vmax * vmax / (2 * a)
    assert x[0] == pytest.approx(ex, abs=1e-14)
    assert v[0] == pytest.approx(min(a * t, vmax), abs=1e-15)
    assert y[0] == 0 and h[0] == 0


def test_deceleration_and_reversal():
    a = BURGER.max_linear_accel_mps2
    # from 0.2 m/s toward -0.2: v(t) = 0.2 - a t until -0.2 at t0 = 0.4 / a, exact
    t0 = 0.4 / a
    for t in (0.1, 0.3):
        x, _, _, v, _, _ = integrate(BURGER, 0, 0, 0, 0.2, 0, -0.2, 0, t)
        tr = min(t, t0)
        ex = 0.2 * tr - a * tr * tr / 2 - 0.2 * (t - tr)
        assert x[0] == pytest.approx(ex, abs=1e-14)
        assert v[0] == pytest.approx(max(0.2 - a * t, -0.2), abs=1e-15)


def test_rotation_ramp_in_place_is_exact():
    al = BURGER.max_angular_accel_radps2
    for t in (0.1, 0.5, 2.0):
        x, y, h, v, w, _ = integrate(BURGER, 1.0, 1.0, 0.0, 0, 0, 0, 10.0, t)
        t1 = BURGER.max_angular_radps / al
        eh = al * t * t / 2 if t <= t1 else BURGER.max_angular_radps * t - BURGER.max_angular_radps ** 2 / (2 * al)
        eh = (eh + math.pi) % (2 * math.pi) - math.pi
        assert h[0] == pytest.approx(eh, abs=1e-12)
        assert (x[0], y[0]) == (1.0, 1.0)  # turning in place never moves the center


@pytest.mark.parametrize("robot", ["turtlebot3_burger", "kobuki"])
@pytest.mark.parametrize("start, cmd", [((0.0, 0.0), (0.2, 2.0)), ((0.15, -1.0), (-0.1, 1.5)), ((0.1, 2.5), (0.2, -2.0))])
def test_combined_ramps_match_the_true_path(robot, start, cmd):
    """Both velocities ramping: compare with the integral of v(t) (cos, sin) theta(t) for the
    exact linear ramps. Heading is exact; the position error stays within the documented
    tolerance per sub-step."""
    prof = load_robot(robot)
    v0, w0 = start
    vc, wc = cmd
    vc = min(max(vc, -prof.max_linear_mps), prof.max_linear_mps)
    wc = min(max(wc, -prof.max_angular_radps), prof.max_angular_radps)
    T = 1.0

    def ramp(x0, target, acc, t):
        d = target - x0
        t1 = abs(d) / acc
        return x0 + math.copysign(acc * t, d) if t < t1 else target

    def theta(t):
        al = prof.max_angular_accel_radps2
        d = wc - w0
        t1 = abs(d) / al
        s = math.copysign(al, d)
        if t < t1:
            return w0 * t + s * t * t / 2
        return w0 * t1 + s * t1 * t1 / 2 + wc * (t - t1)

    def vel(t):
        return ramp(v0, vc, prof.max_linear_accel_mps2, t)

    ex = quad(lambda t: vel(t) * math.cos(theta(t)), 0, T, epsabs=1e-13, limit=200)[0]
    ey = quad(lambda t: vel(t) * math.sin(theta(t)), 0, T, epsabs=1e-13, limit=200)[0]
    x, y, h, v, w, _ = integrate(prof, 0, 0, 0, v0, w0, vc, wc, T)
    eh = (theta(T) + math.pi) % (2 * math.pi) - math.pi
    assert h[0] == pytest.approx(eh, abs=1e-12)
    # at most T / h_min sub-steps, each within RAMP_TOLERANCE_M; observed far below
    assert math.hypot(x[0] - ex, y[0] - ey) < 100 * RAMP_TOLERANCE_M
    assert v[0] == pytest.approx(ramp(v0, vc, prof.max_linear_accel_mps2, T))
    assert w[0] == pytest.approx(ramp(w0, wc, prof.max_angular_accel_radps2, T))


# -- contact ------------------------------------------------------------------------------
def assert_touching(gap):
    """A robot stopped by a wall ends 1..2 nm from it: touching, never overlapping."""
    assert CONTACT_GAP_M - 1e-14 <= gap <= 2.0 * CONTACT_GAP_M + 1e-14, gap


@settings(max_examples=100, deadline=None)
@given(th=angles, r0=st.floats(0, 5), phi=angles)
def test_driving_at_the_ring_stops_touching_it(th, r0, phi):
    arena = Arena.paper()
    x0, y0 = r0 * math.cos(phi), r0 * math.sin(phi)
    x, y, h, v, w, c = integrate(INSTANT, x0, y0, th, 0, 0, 0.22, 0, 200.0, arena)
    gap = arena.clearance(x, y, INSTANT.radius_m)[0]
    assert_touching(gap)
    assert bool(c[0]) and v[0] == 0.0
    # it stopped on its straight line, where the closed-form ray says the wall is
    travel = math.hypot(x[0] - x0, y[0] - y0)
    ray = arena.cast_rays([x0], [y0], [[th]])[0, 0]
    hit_dist = None  # the disc touches before its center reaches the wall
    dx, dy = math.cos(th), math.sin(th)
    pd = x0 * dx + y0 * dy
    hit_dist = -pd + math.sqrt(pd * pd - (x0 * x0 + y0 * y0) + (9.5 - INSTANT.radius_m) ** 2)
    assert travel == pytest.approx(hit_dist, abs=3e-9)
    assert travel < ray


def test_box_wall_end_cap_and_disc_obstacle():
    r = INSTANT.radius_m
    # a box wall 1 m ahead: the center stops at 1 - r
    box = Arena((Box((0.0, 0.0), (2.0, 6.0)),))
    x, *_ = integrate(INSTANT, 0, 0, 0, 0, 0, 0.2, 0, 50.0, box)
    assert 1.0 - r - x[0] == pytest.approx(1.5e-9, abs=0.6e-9)
    # a segment's end point straight ahead: the disc's front touches the end point
    seg = Arena((Segment((1.0, 0.0), (3.0, 0.0)),))
    x, y, *_ = integrate(INSTANT, 0, 0, 0, 0, 0, 0.2, 0, 50.0, seg)
    assert_touching(seg.clearance(x, y, r)[0])
    assert x[0] == pytest.approx(1.0 - r, abs=3e-9) and y[0] == 0
    # a disc obstacle: stop at distance R + r from its center
    disc = Arena((Circle((2.0, 0.0), 0.5),))
    x, y, *_ = integrate(INSTANT, 0, 0, 0, 0, 0, -0.2, 0, 1.0, disc)  # backing away: free
    assert x[0] == pytest.approx(-0.2)
    x, y, *_ = integrate(INSTANT, 0, 0, 0, 0, 0, 0.2, 0, 50.0, disc)
    assert 2.0 - x[0] - 0.5 - r == pytest.approx(1.5e-9, abs=0.6e-9)


def test_no_tunnelling_through_a_thin_wall_in_one_long_step():
    wall = Arena((Segment((1.0, -5.0), (1.0, 5.0)),))
    fast = dataclasses.replace(INSTANT, max_linear_mps=100.0)
    x, y, h, v, w, c = integrate(fast, 0, 0, 0, 0, 0, 100.0, 0, 10.0, wall)  # would travel 1 km
    assert bool(c[0])
    assert_touching(wall.clearance(x, y, fast.radius_m)[0])


def test_after_contact_it_can_turn_and_back_away():
    arena = Arena.paper()
    x, y, h, v, w, c = integrate(INSTANT, 0, 0, 0, 0, 0, 0.2, 0, 100.0, arena)
    # pushing on: stays put (heading may still turn in place against the wall)
    x2, y2, h2, _, _, c2 = integrate(INSTANT, x, y, h, v, w, 0.2, 1.0, 0.5, arena)
    assert bool(c2[0]) and x2[0] == x[0] and y2[0] == y[0] and h2[0] == pytest.approx(0.5)
    # backing away: free
    x3, *_ = integrate(INSTANT, x, y, h, v, w, -0.2, 0.0, 1.0, arena)
    assert x3[0] == pytest.approx(x[0] - 0.2, abs=1e-12)
    # driving tangentially along a straight wall it touches is free (the gap stays 1-2 nm)
    box = Arena((Box((0.0, 0.0), (2.0, 20.0)),))
    xb, yb, hb, vb, wb, _ = integrate(INSTANT, 0, 0, 0, 0, 0, 0.2, 0, 20.0, box)
    xs, ys, _, _, _, cs = integrate(INSTANT, xb, yb, math.pi / 2, 0, 0, 0.2, 0, 5.0, box)
    assert not cs[0] and ys[0] == pytest.approx(1.0) and xs[0] == pytest.approx(xb[0], abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), robot=st.sampled_from(["turtlebot3_burger", "turtlebot3_waffle", "kobuki", "gopigo3"]),
       dt=st.sampled_from([0.05, 0.2, 1.0]))
def test_random_driving_never_enters_a_wall(seed, robot, dt):
    """Long random runs (arcs, ramps, reversals) among every shape type: the disc never
    overlaps a wall, so it never leaves the ring or enters an obstacle."""
    arena = load_arena("obstacles")
    prof = load_robot(robot)
    rng = np.random.default_rng(seed)
    n = 64
    x = rng.uniform(-8, 8, n)
    y = rng.uniform(-8, 8, n)
    ok = arena.clearance(x, y, prof.radius_m) > 0.01
    ok &= np.hypot(x, y) < 9.0
    x, y = x[ok], y[ok]
    h = rng.uniform(-np.pi, np.pi, x.size)
    v = np.zeros(x.size)
    w = np.zeros(x.size)
    inside_disc = np.hypot(x - 3.0, y) < 0.5
    touched = 0
    hold = max(1, int(round(3.0 / dt)))  # keep each random command for ~3 s: long arcs reach walls
    for k in range(int(90 / dt)):
        if k % hold == 0:
            vc = rng.uniform(-1.2, 1.2, x.size) * prof.max_linear_mps
            wc = rng.uniform(-0.3, 0.3, x.size) * prof.max_angular_radps
        x, y, h, v, w, c = integrate(prof, x, y, h, v, w, vc, wc, dt, arena)
        gap = arena.clearance(x, y, prof.radius_m)
        assert gap.min() >= CONTACT_GAP_M - 1e-14, gap.min()  # never closer than 1 nm
        assert (np.hypot(x, y) < 9.5 - prof.radius_m).all()
        assert (np.abs(h) <= math.pi).all()
        touched += int(c.sum())
    np.testing.assert_array_equal(np.hypot(x - 3.0, y) < 0.5, inside_disc)  # nobody crossed in or out
    assert touched > 0  # the runs did push against walls


def test_bad_input():
    with pytest.raises(ConfigError, match="dt_s"):
        integrate(BURGER, 0, 0, 0, 0, 0, 0, 0, -0.1)
    with pytest.raises(ConfigError, match="dt_s"):
        unicycle_step(0, 0, 0, 0, 0, float("nan"))
    with pytest.raises(ConfigError, match="robot 0"):
        integrate(BURGER, 9.45, 0, 0, 0, 0, 0, 0, 0.1, Arena.paper())
