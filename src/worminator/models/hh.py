"""hh: Hodgkin & Huxley's (1952) squid-axon point neuron with conductance synapses.

    c_m dv/dt = g_na m^3 h (e_na - v) + g_k n^4 (e_k - v) + g_l (e_l - v) + i_in
    dx/dt = q (alpha_x(v) (1 - x) - beta_x(v) x)          for the gates x = m, h, n
    q = 3 ** ((celsius - 6.3) / 10)

Units per membrane area, as NEURON's ``hh`` mechanism and Brian2's HH example state them:
v in mV, t in ms, conductances in mS/cm2, c_m in uF/cm2, currents (``i_in``, ``i_ext``)
in uA/cm2. The rate functions are NEURON's ``hh.mod`` (v measured from 0 mV, rest near
-65 mV), with its ``vtrap`` at the removable singularities of alpha_m and alpha_n.

Integration over one step dt (0.025 ms by default, NEURON's default dt): the gates first,
exactly for the v at the start of the step (Rush & Larsen 1978: x <- x_inf + (x - x_inf)
exp(-dt / tau_x)); then v exactly for the new gates and ``i_in`` held over the step
(exponential Euler: v <- v_inf + (v - v_inf) exp(-dt g_total / c_m)). Both are stable at
any dt; the error is first order in dt.

Spike events for synaptic transmission: a cell fires when v reaches ``v_spike_mv`` (0 mV)
from below; v is not reset, and the ``latch`` state (1 after a spike) blocks another event
until v falls back below ``v_spike_mv`` (the refractoriness of the crossing, not of the
membrane). Synapses are conductances (``Conductance`` with the sign of the weight picking
the channel): a positive net weight w arriving in a tick adds ``weight_scale * w`` mS/cm2
to ``g_syn`` (reversal 0 mV), a negative one ``weight_scale * -w`` to ``g_inh`` (reversal
-80 mV); both decay with tau_syn_ms (5 ms).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from worminator.models.contract import (
    Conductance,
    ModelSpec,
    Param,
    Spiking,
    Stage,
    StateVar,
    register_spec,
)
from worminator.models.vector_exp import pick, vexp

#: the resting potential at which the gates start at their steady state
V_REST_MV = -65.0


# error_model="numpy": a float division by zero gives inf / nan (the branch-free _vtrap
# divides by zero in the lane it does not keep), and no check per division, which would keep
# LLVM from vectorising the composed kernel's cell loop
_JIT = dict(cache=True, inline="always", error_model="numpy")
#: exp(-1.5) and exp(0.5): alpha_n's and beta_h's exponentials from alpha_m's (same v)
_EXP_M1_5 = math.exp(-1.5)
_EXP_0_5 = math.exp(0.5)
#: ln 3 / 10: the temperature factor 3 ** ((celsius - 6.3) / 10) as exp((celsius - 6.3) ln 3 / 10)
_LN3_10 = math.log(3.0) / 10.0
#: the rate exponents' divisors as multipliers (a multiply is a quarter of a division's latency
#: on the cell's dependency chain; the product is within an ulp of the quotient)
_INV_10 = 1.0 / 10.0
_INV_720 = 1.0 / 720.0


@njit(**_JIT)
def _scaled_vtrap10(c, x, e):
    """c * x / (exp(x / 10) - 1) given e = exp(x / 10), with its limit c (10 - x / 2) near
    x = 0 (NEURON's hh.mod ``vtrap``); c is taken into the numerator (c * x is ready before
    e, so the chain from e is a subtract and a divide). Branch-free: both computed, one
    selected."""
    return pick(abs(x) < 1e-5, c * (10.0 - 0.5 * x), (c * x) / (e - 1.0))


@njit(**_JIT)
def rates(v_mv):
    """(alpha_m, beta_m, alpha_h, beta_h, alpha_n, beta_n) in 1/ms at 6.3 C.

    Two exponentials per v, not six (vexp: see models/vector_exp.py). exp(-(v+40)/10) is
    its own (alpha_m's and alpha_n's ``e - 1`` cancel near their singularities: an error of
    e there is magnified), and exp(-(v+55)/10), exp(-(v+35)/10) are it times exp(-1.5) and
    exp(0.5). The other three are powers of f = exp(-(v+65)/720): exp(-(v+65)/80) = f^9,
    exp(-(v+65)/20) = f^36, exp(-(v+65)/18) = f^40 (five squarings, three multiplies: a
    power multiplies f's relative error, ~40 x 1.7 ulp: 2e-14 relative at most, no
    cancellation after them; tests/models/test_hh_rates.py asserts 1e-13). ``-40 - v`` is
    ``-(v + 40)`` (the same rounding; only the sign of a zero differs, which vtrap's limit
    does not see)."""
    x_m = -40.0 - v_mv
    e10 = vexp(x_m * _INV_10)
    f = vexp((v_mv + 65.0) * -_INV_720)
    f2 = f * f
    f4 = f2 * f2
    f8 = f4 * f4
    f32 = (f8 * f8) * (f8 * f8)
    alpha_m = _scaled_vtrap10(0.1, x_m, e10)
    beta_m = 4.0 * (f32 * f8)
    alpha_h = 0.07 * (f32 * f4)
    beta_h = 1.0 / (e10 * _EXP_0_5 + 1.0)
    alpha_n = _scaled_vtrap10(0.01, -55.0 - v_mv, e10 * _EXP_M1_5)
    beta_n = 0.125 * (f8 * f)
    return alpha_m, beta_m, alpha_h, beta_h, alpha_n, beta_n


@njit(**_JIT)
def _gate(x, alpha, beta, minus_dt_q):
    """Rush-Larsen: the gate's exact solution over dt for rates held at alpha, beta
    (``minus_dt_q`` = -dt_ms * q, formed once for the three gates, off their chains)."""
    total = alpha + beta
    x_inf = alpha / total
    return x_inf + (x - x_inf) * vexp(minus_dt_q * total)


@njit(**_JIT)
def gates(v_mv, m, h, n, latch, i_in, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius, v_spike_mv, dt_ms):
    """The step's first stage: the gates exactly at the old v (Rush-Larsen)."""
    # 3 ** ((celsius - 6.3) / 10) as an exp (libm's pow would keep the loop scalar): exactly
    # 1.0 at the classic temperature (vexp(0.0) is 1.0)
    q = vexp((celsius - 6.3) * _LN3_10)
    minus_dt_q = -dt_ms * q
    a_m, b_m, a_h, b_h, a_n, b_n = rates(v_mv)
    m = _gate(m, a_m, b_m, minus_dt_q)
    h = _gate(h, a_h, b_h, minus_dt_q)
    n = _gate(n, a_n, b_n, minus_dt_q)
    return v_mv, m, h, n, latch


