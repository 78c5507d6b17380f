"""``worminator viz`` runs the live view with the sensors, world, robot and plug-in files
``worminator run`` takes (issue 11 s1: a sensor "runs inside ... the live view ... without
edits there"): the live view had no --sensors, --robot or --load, so a chemotaxis map or a
sensor of one's own could be watched from Python only (seventh-session audit)."""

from __future__ import annotations

import textwrap

import pytest

from worminator.cli import build_parser
from worminator.cli.viz_cmd import _driver
from worminator.errors import ConfigError

SENSOR = textwrap.dedent('''
    import numpy as np
    from numba import njit

    from worminator.body.sensors import Observable, Sensor, register


    @njit(cache=True, nogil=True)
    def read(i, x, y, cos_h, sin_h, p, circles, segments, food, repellent, temperature, streams, out):
        out[0] = x


    def bind(options, robot, scanner):
        return np.zeros(1)


    register(Sensor(name="xpos7", description="x", observables=(Observable("xpos7_m", "m", "x"),),
                    read=read, bind=bind, options={}, option_units={}, period_k=1))
''')
MAP = textwrap.dedent('''
    name = "xpos7"
    [default]
    name = "food"
    neurons = []
    [[bind]]
    name = "east"
    sensor = "xpos7"
    reading = "m"
    use = "value"
    above = 1.0
    neurons = ["ASJL"]
''')


def _args(*argv):
    return build_parser().parse_args(["viz", *argv])


def test_viz_takes_sensors_world_robot_and_a_plugin(tmp_path):
    (tmp_path / "xpos7.py").write_text(f"# {tmp_path}\n" + SENSOR)
    (tmp_path / "xpos7.toml").write_text(MAP)
    driver = _driver(_args("--sensors", "paper,chemotaxis", "--world", "food-patch", "--robot", "kobuki"))
    cfg = driver.loop.config
    assert (cfg.sensor_map, cfg.arena, cfg.robot) == ("paper,chemotaxis", "food-patch", "kobuki")
    driver = _driver(_args("--load", str(tmp_path / "xpos7.py"), "--sensors", str(tmp_path / "xpos7.toml")))
    assert driver.loop.config.sensor_map == str(tmp_path / "xpos7.toml")


@pytest.mark.parametrize("argv, needle", [
    (("--sensors", "nose7"), "--sensors: unknown sensor 'nose7'"),
    (("--robot", "r2d27"), "--robot r2d27: unknown robot"),
    (("--load", "missing7.py"), "--load missing7.py: no such file"),
])
def test_viz_body_flags_are_one_line(argv, needle):
    with pytest.raises(ConfigError) as info:
        _driver(_args(*argv))
    assert needle in str(info.value) and len(str(info.value).splitlines()) == 1, str(info.value)
