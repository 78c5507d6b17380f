"""A model's ``vector_interleave`` changes how LLVM schedules its cell loops, never the numbers.

hh declares 2 (its step is a latency-bound chain of three vexp per cell). The same model
compiled with LLVM's own choice (0) must give the same bits, through the composed fused
kernel and with electrodes; the option is set only while a composed kernel compiles and is
put back after; a bad value is refused naming the model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Schedule, Simulation, compile_network, composer
from worminator.errors import ConfigError
from worminator.models import base, get_model
from worminator.models.contract import register_spec, spec_of


def _graph(n=41, n_edges=300, seed=5) -> Connectome:
    rng = np.random.default_rng(seed)
    pre, post = rng.integers(0, n, n_edges), rng.integers(0, n, n_edges)
    keep = pre != post
    weight = rng.integers(-3, 9, n_edges).astype(float)
    return Connectome([f"c{i}" for i in range(n)], pre[keep], post[keep], weight[keep])


@pytest.fixture
def hh_plain():
    """hh under another name, compiled with LLVM's own interleave count (0)."""
    spec = dataclasses.replace(spec_of(get_model("hh")), name="hh_interleave_default", vector_interleave=0)
    model = register_spec(spec)
    yield model
    base._REGISTRY.pop(model.name, None)


def _run(name, batch=6, n_ticks=120):
    net = compile_network(_graph(), name, readout=(["c0", "c1"], ["c2", "c3"]))
    rng = np.random.default_rng(2)
    events = [(t, int(rng.integers(0, net.n_cells)), int(rng.integers(0, batch))) for t in range(n_ticks)
              for _ in range(2 * batch)]
    sim = Simulation(net, batch, seed=4, random_initial_state=True)
    sim.stimulate("c7", mode="inject", value=12.0, ticks=range(0, 80))
    res = sim.run(n_ticks, Schedule.from_events(events, net.index))
    return sim.state.copy(), np.asarray(sim.spike_count).copy(), res


def test_hh_declares_three_vectors_in_flight():
    # three vectors of cells in flight hide the latency of hh's rate chain best (63895b0)
    assert spec_of(get_model("hh")).vector_interleave == 3


def test_interleaved_hh_gives_the_same_bits(hh_plain):
    state2, spikes2, res2 = _run("hh")
    state0, spikes0, res0 = _run(hh_plain.name)
    assert spikes2.sum() > 0  # the run exercises threshold and reset
    np.testing.assert_array_equal(state2, state0)
    np.testing.assert_array_equal(spikes2, spikes0)
    np.testing.assert_array_equal(res2.motor_left, res0.motor_left)
    np.testing.assert_array_equal(res2.motor_right, res0.motor_right)


def test_option_is_set_only_while_compiling(monkeypatch):
    calls = []
    monkeypatch.setattr(composer.llvm, "set_option", lambda name, opt: calls.append(opt))
    with composer._many_alias_checks(2):
        assert calls[-1] == "-force-vector-interleave=2"
    assert calls[-1] == "-force-vector-interleave=0"
    calls.clear()
    with composer._many_alias_checks(0):
        pass
    assert not any("interleave" in c for c in calls)  # a model without one leaves LLVM's choice


@pytest.mark.parametrize("bad", [-1, 9, 1.5, "2"])
def test_bad_interleave_is_refused_naming_the_model(bad):
    with pytest.raises(ConfigError, match=r"hh_bad.*vector_interleave"):
        dataclasses.replace(spec_of(get_model("hh")), name="hh_bad", vector_interleave=bad)
