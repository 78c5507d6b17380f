"""The lif model against the analytic solution; fused and general paths agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Schedule, Simulation, compile_network
from worminator.errors import ConfigError

PARAMS = {"tau_m_s": 0.02, "v_rest_mv": -70.0, "v_reset_mv": -75.0, "v_threshold_mv": -54.0,
          "r_m_mohm": 10.0, "refractory_s": 0.004, "weight_scale_mv": 0.5}


def _two_cells():
    return Connectome.from_edges([("A", "B", 3.0)])


def test_membrane_follows_exact_exponential_relaxation():
    net = compile_network(_two_cells(), "lif", params={"lif": PARAMS}, dt_s=1e-3, readout=None)
    sim = Simulation(net, 2)
    sim.stimulate("A", mode="inject", value=1.0, ticks=[0])  # 1 nA held from tick 0 on: v_inf = -60 mV
    rec = sim.run(50)
    t = rec.time_s
    expected = -60.0 + (-70.0 + 60.0) * np.exp(-t / 0.02)
    np.testing.assert_allclose(rec.state[:, 0, 0], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.state[:, 1, 1], -70.0)  # B never receives a spike (A stays sub-threshold)


def test_spike_times_match_the_analytic_period():
    # 2 nA: v_inf = -50 mV > threshold -54 mV. From reset (-75), time to threshold:
    # t* = tau * ln((v_inf - v_reset) / (v_inf - theta)); then refractory, then again.
    p = dict(PARAMS)
    net = compile_network(_two_cells(), "lif", params={"lif": p}, dt_s=1e-4, readout=None)
    sim = Simulation(net, 1)
    sim.stimulate("A", mode="inject", value=2.0, ticks=[0])
    rec = sim.run(2000)
    spikes = np.flatnonzero(rec.fired[:, 0, 0])
    t_first = 0.02 * math.log((-50.0 + 70.0) / (-50.0 + 54.0))  # from rest (-70)
    assert spikes[0] == math.ceil(t_first / 1e-4) - 1  # the tick whose end first crosses
    t_isi = 0.02 * math.log((-50.0 + 75.0) / (-50.0 + 54.0))
    # after a spike the cell is held for round(refractory/dt)-1 ticks, then integrates from v_reset
    held = round(0.004 / 1e-4) - 1
    isi_ticks = held + math.ceil(t_isi / 1e-4)
    assert np.all(np.diff(spikes) == isi_ticks)
    # B receives 3 * 0.5 mV per spike of A, in the tick A fires
    vb = rec.state[:, 0, 1]
    k = spikes[0]
    assert vb[k] - (-70 + (vb[k - 1] + 70) * math.exp(-1e-4 / 0.02)) == pytest.approx(1.5)


def test_fused_and_general_paths_agree_on_a_random_network():
    rng = np.random.default_rng(2)
    n = 40
    pre, post = rng.integers(0, n, 300), rng.integers(0, n, 300)
    c = Connectome([f"c{i}" for i in range(n)], pre, post, rng.normal(2.0, 3.0, 300))
    net = compile_network(c, "lif", params={"lif": {**PARAMS, "weight_scale_mv": 2.0}}, readout=None)
    events = [(t, int(rng.integers(0, n)), int(rng.integers(0, 3))) for t in range(200) for _ in range(3)]
    recs = []
    for fused in (True, False):
        sim = Simulation(net, 3, fused=fused)
        recs.append(sim.run(200, Schedule.from_events(events, net.index)))
    np.testing.assert_array_equal(recs[0].fired, recs[1].fired)
    np.testing.assert_allclose(recs[0].state, recs[1].state, atol=1e-9)
    assert recs[0].fired.sum() > 50


def test_bad_parameters_are_reported():
    with pytest.raises(ConfigError, match="tau_m_s"):
        compile_network(_two_cells(), "lif", params={"lif": {"tau_m_s": -1}})
    with pytest.raises(ConfigError, match="unknown lif parameter"):
        compile_network(_two_cells(), "lif", params={"lif": {"tau": 1}})


@pytest.mark.parametrize("batch", [3, 20, 70])
def test_fused_kernels_with_active_masks_equal_the_general_path(batch):
    """Closed-loop stepping: per-instance electrodes and idle instances, rows and lane kernels."""
    rng = np.random.default_rng(batch)
    n = 50
    pre, post = rng.integers(0, n, 400), rng.integers(0, n, 400)
    c = Connectome([f"c{i}" for i in range(n)], pre, post, rng.normal(3.0, 4.0, 400))
    net = compile_network(c, "lif", params={"lif": {**PARAMS, "weight_scale_mv": 2.0}},
                          readout=(["c0", "c1", "c2"], ["c3", "c4"]))
    fused, general = Simulation(net, batch), Simulation(net, batch, fused=False)
    spikes = 0
    for _ in range(120):
        fire = rng.random((batch, n)) < 0.08
        active = rng.random(batch) < 0.6
        a = fused.step(fire, active=active)
        b = general.step(fire, active=active)
        np.testing.assert_array_equal(a.fired, b.fired)
        spikes += int(a.fired.sum())
        np.testing.assert_array_equal(a.motor_left, b.motor_left)
        np.testing.assert_array_equal(a.motor_right, b.motor_right)
    np.testing.assert_allclose(fused.state, general.state, atol=1e-9)
    assert spikes > 100
