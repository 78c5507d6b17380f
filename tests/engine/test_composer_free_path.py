"""The composed kernel's free path (no cell of an instance can be refractory) gives the
general path's numbers bit for bit, in every state array, refractory counts included.

Where the parameters are uniform, the refractory period is at most one tick and an
instance starts with no cell refractory, ``run_range`` drops the refractory selects and
runs a model's ``step_stages`` as one loop each (izhikevich: three); a fired cell's count
is set with its spike. An instance that starts with a refractory cell, or a period of two
ticks or more, takes the uniform loops with the selects."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Schedule, Simulation, compile_network, composer
from worminator.errors import ConfigError
from worminator.models import available_models, get_model, izhikevich
from worminator.models.contract import Stage, spec_of

CONTRACT = [m for m in available_models() if spec_of(get_model(m)) is not None]


def _graph(n=45, n_edges=330, seed=5) -> Connectome:
    rng = np.random.default_rng(seed)
    pre, post = rng.integers(0, n, n_edges), rng.integers(0, n, n_edges)
    keep = pre != post
    weight = rng.integers(-3, 10, n_edges).astype(float)
    return Connectome([f"c{i}" for i in range(n)], pre[keep], post[keep], weight[keep])


def _run(net, fused: bool, batch=6, n_ticks=70, refractory_at_start=None):
    rng = np.random.default_rng(21)
    events = [(t, int(rng.integers(0, net.n_cells)), int(rng.integers(0, batch))) for t in range(n_ticks)
              for _ in range(2 * batch) if rng.random() < 0.7]
    sim = Simulation(net, batch, fused=fused, seed=4, random_initial_state=True)
    if refractory_at_start is not None:  # (instance, cell, ticks left)
        b, c, k = refractory_at_start
        sim.population_state(0)["refractory_left"][b, c] = k
    sim.stimulate("c7", mode="inject", value=12.0, ticks=range(5, 45))
    sim.stimulate("c11", mode="clamp", value=-30.0, ticks=range(20, 30))
    sim.record()
    rec = sim.run(n_ticks, Schedule.from_events(events, net.index))
    state = {k: v.copy() for k, v in sim.population_state(0).items() if isinstance(v, np.ndarray)}
    return rec, state


def _assert_same(fast, slow):
    np.testing.assert_array_equal(fast[0].state, slow[0].state)
    np.testing.assert_array_equal(fast[0].fired, slow[0].fired)
    np.testing.assert_array_equal(fast[0].motor_left, slow[0].motor_left)
    assert fast[1].keys() == slow[1].keys()
    for k in fast[1]:
        np.testing.assert_array_equal(fast[1][k], slow[1][k], err_msg=k)


@pytest.mark.parametrize("name", CONTRACT)
def test_free_path_equals_general_path(name):
    net = compile_network(_graph(), name, readout=(["c0", "c1"], ["c2", "c3"]))
    fast, slow = _run(net, True), _run(net, False)
    _assert_same(fast, slow)
    if spec_of(get_model(name)).spiking is not None:
        assert fast[0].fired.sum() > 0


def test_instance_starting_refractory_takes_the_select_loops():
    # izhikevich has no refractory period; a count set by hand makes instance 2 not free
    # (its cell 4 holds for 3 ticks), the others stay free: all as the general path
    net = compile_network(_graph(), "izhikevich", readout=(["c0"], ["c1"]))
    fast = _run(net, True, refractory_at_start=(2, 4, 3))
    slow = _run(net, False, refractory_at_start=(2, 4, 3))
    _assert_same(fast, slow)
    assert fast[1]["refractory_left"].min() < 0  # fired cells' counts set (to 0 - 1)


@pytest.mark.parametrize("refractory_ms", [1.0, 3.0])
def test_refractory_periods_of_one_tick_and_more(refractory_ms):
    # lif-exp: a period of one tick leaves 0 after a reset (free), three ticks 2 (selects)
    net = compile_network(_graph(), "lif-exp", readout=(["c0"], ["c1"]),
                          params={"lif-exp": {"refractory_ms": refractory_ms}})
    fast, slow = _run(net, True), _run(net, False)
    _assert_same(fast, slow)
    assert fast[0].fired.sum() > 0


def test_izhikevich_step_is_its_stages_in_turn():
    rng = np.random.default_rng(0)
    fns = [g.fn.py_func for g in izhikevich.SPEC.step_stages]
    for _ in range(200):
        args = [rng.uniform(-120, 60), rng.uniform(-20, 20), rng.uniform(-10, 30), 0.02, 0.2, -65.0, 8.0, 30.0,
                -100.0, rng.choice([0.1, 0.5, 1.0])]
        x = args[:2]
        for f in fns:
            x = list(f(*x, *args[2:]))
        assert tuple(x) == tuple(izhikevich.step.py_func(*args))


def test_a_stage_that_changes_an_undeclared_variable_is_refused():
    spec = izhikevich.SPEC
    wrong = (Stage(izhikevich.bound_and_half_step, ("v_mv",)), Stage(izhikevich.second_half_step, ("v_mv",)),
             Stage(izhikevich.recovery_step, ()))  # changes u
    bad = dataclasses.replace(spec, name="izhikevich_bad_stages", step_stages=wrong)
    with pytest.raises(ConfigError, match="stage 2 changes 'u'"):
        composer.compose(bad)
    with pytest.raises(ConfigError, match="not state variables"):
        dataclasses.replace(spec, name="izhikevich_bad_writes", step_stages=(Stage(izhikevich.step, ("w",)),))
