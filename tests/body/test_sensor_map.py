"""Sensor map: the paper's frontal 60 deg / 0.5 m touch rule, sectors from LaserScan
geometry, REP 117 readings, several rules, the fused World.sense, TOML."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worminator.body import (
    Arena,
    Segment,
    SensorMap,
    SensorRule,
    World,
    load_scanner,
    load_sensor_map,
)
from worminator.errors import ConfigError

PAPER = load_sensor_map("paper")
LDS = load_scanner("lds01")
EXACT = dataclasses.replace(LDS, noise_stddev_m=0.0)
INC = LDS.angle_increment_rad
TOUCH, FOOD = 0, 1


def post(distance_m, bearing_deg, width_m=0.01):
    """A short wall facing the origin at ``distance_m`` and ``bearing_deg`` (from +x)."""
    b = math.radians(bearing_deg)
    cx, cy = distance_m * math.cos(b), distance_m * math.sin(b)
    tx, ty = -math.sin(b) * width_m / 2, math.cos(b) * width_m / 2
    return Arena((Segment((cx - tx, cy - ty), (cx + tx, cy + ty)),))


def outcome_of(arena, heading_rad=0.0):
    r = EXACT.scan(arena, [0.0], [0.0], [heading_rad])
    return int(PAPER.evaluate(r, LDS.angle_min_rad, INC)[0])


def test_paper_map_is_the_papers():
    assert PAPER.outcome_names == ("touch", "food")
    rule = PAPER.rules[0]
    assert rule.sector_deg == (-30.0, 30.0) and rule.closer_than_m == 0.5 and rule.min_beams == 1
    assert set(rule.neurons) == {"FLPL", "FLPR", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVL", "OLQVR"}
    assert set(PAPER.default_neurons) == {"ADFL", "ADFR", "ASGL", "ASGR", "ASIL", "ASIR", "ASJL", "ASJR"}
    assert PAPER.neurons_for("food") == PAPER.default_neurons == PAPER.neurons_for(1)
    # the LDS-01 beams it reads: -30..30 degrees, both edges
    assert PAPER.beams_needed(LDS).tolist() == [*range(0, 31), *range(330, 360)]


@pytest.mark.parametrize("bearing", [0.0, 17.0, 29.9, 30.0, -30.0, -12.5])
def test_touch_inside_the_sector_and_threshold(bearing):
    assert outcome_of(post(0.49, bearing)) == TOUCH
    assert outcome_of(post(0.13, bearing)) == TOUCH
    assert outcome_of(post(0.5001, bearing)) == FOOD  # just beyond the threshold
    assert outcome_of(post(2.0, bearing)) == FOOD


@pytest.mark.parametrize("bearing", [31.5, 32.0, -31.5, 45.0, 90.0, 180.0, -150.0])
def test_no_touch_just_outside_the_sector(bearing):
    # 1 cm wide at 0.3 m: about 2 degrees, so only beams beyond 30 deg see it
    assert outcome_of(post(0.3, bearing)) == FOOD


def test_sector_turns_with_the_robot():
    wall = post(0.3, 60.0)
    assert outcome_of(wall, heading_rad=0.0) == FOOD
    assert outcome_of(wall, heading_rad=math.radians(45.0)) == TOUCH  # now 15 deg off the nose


@settings(max_examples=150, deadline=None)
@given(r=st.floats(8.5, 9.39), phi=st.floats(-math.pi, math.pi), h=st.floats(-math.pi, math.pi))
def test_ring_touch_iff_a_frontal_beam_is_within_half_a_metre(r, phi, h):
    """Against the closed-form ring distance of each frontal beam from the scanner."""
    x, y = r * math.cos(phi), r * math.sin(phi)
    ox, oy = x - 0.032 * math.cos(h), y - 0.032 * math.sin(h)  # the Burger's scanner mount
    dists = []
    for deg in range(-30, 31):
        a = h + math.radians(deg)
        pd = ox * math.cos(a) + oy * math.sin(a)
        dists.append(-pd + math.sqrt(pd * pd - (ox * ox + oy * oy) + 9.5 ** 2))
    margin = abs(min(dists) - 0.5)
    if margin < 1e-9:
        return  # on the threshold itself rounding decides
    ranges = EXACT.scan(Arena.paper(), [x], [y], [h], mount_m=(-0.032, 0.0))
    got = PAPER.evaluate(ranges, LDS.angle_min_rad, INC)[0]
    assert got == (TOUCH if min(dists) < 0.5 else FOOD)


def test_angles_come_from_the_scan_geometry():
    """The same physical scan written as a ROS driver might: beam 0 at -180 deg, float32
    increment; and as a subset of beam indices."""
    r = EXACT.scan(post(0.4, 30.0), [0.0], [0.0], [0.0])
    assert PAPER.evaluate(r, 0.0, INC)[0] == TOUCH
    shifted = np.roll(r, 180, axis=1)  # column j is now the beam at -180 + j degrees
    assert PAPER.evaluate(shifted, -math.pi, INC)[0] == TOUCH
    inc32 = float(np.float32(INC))
    assert PAPER.evaluate(shifted, float(np.float32(-math.pi)), inc32)[0] == TOUCH
    # assuming beam 0 forward for the shifted scan would look at the wrong beams
    assert PAPER.evaluate(shifted, 0.0, INC)[0] == FOOD
    beams = PAPER.beams_needed(LDS)
    assert PAPER.evaluate(r[:, beams], 0.0, INC, beam_indices=beams)[0] == TOUCH
    # a scanner with other geometry: 720 beams of half a degree from -90
    half = dataclasses.replace(EXACT, n_beams=360, angle_min_deg=-90.0, angle_increment_deg=0.5)
    r2 = half.scan(post(0.4, 30.0), [0.0], [0.0], [0.0])
    assert PAPER.evaluate(r2, half.angle_min_rad, half.angle_increment_rad)[0] == TOUCH
    r3 = half.scan(post(0.4, 34.0), [0.0], [0.0], [0.0])
    assert PAPER.evaluate(r3, half.angle_min_rad, half.angle_increment_rad)[0] == FOOD


def test_reading_semantics():
    r = np.full((6, 360), np.inf)
    r[0, 3] = -np.inf  # too close to measure: closer than anything
    r[1, 3] = np.nan  # an erroneous reading never fires
    r[2, 3] = 0.0  # a driver's "no return"
    r[3, 3] = 0.499
    r[4, 3] = 0.5  # not closer than 0.5
    r[5, 40] = 0.1  # outside the sector
    assert PAPER.evaluate(r, 0.0, INC).tolist() == [TOUCH, FOOD, FOOD, TOUCH, FOOD, FOOD]
    strict = dataclasses.replace(PAPER, min_valid_m=0.12)
    r2 = np.full((2, 360), np.inf)
    r2[0, 0] = 0.05
    r2[1, 0] = 0.13
    assert strict.evaluate(r2, 0.0, INC).tolist() == [FOOD, TOUCH]


def test_several_rules_first_wins_min_beams_and_wraparound():
    m = SensorMap(
        (
            SensorRule("bump", (-30, 30), 0.2, ("A",), min_beams=3),
            SensorRule("near", (-90, 90), 0.5, ("B",)),
            SensorRule("behind", (150, -150), 1.0, ("C",)),
        ),
        "free", ("D",),
    )
    assert m.outcome_names == ("bump", "near", "behind", "free")
    r = np.full((6, 360), np.inf)
    r[0, [0, 1, 2]] = 0.1  # three close beams: bump (near fires too, bump comes first)
    r[1, [0, 1]] = 0.1  # two: not a bump, but near
    r[2, 180] = 0.9  # straight behind
    r[3, 210] = 0.9  # -150 deg: the sector's edge
    r[4, 149] = 0.9  # outside both
    assert m.evaluate(r, 0.0, INC).tolist() == [0, 1, 2, 2, 3, 3]
    f = m.fires(r, 0.0, INC)
    assert f[0].tolist() == [True, True, False] and f[5].tolist() == [False, False, False]
    assert m.rules[2].contains(np.radians([180, -180, 150, -150, 149, -149])).tolist() == [
        True, True, True, True, False, False]
    assert SensorRule("all", (-180, 180), 1.0, ("X",)).contains(np.radians(np.arange(-180, 180))).all()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 40))
def test_fused_sense_matches_the_reference_evaluation(seed, n):
    """World.sense (one kernel, only the frontal beams, far robots skipped) equals the
    sensor map evaluated on full noise-free scans."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(7.5, 9.39, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    h = rng.uniform(-np.pi, np.pi, n)
    world = World(n, scanner=EXACT, x_m=r * np.cos(phi), y_m=r * np.sin(phi), heading_rad=h)
    got = world.sense().copy()
    ranges = world.scan()
    expect = PAPER.evaluate(ranges, LDS.angle_min_rad, INC)
    np.testing.assert_array_equal(got, expect)
    mask = rng.random(n) < 0.5
    got2 = world.sense(mask)
    np.testing.assert_array_equal(got2, np.where(mask, expect, -1))


