"""Graded cells drive cells of other models, and spikes drive graded cells (issue 10, "Say
how model families meet"; docs/models.md "How model families meet",
:mod:`worminator.engine.graded_links`).

A graded cell's voltage reaches a cell of another population as the current
``graded_in_scale * w * s(V_pre)`` in its held input current for the tick: the target then
runs exactly as it runs alone with that current held in its ``i_ext``.
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Simulation, compile_network
from worminator.errors import ConfigError

W = 20.0
V_CLAMP_MV = -20.0  # G's clamp: s(V) = 1 / (1 + exp(-5)), near full activation


def g_to_l(model: str, dt_s: float, **params):
    worm = Connectome.from_edges([("G", "L", W)], cells=["G", "L"], name="gl")
    return compile_network(worm, model, populations=[("graded", "G")], readout=None, dt_s=dt_s,
                           params={model: params} if params else None)


def s_of(v_mv: float, v_th_mv: float = -45.0, delta_mv: float = 5.0) -> float:
    return 1.0 / (1.0 + np.exp((v_th_mv - v_mv) / delta_mv))


@pytest.mark.parametrize(("model", "dt_s", "scale"), [
    ("izhikevich", 1e-3, 1.0), ("lif-exp", 1e-3, 1.0), ("hh", 25e-6, 1.0), ("lif", 1e-3, 0.1),
])
def test_a_graded_cell_drives_a_spiking_cell_as_its_held_current(model, dt_s, scale):
    net = g_to_l(model, dt_s)
    k = int(net.population_of()[1])
    assert net.populations[k].model.name == model
    np.testing.assert_array_equal(net.populations[k].params["graded_in_scale"], [scale])
    sim = Simulation(net, 1)
    sim.stimulate("G", mode="clamp", value=V_CLAMP_MV)
    n = round(0.06 / dt_s)  # 60 ms
    rec = sim.run(n)

    worm_l = Connectome.from_edges([], cells=["L"], name="l")
    alone = Simulation(compile_network(worm_l, model, readout=None, dt_s=dt_s), 1)
    alone.population_state(0)["i_ext"][...] = scale * (W * s_of(V_CLAMP_MV))
    rec_alone = alone.run(n)
    np.testing.assert_array_equal(rec.state[:, :, 1], rec_alone.state[:, :, 0])
    np.testing.assert_array_equal(rec.fired[:, :, 1], rec_alone.fired[:, :, 0])
    assert rec.fired[:, 0, 1].sum() >= 2  # the graded input makes L spike
    # the current is for the tick only: L's held input current is as it was
    assert sim.population_state(k)["i_ext"][0, 0] == 0.0


def test_the_target_takes_its_own_graded_in_scale_and_a_silent_graded_cell_sends_nothing():
    net = g_to_l("izhikevich", 1e-3, graded_in_scale=0.0)
    sim = Simulation(net, 1)
    sim.stimulate("G", mode="clamp", value=V_CLAMP_MV)
    assert not sim.run(200).fired[:, 0, 1].any()
    # G at rest (-70 mV in the passive preset: s about 0.007) drives L only a little
    quiet = Simulation(g_to_l("izhikevich", 1e-3), 1).run(200)
    assert not quiet.fired[:, 0, 1].any()


def test_busbice_takes_no_graded_input_and_saying_otherwise_is_an_error():
    net = g_to_l("busbice", 1e-3)
    assert "graded_in_scale" not in net.populations[1].params
    sim = Simulation(net, 1)
    sim.stimulate("G", mode="clamp", value=V_CLAMP_MV)
    rec = sim.run(50)
    assert not rec.state[:, :, 1].any()  # its accumulator takes spike sums only
    with pytest.raises(ConfigError, match="busbice graded_in_scale: busbice cells take no graded input"):
        g_to_l("busbice", 1e-3, graded_in_scale=1.0)
    worm = Connectome.from_edges([("A", "B", 1.0)], cells=["A", "B"])
    with pytest.raises(ConfigError, match="no population of this network is graded"):
        compile_network(worm, "izhikevich", populations=[("lif-exp", "A")], params={"izhikevich": {
            "graded_in_scale": 1.0}}, readout=None)


@pytest.mark.parametrize("model", ["izhikevich", "lif-exp", "lif"])
def test_a_spike_reaches_a_graded_cell_as_an_exp_current_pulse(model):
    worm = Connectome.from_edges([("L", "G", 5.0)], cells=["L", "G"], name="lg")
    net = compile_network(worm, model, populations=[("graded", "G")], readout=None)
    k = int(net.population_of()[1])
    sim = Simulation(net, 1)
    sim.step(fire=np.array([[True, False]]))  # L fires by electrode: its weight arrives at G
    assert sim.population_state(k)["i_syn"][0, 0] == pytest.approx(10.0, rel=1e-12)  # 2 pA x 5
    sim.step()
    assert sim.population_state(k)["i_syn"][0, 0] == pytest.approx(10.0 * np.exp(-1.0 / 5.0), rel=1e-12)


def test_worminator_models_lists_what_each_model_takes_from_graded_cells(capsys):
    import json

    from worminator.cli import main

    assert main(["models", "--json"]) == 0
    listed = {m["name"]: m for m in json.loads(capsys.readouterr().out)}
    assert listed["lif"]["graded_input_scale"] == 0.1 and listed["busbice"]["graded_input_scale"] is None
    assert listed["izhikevich"]["graded_input_scale"] == 1.0 and listed["graded"]["graded"] is True
