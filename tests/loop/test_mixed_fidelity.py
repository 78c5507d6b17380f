"""Mixed fidelity in one network driving the robot (issue 10; docs/models.md "Mixed fidelity").

hh for the touch-reversal circuit, graded for the ventral-cord motor neurons and the
body-wall muscles they drive, lif elsewhere, on one clock (hh's 0.025 ms), in the closed
loop; and how the families meet, on three-cell networks, against docs/models.md's rules:
an hh spike event reaches a graded cell as an exp current pulse of 2 pA per unit weight
decaying over 5 ms; a graded cell's voltage reaches cells of its own population and,
as a current into their held input, cells of the other populations (a lif cell too).
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.connectome.types import Connectome
from worminator.engine import Simulation, compile_network
from worminator.loop import ClosedLoop, LoopConfig

TOUCH_REVERSAL = "ALM*,AVM,PLM*,AVA*,AVD*,AVB*,PVC*"
# the ventral cord's motor classes and the body-wall muscles: graded synapses act within a
# population only, so the muscles the readout counts run the same model as their inputs
VENTRAL_CORD = "DA*,DB*,DD*,VA*,VB*,VD*,AS[0-9]*"  # AS* would take the amphid ASH, ASI, ... too
MUSCLES = "MDL*,MDR*,MVL*,MVR*"
HH_DT_S = 25e-6


def mixed_network():
    return compile_network(load(), "lif", populations=[("hh", TOUCH_REVERSAL), ("graded", f"{VENTRAL_CORD},{MUSCLES}")],
                           readout="published")


def test_the_issue_mixture_has_its_populations_on_hh_clock():
    net = mixed_network()
    models = {p.model.name: p for p in net.populations}
    assert list(models) == ["hh", "graded", "lif"]
    names = {k: {net.cells[i] for i in p.cells} for k, p in models.items()}
    assert {"ALML", "ALMR", "AVM", "PLML", "PLMR", "AVAL", "AVAR", "AVDL", "AVDR", "AVBL", "AVBR",
            "PVCL", "PVCR"} <= names["hh"]
    assert {"DA1", "VB11", "AS1", "AS11", "VD13", "MDL01", "MVR24"} <= names["graded"]
    assert names["graded"].isdisjoint({"ASHL", "ASHR", "ASEL", "ASIL"})  # sensory: lif
    assert net.dt_s == HH_DT_S  # the finest tick a population needs: hh's
    assert net.steps_per_period(0.2) == 8000
    assert net.readout.variable == "graded"  # the muscles are graded: spike equivalents


def test_the_mixed_network_drives_the_closed_loop_and_run_equals_stepping():
    net = mixed_network()
    config = LoopConfig(n_robots=2, duration_s=0.4, seed=3, model="lif", readout="published")
    loop = ClosedLoop(config, network=net)
    assert loop.brain_steps_per_period == 8000
    start = np.stack([loop.world.x_m.copy(), loop.world.y_m.copy()])
    traj = loop.run()
    assert traj.n_ticks == 2
    assert traj.brain["populations"][0] == {"model": "hh", "cells": 13, "brain_dt_s": HH_DT_S,
                                            "steps_per_period": 8000}
    # the graded muscles' spike equivalents give a motor program, and the robots move
    assert (traj.motor_left[0] > 0).all() and (traj.motor_right[0] > 0).all()
    assert (np.hypot(traj.x_m[-1] - start[0], traj.y_m[-1] - start[1]) > 0.01).all()

    stepped = ClosedLoop(config, network=net)
    for t in range(traj.n_ticks):
        stepped.step()
        np.testing.assert_array_equal(stepped.motor_left, traj.motor_left[t])
        np.testing.assert_array_equal(stepped.motor_right, traj.motor_right[t])
        np.testing.assert_array_equal(stepped.world.x_m, traj.x_m[t])
        np.testing.assert_array_equal(stepped.world.y_m, traj.y_m[t])
    for k in range(len(net.populations)):
        for name, v in loop.sim.population_state(k).items():
            np.testing.assert_array_equal(stepped.sim.population_state(k)[name], v, err_msg=name)


def three_cells(graded_lif_model: str = "lif"):
    """H (hh) -> G (graded) -> L: H driven by an inject electrode, G clamped high by one."""
    worm = Connectome.from_edges([("H", "G", 5.0), ("G", "L", 10.0)], cells=["H", "G", "L"], name="three")
    pops = [("hh", "H"), ("graded", "G")] if graded_lif_model == "lif" else [("hh", "H"), ("graded", "G,L")]
    return compile_network(worm, "lif", populations=pops, readout=None)


def test_an_hh_spike_reaches_a_graded_cell_as_an_exp_current_pulse():
    net = three_cells()
    g_pop = next(k for k, p in enumerate(net.populations) if p.model.name == "graded")
    sim = Simulation(net, 1)
    sim.stimulate("H", mode="inject", value=10.0)  # uA/cm2: H spikes at about 68 Hz
    i_syn, fired = [], []
    for _ in range(1200):  # 30 ms of 0.025 ms steps
        res = sim.step()
        fired.append(bool(res.fired[0, 0]))
        i_syn.append(float(sim.population_state(g_pop)["i_syn"][0, 0]))
    i_syn, fired = np.array(i_syn), np.array(fired)
    t_fire = int(np.flatnonzero(fired)[0])
    assert np.all(i_syn[:t_fire] == 0.0)  # nothing before the first spike event
    # the event's tick: 2 pA per unit weight x w = 5 arrives; then exact decay over 5 ms
    assert i_syn[t_fire] == pytest.approx(10.0, rel=1e-12)
    nxt = int(np.flatnonzero(fired[t_fire + 1:])[0]) + t_fire + 1
    k = np.arange(t_fire, nxt)
    np.testing.assert_allclose(i_syn[k], 10.0 * np.exp(-(k - t_fire) * HH_DT_S * 1e3 / 5.0), rtol=1e-9)


def test_a_graded_cells_voltage_reaches_its_own_population_and_the_others():
    def v_of_l_after_10_ms(net):
        """(model of L, L's membrane potential at the start, after 10 ms of G clamped high)."""
        k = int(net.population_of()[net.index["L"]])
        pop = net.populations[k]
        var = "v" if pop.model.name == "lif" else "v_mv"
        at = int(np.flatnonzero(pop.cells == net.index["L"])[0])
        sim = Simulation(net, 1)
        before = float(sim.population_state(k)[var][0, at])
        sim.stimulate("G", mode="clamp", value=-20.0)  # mV: s(V_G) = 1/(1 + exp(-5)), near 1
        for _ in range(400):
            sim.step()
        return pop.model.name, before, float(sim.population_state(k)[var][0, at])

    # L runs lif: G never fires, but its voltage reaches L across populations as a current
    # (graded_in_scale, lif's 0.1 nA per unit weight; tests/engine/test_graded_across_models.py)
    model, before, after = v_of_l_after_10_ms(three_cells("lif"))
    assert model == "lif" and after > before + 1.0
    # the same edge inside the graded population carries G's voltage: L depolarises
    model, before, after = v_of_l_after_10_ms(three_cells("graded"))
    assert model == "graded" and after > before + 1.0


def test_worminator_run_population_flag_runs_the_mixture_and_replays_it(tmp_path, capsys):
    import json

    from worminator.cli import main

    out = tmp_path / "mixed"
    flags = ["--population", f"hh:{TOUCH_REVERSAL}", "--population", f"graded:{VENTRAL_CORD},{MUSCLES}"]
    assert main(["run", "--model", "lif", *flags, "--robots", "1", "--duration", "0.2", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [p["model"] for p in summary["brain"]["populations"]] == ["hh", "graded", "lif"]
    assert {p["steps_per_period"] for p in summary["brain"]["populations"]} == {8000}
    assert summary["config"]["populations"] == [["hh", TOUCH_REVERSAL], ["graded", f"{VENTRAL_CORD},{MUSCLES}"]]
    capsys.readouterr()
    assert main(["run", "--replay", str(out / "trajectories.parquet")]) == 0  # the stored mixture, identical
    assert "identical" in capsys.readouterr().out


@pytest.mark.parametrize(("value", "said"), [
    ("hh", "--population 'hh': expected MODEL:CELLS"),
    ("nosuch:AVA*", "--population 'nosuch:AVA*': unknown neuron model 'nosuch'"),
    ("hh:NOTACELL", "--population hh:NOTACELL:"),
])
def test_a_bad_population_flag_is_told_naming_the_flag(tmp_path, capsys, value, said):
    from worminator.cli import main

    rc = main(["run", "--model", "lif", "--population", value, "--robots", "1", "--duration", "0.2",
               "--out", str(tmp_path / "r"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and said in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()
