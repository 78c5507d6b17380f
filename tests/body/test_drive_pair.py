"""drive_pair is the body's drive and the odometry's wall-free drive, bit for bit.

The act kernel drives the body and its wheel odometry in one call (``drive_pair``) whenever
the two share their velocity; it must give exactly what two separate ``drive`` calls give
(the body against the walls, the odometry in an arena without walls), through ramps,
quarter-turn splits and contacts under both contact models, and wherever the two headings
differ (after a contact) or are the same. ``drive_shadow`` (the kernel's path while the
two headings are the same values too) must be ``drive_pair`` with the body's heading.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from worminator.body.arena import load_arena
from worminator.body.kinematics import drive, drive_pair, drive_shadow, limits_array, same_float
from worminator.body.robots import load_robot

RAMP_TOL_M = 1e-5


def _cases(rng, n):
    """n drives: poses in the paper's ring (many a few cm from its wall, heading out),
    odometry headings equal to the body's or apart, velocities on and off the command."""
    r = np.where(rng.random(n) < 0.6, rng.uniform(9.5 - 0.2, 9.5 - 0.105 - 1e-6, n), rng.uniform(0.0, 9.0, n))
    a = rng.uniform(-np.pi, np.pi, n)
    x, y = r * np.cos(a), r * np.sin(a)
    th = a + rng.uniform(-1.5, 1.5, n)
    tho = np.where(rng.random(n) < 0.3, th, th + rng.uniform(-3, 3, n))
    v = rng.choice([0.0, 0.22, -0.22, 0.1], n)
    w = rng.choice([0.0, 2.84, -2.84, 1.0], n)
    vc = np.where(rng.random(n) < 0.5, v, rng.uniform(-0.3, 0.3, n))
    wc = np.where(rng.random(n) < 0.5, w, rng.uniform(-3.0, 3.0, n))
    d = rng.choice([0.2, 0.05, 1.3, 0.0], n)
    return x, y, th, tho, v, w, vc, wc, d


@pytest.mark.parametrize("slide_mu", [-1.0, 0.0, 1.0])
def test_drive_pair_equals_two_drives(slide_mu):
    rng = np.random.default_rng(3)
    arena = load_arena("paper")
    vmax, wmax, av, aw, radius = limits_array(load_robot("turtlebot3_burger"))
    circles, segments = arena.circles, arena.segments
    no_c, no_s = circles[:0], segments[:0]
    met = 0
    for x, y, th, tho, v, w, vc, wc, d in zip(*_cases(rng, 400), strict=True):
        gap = arena.clearance(np.array([x]), np.array([y]), radius)[0]
        ch, sh, cho, sho = np.cos(th), np.sin(th), np.cos(tho), np.sin(tho)
        xo, yo = x + 1.0, y - 2.0
        body = drive(x, y, th, ch, sh, v, w, vc, wc, d, vmax, wmax, av, aw, radius, circles, segments, gap,
                     RAMP_TOL_M, slide_mu)
        odom = drive(xo, yo, tho, cho, sho, v, w, vc, wc, d, vmax, wmax, av, aw, radius, no_c, no_s, np.inf,
                     RAMP_TOL_M, -1.0)
        pair = drive_pair(x, y, th, ch, sh, v, w, xo, yo, tho, cho, sho, vc, wc, d, vmax, wmax, av, aw, radius,
                          circles, segments, gap, RAMP_TOL_M, slide_mu)
        assert pair[:9] == body  # the body's pose, velocity, contact and gap bound, exactly
        assert pair[9:] == odom[:7]  # the odometry's pose and velocity, exactly
        met += bool(body[7])
    assert met >= 20  # contacts were met (the case after which the two go on alone)


@pytest.mark.parametrize("slide_mu", [-1.0, 0.0, 1.0])
def test_drive_shadow_is_drive_pair_with_the_bodys_heading(slide_mu):
    # the act kernel's path for an odometry whose heading (th, cos, sin) is the body's as
    # well as its velocity: one arc per sub-step for both, the same bits as drive_pair
    rng = np.random.default_rng(5)
    arena = load_arena("paper")
    vmax, wmax, av, aw, radius = limits_array(load_robot("turtlebot3_burger"))
    circles, segments = arena.circles, arena.segments
    met = 0
    for x, y, th, _tho, v, w, vc, wc, d in zip(*_cases(rng, 400), strict=True):
        gap = arena.clearance(np.array([x]), np.array([y]), radius)[0]
        ch, sh = np.cos(th), np.sin(th)
        for xo, yo in ((x, y), (x + 1.0, y - 2.0)):
            pair = drive_pair(x, y, th, ch, sh, v, w, xo, yo, th, ch, sh, vc, wc, d, vmax, wmax, av, aw, radius,
                              circles, segments, gap, RAMP_TOL_M, slide_mu)
            shadow = drive_shadow(x, y, th, ch, sh, v, w, xo, yo, vc, wc, d, vmax, wmax, av, aw, radius, circles,
                                  segments, gap, RAMP_TOL_M, slide_mu)
            assert shadow == pair
            assert [math.copysign(1.0, a) for a in shadow[:7] + shadow[9:]] == \
                [math.copysign(1.0, a) for a in pair[:7] + pair[9:]]
        met += bool(pair[7])
    assert met >= 20


def test_same_float_tells_signed_zeros_apart():
    assert same_float(1.5, 1.5) and same_float(0.0, 0.0) and same_float(-0.0, -0.0)
    assert not same_float(0.0, -0.0) and not same_float(-0.0, 0.0)
    assert not same_float(1.0, np.nextafter(1.0, 2.0)) and not same_float(np.nan, np.nan)
