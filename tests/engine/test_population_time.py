"""Per-population time steps (issue 10, "Time"; docs/models.md "Time"): a population at its
own step equals the same cells run alone at that step where nothing couples it to the rest,
the run records each population's step and steps per period, and steps that do not fit are
told as errors naming the population or the flag."""

from __future__ import annotations

import json

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Simulation, compile_network
from worminator.errors import ConfigError

# two uncoupled pairs: A -> B runs izhikevich at 1 ms, C -> D lif-exp at 0.5 ms
WORM = Connectome.from_edges([("A", "B", 12.0), ("C", "D", 12.0)], cells=["A", "B", "C", "D"], name="pairs")
DRIVE = {"A": 10.0, "C": 12.0}  # held input currents (mV/ms, mV): both cells spike regularly


def drive(sim: Simulation) -> None:
    """Hold the drive currents in every population's i_ext (no electrode: the same input
    whatever the population's step)."""
    for k, pop in enumerate(sim.network.populations):
        for name, value in DRIVE.items():
            at = np.flatnonzero(pop.cells == sim.network.index[name])
            sim.population_state(k)["i_ext"][:, at] = value


def local_state(sim: Simulation, cells: list[str]) -> tuple[int, dict[str, np.ndarray]]:
    """(population, its state arrays restricted to ``cells``) of the population of cells[0]."""
    net = sim.network
    k = int(net.population_of()[net.index[cells[0]]])
    at = [int(np.flatnonzero(net.populations[k].cells == net.index[c])[0]) for c in cells]
    return k, {n: v[:, at] for n, v in sim.population_state(k).items() if v.ndim == 2 and n != "delay_ring"}


def test_a_population_at_half_the_step_equals_it_alone_at_that_step_where_uncoupled():
    mixed = compile_network(WORM, "izhikevich", populations=[("lif-exp", "C,D@dt=0.5ms")], readout=None)
    assert mixed.dt_s == 5e-4  # the engine ticks at the finest step
    steps = {p.model.name: (p.dt_s, p.every, float(p.params["dt_s"][0])) for p in mixed.populations}
    assert steps == {"lif-exp": (5e-4, 1, 5e-4), "izhikevich": (1e-3, 2, 1e-3)}
    n_slow = 300  # 300 ms
    sim = Simulation(mixed, 2)
    drive(sim)
    rec = sim.run(2 * n_slow)

    fast = Simulation(compile_network(WORM, "lif-exp", dt_s=5e-4, readout=None), 2)
    drive(fast)
    rec_fast = fast.run(2 * n_slow)
    slow = Simulation(compile_network(WORM, "izhikevich", dt_s=1e-3, readout=None), 2)
    drive(slow)
    rec_slow = slow.run(n_slow)

    cd, ab = [2, 3], [0, 1]
    # C, D: every engine tick is one of their steps: the same spikes and state, bit for bit
    np.testing.assert_array_equal(rec.fired[:, :, cd], rec_fast.fired[:, :, cd])
    np.testing.assert_array_equal(rec.state[:, :, cd], rec_fast.state[:, :, cd])
    for name, v in local_state(fast, ["C", "D"])[1].items():
        np.testing.assert_array_equal(local_state(sim, ["C", "D"])[1][name], v, err_msg=name)
    # A, B: one step per two ticks, on the second; they hold their state in between
    np.testing.assert_array_equal(rec.fired[1::2][:, :, ab], rec_slow.fired[:, :, ab])
    assert not rec.fired[0::2][:, :, ab].any()
    np.testing.assert_array_equal(rec.state[1::2][:, :, ab], rec_slow.state[:, :, ab])
    np.testing.assert_array_equal(rec.state[2::2][:, :, ab], rec_slow.state[:-1, :, ab])
    for name, v in local_state(slow, ["A", "B"])[1].items():
        np.testing.assert_array_equal(local_state(sim, ["A", "B"])[1][name], v, err_msg=name)
    # the check has teeth: both pairs spike, B and D through their synapses
    assert rec_slow.fired[:, :, 1].sum() > 3 and rec_fast.fired[:, :, 3].sum() > 3


def test_a_coarse_population_receives_what_arrived_over_its_step_at_its_step():
    """A (fine, fired by electrode on the first of the coarse cell's two ticks) -> B
    (coarse): B's jump arrives at its step, once."""
    worm = Connectome.from_edges([("A", "B", 2.0)], cells=["A", "B"], name="ab")
    net = compile_network(worm, "izhikevich", populations=[("izhikevich", "A@dt=0.5ms"), ("izhikevich", "B",
                                                                                          1e-3)], readout=None)
    assert [p.every for p in net.populations] == [1, 2]
    sim = Simulation(net, 1)
    k, before = local_state(sim, ["B"])
    sim.step(fire=np.array([[True, False]]))  # engine tick 0: B does not step
    assert local_state(sim, ["B"])[1]["v_mv"][0, 0] == before["v_mv"][0, 0]
    sim.step()  # tick 1, B's step: its integration, then the weight that arrived at tick 0
    alone = Simulation(compile_network(Connectome.from_edges([("A", "B", 2.0)], cells=["A", "B"]), "izhikevich",
                                       dt_s=1e-3, readout=None), 1)
    alone.step(fire=np.array([[True, False]]))
    assert local_state(sim, ["B"])[1]["v_mv"][0, 0] == alone.population_state(0)["v_mv"][0, 1]
    assert alone.population_state(0)["v_mv"][0, 1] > before["v_mv"][0, 0] + 3.0  # 3 mV x 2 arrived


