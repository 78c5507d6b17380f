"""TOML reading/writing, bundled robot profiles, strict errors."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worminator.body import RobotProfile, load_robot, robot_names
from worminator.body.config import dumps_toml
from worminator.errors import ConfigError

keys = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=8)
scalars = st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), st.text(max_size=12),
                    st.floats(allow_nan=False))
values = st.one_of(scalars, st.lists(st.floats(allow_nan=False), max_size=4), st.lists(st.text(max_size=5), max_size=3))
tables = st.recursive(st.dictionaries(keys, values, max_size=4),
                      lambda inner: st.dictionaries(keys, st.one_of(values, inner, st.lists(inner, min_size=1, max_size=2)),
                                                    max_size=4), max_leaves=12)


@settings(max_examples=200, deadline=None)
@given(tables)
def test_dumps_toml_round_trips(d):
    assert tomllib.loads(dumps_toml(d)) == d


def test_bundled_profiles_have_the_specs():
    assert set(robot_names()) == {"turtlebot3_burger", "turtlebot3_waffle", "kobuki", "gopigo3"}
    b = load_robot()
    assert b.name == "turtlebot3_burger"
    assert (b.max_linear_mps, b.max_angular_radps, b.wheel_separation_m, b.radius_m) == (0.22, 2.84, 0.160, 0.105)
    assert (b.max_linear_accel_mps2, b.max_angular_accel_radps2) == (2.5, 3.2)
    assert b.scanner_mount_m == (-0.032, 0.0)
    w = load_robot("waffle")
    assert (w.max_linear_mps, w.max_angular_radps, w.wheel_separation_m, w.radius_m) == (0.26, 1.82, 0.287, 0.22)
    k = load_robot("turtlebot2")
    assert (k.name, k.max_linear_mps, k.max_angular_radps, k.wheel_separation_m, k.radius_m) == (
        "kobuki", 0.7, math.pi, 0.230, 0.177)
    g = load_robot("gopigo")
    assert (g.wheel_separation_m, 2 * g.wheel_radius_m) == (0.117, 0.0665)
    assert g.max_angular_radps == pytest.approx(2 * g.max_linear_mps / g.wheel_separation_m, rel=1e-3)
    assert g.max_linear_accel_mps2 == math.inf
    for name in robot_names():
        r = load_robot(name)
        assert r.sources, f"{name} cites no sources"
        assert RobotProfile.from_toml(r.to_toml()) == r


def test_profile_file_round_trip(tmp_path):
    r = load_robot().with_noise(0.0, 0.1)
    p = tmp_path / "bot.toml"
    r.save(p)
    assert load_robot(p) == r
    assert load_robot(str(p)) == r


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["geometry"].update(radius_m=-0.1), "radius_m"),
        (lambda d: d.pop("limits"), "missing key 'limits'"),
        (lambda d: d["geometry"].update(wheel_sep_m=0.1), "unknown key 'wheel_sep_m'"),
        (lambda d: d["limits"].update(max_linear_mps="fast"), "max_linear_mps"),
        (lambda d: d["limits"].update(max_linear_accel_mps2=0.0), "max_linear_accel_mps2"),
        (lambda d: d["noise"].update(linear_fraction=0.7), "linear_noise_fraction"),
        (lambda d: d["geometry"].update(scanner_mount_m=[0.0]), "scanner_mount_m"),
        (lambda d: d.update(colour="red"), "unknown key 'colour'"),
    ],
)
def test_bad_profiles(edit, match):
    d = load_robot().to_dict()
    edit(d)
    with pytest.raises(ConfigError, match=match):
        RobotProfile.from_dict(d, "bad.toml")


def test_unknown_name_suggests():
    with pytest.raises(ConfigError, match="did you mean"):
        load_robot("kobki")
    with pytest.raises(ConfigError, match="invalid TOML"):
        RobotProfile.from_toml("name = \n", "x.toml")
