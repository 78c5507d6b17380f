"""An experiment spec's [network] model_params carry a model's constructor options
(busbice's ``order``: NeuronModel.options) like its parameters; preflight checks the model by
name whatever it is (it skipped busbice, "built per order", by name) and the network it
compiles is the configured instance (issue 10 s1)."""

from __future__ import annotations

import pytest

from worminator.errors import ConfigError
from worminator.experiments.runner import base_network, preflight
from worminator.experiments.spec import ExperimentSpec

HEAD = 'name = "opt"\nduration_s = 0.2\nrobots = 1\n'
CONDITION = '[[conditions]]\nname = "a"\n'


def test_a_specs_order_option_reaches_its_network():
    spec = ExperimentSpec.from_toml(HEAD + '[network]\nmodel = "busbice"\n'
                                    'model_params = { busbice = { order = "synchronous" } }\n' + CONDITION)
    preflight(spec)
    _, net = base_network(spec.loop_config(spec.conditions[0], spec.seeds[0]))
    assert [p.model.order for p in net.populations] == ["synchronous"]


def test_a_bad_order_option_in_a_spec_is_one_line():
    with pytest.raises(ConfigError) as info:
        spec = ExperimentSpec.from_toml(HEAD + '[network]\nmodel = "busbice"\n'
                                        'model_params = { busbice = { order = "backwards" } }\n' + CONDITION)
        preflight(spec)
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    assert "model_params busbice" in message and "unknown update order 'backwards'" in message, message
