"""A model's constructor options (``NeuronModel.options``: busbice's ``order``, ``dtype``)
given like its parameters: ``run --model-param order=synchronous`` and a TOML's / a
LoopConfig's ``model_params``, checked by the model's own ``with_options`` (issue 10 s1).

On 8478c93 check_model_param knew only ``param_names``, so the option was refused as
"busbice has no parameter 'order'" although compile_network takes it in ``params``.
"""

from __future__ import annotations

import pytest

from worminator.cli.run_cmd import parse_model_params
from worminator.errors import ConfigError
from worminator.loop.config import LoopConfig, check_model_params


def test_an_option_is_taken_by_the_flag_and_the_config():
    assert parse_model_params(["order=synchronous"], "busbice") == {"busbice": {"order": "synchronous"}}
    assert parse_model_params(["busbice:dtype=int32"], "lif") == {"busbice": {"dtype": "int32"}}
    LoopConfig(model_params={"busbice": {"order": "synchronous", "threshold": 25}})
    check_model_params({"busbice": {"dtype": "int32"}}, where="spec.toml [network] model_params")


def test_the_option_reaches_the_run_network():
    from worminator.loop import ClosedLoop

    config = LoopConfig(n_robots=1, duration_s=0.2, model_params={"busbice": {"order": "synchronous"}})
    loop = ClosedLoop(config)
    assert [p.model.order for p in loop.network.populations] == ["synchronous"]


@pytest.mark.parametrize("value, needles", [
    ("order=sideways", ["--model-param order=sideways", "unknown update order 'sideways'", "options: order, dtype"]),
    ("dtype=float32", ["--model-param dtype=float32", "int32 or int64", "options: order, dtype"]),
    ("dtype=nonsense", ["--model-param dtype=nonsense", "busbice option 'dtype'", "nonsense"]),
    ("ordr=file", ["'ordr'", "threshold", "options: order, dtype"]),
])
def test_a_bad_option_is_one_line_naming_flag_option_and_options(value, needles):
    with pytest.raises(ConfigError) as info:
        parse_model_params([value], "busbice")
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    for needle in needles:
        assert needle in message, (needle, message)


def test_a_bad_option_in_model_params_names_where():
    with pytest.raises(ConfigError, match=r"model_params busbice: .*unknown update order 'up'.*options: order"):
        LoopConfig(model_params={"busbice": {"order": "up"}})


def test_a_model_without_options_lists_none():
    with pytest.raises(ConfigError) as info:
        parse_model_params(["order=file"], "lif")
    assert "lif has no parameter 'order'" in str(info.value)
    assert "options" not in str(info.value)  # lif's message is as before