def test_noisy_sense_is_seeded_per_robot():
    # robots right at the threshold: noise decides, reproducibly
    n = 200
    x = np.full(n, 9.5 - 0.515 + 0.032)  # scanner 1.5 sigma beyond 0.5 m from the ring, facing it
    a = World(n, seed=5, x_m=x, y_m=0.0, heading_rad=0.0).sense().copy()
    b = World(n, seed=5, x_m=x, y_m=0.0, heading_rad=0.0).sense().copy()
    c = World(n, seed=6, x_m=x, y_m=0.0, heading_rad=0.0).sense().copy()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert 0.3 < np.mean(a == TOUCH) < 0.9  # any frontal beam may read under 0.5 m
    # robot i's draws do not depend on the batch: the first 50 of 200 equal a batch of 50
    d = World(50, seed=5, x_m=x[:50], y_m=0.0, heading_rad=0.0).sense()
    np.testing.assert_array_equal(d, a[:50])


def test_toml_round_trip_and_errors(tmp_path):
    assert SensorMap.from_toml(PAPER.to_toml()) == PAPER
    p = tmp_path / "m.toml"
    PAPER.save(p)
    assert load_sensor_map(p) == PAPER
    bad = {
        'name = "x"\n[default]\nname = "food"\nneurons = ["A"]\n[[rule]]\nname = "food"\nsector_deg = [-30, 30]\ncloser_than_m = 0.5\nneurons = ["B"]\n': "used twice",
        'name = "x"\n[default]\nname = "food"\nneurons = ["A"]\n[[rule]]\nname = "t"\nsector_deg = [-30, 30]\ncloser_than_m = 0.5\nneurons = []\n': "at least one cell",
        'name = "x"\n[default]\nname = "food"\nneurons = ["A"]\n[[rule]]\nname = "t"\nsector_deg = [-30]\ncloser_than_m = 0.5\nneurons = ["B"]\n': "sector_deg",
        'name = "x"\n[default]\nname = "food"\nneurons = ["A"]\n[[rule]]\nname = "t"\nsector_deg = [-30, 30]\ncloser_than_m = -0.5\nneurons = ["B"]\n': "closer_than_m",
        'name = "x"\n[default]\nname = "food"\nneurons = ["A"]\n[[rule]]\nname = "t"\nsector = [-30, 30]\ncloser_than_m = 0.5\nneurons = ["B"]\n': "sector_deg",
        'name = "x"\n[[rule]]\nname = "t"\nsector_deg = [-30, 30]\ncloser_than_m = 0.5\nneurons = ["B"]\n': "missing key 'default'",
    }
    for text, match in bad.items():
        with pytest.raises(ConfigError, match=match):
            SensorMap.from_toml(text, "bad.toml")
    with pytest.raises(ConfigError, match="no outcome 'nope'"):
        PAPER.outcome_index("nope")
