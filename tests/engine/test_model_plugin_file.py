"""Issue 10, section 1: "A neuron model is one file ... Registering it by name is all that
is needed". Brand-new models, each written in ONE file in tmp_path (not shipped), loaded by
path, run through compile_network (alone, mixed, with their own dt_s), Simulation with
every electrode kind, an ablation, the compiled closed loop, the live view's readout and
the ROS brain; `worminator models --json` and `worminator run --model FILE.py` take them.

Each test of a removed name check in engine/ says which one it guards: it failed before
(the new model errored or misbehaved where busbice / lif by name did not).
"""
from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from worminator.connectome import load
from worminator.engine import Simulation, compile_network
from worminator.errors import ConfigError
from worminator.models.base import get_model, load_model_file

#: a contract model: quadratic integrate-and-fire, continuous time, its own parameters
QIF_SOURCE = '''
"""qif-plugin: quadratic integrate-and-fire (a test's model, written as a user would)."""
from numba import njit

from worminator.models.contract import DeltaInput, ModelSpec, Param, Spiking, StateVar, register_spec


@njit(cache=True, inline="always")
def step(v_mv, i_in, v_rest_mv, v_crit_mv, tau_ms, v_peak_mv, v_reset_mv, dt_ms):
    dv = (v_mv - v_rest_mv) * (v_mv - v_crit_mv) / (tau_ms * (v_crit_mv - v_rest_mv)) + i_in
    return (min(v_mv + dt_ms * dv, v_peak_mv),)


@njit(cache=True, inline="always")
def threshold(v_mv, v_rest_mv, v_crit_mv, tau_ms, v_peak_mv, v_reset_mv):
    return v_mv >= v_peak_mv


@njit(cache=True, inline="always")
def reset(v_mv, v_rest_mv, v_crit_mv, tau_ms, v_peak_mv, v_reset_mv):
    return (v_reset_mv,)


SPEC = ModelSpec(
    name="qif-plugin",
    doc="quadratic integrate-and-fire",
    state=(StateVar("v_mv", "mV", -65.0, "membrane potential"),),
    params=(Param("v_rest_mv", "mV", -65.0, "rest"),
            Param("v_crit_mv", "mV", -50.0, "critical potential"),
            Param("tau_ms", "ms", 10.0, "membrane time constant"),
            Param("v_peak_mv", "mV", 20.0, "spike cut-off"),
            Param("v_reset_mv", "mV", -70.0, "reset")),
    step=step,
    spiking=Spiking(threshold, reset),
    synapse=DeltaInput("v_mv", weight_scale=4.0, unit="mV"),
    display_range=(-70.0, 20.0),
    random_range=(-70.0, -55.0),
)
MODEL = register_spec(SPEC)
'''

#: a hand-written model: an integer leaky counter, one update per tick (no time constant),
#: a constructor option ``leak``
TALLY_SOURCE = '''
"""tally-plugin: an integer leaky counter that fires past its threshold (a test's model)."""
from typing import Any, ClassVar

import numpy as np

from worminator.errors import ConfigError
from worminator.models.base import NeuronModel, per_cell, register_model


class TallyParams:
    threshold = 20


class TallyModel(NeuronModel):
    """tally-plugin: integer leaky counter."""

    name: ClassVar[str] = "tally-plugin"
    primary: ClassVar[str] = "count"
    primary_dtype: ClassVar[Any] = np.int64

    def __init__(self, leak: int = 1) -> None:
        self.leak = int(leak)

    def params(self, cells, overrides=None):
        overrides = dict(overrides or {})
        thr = per_cell(overrides.pop("threshold", TallyParams.threshold), len(cells), np.int64, "threshold")
        can_fire = per_cell(overrides.pop("can_fire", True), len(cells), bool, "can_fire")
        if overrides:
            raise ConfigError(f"unknown tally-plugin parameter(s): {', '.join(sorted(overrides))}")
        return {"threshold": thr, "can_fire": can_fire}

    def init_state(self, params, n_instances):
        return {"count": np.zeros((n_instances, params["threshold"].size), np.int64)}

    def fired(self, params, state):
        return params["can_fire"] & (state["count"] > params["threshold"])

    def update(self, params, state, fired, syn_total, syn_after, stim):
        c = state["count"]
        new = c + np.rint(syn_total + stim).astype(np.int64)
        new = new - np.sign(new) * np.minimum(np.abs(new), self.leak)
        c[...] = np.where(fired, 0, new)

    def silenced(self, params, local_index):
        out = dict(params)
        out["can_fire"] = params["can_fire"].copy()
        out["can_fire"][local_index] = False
        return out

    def activity(self, params, state):
        return np.minimum(np.abs(state["count"]) / params["threshold"], 1.0).astype(np.float32)


register_model(TallyModel())
'''

