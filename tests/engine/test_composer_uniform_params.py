"""The composed kernel's two sets of cell loops give the general path's numbers bit for bit.

``run_range`` reads the per-cell parameters as scalars when every cell has the same bits
(the usual case: one preset for the whole network), and per cell otherwise; the fired cells
are gathered a 64-bit word of flags at a time. Both must give exactly what the general
three-phase path (``fused=False``) gives, for every contract model, with electrodes (fire,
inject, clamp, record) and idle instances, and with one cell's parameter changed (the
per-cell loops)."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Schedule, Simulation, compile_network, composer
from worminator.models import available_models, get_model
from worminator.models.contract import spec_of

CONTRACT = [m for m in available_models() if spec_of(get_model(m)) is not None]


def _graph(n=37, n_edges=260, seed=3) -> Connectome:
    # 37 cells: the flag words' last one is partly padding
    rng = np.random.default_rng(seed)
    pre, post = rng.integers(0, n, n_edges), rng.integers(0, n, n_edges)
    keep = pre != post
    weight = rng.integers(-3, 9, n_edges).astype(float)
    return Connectome([f"c{i}" for i in range(n)], pre[keep], post[keep], weight[keep])


def _net(name, perturb: bool):
    net = compile_network(_graph(), name, readout=(["c0", "c1", "c2"], ["c3", "c4"]))
    if perturb:  # one cell's first float parameter differs: the per-cell loops run
        params = net.populations[0].params
        first = spec_of(get_model(name)).all_params[0].name
        params[first] = params[first].copy()
        params[first][5] = params[first][5] * 1.03 + 0.01
    return net


def _run(net, fused: bool, batch=5, n_ticks=60):
    rng = np.random.default_rng(11)
    events = [(t, int(rng.integers(0, net.n_cells)), int(rng.integers(0, batch))) for t in range(n_ticks)
              for _ in range(3 * batch)]
    sim = Simulation(net, batch, fused=fused, seed=2, random_initial_state=True)
    sim.stimulate("c9", mode="inject", value=15.0, ticks=range(0, 40))
    sim.stimulate("c12", mode="clamp", value=-20.0, ticks=range(10, 25))
    sim.record()
    whole = sim.run(n_ticks, Schedule.from_events(events, net.index))
    # then tick by tick with idle instances (1 and 3 idle on odd ticks)
    states, motors = [], []
    for t in range(20):
        active = np.ones(batch, bool)
        if t % 2:
            active[[1, 3]] = False
        res = sim.step(fire=rng.random((batch, net.n_cells)) < 0.05, active=active)
        states.append(sim.state.copy())
        motors.append(res.motor_left.copy())
    return whole, np.array(states), np.array(motors)


@pytest.mark.parametrize("perturb", [False, True], ids=["uniform", "per-cell"])
@pytest.mark.parametrize("name", CONTRACT)
def test_composed_kernel_equals_general_path_bit_for_bit(name, perturb):
    net = _net(name, perturb)
    fast, slow = _run(net, True), _run(net, False)
    np.testing.assert_array_equal(fast[0].state, slow[0].state)
    np.testing.assert_array_equal(fast[0].fired, slow[0].fired)
    np.testing.assert_array_equal(fast[0].motor_left, slow[0].motor_left)
    np.testing.assert_array_equal(fast[0].motor_right, slow[0].motor_right)
    np.testing.assert_array_equal(fast[1], slow[1])
    np.testing.assert_array_equal(fast[2], slow[2])
    if spec_of(get_model(name)).spiking is not None:
        assert fast[0].fired.sum() > 0


def test_uniform_check_compares_bits():
    assert composer._same_float(np.array([0.5, 0.5, 0.5]))
    assert not composer._same_float(np.array([0.5, 0.5, 0.25]))
    assert not composer._same_float(np.array([0.0, -0.0]))  # equal, but not the same number
    assert not composer._same_float(np.array([np.nan, np.nan]))
    assert not composer._same_float(np.zeros(0))
    assert composer._same_exact(np.array([True, True]))
    assert not composer._same_exact(np.array([True, False]))
    assert composer._same_exact(np.array([4, 4], np.int64))
    assert composer._first(np.zeros(0, np.int64)) == 0 and composer._first(np.array([2.5])) == 2.5
