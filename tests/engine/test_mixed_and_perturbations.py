"""Mixing models in one network; perturbations on the compiled network; recordings on disk."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Recording, Schedule, Simulation, compile_network
from worminator.errors import ConfigError, SelectionError


def test_mixed_network_equals_its_parts_when_disconnected(busbice_connectome):
    """busbice worm plus an unconnected lif circuit: each part behaves as if run alone."""
    c = busbice_connectome
    rng = np.random.default_rng(0)
    lif_cells = [f"XL{i}" for i in range(10)]
    extra_pre, extra_post = rng.integers(0, 10, 30) + c.n_cells, rng.integers(0, 10, 30) + c.n_cells
    mixed = Connectome(
        c.cells + tuple(lif_cells),
        np.concatenate([c.pre, extra_pre]), np.concatenate([c.post, extra_post]),
        np.concatenate([c.weight, rng.uniform(5, 10, 30)]),
    )
    lif_params = {"lif": {"weight_scale_mv": 1.0}}
    net = compile_network(mixed, "busbice", populations=[("lif", "XL*")], params=lif_params)
    assert [p.model.name for p in net.populations] == ["lif", "busbice"]
    events = [(t, "ADFL") for t in range(40)] + [(t, "XL0") for t in range(0, 40, 2)] + [(t, "XL1") for t in range(40)]
    rec = Simulation(net, 2).run(40, Schedule.from_events(events, net.index))

    worm = Simulation(compile_network(c), 2).run(40, Schedule.from_events([e for e in events if e[1] == "ADFL"], c.index))
    np.testing.assert_array_equal(rec.state[:, :, : c.n_cells], worm.state)
    np.testing.assert_array_equal(rec.motor_left, worm.motor_left)

    own = mixed.pre >= c.n_cells
    alone = Connectome(lif_cells, mixed.pre[own] - c.n_cells, mixed.post[own] - c.n_cells, mixed.weight[own])
    lif_net = compile_network(alone, "lif", params=lif_params, readout=None)
    lif_rec = Simulation(lif_net, 2).run(40, Schedule.from_events([e for e in events if e[1] != "ADFL"], lif_net.index))
    np.testing.assert_allclose(rec.state[:, :, c.n_cells:], lif_rec.state)
    assert lif_rec.fired.sum() > 0


def test_busbice_cell_drives_lif_cell_and_back():
    # B (busbice) fires when |acc| > 30; its weight 4 lands on L (lif) as 4 * 2 mV.
    c = Connectome.from_edges([("B", "L", 4), ("L", "B", 20)])
    net = compile_network(c, "busbice", populations=[("lif", "L")],
                          params={"lif": {"weight_scale_mv": 2.0, "v_rest_mv": 0.0, "v_reset_mv": 0.0,
                                          "v_threshold_mv": 7.0, "tau_m_s": 1e9, "refractory_s": 0.0}},
                          readout=None)
    sim = Simulation(net, 1)
    sim.stimulate("B", mode="inject", value=31, ticks=[0])
    rec = sim.run(3)
    # tick 0: B fires (31) and resets; L integrates (no leak) then receives 8 mV -> 8 (> 7 fires next tick)
    # tick 1: L fires (8 > 7), resets to 0, and delivers 20 to B: B = 20.
    np.testing.assert_allclose(rec.state[:, 0], [[0, 8], [20, 0], [20, 0]], atol=1e-6)
    np.testing.assert_array_equal(rec.fired[:, 0], [[True, False], [False, True], [False, False]])


def test_perturbations_keep_indices_and_change_behaviour(busbice_connectome):
    c = busbice_connectome
    net = compile_network(c)
    ablated = net.remove_cells("VD*,DD*,AVL,DVB,RIS,RME*")
    assert ablated.cells == net.cells
    gone = ablated.removed
    assert gone.sum() == 13 + 6 + 1 + 1 + 1 + 4
    assert not np.any(gone[ablated.pre] | gone[ablated.post])
    assert ablated.n_edges < net.n_edges
    no_gap = net.remove_edges(synapse_class="electrical")
    assert no_gap.n_edges == net.n_edges  # this reference graph has only chemical edges
    lesion = net.remove_edges(pre="AVAL", post="AVBL")
    assert lesion.n_edges == net.n_edges - int(np.any((net.pre == c.index["AVAL"]) & (net.post == c.index["AVBL"])))
    doubled = net.scale_edges(2.0, pre="ADFL")
    m = net.pre == c.index["ADFL"]
    np.testing.assert_array_equal(doubled.weight[m], 2 * net.weight[m])
    np.testing.assert_array_equal(doubled.weight[~m], net.weight[~m])
    assert "scale_edges" in doubled.perturbations[-1]
    with pytest.raises(ConfigError):
        net.replace_weights(np.ones(3))
    with pytest.raises(SelectionError, match="did you mean"):
        net.remove_cells("AVAX")

    sched = Schedule.from_events([(t, n) for t in range(60) for n in ("ADFL", "ADFR", "ASGL", "ASGR")], c.index)
    base = Simulation(net, 1).run(60, sched)
    abl = Simulation(ablated, 1).run(60, sched)
    assert not np.array_equal(base.motor_left, abl.motor_left)
    assert not abl.fired[:, 0, gone].any()

    sim = Simulation(net, 1)
    sim.run(10, sched)
    sim.set_network(ablated)  # live: state kept, cells now inert
    assert sim.tick == 10
    after = sim.run(50, sched.shifted(0))
    assert not after.fired[:, 0, gone].any()


def test_recording_selection_save_and_load(tmp_path, busbice_connectome):
    sim = Simulation(compile_network(busbice_connectome), 3)
    sim.record("AVA*")
    sim.record("MDL07")
    sim.stimulate("nose-touch" if "nose-touch" in busbice_connectome.groups() else "FLPL,FLPR", ticks=range(5))
    rec = sim.run(12)
    assert rec.cells == ("AVAL", "AVAR", "MDL07")
    assert rec.state.shape == (12, 3, 3)
    np.testing.assert_allclose(rec.time_s, (np.arange(12) + 1) * sim.network.dt_s)
    path = rec.save(tmp_path / "rec.npz")
    back = Recording.load(path)
    assert back.cells == rec.cells
    np.testing.assert_array_equal(back.state, rec.state)
    np.testing.assert_array_equal(back.motor_left, rec.motor_left)
    rec.save(tmp_path / "rec.parquet")
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "rec.parquet")
    assert table.num_rows == 36 and "AVAL" in table.column_names


def test_schedule_csv_errors_name_file_and_line(tmp_path, busbice_connectome):
    net = compile_network(busbice_connectome)
    p = tmp_path / "s.csv"
    p.write_text("tick,neuron\n0,ADFL\n1,ADFX\n")
    with pytest.raises(SelectionError, match=r"s.csv:3: unknown cell 'ADFX'.*did you mean.*ADFL"):
        Schedule.from_csv(p, net)
    p.write_text("tick,neuron\nzero,ADFL\n")
    with pytest.raises(ConfigError, match=r"s.csv:2: tick 'zero' is not an integer"):
        Schedule.from_csv(p, net)
    p.write_text("when,who\n")
    with pytest.raises(ConfigError, match="header"):
        Schedule.from_csv(p, net)
    with pytest.raises(ConfigError, match="cannot read"):
        Schedule.from_csv(tmp_path / "missing.csv", net)


def test_ablation_never_leaks_into_the_network_it_came_from(busbice_connectome):
    net = compile_network(busbice_connectome)
    before = {k: v.copy() for k, v in net.populations[0].params.items()}
    ablated = net.remove_cells("DD*,VD*")
    Simulation(ablated, 2).run(5)
    for k, v in net.populations[0].params.items():
        np.testing.assert_array_equal(v, before[k])
    assert not ablated.populations[0].params["can_fire"][ablated.removed].any()
    sched = Schedule.from_events([(t, "ADFL") for t in range(40)], busbice_connectome.index)
    fresh = Simulation(net, 1).run(40, sched)
    sim = Simulation(net, 1)
    sim.set_network(ablated)
    sim.set_network(net)  # toggled back: behaves exactly like a fresh simulation
    sim.reset()
    np.testing.assert_array_equal(sim.run(40, sched).state, fresh.state)
