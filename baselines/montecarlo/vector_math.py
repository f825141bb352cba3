"""Branch-free atan2, asin and exp that LLVM can vectorize: the opt-in SIMD closed loop.

Why: glibc's scalar ``atan2`` costs ~25 ns and ``asin`` ~10 ns on this machine. The
analytic law needs three atan2 and one asin per RK4 stage, so the exact closed loop has a
floor of ~80 ns per stage that no restructuring lowers (``python -m baselines.montecarlo.bench``
prints it). These versions are plain float64 arithmetic: the Cephes rational
approximations, with range reduction by selects instead of branches. So a loop over the
lanes of a block compiles to packed SIMD instructions.

They are *not* glibc's functions: results differ from libm by up to 2 units in the last
place (tests/test_vector_math.py checks the bound on about a million inputs). So
everything computed with them is a different, opt-in build (``math_lib="simd"`` in
:func:`baselines.montecarlo.closed_loop.run_closed_loop`), and the default stays bit-identical to
libm. The functions use no fastmath flags: every operation is IEEE, in the order written.
(The simd build's step does allow FMA contraction; see :mod:`baselines.montecarlo.blocks`.)

Domain: finite inputs; NaN and infinities are not handled. ``exp`` flushes results
below 2^-1022 (x < -708.39) to 0 and is accurate for x <= 709.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ssap_env.jit import kernel

__all__ = ["atan2", "asin", "exp"]

# Cephes atan.c: atan(x) = x + x z P(z) / Q(z), z = x^2, |x| <= 0.66 (relative error ~2e-16)
_P0, _P1, _P2, _P3, _P4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1,
                           -7.500855792314704667340e1, -1.228866684490136173410e2,
                           -6.485021904942025371773e1)
_Q0, _Q1, _Q2, _Q3, _Q4 = (2.485846490142306297962e1, 1.650270098316988542046e2,
                           4.328810604912902668951e2, 4.853903996359136964868e2,
                           1.945506571482613964425e2)
_PIO4 = 0.25 * math.pi
_PIO2 = 0.5 * math.pi
# pi/2 - float(pi/2): adding it back keeps pi/2 - r and pi - r exact to ~1 ulp
_MOREBITS = 6.123233995736765886130e-17

# Cephes exp.c: exp(r) = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)), |r| <= ln(2) / 2
_EP0, _EP1, _EP2 = 1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1
_EQ0, _EQ1, _EQ2, _EQ3 = (3.00198505138664455042e-6, 2.52448340349684104192e-3,
                          2.27265548208155028766e-1, 2.00000000000000000009e0)
_C1 = 6.93145751953125e-1  # ln 2 split in two: C1 has few bits, so n C1 is exact
_C2 = 1.42860682030941723212e-6
_LOG2E = 1.4426950408889634073599
_EXP_MIN = -708.39  # below this 2^n is subnormal: the result is flushed to 0
_MAGIC = 6755399441055744.0  # 1.5 * 2^52
_MAGIC_BITS = 0x4338000000000000  # its bit pattern


@intrinsic
def _bits_to_float(typingctx, bits):  # type: ignore[no-untyped-def]
    """The float64 whose IEEE bit pattern is the int64 ``bits`` (a register move, vectorizable)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def _float_to_bits(typingctx, value):  # type: ignore[no-untyped-def]
    """The int64 holding the IEEE bit pattern of the float64 ``value``."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@kernel(inline=True, contract=True)
def _atan_ratio(mn: float, mx: float) -> float:
    """atan(mn / mx) for 0 <= mn <= mx, mx > 0 (Cephes' reduction at 0.66 written as selects).

    Above 0.66 Cephes maps t to (t - 1) / (t + 1) = (mn - mx) / (mn + mx): one division
    instead of two, and no rounding of t in between.
    """
    big = mn > 0.66 * mx
    u = ((mn - mx) if big else mn) / ((mn + mx) if big else mx)
    z = u * u
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    r = u + u * (z * p / q)
    return (_PIO4 + (r + 0.5 * _MOREBITS)) if big else r


@kernel(inline=True, contract=True)
def atan2(y: float, x: float) -> float:
    """Angle of the point (x, y), rad, in [-pi, pi]; see the module docstring."""
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    mn = min(ax, ay)
    r = _atan_ratio(mn, mx) if mx > 0.0 else 0.0
    r = ((_PIO2 - r) + _MOREBITS) if ay > ax else r
    r = ((math.pi - r) + 2.0 * _MOREBITS) if x < 0.0 else r
    return math.copysign(r, y)


@kernel(inline=True, contract=True)
def asin(x: float) -> float:
    """Arcsine, rad, for -1 <= x <= 1: atan2(x, sqrt((1 - x)(1 + x)))."""
    return atan2(x, math.sqrt((1.0 - x) * (1.0 + x)))


@kernel(inline=True, contract=True)
def exp(x: float) -> float:
    """e^x for finite x <= 709; 0 below -708.39 (see the module docstring)."""
    xc = max(x, _EXP_MIN)
    n = np.floor(_LOG2E * xc + 0.5)  # np.floor stays a float: math.floor's int would not vectorize
    r = (xc - n * _C1) - n * _C2
    rr = r * r
    p = r * ((_EP0 * rr + _EP1) * rr + _EP2)
    q = ((_EQ0 * rr + _EQ1) * rr + _EQ2) * rr + _EQ3
    e = 1.0 + 2.0 * (p / (q - p))
    # 2^n from its bits; n's integer comes out of the low bits of n + 1.5 * 2^52 (exact for
    # |n| < 2^51), not from a float -> int conversion, which AVX2 has no packed form of
    n_int = _float_to_bits(n + _MAGIC) - _MAGIC_BITS  # type: ignore[call-arg]
    scale = _bits_to_float((n_int + 1023) << 52)
    return e * scale if x >= _EXP_MIN else 0.0
