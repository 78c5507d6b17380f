"""models/hh.py's rate functions and step against the textbook formulas in 50-digit arithmetic.

hh.py forms its rates with three vexp per v (shared exponentials), the exponents' divisors as
multipliers and vtrap's factor in its numerator (a short dependency chain for the vectorised
cell loop); these check that it is still NEURON's hh.mod rates. Bounds stated before
measuring: each rate within 1e-13 relative of the exact value away from the removable
singularities of alpha_m (v = -40 mV) and alpha_n (v = -55 mV); within 1e-8 relative at
and around them (|v - v0| <= 1e-3 mV: ``x / (exp(x / 10) - 1)`` cancels there, in every
double implementation, and hh.mod's own limit ``10 (1 - x / 20)`` takes over at |x| < 1e-5);
one step's gates and v within 1e-12 relative of the exact scheme.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from worminator.models.hh import SPEC, rates, step

mpmath.mp.dps = 50


def _exact_rates(v):
    v = mpmath.mpf(v)

    def vtrap(x, y):  # the exact function (its limit y at x = 0)
        return y if x == 0 else x / (mpmath.exp(x / y) - 1)

    return (0.1 * vtrap(-(v + 40), 10), 4 * mpmath.exp(-(v + 65) / 18), mpmath.mpf("0.07") * mpmath.exp(-(v + 65) / 20),
            1 / (mpmath.exp(-(v + 35) / 10) + 1), mpmath.mpf("0.01") * vtrap(-(v + 55), 10),
            mpmath.mpf("0.125") * mpmath.exp(-(v + 65) / 80))


def _rel(ours, exact):
    return float(abs((mpmath.mpf(ours) - exact) / exact))


def test_rates_within_1e_13_of_the_exact_rates():
    worst = 0.0
    for v in np.linspace(-120.0, 80.0, 457):
        if min(abs(v + 40.0), abs(v + 55.0)) < 1e-2:
            continue
        for ours, exact in zip(rates(float(v)), _exact_rates(float(v)), strict=True):
            worst = max(worst, _rel(ours, exact))
    assert worst <= 1e-13, f"largest relative error {worst:.3g}"


@pytest.mark.parametrize("v0", [-40.0, -55.0])
def test_rates_at_and_around_the_removable_singularities(v0):
    k = 0 if v0 == -40.0 else 4  # alpha_m, alpha_n
    offsets = [0.0] + [s * d for d in (1e-9, 1e-7, 9.9e-7, 1.01e-6, 1e-5, 1e-4, 1e-3) for s in (1.0, -1.0)]
    for dv in offsets:
        ours = rates(v0 + dv)[k]
        assert np.isfinite(ours)
        err = _rel(ours, _exact_rates(v0 + dv)[k])
        assert err <= 1e-8, f"alpha at v = {v0} + {dv}: relative error {err:.3g}"


def test_one_step_within_1e_12_of_the_exact_scheme():
    p = {q.name: q.default for q in SPEC.params}
    dt = mpmath.mpf("0.025")
    for v, m, h, n, i_in in [(-65.0, 0.05, 0.6, 0.32, 0.0), (-50.0, 0.2, 0.4, 0.45, 10.0), (20.0, 0.9, 0.2, 0.7, 3.0)]:
        ours = step(v, m, h, n, 0.0, i_in, p["g_na"], p["g_k"], p["g_l"], p["e_na_mv"], p["e_k_mv"], p["e_l_mv"],
                    p["c_m"], p["celsius"], p["v_spike_mv"], 0.025)
        a_m, b_m, a_h, b_h, a_n, b_n = _exact_rates(v)
        gates = []
        for x, a, b in ((m, a_m, b_m), (h, a_h, b_h), (n, a_n, b_n)):
            x_inf = a / (a + b)
            gates.append(x_inf + (x - x_inf) * mpmath.exp(-dt * (a + b)))
        m1, h1, n1 = gates
        g_na, g_k, g_l = p["g_na"] * m1 ** 3 * h1, p["g_k"] * n1 ** 4, mpmath.mpf(p["g_l"])
        g = g_na + g_k + g_l
        v_inf = (g_na * p["e_na_mv"] + g_k * p["e_k_mv"] + g_l * p["e_l_mv"] + i_in) / g
        v1 = v_inf + (v - v_inf) * mpmath.exp(-dt * g / p["c_m"])
        for got, exact in zip(ours[:4], (v1, m1, h1, n1), strict=True):
            assert _rel(got, exact) <= 1e-12, f"step from v = {v}: {got!r} vs {mpmath.nstr(exact, 20)}"


def test_power_rates_within_1e_13_on_a_dense_grid():
    """beta_m, alpha_h and beta_n are f^40, f^36 and f^9 of one f = exp(-(v + 65) / 720)
    (a power multiplies f's error): within the same 1e-13 relative over a wider, denser
    grid than the test above (measured: 7.1e-15 at most)."""
    worst = 0.0
    for v in np.linspace(-150.0, 100.0, 2003):
        ours, exact = rates(float(v)), _exact_rates(float(v))
        for k in (1, 2, 5):
            worst = max(worst, _rel(ours[k], exact[k]))
    assert worst <= 1e-13, f"largest relative error {worst:.3g}"
