"""Bad input found by trying every subcommand as a new user would (after issues 14 and 16):
each is one line on stderr naming the flag or file, exit 2, no traceback, no Python name."""

from __future__ import annotations

import pytest

from worminator.cli import main

# (duration_s is no Python name here: it is a spec file's key, which messages name)
PYTHON_NAMES = ("pass weight_attr", "n_robots", "n_instances", "Error:", "Traceback")


def fails(capsys, *argv) -> str:
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2, (argv, err)
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"worminator {argv[0]}: error: "), err
    for name in PYTHON_NAMES:
        assert name not in err, err
    return err


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_simulate_out_that_is_a_folder_is_refused_before_the_run(here, capsys):
    (here / "rec.npz").mkdir()
    err = fails(capsys, "simulate", "--ticks", 5, "--out", "rec.npz")
    assert "--out rec.npz" in err and "folder" in err, err


@pytest.mark.parametrize(
    ("argv", "flags"),
    [
        (["simulate", "--ticks", 10**12, "--out", "r.npz"], ("--ticks", "--record")),
        (["simulate", "--ticks", 5, "--instances", 10**12, "--out", "r.npz"], ("--instances",)),
    ],
)
def test_a_simulation_too_big_to_record_names_the_flags(here, capsys, argv, flags):
    err = fails(capsys, *argv)
    assert "memory" in err and all(f in err for f in flags), err
    assert not (here / "r.npz").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--robots", 10**16, "--duration", 1, "--out", "o", "--no-progress"], "--robots 10000000000000000 for 5"),
        (["run", "--robots", 10**23, "--duration", 1, "--out", "o"], f"--robots {10**23} for 5"),
        (["viz", "--robots", 10**23, "--port", 0], f"--robots {10**23} needs"),
        (["experiment", "paper", "--out", "o", "--robots", 10**12], f"--robots {10**12} for 3000 brain ticks"),
    ],
)
def test_too_many_robots_for_memory_names_the_flag(here, capsys, argv, needle):
    # numpy said "Maximum allowed dimension exceeded" (a traceback) or failed part way in
    err = fails(capsys, *argv)
    assert needle in err and "GiB of memory" in err, err
    assert not (here / "o").exists()


def test_experiment_seed_past_64_bits_names_the_flag(here, capsys):
    err = fails(capsys, "experiment", "paper", "--out", "o", "--seed", 2**63, "--duration", 1, "--robots", 1)
    assert f"--seed {2**63}" in err and "2**63" in err, err
    assert not (here / "o").exists()


def test_running_out_of_memory_anyway_is_one_line(here, capsys, monkeypatch):
    """An allocation no check foresaw: the entry point turns numpy's MemoryError into one line.
    (The command is replaced by one that really asks numpy for 4 EiB.)"""
    import numpy as np

    from worminator.cli import info_cmd

    monkeypatch.setattr(info_cmd, "run", lambda args: np.zeros(2**62, np.uint8))
    err = fails(capsys, "info")
    assert "not enough memory" in err and "EiB" in err, err


def test_a_missing_weight_attribute_names_the_flag(here, capsys):
    (here / "g.csv").write_text("pre,post,weight\nA,B,1\n")
    err = fails(capsys, "info", "g.csv", "--weight-attr", "count")
    assert "--weight-attr" in err and "count" in err, err
    (here / "g.graphml").write_text(
        '<?xml version="1.0"?>\n<graphml xmlns="http://graphml.graphdrawing.org/xmlns">'
        '<key id="w" for="edge" attr.name="weight" attr.type="double"/><graph edgedefault="directed">'
        '<node id="A"/><node id="B"/><edge source="A" target="B"><data key="w">1</data></edge></graph></graphml>\n')
    err = fails(capsys, "info", "g.graphml", "--weight-attr", "count")
    assert "--weight-attr" in err and "'count'" in err, err


def test_viz_unknown_arena_names_the_flag_and_close_names(here, capsys):
    # viz takes --world as run does, --arena its old name: the message names the flag as
    # run's does (tests/body/test_worlds.py::test_run_world_errors)
    for flag in ("--world", "--arena"):
        err = fails(capsys, "viz", flag, "mase")
        assert "--world mase: no such world; did you mean maze?" in err, err


def test_unreachable_ray_cluster_is_one_line(here, capsys):
    pytest.importorskip("ray")
    err = fails(capsys, "experiment", "paper", "--out", "e", "--address", "nowhere", "--duration", 1,
                "--robots", 1, "--no-progress")
    assert "--address nowhere" in err and "Ray" in err, err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--robots", 0, "--out", "o"], "--robots must be >= 1, got 0"),
        (["run", "--duration", "inf", "--out", "o"], "--duration must be a positive number of seconds, got inf"),
        (["viz", "--port", 99999], "--port must be in 0..65535, got 99999"),
        (["simulate", "--model", "nosuch", "--ticks", 5, "--out", "r.npz"], "unknown neuron model 'nosuch'"),
        (["experiment", "run", "nosuchpreset", "--out", "e"], "no experiment preset 'nosuchpreset'"),
        (["ros2", "brain", "--duration", "nan"], "--duration must be a number of seconds >= 0"),
        (["ros1", "brain", "--master-timeout", "nan"], "--master-timeout must be a number of seconds >= 0"),
    ],
)
def test_the_briefs_examples_stay_one_line(here, capsys, argv, needle):
    assert needle in fails(capsys, *argv)


def test_a_schedule_neuron_that_does_not_exist_gets_close_names(here, capsys):
    (here / "s.csv").write_text("tick,neuron\n0,avar\n")
    err = fails(capsys, "simulate", "--stimulus", "s.csv", "--ticks", 5, "--out", "r.npz")
    assert "s.csv:2" in err and "'avar'" in err and "AVAR" in err, err


def test_a_graphml_weight_that_is_not_a_number_names_the_edge(here, capsys):
    (here / "w.graphml").write_text(
        '<?xml version="1.0"?>\n<graphml xmlns="http://graphml.graphdrawing.org/xmlns">'
        '<key id="w" for="edge" attr.name="weight" attr.type="string"/><graph edgedefault="directed">'
        '<node id="A"/><node id="B"/><edge source="A" target="B"><data key="w">abc</data></edge></graph></graphml>\n')
    err = fails(capsys, "info", "w.graphml")
    assert "w.graphml" in err and "A -> B" in err and "'abc'" in err, err