@njit(**_JIT)
def membrane(v_mv, m, h, n, latch, i_in, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius, v_spike_mv,
             dt_ms):
    """The step's second stage: v exactly for the new gates (exponential Euler), the latch."""
    g_na_open = (g_na * (m * m)) * (m * h)
    n2 = n * n
    g_k_open = (g_k * n2) * n2
    g_total = g_na_open + g_k_open + g_l
    v_inf = (g_na_open * e_na_mv + g_k_open * e_k_mv + g_l * e_l_mv + i_in) / g_total
    v_mv = v_inf + (v_mv - v_inf) * vexp((-dt_ms / c_m) * g_total)
    # back below the crossing level: the next upward crossing is an event
    latch = pick(v_mv < v_spike_mv, 0.0, latch)
    return v_mv, m, h, n, latch


@njit(**_JIT)
def step(v_mv, m, h, n, latch, i_in, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius, v_spike_mv, dt_ms):
    """One step of dt_ms: gates exactly at the old v, then v exactly for the new gates (the
    two stages, in order: ``ModelSpec.step_stages``).

    Branch-free, every exp a vexp, so that the composed kernel's loop over cells vectorises.
    The vectorised loop is bound by the latency of one cell's chain (v -> rates -> gates ->
    v, three vexp in series), so what depends on parameters only (-dt q, -dt / c_m) is formed
    off that chain and the products are associated for a short one."""
    v_mv, m, h, n, latch = gates(v_mv, m, h, n, latch, i_in, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m,
                                 celsius, v_spike_mv, dt_ms)
    return membrane(v_mv, m, h, n, latch, i_in, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius,
                    v_spike_mv, dt_ms)


