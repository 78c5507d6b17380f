"""Motor maps: Busbice's table branch by branch (thresholds, clamp, test order, pause),
the batched executor's timing, the differential formula, TOML."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worminator.body import (
    BusbiceMotorMap,
    DifferentialMotorMap,
    load_motor_map,
    load_robot,
    motor_map_names,
)
from worminator.body.motor_map import motor_map_from_toml
from worminator.errors import ConfigError

BURGER = load_robot("turtlebot3_burger")
BUSBICE = load_motor_map("busbice")
DIFF = load_motor_map("differential")


def wheel(units, robot=BURGER):
    """GoPiGo speed units -> wheel speed: a fraction of 255 of the robot's top speed."""
    return units / 255.0 * robot.max_linear_mps


def spin(units, robot=BURGER):
    """Rotate in place: wheels at +-v, omega = 2 v / separation, clipped."""
    return min(2.0 * wheel(units, robot) / robot.wheel_separation_m, robot.max_angular_radps)


def reference_program(L, R, food, robot=BURGER, latch=True):
    """Busbice's motor program, transcribed line by line from the README table."""
    speed = abs(L) + abs(R)
    if speed > 150:
        speed = 150
    elif speed < 75:
        speed = 75
    segs = []
    if L == 0 and R == 0:
        segs.append(("stop", 0.0, 0.0, 0.0))
    elif R <= 0 and L < 0:
        speed = 150
        ratio = R / L
        if ratio <= 0.6:
            segs.append(("rotate_left", 0.0, spin(speed, robot), 0.8))
        elif ratio >= 2:
            segs.append(("rotate_right", 0.0, -spin(speed, robot), 0.8))
        segs.append(("backward", -wheel(speed, robot), 0.0, 0.5))
    elif R <= 0 and L >= 0:
        segs.append(("rotate_right", 0.0, -spin(speed, robot), 0.8))
    elif R >= 0 and L <= 0:
        segs.append(("rotate_left", 0.0, spin(speed, robot), 0.8))
    elif R >= 0 and L > 0:
        ratio = R / L
        if ratio <= 0.6:
            segs.append(("rotate_left", 0.0, spin(speed, robot), 0.8))
        elif ratio >= 2:
            segs.append(("rotate_right", 0.0, -spin(speed, robot), 0.8))
        segs.append(("forward", wheel(speed, robot), 0.0, 0.5))
    else:
        segs.append(("stop", 0.0, 0.0, 0.0))
    last = segs[-1][1:3] if latch else (0.0, 0.0)
    timed = [s for s in segs if s[3] > 0]
    if food:
        timed.append(("pause", *last, 0.5))
    return timed, last


def program_of(L, R, food=False, motor=BUSBICE, robot=BURGER):
    e = motor.executor(robot, 1)
    e.start([L], [R], food_tick=[food])
    return e.program(0), int(e.branch[0]), e


S150 = spin(150)
W150 = wheel(150)


@pytest.mark.parametrize(
    "L, R, branch, expect",
    [
        # 1. L = 0 and R = 0: stop (takes no time)
        (0, 0, 1, []),
        # 2. R <= 0 and L < 0: speed 150 whatever |L| + |R|; ratio R / L
        (-10, -4, 2, [("rotate_left", 0.0, S150, 0.8), ("backward", -W150, 0.0, 0.5)]),
        (-10, -6, 2, [("rotate_left", 0.0, S150, 0.8), ("backward", -W150, 0.0, 0.5)]),  # ratio exactly 0.6
        (-10, -7, 2, [("backward", -W150, 0.0, 0.5)]),  # 0.7: neither
        (-10, -19, 2, [("backward", -W150, 0.0, 0.5)]),  # 1.9: neither
        (-10, -20, 2, [("rotate_right", 0.0, -S150, 0.8), ("backward", -W150, 0.0, 0.5)]),  # exactly 2
        (-10, 0, 2, [("rotate_left", 0.0, S150, 0.8), ("backward", -W150, 0.0, 0.5)]),  # R = 0: ratio 0
        (-1, -1, 2, [("backward", -W150, 0.0, 0.5)]),  # |L| + |R| = 2, still speed 150
        # 3. R <= 0 and L >= 0: rotate right (speed clamped up to 75)
        (5, -3, 3, [("rotate_right", 0.0, -spin(75), 0.8)]),
        (0, -3, 3, [("rotate_right", 0.0, -spin(75), 0.8)]),
        (5, 0, 3, [("rotate_right", 0.0, -spin(75), 0.8)]),  # R = 0, L > 0: branch 3 is tested before 5
        (300, -10, 3, [("rotate_right", 0.0, -S150, 0.8)]),  # clamped down to 150
        # 4. R >= 0 and L <= 0: rotate left
        (-3, 5, 4, [("rotate_left", 0.0, spin(75), 0.8)]),
        (0, 5, 4, [("rotate_left", 0.0, spin(75), 0.8)]),
        (-40, 60, 4, [("rotate_left", 0.0, spin(100), 0.8)]),  # |L| + |R| = 100, inside the clamp
        # 5. R >= 0 and L > 0: ratio R / L; then forward
        (10, 6, 5, [("rotate_left", 0.0, spin(75), 0.8), ("forward", wheel(75), 0.0, 0.5)]),  # exactly 0.6
        (10, 7, 5, [("forward", wheel(75), 0.0, 0.5)]),
        (10, 20, 5, [("rotate_right", 0.0, -spin(75), 0.8), ("forward", wheel(75), 0.0, 0.5)]),  # exactly 2
        (60, 50, 5, [("forward", wheel(110), 0.0, 0.5)]),
        (100, 50, 5, [("rotate_left", 0.0, S150, 0.8), ("forward", W150, 0.0, 0.5)]),  # 150 exactly
        (200, 300, 5, [("forward", W150, 0.0, 0.5)]),  # 500 clamped to 150
        (0.5, 0.3, 5, [("rotate_left", 0.0, spin(75), 0.8), ("forward", wheel(75), 0.0, 0.5)]),  # floats
        # NaN reaches the original's final else: stop
        (math.nan, 1.0, 0, []),
    ],
)
def test_busbice_table(L, R, branch, expect):
    prog, b, e = program_of(L, R)
    assert b == branch
    assert [s[0] for s in prog] == [s[0] for s in expect]
    for got, want in zip(prog, expect, strict=True):
        assert got[1:] == pytest.approx(want[1:], abs=1e-15)
    assert e.busy[0] == bool(expect)