#: a hand-written continuous model nobody in engine/ knows by name: lif's arithmetic under
#: a new name (its dt_s comes from its own parameters)
LIFLIKE_SOURCE = '''
from typing import ClassVar

from worminator.models.base import register_model
from worminator.models.lif import LIFModel


class LifLikeModel(LIFModel):
    """lif-like-plugin: lif under another name."""

    name: ClassVar[str] = "lif-like-plugin"


register_model(LifLikeModel())
'''

#: a busbice variant that changes the step: it must not run on busbice's fused kernels
BUSBICE_VARIANT_SOURCE = '''
from typing import ClassVar

from worminator.models.base import register_model
from worminator.models.busbice import BusbiceModel


class DriftingBusbice(BusbiceModel):
    """busbice-drift-plugin: busbice plus one unit of drift per tick on every cell that can fire."""

    name: ClassVar[str] = "busbice-drift-plugin"
    period_loop: ClassVar[str | None] = None
    step_kernels: ClassVar[str | None] = None

    def update(self, params, state, fired, syn_total, syn_after, stim):
        super().update(params, state, fired, syn_total, syn_after, stim)
        state["acc"][:, params["can_fire"]] += 1


register_model(DriftingBusbice())
'''

SOURCES = {"qif": QIF_SOURCE, "tally": TALLY_SOURCE, "liflike": LIFLIKE_SOURCE, "drift": BUSBICE_VARIANT_SOURCE}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """name -> path of each model file (written once per module; loading is once per
    process). Afterwards the registry is as it was: later tests list the shipped models."""
    from worminator.models import base

    loaded = dict(base._FILES)
    root = tmp_path_factory.mktemp("model_files")
    out = {}
    for key, src in SOURCES.items():
        path = root / f"{key}_model.py"
        path.write_text(textwrap.dedent(src))
        out[key] = str(path)
    yield out
    for key in set(base._FILES) - set(loaded):  # what these files registered, nothing else
        for model in base._FILES.pop(key):
            base._REGISTRY.pop(model.name, None)


@pytest.fixture(scope="module")
def worm():
    return load("celegans")


def test_a_model_file_registers_by_name(files):
    (m,) = load_model_file(files["qif"])
    assert m.name == "qif-plugin" and get_model("qif-plugin") is m and get_model(files["qif"]) is m


def test_a_model_files_parameters_keyed_by_its_path(files, worm):
    """run --model FILE.py --model-param NAME=VALUE keys the parameters by the path."""
    net = compile_network(worm, files["qif"], params={files["qif"]: {"tau_ms": 12.0}})
    assert net.populations[0].params["tau_ms"][0] == 12.0


