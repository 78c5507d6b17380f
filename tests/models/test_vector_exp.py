"""models/vector_exp.vexp: libm-grade exp in arithmetic LLVM can pack (hh's exponentials).

Bounds stated before measuring: within 2 ulp of exp computed in extended precision
(numpy's longdouble, 64-bit significand on x86-64) over the whole finite range, libm's
answers at the edges (inf above log(DBL_MAX), 0 below the smallest subnormal's log, NaN for
NaN, exactly 1 at 0), and the same bits in a vectorised loop as called one at a time.
"""

from __future__ import annotations

import math
import platform

import numpy as np
import pytest
from numba import njit

from worminator.models.vector_exp import vexp

pytestmark = pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                                reason="needs an extended-precision longdouble for the reference")


@njit(cache=False, error_model="numpy")
def _exp_all(x, out):
    for i in range(x.size):  # vectorised by LLVM (see the last test)
        out[i] = vexp(x[i])


def _ulp_error(x):
    out = np.empty_like(x)
    _exp_all(x, out)
    ref = np.exp(x.astype(np.longdouble))
    spacing = np.spacing(ref.astype(np.float64))
    return np.abs((out.astype(np.longdouble) - ref) / spacing).astype(np.float64), out


@pytest.mark.parametrize("lo, hi", [(-1.0, 1.0), (-60.0, 60.0), (-708.0, 709.7), (-745.0, -708.0)])
def test_within_two_ulp_of_the_exact_exp(lo, hi):
    x = np.random.default_rng(0).uniform(lo, hi, 200_000)
    err, _ = _ulp_error(x)
    assert err.max() <= 2.0, f"max error {err.max():.3f} ulp at x = {x[err.argmax()]!r}"


def test_edges_as_libm():
    x = np.array([0.0, -0.0, 709.78, 709.79, 710.0, np.inf, -745.13, -745.14, -800.0, -np.inf, 1e-300, -1e-300])
    out = np.empty_like(x)
    _exp_all(x, out)
    expected = np.array([math.exp(v) if v < 709.79 else math.inf for v in x[:5]] + [math.inf] +
                        [math.exp(v) for v in x[6:9]] + [0.0, 1.0, 1.0])
    np.testing.assert_array_equal(out, expected)
    nan = np.empty(1)
    _exp_all(np.array([np.nan]), nan)
    assert np.isnan(nan[0])


def test_packed_loop_gives_the_bits_of_single_calls():
    x = np.random.default_rng(1).uniform(-50.0, 50.0, 1001)
    out = np.empty_like(x)
    _exp_all(x, out)
    single = np.array([vexp(v) for v in x])  # one call each: the scalar code
    np.testing.assert_array_equal(out.view(np.int64), single.view(np.int64))


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="x86-64 machine code")
def test_a_loop_of_vexp_is_vectorised():
    asm = "\n".join(_exp_all.inspect_asm().values())
    assert "call" not in "".join(line for line in asm.splitlines() if "exp" in line)  # no libm exp
    packed = len([m for m in asm.split() if m in ("mulpd", "vmulpd")])
    assert packed >= 6, f"vexp's loop is not vectorised ({packed} packed multiplies)"


def test_edges_without_selects_round_as_libm():
    """vexp clamps to [-746, 710] and lets 2^k overflow or underflow (no select of inf or 0):
    every double from just below X_MAX to 710.5 and from -746.5 to just above X_MIN gives
    libm's answer (inf, +0.0, or a finite value within 2 ulp), the neighbours of the edges
    one by one."""
    from worminator.models.vector_exp import X_MAX, X_MIN

    def libm(v):
        try:
            return math.exp(v)
        except OverflowError:
            return math.inf

    steps = np.arange(-3000, 3000)
    x = np.concatenate([X_MAX + steps * np.spacing(X_MAX), X_MIN + steps * np.spacing(X_MIN),
                        np.linspace(709.0, 710.5, 4001), np.linspace(-746.5, -744.0, 4001),
                        np.array([710.0, -746.0, np.nextafter(710.0, 0.0), np.nextafter(-746.0, 0.0)])])
    out = np.empty_like(x)
    _exp_all(x, out)
    ref = np.array([libm(float(v)) for v in x])
    edge = ~np.isfinite(ref) | (ref == 0.0)
    np.testing.assert_array_equal(out[edge], ref[edge])
    assert np.all(np.isfinite(out[~edge])) and np.all(out[~edge] > 0.0)
    err, _ = _ulp_error(x[~edge])
    assert err.max() <= 2.0
    assert np.signbit(out[ref == 0.0]).sum() == 0  # +0.0, not -0.0
