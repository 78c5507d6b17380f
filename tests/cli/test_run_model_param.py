"""`worminator run --model-param NAME=VALUE`: a model parameter from the command line.

The flag goes through the same check as a LoopConfig's (a TOML experiment's)
``model_params``: the model's own parameter validation, wrapped in a one-line error that
names the flag, the parameter and the model's parameters (exit 2, no traceback).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from worminator.errors import ConfigError
from worminator.loop.config import LoopConfig


def worminator(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "worminator.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=600)


def test_model_param_reaches_the_run_and_its_record(tmp_path):
    out = tmp_path / "lif"
    r = worminator("run", "--model", "lif", "--model-param", "tau_m_s=0.02", "--model-param", "v_threshold_mv=-52",
                   "--robots", 1, "--duration", 0.4, "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    config = json.loads((out / "summary.json").read_text())["config"]
    assert config["model_params"] == {"lif": {"tau_m_s": 0.02, "v_threshold_mv": -52}}


@pytest.mark.parametrize("value, needles", [
    ("tau_m_ms=10", ["--model-param tau_m_ms=10", "'tau_m_ms'", "tau_m_s", "v_threshold_mv"]),  # lif's is in s
    ("tau_m_s=-1", ["--model-param tau_m_s=-1", "tau_m_s must be positive", "tau_m_s, "]),
    ("tau_m_s=fast", ["--model-param tau_m_s=fast", "not a number", "tau_m_s"]),
    ("tau_m_s", ["--model-param 'tau_m_s'", "NAME=VALUE"]),
])
def test_a_bad_model_param_is_one_line_naming_flag_parameter_and_parameters(tmp_path, value, needles):
    r = worminator("run", "--model", "lif", "--model-param", value, "--robots", 1, "--duration", 0.2,
                   "--out", tmp_path / "x", "--no-progress")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for needle in needles:
        assert needle in r.stderr, (needle, r.stderr)
    assert not (tmp_path / "x").exists()  # told before the run


def test_loop_config_checks_model_params_as_the_flag_does():
    with pytest.raises(ConfigError, match=r"model_params izhikevich: .*'q'.*a, b, c, d"):
        LoopConfig(model="izhikevich", model_params={"izhikevich": {"q": 1.0}})
    with pytest.raises(ConfigError, match=r"model_params: unknown neuron model 'nope'"):
        LoopConfig(model_params={"nope": {"a": 1.0}})
    # a contract model's preset and step, and per-population arrays (their length is the
    # network's, checked when it is compiled), pass
    LoopConfig(model="izhikevich", model_params={"izhikevich": {"preset": "CH", "dt_s": 5e-4,
                                                                "a": [0.02, 0.03]}})


def test_a_population_models_parameter_takes_its_name():
    from worminator.cli.run_cmd import parse_model_params

    got = parse_model_params(["hh:g_na=100", "preset=CH", "hh:celsius=6.3"], "izhikevich")
    assert got == {"hh": {"g_na": 100, "celsius": 6.3}, "izhikevich": {"preset": "CH"}}
    with pytest.raises(ConfigError, match=r"--model-param hh:tau_m_s=1: hh has no parameter 'tau_m_s'; hh's par"):
        parse_model_params(["hh:tau_m_s=1"], "lif")
