"""hh's step with vexp (models/vector_exp.py) against the same scheme with libm's exp, and
its composed cell loop vectorised.

Bounds stated before measuring (the lead's decision for issue 10: a vector exp may change
hh's last bits): a cell driven by a 10 uA/cm2 step for 100 ms (4000 steps of 0.025 ms)
spikes at the same steps as with libm's exp, and its v trace is within 1e-9 mV RMS (and
1e-8 mV at any step) of libm's (measured: 1.5e-12 mV RMS, 2e-11 mV at most).
"""

from __future__ import annotations

import math
import platform

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Simulation, compile_network, composer
from worminator.models.hh import SPEC, V_REST_MV

N_STEPS = 4000
DT_MS = 0.025
V_RMS_BOUND_MV = 1e-9
V_MAX_BOUND_MV = 1e-8


def _libm_trace(i_in):
    """The hh step as written before vexp (six rate exps, math.exp), in plain Python."""
    def vtrap(x, y):
        return y * (1.0 - x / y / 2.0) if abs(x / y) < 1e-6 else x / (math.exp(x / y) - 1.0)

    def rates(v):
        return (0.1 * vtrap(-(v + 40.0), 10.0), 4.0 * math.exp(-(v + 65.0) / 18.0),
                0.07 * math.exp(-(v + 65.0) / 20.0), 1.0 / (math.exp(-(v + 35.0) / 10.0) + 1.0),
                0.01 * vtrap(-(v + 55.0), 10.0), 0.125 * math.exp(-(v + 65.0) / 80.0))

    def gate(x, a, b):
        x_inf = a / (a + b)
        return x_inf + (x - x_inf) * math.exp(-DT_MS * (a + b))

    p = {q.name: q.default for q in SPEC.params}
    r = rates(V_REST_MV)
    v, m, h, n = V_REST_MV, r[0] / (r[0] + r[1]), r[2] / (r[2] + r[3]), r[4] / (r[4] + r[5])
    vs, fired, latch = [], [], 0.0
    for _ in range(N_STEPS):
        a_m, b_m, a_h, b_h, a_n, b_n = rates(v)
        m, h, n = gate(m, a_m, b_m), gate(h, a_h, b_h), gate(n, a_n, b_n)
        g_na = p["g_na"] * m * m * m * h
        n2 = n * n
        g_k = p["g_k"] * n2 * n2
        g = g_na + g_k + p["g_l"]
        v_inf = (g_na * p["e_na_mv"] + g_k * p["e_k_mv"] + p["g_l"] * p["e_l_mv"] + i_in) / g
        v = v_inf + (v - v_inf) * math.exp(-DT_MS * g / p["c_m"])
        latch = 0.0 if v < p["v_spike_mv"] else latch
        fired.append(v >= p["v_spike_mv"] and latch == 0.0)
        latch = 1.0 if fired[-1] else latch
        vs.append(v)
    return np.array(vs), np.array(fired)


def _ours(i_in):
    none = np.zeros(0, np.int64)
    net = compile_network(Connectome(["c0"], none, none, np.zeros(0)), "hh", readout=None, dt_s=DT_MS * 1e-3)
    sim = Simulation(net, 1)
    sim.record("c0")
    sim.stimulate("c0", mode="inject", value=i_in, ticks=[0])
    rec = sim.run(N_STEPS)
    return rec.state[:, 0, 0].astype(np.float64), rec.fired[:, 0, 0]


def test_vexp_step_spikes_at_the_same_steps_and_v_within_bounds_of_libm():
    v_ref, fired_ref = _libm_trace(10.0)
    v, fired = _ours(10.0)
    assert fired_ref.sum() >= 6
    np.testing.assert_array_equal(np.flatnonzero(fired), np.flatnonzero(fired_ref))
    diff = v - v_ref
    assert float(np.sqrt(np.mean(diff ** 2))) < V_RMS_BOUND_MV
    assert float(np.abs(diff).max()) < V_MAX_BOUND_MV


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="x86-64 machine code")
def test_hh_fused_cell_loop_is_vectorised_without_libm_exp(tmp_path, monkeypatch):
    monkeypatch.setenv("WORMINATOR_KERNEL_DIR", str(tmp_path))
    monkeypatch.setattr(composer, "_MEMO", {})
    kernels = composer.compose(SPEC)
    assert kernels.path.parent == tmp_path  # compiled here, not loaded from a cache
    net = compile_network(Connectome(["a", "b"], np.array([0]), np.array([1]), np.array([2.0])), "hh",
                          readout=None)
    monkeypatch.setattr(net.populations[0].model, "_kernels", kernels)
    Simulation(net, 2).run(20, record=False)
    asm = "\n".join(kernels.run_range.inspect_asm().values())
    assert not [ln for ln in asm.splitlines() if "call" in ln and "exp" in ln], "libm exp is called"
    # the step's ~150 multiplies packed (4 doubles a ymm on AVX2): at LLVM's default limit of
    # runtime alias checks the loop stayed scalar (no packed multiply at all)
    packed = len([w for w in asm.split() if w in ("mulpd", "vmulpd")])
    assert packed >= 100, f"run_range's cell loop is not vectorised ({packed} packed multiplies)"