@settings(max_examples=400, deadline=None)
@given(L=st.integers(-400, 400), R=st.integers(-400, 400), food=st.booleans(), latch=st.booleans())
def test_executor_equals_the_transcribed_table(L, R, food, latch):
    motor = dataclasses.replace(BUSBICE, motors_latch=latch)
    prog, _, e = program_of(L, R, food, motor)
    expect, idle = reference_program(L, R, food, latch=latch)
    assert [s[0] for s in prog] == [s[0] for s in expect]
    for got, want in zip(prog, expect, strict=True):
        assert got[1:] == pytest.approx(want[1:], abs=1e-15)
    # after the program the motors hold the last command (GoPiGo latching) or stop
    e.step(10.0)
    assert not e.busy[0]
    assert tuple(float(c[0]) for c in e.command) == pytest.approx(idle, abs=1e-15)


def test_pause_after_food_holds_the_last_command():
    prog, _, _ = program_of(10, 7, food=True)
    assert [s[0] for s in prog] == ["forward", "pause"]
    assert prog[1] == ("pause", wheel(75), 0.0, 0.5)  # the motors keep going (latched)
    prog, _, _ = program_of(10, 7, food=True, motor=dataclasses.replace(BUSBICE, motors_latch=False))
    assert prog[1] == ("pause", 0.0, 0.0, 0.5)
    prog, _, _ = program_of(0, 0, food=True)
    assert prog == [("pause", 0.0, 0.0, 0.5)]  # stopped, then a still pause
    prog, _, _ = program_of(10, 7, food=False)
    assert [s[0] for s in prog] == ["forward"]  # nose touch: no pause


def test_speeds_follow_the_robot_specs():
    for name in ("turtlebot3_burger", "turtlebot3_waffle", "kobuki", "gopigo3"):
        robot = load_robot(name)
        prog, _, _ = program_of(100, 50, robot=robot)
        expect = min(2 * (150 / 255 * robot.max_linear_mps) / robot.wheel_separation_m, robot.max_angular_radps)
        assert prog[0][2] == pytest.approx(expect)  # the Kobuki's 3.58 rad/s is clipped to pi
        assert prog[1][1] == pytest.approx(150 / 255 * robot.max_linear_mps)
        d = BUSBICE.derived(robot)
        assert d["wheel_mps_at_max"] == pytest.approx(prog[1][1])
    slow_turner = dataclasses.replace(BURGER, max_angular_radps=1.0)
    prog, _, _ = program_of(100, 50, robot=slow_turner)
    assert prog[0][2] == 1.0  # 2 v / separation = 1.62 rad/s is clipped to the profile's limit


def test_busy_timing_and_tick_means():
    e = BUSBICE.executor(BURGER, 3)
    e.start([100, 10, 0], [50, 7, 0], food_tick=[True, False, False])  # 0.8 + 0.5 + 0.5 s; 0.5 s; none
    assert e.busy.tolist() == [True, True, False]
    busy = []
    for _ in range(10):
        v, w = e.step(0.2)
        busy.append(e.busy.tolist())
    assert [b[0] for b in busy] == [True] * 8 + [False] * 2  # 1.8 s = 9 ticks
    assert [b[1] for b in busy] == [True, True, False, False, False, False, False, False, False, False]
    # a tick that straddles a boundary averages the commands over it
    f = BUSBICE.executor(BURGER, 1)
    f.start([100], [50])
    f.step(0.6)
    v, w = f.step(0.3)  # 0.6..0.9 s: 0.2 s of rotation, 0.1 s forward
    assert v[0] == pytest.approx(W150 / 3) and w[0] == pytest.approx(S150 * 2 / 3)


