"""The seventh session's audit of issues 10/11 as a new user (docs' worked examples, run
from the command line):

- docs/body.md "Writing a sensor": the sensor file worked from Python only; ``worminator
  run --sensors sensor_light.toml`` was refused ("no sensor named 'light'") with no way to
  load the file. ``run --load FILE.py`` imports a plug-in file (a sensor, a motor law, a
  robot...) first, and the refusal says so;
- docs/body.md "Writing a world": ``worminator worlds --plot DIR draws it``, but ``worlds``
  took no world; it now takes names or files (listed, drawn);
- ``--robot`` and ``--motor-map`` errors named no flag (a bad robot file: "badrobot.toml:
  missing key 'geometry'").
"""

from __future__ import annotations

import textwrap

import pytest

from worminator.cli import main

SENSOR = textwrap.dedent('''
    import numpy as np
    from numba import njit

    from worminator.body.fields import field_value
    from worminator.body.sensors import Observable, Sensor, register


    @njit(cache=True, nogil=True)
    def read(i, x, y, cos_h, sin_h, p, circles, segments, food, repellent, temperature, streams, out):
        out[0] = max(field_value(temperature, x + p[0] * cos_h, y + p[0] * sin_h), 0.0)


    def bind(options, robot, scanner):
        return np.array([options["forward_fraction"] * robot.radius_m])


    register(Sensor(name="lamp7", description="lamp brightness", observables=(Observable("lamp7_lux", "lux", "b"),),
                    read=read, bind=bind, options={"forward_fraction": 1.0},
                    option_units={"forward_fraction": "of radius_m"}, period_k=1))
''')
MAP = textwrap.dedent('''
    name = "lamp7"
    [default]
    name = "food"
    neurons = []
    [[bind]]
    name = "bright"
    sensor = "lamp7"
    reading = "lux"
    use = "value"
    above = 5.0
    neurons = ["ASJL", "ASJR"]
''')
WORLD = textwrap.dedent('''
    name = "room7"
    description = "a warm room"
    [[shape]]
    type = "box"
    center_m = [0.0, 0.0]
    size_m = [6.0, 4.0]
    [[field]]
    kind = "temperature"
    profile = "linear"
    origin_m = [0.0, 0.0]
    value = 20.0
    gradient_per_m = [0.5, 0.0]
''')


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_a_sensor_file_runs_from_the_command_line(tmp_path, capsys):
    # the folder in the source: body/sensors/compose.py's kernel digest leaves out the
    # sensor module's name, so the same source loaded under another name (another folder)
    # would find a cached kernel that imports the old name (reported, not this file's)
    (tmp_path / "lamp7.py").write_text(f"# {tmp_path}\n" + SENSOR)
    (tmp_path / "lamp7.toml").write_text(MAP)
    (tmp_path / "room7.toml").write_text(WORLD)
    args = ["run", "--robots", "1", "--duration", "1", "--no-progress", "--world", str(tmp_path / "room7.toml"),
            "--sensors", str(tmp_path / "lamp7.toml")]
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = _err(capsys)
    assert "no sensor named 'lamp7'" in err and "--load" in err, err
    assert main([*args, "--load", str(tmp_path / "lamp7.py"), "--out", str(tmp_path / "b")]) == 0
    from worminator.loop import Trajectories

    saved = Trajectories.load(tmp_path / "b" / "trajectories.parquet")
    assert "lamp7_lux" in saved.observables
    assert saved.observables["lamp7_lux"].min() > 15.0  # 20 C at the origin, 0.5 per m
    # a replay needs the file too, and says so
    assert main(["run", "--replay", str(tmp_path / "b" / "trajectories.parquet"), "--load", str(tmp_path / "lamp7.py")]) == 0
    assert "identical" in capsys.readouterr().out


@pytest.mark.parametrize("body, needle", [
    ("def (:\n", "SyntaxError"),
    ("raise RuntimeError('boom')\n", "boom"),
])
def test_a_bad_plugin_file_is_one_line(tmp_path, capsys, body, needle):
    (tmp_path / "lamp7x.py").write_text(body)
    assert main(["run", "--load", str(tmp_path / "lamp7x.py"), "--duration", "1", "--out", str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert "--load" in err and needle in err, err
    assert main(["run", "--load", str(tmp_path / "missing.py"), "--duration", "1", "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in _err(capsys)
    assert not (tmp_path / "o").exists()


def test_worlds_takes_a_world_file_and_draws_it(tmp_path, capsys):
    (tmp_path / "room7.toml").write_text(WORLD)
    assert main(["worlds", str(tmp_path / "room7.toml"), "paper", "--plot", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert "room7" in out and "temperature (linear)" in out and "paper" in out and "maze" not in out, out
    assert (tmp_path / "fig" / "room7.png").is_file() and (tmp_path / "fig" / "paper.png").is_file()
    assert main(["worlds", "nowhere7"]) == 2
    assert "nowhere7" in _err(capsys)


@pytest.mark.parametrize("flag, value, needle", [
    ("--robot", "r2d2", "unknown robot 'r2d2'"),
    ("--robot", "BADROBOT", "missing key"),
    ("--motor-map", "fast7", "fast7"),
])
def test_body_flags_name_the_flag(tmp_path, capsys, flag, value, needle):
    if value == "BADROBOT":
        value = str(tmp_path / "badrobot.toml")
        (tmp_path / "badrobot.toml").write_text('name = "r"\n')
    assert main(["run", flag, value, "--duration", "1", "--out", str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert f"{flag} " in err and needle in err, err
    assert not (tmp_path / "o").exists()


def test_busbice_on_fractional_weights_names_the_source_and_the_way_out(tmp_path, capsys):
    # c302's parameter set D (excitatory 0.01 nS against inhibitory 3 nS) loads fractional
    (tmp_path / "frac7.csv").write_text("pre,post,weight\nASHL,AVAL,0.5\nAVAL,MDL07,2.25\nAVAL,MDR07,1.5\nASJL,AVAL,1.5\nFLPL,AVAL,1\n")
    assert main(["run", str(tmp_path / "frac7.csv"), "--duration", "1", "--no-progress",
                 "--out", str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert "frac7.csv has fractional weights" in err and "--model lif" in err, err


def test_a_run_whose_readout_stays_silent_says_so(tmp_path, capsys):
    # lif's defaults (1 mV per unit weight, threshold 15 mV above rest) never reach the muscles:
    # the robots stood still with only "mean speed 0.0000 m/s" to show for it
    assert main(["run", "--model", "lif", "--duration", "2", "--robots", "1", "--no-progress",
                 "--out", str(tmp_path / "o")]) == 0
    err = _err(capsys)
    assert "motor readout was 0 in all 10 periods" in err and "weight_scale_mv=3" in err, err
    assert main(["run", "--model", "lif", "--model-param", "weight_scale_mv=3", "--duration", "2", "--robots", "1",
                 "--no-progress", "--out", str(tmp_path / "p")]) == 0
    assert capsys.readouterr().err == ""
