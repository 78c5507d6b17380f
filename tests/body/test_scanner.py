"""Laser scanner: LDS-01 geometry, REP 117 ranges, mount offset, seeded noise, TOML."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from worminator.body import Arena, Box, ScannerSpec, load_scanner, scanner_names
from worminator.errors import ConfigError

LDS = load_scanner("lds01")
EXACT = dataclasses.replace(LDS, noise_stddev_m=0.0)
#: walls at x = -1.2 and 1.8, y = -1.6 and 3.0 around the origin
ROOM = Arena((Box((0.3, 0.7), (3.0, 4.6)),))


def test_lds01_spec():
    assert "lds01" in scanner_names()
    assert LDS.n_beams == 360 and LDS.angle_min_rad == 0.0
    assert LDS.angle_increment_rad == pytest.approx(math.pi / 180)
    assert LDS.angle_max_rad == pytest.approx(math.radians(359))
    assert (LDS.range_min_m, LDS.range_max_m) == (0.12, 3.5)
    assert LDS.rate_hz == 5.0 and LDS.period_s == pytest.approx(0.2)
    assert LDS.noise_stddev_m == 0.01  # the TurtleBot3 Gazebo model's


def test_beam_zero_is_forward_and_beams_go_counter_clockwise():
    r = EXACT.scan(ROOM, [0.0], [0.0], [0.0])[0]
    assert (r[0], r[90], r[180], r[270]) == pytest.approx((1.8, 3.0, 1.2, 1.6), abs=1e-12)
    # facing +y, beam 0 sees the +y wall and beam 90 (to the left) the -x wall
    r = EXACT.scan(ROOM, [0.0], [0.0], [math.pi / 2])[0]
    assert (r[0], r[90], r[180], r[270]) == pytest.approx((3.0, 1.2, 1.6, 1.8), abs=1e-12)
    # an oblique beam: 45 deg left of +x hits x = 1.8 at 1.8 sqrt 2 = 2.546 < 3.0 (y = 1.8)
    assert EXACT.scan(ROOM, [0.0], [0.0], [0.0])[0, 45] == pytest.approx(1.8 * math.sqrt(2), abs=1e-12)


def test_rep117_too_close_and_out_of_range():
    near = Arena((Box((0.0, 0.0), (0.2, 20.0)),))  # walls 0.1 m left and right... in x
    r = EXACT.scan(near, [0.0], [0.0], [0.0])[0]
    assert r[0] == -math.inf and r[180] == -math.inf  # 0.1 m < range_min 0.12
    assert r[90] == math.inf  # 10 m > range_max 3.5
    assert EXACT.scan(Arena(), [0.0], [0.0], [0.0])[0].tolist() == [math.inf] * 360


def test_mount_offset():
    r0 = EXACT.scan(ROOM, [0.0], [0.0], [0.0], mount_m=(-0.032, 0.0))[0]
    assert r0[0] == pytest.approx(1.832) and r0[180] == pytest.approx(1.168)
    r1 = EXACT.scan(ROOM, [0.0], [0.0], [math.pi / 2], mount_m=(-0.032, 0.05))[0]
    # the mount is 0.032 behind (toward -y) and 0.05 left (toward -x) of the center
    assert r1[0] == pytest.approx(3.032) and r1[90] == pytest.approx(1.15)


def test_beam_subset_equals_columns_of_the_full_scan():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1.5, 20)
    y = rng.uniform(-1.3, 2.7, 20)
    h = rng.uniform(-np.pi, np.pi, 20)
    full = EXACT.scan(ROOM, x, y, h)
    beams = [0, 1, 30, 330, 359, 180]
    np.testing.assert_array_equal(EXACT.scan(ROOM, x, y, h, beams=beams), full[:, beams])
    assert EXACT.scan(ROOM, x, y, h).shape == (20, 360)


def test_noise_is_seeded_gaussian_and_clipped():
    x = np.zeros(100)
    a = LDS.scan(ROOM, x, x, x, rng=np.random.default_rng(7))
    b = LDS.scan(ROOM, x, x, x, rng=np.random.default_rng(7))
    c = LDS.scan(ROOM, x, x, x, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    true = EXACT.scan(ROOM, x[:1], x[:1], x[:1])[0]
    err = (a - true)[:, np.isfinite(true)]
    assert abs(err.mean()) < 0.01 * 4 / math.sqrt(err.size)
    assert err.std() == pytest.approx(0.01, rel=0.03)
    # a wall just inside range_max: noisy readings stay within [range_min, range_max]
    far = Arena((Box((0.0, 0.0), (6.995, 6.995)),))
    r = LDS.scan(far, x, x, x, rng=np.random.default_rng(1), beams=[0])
    assert r.max() <= 3.5 and r.min() >= 3.49 - 0.1
    assert (r == 3.5).any()  # some were clipped


def test_toml_round_trip_and_errors(tmp_path):
    assert ScannerSpec.from_toml(LDS.to_toml()) == LDS
    p = tmp_path / "s.toml"
    LDS.save(p)
    assert load_scanner(p) == LDS
    base = LDS.to_dict()
    for change, match in [
        ({"n_beams": 0}, "n_beams"),
        ({"range_min_m": 4.0}, "range_min_m"),
        ({"n_beams": 361}, "exceed one turn"),
        ({"angle_increment_deg": 0.0}, "angle_increment_deg"),
        ({"rate_hz": -5.0}, "rate_hz"),
        ({"beams": 3}, "unknown key 'beams'"),
    ]:
        d = {**base, **change}
        with pytest.raises(ConfigError, match=match):
            ScannerSpec.from_dict(d, "bad.toml")
    with pytest.raises(ConfigError, match="beam indices"):
        LDS.scan(ROOM, [0.0], [0.0], [0.0], beams=[360])