def test_mask_and_restart():
    e = BUSBICE.executor(BURGER, 3)
    e.start([100, 100, 100], [50, 50, 50])
    e.step(0.4)
    e.start([-10, -10, -10], [-4, -4, -4], mask=[False, True, False])
    assert e.program(0)[0] == ("rotate_left", 0.0, S150, pytest.approx(0.4))
    assert e.program(1)[0] == ("rotate_left", 0.0, S150, 0.8)  # restarted
    assert [s[0] for s in e.program(1)] == ["rotate_left", "backward"]
    assert e.branch.tolist() == [5, 2, 5]


def test_actuation_noise_is_seeded_and_per_command():
    robot = dataclasses.replace(BURGER, linear_noise_fraction=0.02, angular_noise_fraction=0.05)
    e = BUSBICE.executor(robot, 4000)
    L = np.full(4000, 100.0)
    R = np.full(4000, 50.0)
    e.start(L, R, rng=np.random.default_rng(3))
    w_rot = np.array([e.program(i)[0][2] for i in range(4000)])
    v_fwd = np.array([e.program(i)[1][1] for i in range(4000)])
    assert (w_rot / S150 - 1).std() == pytest.approx(0.05, rel=0.08)
    assert (v_fwd / W150 - 1).std() == pytest.approx(0.02, rel=0.08)
    e2 = BUSBICE.executor(robot, 4000)
    e2.start(L, R, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(e.prog, e2.prog)
    e3 = BUSBICE.executor(robot, 4000)
    e3.start(L, R)  # no rng: noise-free
    assert e3.program(0)[0][2] == S150


# -- differential -------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(L=st.floats(-600, 600), R=st.floats(-600, 600), wiring=st.sampled_from(["crossed", "direct"]))
def test_differential_formula(L, R, wiring):
    m = dataclasses.replace(DIFF, wiring=wiring)
    e = m.executor(BURGER, 1)
    e.start([L], [R])
    v, w = (float(c[0]) for c in e.command)
    vmax = BURGER.max_linear_mps
    left_wheel_drive, right_wheel_drive = (R, L) if wiring == "crossed" else (L, R)
    vl = min(max(left_wheel_drive / 255 * vmax, -vmax), vmax)
    vr = min(max(right_wheel_drive / 255 * vmax, -vmax), vmax)
    assert v == pytest.approx((vl + vr) / 2, abs=1e-15)
    wmax = BURGER.max_angular_radps
    assert w == pytest.approx(min(max((vr - vl) / BURGER.wheel_separation_m, -wmax), wmax), abs=1e-12)
    assert not e.busy[0]
    assert e.step(0.2)[0][0] == pytest.approx(v)  # held until the next command


def test_differential_steers_like_busbice():
    """Crossed wiring turns toward the side whose muscles pull harder, as Busbice's table
    does (L dominant: rotate left, counter-clockwise)."""
    for L, R in [(100, 40), (40, 100), (-100, -40)]:
        e = DIFF.executor(BURGER, 1)
        e.start([L], [R])
        w_diff = float(e.command[1][0])
        prog, _, _ = program_of(L, R)
        turn = next((s[2] for s in prog if s[0].startswith("rotate")), None)
        if L > 0:
            assert np.sign(w_diff) == np.sign(turn)
    v, w = DIFF.command([255, 0], [255, 0], BURGER)
    assert v.tolist() == [0.22, 0.0] and w.tolist() == [0.0, 0.0]


def test_toml_round_trip_and_errors(tmp_path):
    assert set(motor_map_names()) >= {"busbice", "differential"}
    for m in (BUSBICE, DIFF):
        assert motor_map_from_toml(m.to_toml()) == m
        p = tmp_path / f"{m.name}.toml"
        p.write_text(m.to_toml())
        assert load_motor_map(p) == m
    assert isinstance(BUSBICE, BusbiceMotorMap) and isinstance(DIFF, DifferentialMotorMap)
    for text, match in [
        ('kind = "teleport"\n', "kind"),
        ('kind = "busbice"\nrotate_s = -1\n', "rotate_s"),
        ('kind = "busbice"\nspeed_min_units = 200\n', "speed_min_units"),
        ('kind = "busbice"\nrotate = 0.8\n', "unknown key 'rotate'"),
        ('kind = "differential"\nwiring = "sideways"\n', "wiring"),
        ('kind = "differential"\nfull_scale_units = 0\n', "full_scale_units"),
    ]:
        with pytest.raises(ConfigError, match=match):
            motor_map_from_toml(text, "bad.toml")
    e = BUSBICE.executor(BURGER, 2)
    with pytest.raises(ConfigError, match="left"):
        e.start([1, 2, 3], [1, 2])
    with pytest.raises(ConfigError, match="dt_s"):
        e.step(0.0)