def test_lif_in_a_mixture_integrates_over_its_own_step():
    """lif beside hh used to integrate 1 ms per 0.025 ms tick: it now gets the step it runs at."""
    net = compile_network(WORM, "lif", populations=[("hh", "A,B")], readout=None)
    assert {p.model.name: float(p.params["dt_s"][0]) for p in net.populations} == {"hh": 25e-6, "lif": 25e-6}
    net = compile_network(WORM, "lif", populations=[("hh", "A,B@dt=0.025ms")], readout=None)
    assert {p.model.name: (p.every, float(p.params["dt_s"][0])) for p in net.populations} == {
        "hh": (1, 25e-6), "lif": (40, 1e-3)}


def test_the_brain_time_record_has_each_populations_step_and_steps_per_period():
    net = compile_network(WORM, "izhikevich", populations=[("lif-exp", "C,D@dt=0.5ms")], readout=None)
    assert net.population_steps_per_period(0.2) == (400, 200)
    assert net.brain_time(0.2) == {"shared_clock": False, "engine_dt_s": 5e-4, "populations": [
        {"model": "lif-exp", "cells": 2, "brain_dt_s": 5e-4, "steps_per_period": 400},
        {"model": "izhikevich", "cells": 2, "brain_dt_s": 1e-3, "steps_per_period": 200}]}


@pytest.mark.parametrize(("populations", "kw", "said"), [
    ([("lif-exp", "C,D@dt=0.3ms")], {}, "izhikevich (the cells no population claims): its step 1 ms is not a whole "
                                         "number of the network's finest step 0.3 ms"),
    ([("lif-exp", "C,D@dt=fast")], {}, "population lif-exp: 'C,D@dt=fast': time step 'fast' is not a number"),
    ([("lif-exp", "C,D", -1.0)], {}, "dt_s must be positive"),
    ([("busbice", "C,D@dt=2ms")], {"model": "busbice"}, "busbice alone ticks once per closed-loop period"),
])
def test_steps_that_do_not_fit_are_told(populations, kw, said):
    with pytest.raises(ConfigError) as err:
        compile_network(WORM, kw.get("model", "izhikevich"), populations=populations, readout=None)
    assert said in str(err.value)


def test_a_period_that_is_not_a_whole_number_of_a_populations_steps_is_told():
    net = compile_network(WORM, "izhikevich", populations=[("lif-exp", "C,D@dt=3ms")], readout=None)
    with pytest.raises(ConfigError, match="not a whole number of the lif-exp population's 3 ms steps"):
        net.steps_per_period(0.2)


def test_worminator_run_records_each_populations_step_and_replays(tmp_path, capsys):
    from worminator.cli import main

    out = tmp_path / "r"
    assert main(["run", "--model", "lif", "--population", "izhikevich:AVA*,AVB*@dt=0.5ms", "--robots", "1",
                 "--duration", "0.4", "--out", str(out), "--no-progress"]) == 0
    brain = json.loads((out / "summary.json").read_text())["brain"]
    assert brain["shared_clock"] is False and brain["engine_dt_s"] == 5e-4
    assert [(p["model"], p["brain_dt_s"], p["steps_per_period"]) for p in brain["populations"]] == [
        ("izhikevich", 5e-4, 400), ("lif", 1e-3, 200)]
    capsys.readouterr()
    assert main(["run", "--replay", str(out / "trajectories.parquet")]) == 0
    assert "identical" in capsys.readouterr().out


@pytest.mark.parametrize(("value", "said"), [
    ("izhikevich:AVA*@dt=3ms", "not a whole number of the izhikevich population's 3 ms steps"),
    ("izhikevich:AVA*@dt=0ms", "--population izhikevich: 'AVA*@dt=0ms': time step '0ms' must be positive"),
    ("izhikevich:AVA*@dt=often", "--population izhikevich: 'AVA*@dt=often': time step 'often' is not a number"),
])
def test_a_bad_population_step_is_told_naming_the_flag(tmp_path, capsys, value, said):
    from worminator.cli import main

    rc = main(["run", "--model", "lif", "--population", value, "--robots", "1", "--duration", "0.2",
               "--out", str(tmp_path / "r"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and said in err and "Traceback" not in err, err


def test_busbice_keeps_one_tick_per_period_beside_lif_when_given_the_period_as_its_step():
    from worminator.loop import ClosedLoop, LoopConfig

    config = LoopConfig(n_robots=1, duration_s=0.4, seed=1, model="lif",
                        populations=(("lif", "AVA*,AVB*"), ("busbice", "*@dt=200ms")))
    loop = ClosedLoop(config)
    assert [(p.model.name, p.every) for p in loop.network.populations] == [("lif", 1), ("busbice", 200)]
    traj = loop.run()
    assert [(p["model"], p["brain_dt_s"], p["steps_per_period"]) for p in traj.brain["populations"]] == [
        ("lif", 1e-3, 200), ("busbice", 0.2, 1)]
    assert loop.sim.tick == 400


def test_an_idle_instance_keeps_nothing_of_what_arrived_for_a_coarse_population():
    worm = Connectome.from_edges([("A", "B", 2.0)], cells=["A", "B"], name="ab")
    net = compile_network(worm, "izhikevich", populations=[("izhikevich", "A@dt=0.5ms")], readout=None)
    sim = Simulation(net, 2)
    # tick 0: A fires by electrode in both instances, but instance 1 is idle
    sim.step(fire=np.array([[True, False], [True, False]]), active=np.array([True, False]))
    sim.step()  # tick 1: B's step in both
    quiet = Simulation(net, 1)
    quiet.step()
    quiet.step()
    k, b_v = local_state(sim, ["B"])
    _, b_quiet = local_state(quiet, ["B"])
    assert b_v["v_mv"][1, 0] == b_quiet["v_mv"][0, 0]  # the idle instance received nothing
    assert b_v["v_mv"][0, 0] > b_quiet["v_mv"][0, 0] + 3.0  # the active one took A's weight
