"""izhikevich: Izhikevich's simple spiking model (Izhikevich 2003, IEEE TNN 14:1569).

    dv/dt = 0.04 v^2 + 5 v + 140 - u + I        (v in mV, t in ms, I in the model's units)
    du/dt = a (b v - u)
    if v >= v_peak (30 mV): v <- c, u <- u + d

Integration: Izhikevich's own scheme from the paper's program, generalised to a step dt_ms:
v takes two Euler half steps of dt/2 (for numerical stability), then u one Euler step of dt
using the new v (at dt = 1 ms exactly the published ``v=v+0.5*(...); v=v+0.5*(...);
u=u+a.*(b.*v-u)``). The threshold is tested on the integrated v, as in the paper's
program (which tests at the start of the next step: the same sequence per cell).

Parameter sets (``preset``), Fig. 2 of the 2003 paper: RS regular spiking, IB intrinsically
bursting, CH chattering, FS fast spiking, LTS low-threshold spiking, TC thalamo-cortical,
RZ resonator. Explicit a, b, c, d override the preset's. A delivered weight w jumps v by
``weight_scale * w`` mV; an inject electrode adds to the held input current I.

Bound (issue 10): each step starts from v bounded to [v_min_mv, v_peak_mv]. A tick's
arrivals on the bundled connectome (|w| up to 37, summed |w| up to 342 into one cell, at
3 mV per unit weight) move v by up to ~1000 mV; from there the quadratic half steps reach
~1e7 mV, u's update takes that v, and v and u ran to inf and NaN within the default closed
loop's first 0.2 s period (AVAL), after which the cell never fired again. A cell pushed to
or past its cut-off integrates from the cut-off (and fires: the paper's program resets any
v >= 30 before it integrates, so it never integrates from above the cut-off either); the
lower bound is NEST's izhikevich ``V_min`` (an absolute lower bound of v), here -100 mV:
below the left root of the v-nullcline at u = I = 0 (-82.66 mV) and every preset's reset c,
so a cell on its own dynamics never meets it, and where a step from it stays bounded. A run
whose v starts every step inside the bounds is unchanged (benchmarks/models_vs_brian2.py
writes the same bound on Brian2's side). weight_scale stays 3 mV: the bound, not a smaller
scale, keeps the loop finite, and at 1 mV the muscles stay silent.
"""

from __future__ import annotations

from numba import njit

from worminator.models.contract import (
    DeltaInput,
    ModelSpec,
    Param,
    Spiking,
    Stage,
    StateVar,
    register_spec,
)

PRESETS = {
    "RS": {"a": 0.02, "b": 0.2, "c": -65.0, "d": 8.0},
    "IB": {"a": 0.02, "b": 0.2, "c": -55.0, "d": 4.0},
    "CH": {"a": 0.02, "b": 0.2, "c": -50.0, "d": 2.0},
    "FS": {"a": 0.1, "b": 0.2, "c": -65.0, "d": 2.0},
    "LTS": {"a": 0.02, "b": 0.25, "c": -65.0, "d": 2.0},
    "TC": {"a": 0.02, "b": 0.25, "c": -65.0, "d": 0.05},
    "RZ": {"a": 0.1, "b": 0.26, "c": -65.0, "d": 2.0},
}


@njit(cache=True, inline="always")
def _half_step(v_mv, u, i_in, dt_ms):
    half = 0.5 * dt_ms
    return v_mv + half * (0.04 * v_mv * v_mv + 5.0 * v_mv + 140.0 - u + i_in)


@njit(cache=True, inline="always")
def bound_and_half_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms):
    """Stage 1 of ``step``: v bounded, then its first half step."""
    # the bound: a tick's arrivals (weight_scale * summed weights, up to ~1000 mV on the
    # bundled connectome) must not start the quadratic half steps far outside the model's
    # range, where v reaches ~1e7 mV and u, updated with it, runs to inf (then NaN)
    v_mv = min(max(v_mv, v_min_mv), v_peak_mv)
    return _half_step(v_mv, u, i_in, dt_ms), u


@njit(cache=True, inline="always")
def second_half_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms):
    """Stage 2 of ``step``: v's second half step."""
    return _half_step(v_mv, u, i_in, dt_ms), u


@njit(cache=True, inline="always")
def recovery_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms):
    """Stage 3 of ``step``: u's Euler step with the new v."""
    return v_mv, u + dt_ms * a * (b * v_mv - u)


@njit(cache=True, inline="always")
def step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms):
    """One step of dt_ms: v bounded to [v_min_mv, v_peak_mv], two half steps of v, then u
    with the new v (the three stages in turn: ``SPEC.step_stages``)."""
    v_mv, u = bound_and_half_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms)
    v_mv, u = second_half_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms)
    return recovery_step(v_mv, u, i_in, a, b, c, d, v_peak_mv, v_min_mv, dt_ms)


@njit(cache=True, inline="always")
def threshold(v_mv, u, a, b, c, d, v_peak_mv, v_min_mv):
    return v_mv >= v_peak_mv


@njit(cache=True, inline="always")
def reset(v_mv, u, a, b, c, d, v_peak_mv, v_min_mv):
    return c, u + d


def _u_rest(params):
    # the paper's program starts at v = -65 mV, u = b v
    return params["b"] * -65.0


SPEC = ModelSpec(
    name="izhikevich",
    doc="Izhikevich 2003 simple model (presets RS IB CH FS LTS TC RZ), Izhikevich's half-step scheme",
    state=(StateVar("v_mv", "mV", -65.0, "membrane potential"),
           StateVar("u", "mV/ms", _u_rest, "recovery variable")),
    params=(Param("a", "1/ms", 0.02, "recovery time scale"),
            Param("b", "1", 0.2, "sensitivity of u to v"),
            Param("c", "mV", -65.0, "after-spike reset of v"),
            Param("d", "mV/ms", 8.0, "after-spike increment of u"),
            Param("v_peak_mv", "mV", 30.0, "spike cut-off (and the upper bound of v at a step's start)"),
            Param("v_min_mv", "mV", -100.0, "lower bound of v at a step's start (NEST's V_min)")),
    step=step,
    # the fused kernel's loops where no cell is refractory: one per stage (composer.py)
    step_stages=(Stage(bound_and_half_step, ("v_mv",)), Stage(second_half_step, ("v_mv",)),
                 Stage(recovery_step, ("u",))),
    spiking=Spiking(threshold, reset),
    # 3 mV per unit weight: the bundled connectome's sensory electrodes then reach its motor
    # neurons and drive a robot (at 1 mV the closed loop's muscles stay silent)
    synapse=DeltaInput("v_mv", weight_scale=3.0, unit="mV"),
    presets=PRESETS,
    default_preset="RS",
    display_range=(-65.0, 30.0),
    random_range=(-70.0, -55.0),
    current_unit="mV/ms",
    source="Izhikevich EM (2003) Simple model of spiking neurons. IEEE Trans Neural Netw 14:1569-1572",
)

MODEL = register_spec(SPEC)