def test_bad_model_files_are_told_in_one_line(files, tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        get_model(str(tmp_path / "missing.py"))
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(ConfigError, match=r"broken.py.*failed to import: RuntimeError: boom"):
        get_model(str(broken))
    empty = tmp_path / "empty.py"
    empty.write_text("x = 1\n")
    with pytest.raises(ConfigError, match="registers no model"):
        get_model(str(empty))
    clash = tmp_path / "clash.py"
    clash.write_text("from worminator.models.base import register_model\n"
                     "from worminator.models.busbice import BusbiceModel\nregister_model(BusbiceModel())\n")
    with pytest.raises(ConfigError, match="'busbice', a model already known"):
        get_model(str(clash))
    assert type(get_model("busbice")).__name__ == "BusbiceModel"  # the registry is as it was


# -- compile_network: the name checks it had ----------------------------------------------
def test_tick_model_gets_no_dt_s(files, worm):
    """network.py passed dt_s to every model but busbice (isinstance BusbiceModel): a
    tick model's own params() refused it."""
    net = compile_network(worm, files["tally"], readout="motor-neurons")
    (pop,) = net.populations
    assert pop.model.name == "tally-plugin" and "dt_s" not in pop.params
    assert not net.continuous_time and net.steps_per_period(0.2) == 1
    assert net.brain_time(0.2)["populations"][0]["steps_per_period"] == 1


def test_tick_model_alone_refuses_its_own_dt(files, worm):
    """network.py refused a busbice-only network's @dt= by isinstance BusbiceModel."""
    with pytest.raises(ConfigError, match=r"tally-plugin.*needs a continuous-time population"):
        compile_network(worm, files["tally"], populations=[(files["tally"], "AVA*@dt=2ms")])


def test_dt_s_from_a_new_continuous_models_params(files, worm):
    """network.py read the step from params['lif'] or a contract model's only."""
    net = compile_network(worm, files["liflike"], params={"lif-like-plugin": {"dt_s": 5e-4}})
    assert net.dt_s == 5e-4 and net.populations[0].params["dt_s"][0] == 5e-4


def test_constructor_options_through_params(files, worm):
    """network.py built BusbiceModel(order=order) by name; options are the model's own."""
    net = compile_network(worm, files["tally"], params={"tally-plugin": {"leak": 3, "threshold": 7}})
    pop = net.populations[0]
    assert pop.model.leak == 3 and pop.params["threshold"][0] == 7
    assert get_model("tally-plugin").leak == 1  # the registered instance is untouched
    sync = compile_network(worm, "busbice", params={"busbice": {"order": "synchronous"}})
    assert sync.populations[0].model.order == "synchronous"
    assert compile_network(worm, "busbice", order="synchronous").populations[0].model.order == "synchronous"
    with pytest.raises(ConfigError, match="tally-plugin has no option 'order'"):
        get_model("tally-plugin").with_options(order="synchronous")


def test_mixed_with_busbice_and_lif_each_at_its_step(files, worm):
    net = compile_network(worm, "lif", populations=[(files["qif"], "AVA*,AVB*@dt=0.5ms"), ("busbice", "PVC*"),
                                                    (files["tally"], "AVD*")], dt_s=1e-3)
    names = [p.model.name for p in net.populations]
    assert names == ["qif-plugin", "busbice", "tally-plugin", "lif"]
    assert net.dt_s == 5e-4 and [p.every for p in net.populations] == [1, 2, 2, 2]
    sim = Simulation(net, 2, seed=0)
    sim.stimulate("PLM*", ticks=range(0, 40, 4))
    rec = sim.run(60)
    assert rec.fired.any() and np.isfinite(rec.state).all()


# -- Simulation: electrodes, integer state, step kernels ------------------------------------
def test_integer_model_state_stays_integer(files, worm):
    """simulation.py kept int64 state only for isinstance BusbiceModel."""
    net = compile_network(worm, files["tally"], readout="motor-neurons")
    sim = Simulation(net, 2)
    sim.stimulate("PLM*", ticks=range(5))
    rec = sim.run(10)
    assert sim.state.dtype == np.int64 and rec.state.dtype == np.int64
    assert rec.motor_left.dtype == np.int64 and rec.state.any()


def test_a_busbice_variant_runs_its_own_step(files, worm):
    """simulation.py ran busbice's fused kernels for any isinstance BusbiceModel, also a
    subclass that changes the step (its declared step_kernels now decides)."""
    net = compile_network(worm, files["drift"])
    sim = Simulation(net, 2, seed=0)
    ref = Simulation(net, 2, seed=0, fused=False)
    assert sim._fast_path(1, [], []) == "general"
    for s in (sim, ref):
        s.stimulate("PLM*", ticks=[0])
        s.run(15)
    np.testing.assert_array_equal(sim.state, ref.state)
    plain = Simulation(compile_network(worm, "busbice"), 2, seed=0)
    plain.stimulate("PLM*", ticks=[0])
    plain.run(15)
    assert not np.array_equal(sim.state, plain.state)  # the drift is there


@pytest.mark.parametrize("key", ["qif", "tally"])
def test_every_electrode_kind(files, worm, key):
    """fire, inject, clamp and record on a new model; the fused path (where it has one)
    equals the general path bit for bit."""
    net = compile_network(worm, files[key], readout="motor-neurons")
    runs = []
    for fused in (True, False):
        sim = Simulation(net, 3, seed=1, fused=fused)
        sim.stimulate("PLM*", "fire", ticks=range(0, 30, 3))
        sim.stimulate("AVAL", "inject", value=5.0, ticks=range(10))
        sim.stimulate("AVBL", "clamp", value=-60.0 if key == "qif" else 4.0, ticks=range(30))
        sim.record("AVAL,AVBL,PVCL")
        runs.append(sim.run(30))
    fast, slow = runs
    np.testing.assert_array_equal(fast.state, slow.state)
    np.testing.assert_array_equal(fast.fired, slow.fired)
    np.testing.assert_array_equal(fast.motor_left, slow.motor_left)
    assert fast.cells == ("AVAL", "AVBL", "PVCL")
    assert np.all(fast.state[:, :, 1] == (-60.0 if key == "qif" else 4))  # the clamp holds
    silent = Simulation(net, 3, seed=1)
    silent.record("AVAL")
    assert not np.array_equal(silent.run(30).state[:, :, 0], fast.state[:, :, 0])  # the injection acted


@pytest.mark.parametrize("key", ["qif", "tally"])
def test_ablation_silences_a_new_models_cells(files, worm, key):
    net = compile_network(worm, files[key])
    cut = net.remove_cells("AVA*")
    counts = []
    for n in (net, cut):
        sim = Simulation(n, 1)
        sim.stimulate("AVA*", "inject", value=50.0 if key == "qif" else 30.0)
        sim.record("AVA*")
        counts.append(int(sim.run(40).fired.sum()))
    assert counts[0] > 0 and counts[1] == 0


# -- the closed loop, the live view, the ROS brain ---------------------------------------------
def test_compiled_closed_loop_equals_stepping(files):
    from worminator.loop.config import LoopConfig
    from worminator.loop.runner import ClosedLoop

    cfg = LoopConfig(n_robots=3, duration_s=2.0, seed=3, model=files["qif"], random_initial_state=True)
    fast, slow = ClosedLoop(cfg), ClosedLoop(cfg)
    slow.compiled_run = False
    assert fast.sim.period_loop(fast.network.steps_per_period(0.2)) == "contract"

    def no_step(*_a, **_k):
        raise AssertionError("the compiled run called step()")

    fast.step = no_step
    a, b = fast.run(), slow.run()
    for col in ("x_m", "y_m", "heading_rad", "motor_left", "motor_right", "action"):
        np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
    np.testing.assert_array_equal(fast.sim.state, slow.sim.state)
    assert a.brain["populations"][0]["model"] == "qif-plugin"


def test_live_view_reads_a_new_models_state(files):
    from worminator.loop.config import LoopConfig
    from worminator.loop.runner import ClosedLoop
    from worminator.viz.driver import LiveDriver

    loop = ClosedLoop(LoopConfig(n_robots=2, duration_s=10.0, seed=0, model=files["tally"], readout="motor-neurons"))
    driver = LiveDriver(loop, paused=True)
    loop.stimulate("PLM*")
    driver._advance()
    snap = driver.snapshot()
    assert snap.activity.shape == (2, loop.network.n_cells) and snap.activity.dtype == np.float32
    assert snap.activity.max() > 0 and snap.activity.max() <= 1.0
    assert driver.hello()["model"] == files["tally"]


def test_ros_brain_runs_a_new_model(files):
    """The ROS brain steps a model without the fused period loop through Simulation.step."""
    import math

    from worminator.ros.brain import BrainCore
    from worminator.ros.params import BRAIN_PARAMS, resolve

    params = resolve(BRAIN_PARAMS, {"motor_map": "differential", "model": files["qif"], "readout": "motor-neurons"})
    core = BrainCore(params)
    assert core.steps_per_scan == 200 and core.network.populations[0].model.name == "qif-plugin"
    outs = []
    for k in range(20):
        r = np.full(360, 2.0, np.float32)
        r[0] = 0.3 if k % 2 else 2.0
        a = core.on_scan(r, 0.0, math.radians(1), 0.12, 3.5, "base_scan", 0.5 * k)
        core.advance(0.5 * k + 0.4)
        if a is not None:
            outs.append(a.motor_left + a.motor_right)
    assert len(outs) > 5 and sum(outs) > 0


# -- the command line ---------------------------------------------------------------------------
def test_models_json_lists_a_loaded_file(files, capsys):
    from worminator.cli import main

    assert main(["models", "--json", "--load", files["tally"], "--load", files["qif"]]) == 0
    listed = {m["name"]: m for m in json.loads(capsys.readouterr().out)}
    assert "busbice" in listed and listed["qif-plugin"]["kind"] == "contract"
    tally = listed["tally-plugin"]
    assert tally["kind"] == "hand-written" and [p["name"] for p in tally["params"]] == ["threshold"]
    assert tally["options"] == [{"name": "leak", "default": 1}] and tally["time_step"] == "tick"
    assert main(["models", "--load", "/nonexistent/model.py"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_run_with_a_model_file_end_to_end(files, tmp_path, capsys):
    from worminator.cli import main

    out = tmp_path / "run"
    code = main(["run", "--model", files["qif"], "--robots", "2", "--duration", "2", "--no-progress",
                 "--model-param", "tau_ms=12", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["brain"]["populations"][0]["model"] == "qif-plugin"
    assert summary["config"]["model"] == files["qif"]
    code = main(["run", "--model", files["tally"], "--population", f"{files['qif']}:AVA*@dt=0.5ms",
                 "--readout", "motor-neurons", "--robots", "1", "--duration", "1", "--no-progress",
                 "--out", str(tmp_path / "mixed")])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    assert main(["run", "--model", str(tmp_path / "nope.py"), "--duration", "1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "nope.py" in err and "no such file" in err and len(err.splitlines()) == 1


def test_simulate_with_a_model_file_and_options(files, tmp_path, capsys):
    """simulate built BusbiceModel(order, dtype) by name and sized the recording at 8 bytes
    for every other model; --order and --dtype are now the model's own options."""
    from worminator.cli import main

    assert main(["simulate", "--model", files["tally"], "--ticks", "5", "--out", str(tmp_path / "t.npz")]) == 0
    rec = np.load(tmp_path / "t.npz")
    assert rec["state"].dtype == np.int64
    assert main(["simulate", "--dtype", "int32", "--order", "synchronous", "--ticks", "5",
                 "--out", str(tmp_path / "b.npz")]) == 0
    assert np.load(tmp_path / "b.npz")["state"].dtype == np.int32
    capsys.readouterr()
    assert main(["simulate", "--model", files["qif"], "--dtype", "int32", "--ticks", "5",
                 "--out", str(tmp_path / "q.npz")]) == 2
    err = capsys.readouterr().err
    assert "--dtype int32: model qif-plugin has no dtype option" in err
