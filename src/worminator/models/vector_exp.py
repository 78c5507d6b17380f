"""exp(x) in plain double arithmetic, so that LLVM's loop vectoriser can pack it.

numba compiles ``math.exp`` to a call of libm's scalar ``exp`` per element: a loop that calls
it stays scalar. numba's way to a vector exp is Intel's SVML, but it needs an llvmlite built
against an SVML-patched LLVM; the llvmlite 0.50 wheel (LLVM 22) is not
(``llvmlite.binding.config.has_svml`` is False, ``numba -s``: "llvmlite Using SVML Patched
LLVM: False"), so with ``intel-cmplr-lib-rt`` installed numba still leaves SVML unused
(``numba/__init__.py``, ``_try_enable_svml``). SVML would also pick its code by the CPU at
run time, so results could differ between machines.

:func:`vexp` is the classic Cody-Waite reduction (fdlibm's split of ln 2) and Cephes'
rational form on |r| <= ln(2)/2 (Moshier's coefficients: a handful of multiplies and adds
and one division, 1.65x faster here than a degree-13 Taylor polynomial; the denominator in
Estrin's form, for a shorter dependency chain: see :func:`vexp`), with the power of two
built from the bits of a rounded double, in two factors so that the result under- and
overflows as IEEE arithmetic does. Only adds, multiplies, integer adds and shifts, selects
and a round to the nearest integer (exact; ``vroundpd`` with SSE4.1, libm's ``rint`` on a
plain SSE2 target, the same number): no FMA contraction and no CPU-dependent result, so the
same bits scalar or packed, on every x86-64 (and on SSE2, AVX2 or AVX-512 alike). Error: within 2 ulp (1.7 measured) of
the correctly rounded exp on [-745, 709.78] (``tests/models/test_vector_exp.py``); libm's is within 1.
inf for x > 709.78, +0.0 for x < -745.13, NaN for NaN.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic

LOG2E = 1.4426950408889634
#: ln 2 in two parts (fdlibm's ln2_hi / ln2_lo): k * LN2_HI is exact for |k| < 2^20
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
#: 1.5 * 2^52: adding it rounds a double below 2^51 to an integer held in the low bits
SHIFTER = 6755399441055744.0
X_MAX = 709.782712893384  # log(DBL_MAX)
X_MIN = -745.1332191019412  # log of half the smallest subnormal: below it exp rounds to 0
#: the clamp: 2^k of X_HI overflows, of X_LO underflows to 0 (as exp above X_MAX, below X_MIN)
X_HI = 710.0
X_LO = -746.0
#: Cephes' exp: exp(r) = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)) on |r| <= ln(2)/2
P0, P1, P2 = 1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1
Q0, Q1, Q2, Q3 = 3.00198505138664455042e-6, 2.52448340349684104192e-3, 2.27265548208155028766e-1, 2.0


@intrinsic
def _f64_bits(typingctx, x):
    """The IEEE bits of a float64 as an int64 (a bitcast)."""
    if x != types.float64:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _bits_f64(typingctx, k):
    """The float64 whose IEEE bits are the int64 ``k`` (a bitcast)."""
    if k != types.int64:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@intrinsic
def _rint(typingctx, x):
    """The float64 integer nearest to x, ties to even (LLVM's ``rint``: one ``vroundpd`` where
    SSE4.1 is there; (x + SHIFTER) - SHIFTER rounds the same for |x| < 2^51)."""
    if x != types.float64:
        return None

    def codegen(context, builder, sig, args):
        fn = builder.module.declare_intrinsic("llvm.rint", [ir.DoubleType()])
        return builder.call(fn, [args[0]])

    return types.float64(types.float64), codegen


@intrinsic
def pick(typingctx, cond, if_true, if_false):
    """``if_true if cond else if_false`` as one LLVM select of two float64 (no branch)."""
    if not (isinstance(cond, types.Boolean) and if_true == types.float64 and if_false == types.float64):
        return None

    def codegen(context, builder, sig, args):
        return builder.select(args[0], args[1], args[2])

    return types.float64(cond, types.float64, types.float64), codegen


@njit(cache=True, inline="always", error_model="numpy")
def vexp(x):
    """exp(x) for a float64 x, branch-free (see the module docstring).

    Written for a short dependency chain (hh's step runs three vexp in series per cell, and
    its vectorised cell loop is bound by that latency, not by the number of operations):
    Q(rr) in Estrin's form, the factor 2 of 2 px / (Q - px) taken into the
    numerator (px + px: exact, the same quotient), and the first power of two too.

    The edges without selects of their own: x is clamped to [X_LO, X_HI] (-746, 710), just
    outside [X_MIN, X_MAX], where k is -1076..1024 and 2^k1 2^k2 stay normal factors; the
    product then overflows to inf above X_MAX and rounds to +0.0 below X_MIN as IEEE
    arithmetic does (exp there is past the overflow threshold, or below half the smallest
    subnormal, by far more than the polynomial's 2 ulp). The same bits as clamping to
    [X_MIN, X_MAX] and selecting inf and 0.0 (5.2 M arguments compared, the edges' neighbours
    included), four operations fewer per exp (hh's cell loop: ~8% of its CPU time)."""
    xc = pick(x < X_LO, X_LO, pick(x > X_HI, X_HI, x))
    y = xc * LOG2E
    t = y + SHIFTER  # k = round(x / ln 2) in t's low bits (off the chain: the scale)
    kf = _rint(y)  # k as a double: (t - SHIFTER), one rounding instead of an add and a subtract
    k = _f64_bits(t) - _f64_bits(SHIFTER)
    r = (xc - kf * LN2_HI) - kf * LN2_LO
    rr = r * r
    rr2 = rr * rr
    px = r * ((P0 * rr + P1) * rr + P2)
    qx = (Q0 * rr + Q1) * rr2 + (Q2 * rr + Q3)
    # 2^k as 2^k1 * 2^k2, both normal for every k of the clamped range (-1075..1024): the
    # first product is exact, the second rounds once (a subnormal or inf as IEEE gives it).
    # s1 (1 + 2 px / d) as s1 + (s1 2 px) / d: the same bits (a power of two scales exactly,
    # the quotient included), with s1's multiply off the chain that ends in the division
    k1 = k >> 1
    s1 = _bits_f64((k1 + 1023) << 52)
    # (s1 + s1) px is s1 (px + px) (both exact), with the doubling off the chain
    return (s1 + ((s1 + s1) * px) / (qx - px)) * _bits_f64((k - k1 + 1023) << 52)
