"""LoopConfig's ``order`` (a spec's ``[network] order``) against the run's models and its
``model_params`` (issue 10 s1, the sixth session's "noticed and left alone"):

- an update order other than the default for a run none of whose models has an ``order``
  option (lif) did nothing, silently: it is refused in one line naming the models and the
  per-model alternative;
- ``order`` and ``model_params.busbice.order`` could disagree, and model_params won
  silently: two explicit values that disagree are refused; a model_params order with the
  default ``order`` is what ran, so the record's ``order`` says it too (a record no longer
  holds ``order = "file"`` beside ``model_params.busbice.order = "synchronous"``);
- a record written before this (order "file", model_params order "synchronous") still
  replays: model_params won when it ran.
"""

from __future__ import annotations

import json

import pytest

from worminator.errors import ConfigError
from worminator.loop.config import LoopConfig

SYNC = {"busbice": {"order": "synchronous"}}


def _one_line(info) -> str:
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    return message


def test_an_order_for_a_model_without_one_is_refused():
    with pytest.raises(ConfigError) as info:
        LoopConfig(model="lif", order="synchronous")
    message = _one_line(info)
    assert "order 'synchronous'" in message and "lif" in message and "model_params" in message, message


def test_the_default_order_for_lif_is_fine_and_a_mixed_run_takes_it():
    LoopConfig(model="lif")
    LoopConfig(model="lif", order="file")
    # busbice runs some cells: the order is busbice's
    LoopConfig(model="lif", populations=(("busbice", "AVA*"),), order="synchronous")
    # a busbice order among model_params while lif runs: ignored as any model_params of a
    # model that does not run (a spec sweeping the model over busbice and lif)
    LoopConfig(model="lif", model_params=SYNC)


def test_an_order_and_a_model_params_order_that_disagree_are_refused():
    with pytest.raises(ConfigError) as info:
        LoopConfig(order="synchronous", model_params={"busbice": {"order": "file"}})
    message = _one_line(info)
    assert "order 'synchronous'" in message and "model_params busbice order 'file'" in message, message
    LoopConfig(order="synchronous", model_params=SYNC)  # agreeing: fine


def test_a_model_params_order_is_the_records_order():
    config = LoopConfig(model_params=SYNC)
    assert config.order == "synchronous"
    assert config.to_dict()["order"] == "synchronous"
    assert config.replace(seed=3).order == "synchronous"
    # the run's network is the same as before: busbice synchronous
    assert LoopConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_an_old_record_with_both_still_loads_as_what_ran():
    old = LoopConfig().to_dict()
    old["model_params"] = SYNC
    old["order"] = "file"  # written before: model_params won
    config = LoopConfig.from_dict(old, where="old.parquet")
    assert config.order == "synchronous"


def test_a_spec_with_order_for_lif_is_one_line_naming_the_spec():
    from worminator.experiments.runner import preflight
    from worminator.experiments.spec import ExperimentSpec

    text = ('name = "o"\nduration_s = 0.2\nrobots = 1\n[network]\nmodel = "lif"\norder = "synchronous"\n'
            '[[conditions]]\nname = "a"\n')
    with pytest.raises(ConfigError) as info:
        preflight(ExperimentSpec.from_toml(text, "o.toml"))
    message = _one_line(info)
    assert "order 'synchronous'" in message and "lif" in message, message


def test_the_cli_run_with_a_model_param_order_records_it(tmp_path, capsys):
    from worminator.cli import main
    from worminator.loop import Trajectories

    rc = main(["run", "--robots", "1", "--duration", "0.4", "--model-param", "order=synchronous",
               "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    saved = Trajectories.load(tmp_path / "trajectories.parquet")
    assert saved.config["order"] == "synchronous"
    assert saved.config["model_params"] == SYNC


def test_simulate_order_for_a_model_without_one_is_one_line(tmp_path, capsys):
    from worminator.cli import main

    rc = main(["simulate", "--model", "lif", "--order", "synchronous", "--ticks", "2",
               "--out", str(tmp_path / "rec.npz")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--order synchronous" in err and "lif" in err, err
    assert not (tmp_path / "rec.npz").exists()


def test_simulate_tells_an_order_only_for_a_model_with_one(tmp_path, capsys):
    from worminator.cli import main

    assert main(["simulate", "--model", "lif", "--ticks", "2", "--out", str(tmp_path / "a.npz")]) == 0
    assert "(lif); " in capsys.readouterr().out.splitlines()[-1]
    assert main(["simulate", "--ticks", "2", "--out", str(tmp_path / "b.npz")]) == 0
    assert "(busbice, order file)" in capsys.readouterr().out