@njit(cache=True, inline="always")
def threshold(v_mv, m, h, n, latch, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius, v_spike_mv):
    return v_mv >= v_spike_mv and latch == 0.0


@njit(cache=True, inline="always")
def reset(v_mv, m, h, n, latch, g_na, g_k, g_l, e_na_mv, e_k_mv, e_l_mv, c_m, celsius, v_spike_mv):
    # no reset of the membrane: the spike runs its course; only the crossing is latched
    return v_mv, m, h, n, 1.0


def _steady(gate: int):
    """Rest value of a gate: x_inf at V_REST_MV (the same at every temperature)."""

    def rest(params):
        a = rates.py_func(V_REST_MV)
        alpha, beta = a[2 * gate], a[2 * gate + 1]
        return np.full(params["g_na"].size, alpha / (alpha + beta))

    return rest


SPEC = ModelSpec(
    name="hh",
    doc="Hodgkin-Huxley 1952 squid axon (NEURON's hh rates), conductance synapses; "
        "Rush-Larsen gates + exponential Euler v, dt 0.025 ms",
    state=(StateVar("v_mv", "mV", V_REST_MV, "membrane potential"),
           StateVar("m", "1", _steady(0), "sodium activation"),
           StateVar("h", "1", _steady(1), "sodium inactivation"),
           StateVar("n", "1", _steady(2), "potassium activation"),
           StateVar("latch", "1", 0.0, "1 from a spike event until v falls below v_spike_mv")),
    params=(Param("g_na", "mS/cm2", 120.0, "peak sodium conductance"),
            Param("g_k", "mS/cm2", 36.0, "peak potassium conductance"),
            Param("g_l", "mS/cm2", 0.3, "leak conductance"),
            Param("e_na_mv", "mV", 50.0, "sodium reversal potential"),
            Param("e_k_mv", "mV", -77.0, "potassium reversal potential"),
            Param("e_l_mv", "mV", -54.3, "leak reversal potential"),
            Param("c_m", "uF/cm2", 1.0, "membrane capacitance"),
            Param("celsius", "degC", 6.3, "temperature (rates scale by 3 ** ((celsius - 6.3) / 10))"),
            Param("v_spike_mv", "mV", 0.0, "upward crossing that is a spike event")),
    step=step,
    spiking=Spiking(threshold, reset),
    # 0.05 mS/cm2 per unit weight: at -65 mV a unit excitatory weight gives a 3.25 uA/cm2
    # current decaying over 5 ms; the bundled connectome's sensory electrodes then reach
    # its motor neurons (HH's rheobase is about 2.3 uA/cm2 for a step)
    synapse=Conductance(var="v_mv", tau_syn_ms=5.0, e_rev_mv=0.0, e_rev_inh_mv=-80.0, weight_scale=0.05,
                        unit="mS/cm2"),
    display_range=(-80.0, 40.0),
    random_range=(-70.0, -60.0),
    current_unit="uA/cm2",
    default_dt_s=25e-6,
    source="Hodgkin AL, Huxley AF (1952) J Physiol 117:500-544; rates as NEURON's hh.mod",
    # the step is three vexp in series per cell, bound by their latency: three vectors of
    # cells in flight (same bits as 0 or 2). One thread, C. elegans graph, 300 steps, B=64
    # (benchmarks/models_vs_brian2.py's input), rates with two vexp and vexp without its
    # edge selects: 2 -> 3 gave 154 -> 129 ms CPU, 4 129 ms (more spills), 6 and 8 slower
    vector_interleave=3,
    # the composed kernel's free path runs each stage as its own loop over a row of cells
    # (same operations, same bits): B=64 as above, 3 alternating rounds, 120.6 -> 116.4 ms
    step_stages=(Stage(gates, ("m", "h", "n")), Stage(membrane, ("v_mv", "latch"))),
)

MODEL = register_spec(SPEC)


def _guard_kernel_cache() -> None:
    # the rate functions compile in vector_exp's vexp; numba's cache keys on this file only
    from worminator import kernel_cache

    sources = [kernel_cache.module_path(m) for m in ("models.hh", "models.vector_exp")]
    kernel_cache.refresh([step, gates, membrane, rates, _gate, _scaled_vtrap10], sources, ("hh",), "hh")


_guard_kernel_cache()
