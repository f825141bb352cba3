"""Exact coupled body/wheel dynamics and the RK4 integrator (compiled, batched, vectorized).

State row ``x`` (float64, :data:`ssap_env.layout.STATE`): ``q0 q1 q2 q3 | w1 w2 w3 | h1 h2``
-- attitude quaternion of B relative to N (scalar first, see :mod:`ssap_env.attitude`),
body rate in rad/s (body components), wheel momenta relative to the body in N m s.

Equations (paper Eqs. 1-4 with the wheel inertia coupling solved exactly)::

    H_B = J w + S h                                  (total momentum, body comps)
    (J - Jw S S^T) dw/dt = -S g - w x H_B            (g: motor torque on the wheels)
    dh/dt = g - Jw S^T dw/dt                         (so d/dt(h_i + Jw w_i) = g_i)
    dq/dt = 1/2 q (x) (0, w)

A *law* turns the state and a command into the motor torque ``g``: zero-order-hold
motor torque (``mode="torque"``), or a commanded wheel momentum tracked by the wheel
servo of paper Eq. 22 (``mode="momentum"``); the analytic controller of
:mod:`baselines.montecarlo.closed_loop` is a third law built from the same helpers. Every law
goes through :func:`limit_torque`: ``|g_i| <= g_max`` and a wheel at ``|h_i| >= h_max``
is not driven further outward. Laws are evaluated at every RK4 stage.

How the kernel is laid out, and why (issues "The kernel at the machine's limit" and "A first
result in a minute"):

* The physics is written once, as scalar functions of scalars (:func:`body_momentum`,
  :func:`state_derivative`, :func:`servo_torque`, :func:`limit_torque`,
  :func:`rk4_substep`), used by every caller: the env kernel below, the Monte Carlo
  closed loop and the observation-driven policies. No arrays are passed to them, so the
  four RK4 stages live in registers, and there are no out-of-line calls on the hot path.
* They are inlined by LLVM (``forceinline=True``: LLVM's ``alwaysinline``), not by numba
  (``inline="always"``). numba's own inliner copies and re-types the callee's IR at each
  call site, nested inlining multiplies that, and the env step took 100-140 s to compile
  that way; each function is now compiled once and LLVM inlines it in a fraction of a
  second (``python -m ssap_env.compile_times``).
* The env kernel works on *blocks* of :data:`BLOCK` envs gathered into one flat
  structure-of-arrays buffer (``buf[field * BLOCK + lane]``). The innermost loop of
  :func:`integrate_block` runs over the lanes of a block, every access at a constant
  offset from one base pointer, and LLVM vectorizes it: one SIMD lane per env (packed
  AVX2 arithmetic on a Zen 3 core). Its trip count is a run-time value on purpose: with
  the constant ``BLOCK`` LLVM unrolled the loop instead and vectorized nothing. The stage
  loop is written out inside :func:`rk4_substep`, so the per-stage constants (0.5 dt, dt,
  the weights 1, 2, 2, 1) stay visible to the vectorizer.
* The action mode is a run-time argument: LLVM unswitches the lane loop on it (one
  vectorized loop per mode) while numba compiles the substep once.
* Same arithmetic in the same order as the row-by-row kernel it replaced, no
  fastmath, no FMA contraction: results are bit-identical (``tests/test_golden.py``),
  whether a lane runs in a SIMD register or in the loop's scalar remainder.

All public functions take arrays with a leading batch axis; the parameter rows come from
:meth:`ssap_env.params.SpacecraftParams.as_row` (one row per batch element, so the
batch may mix parameter values).
"""

from __future__ import annotations

import math
from typing import cast

import numba
import numpy as np
from numba import prange
from numpy.typing import NDArray

from ssap_env.attitude import qmul
from ssap_env.jit import kernel
from ssap_env.layout import (
    N_PARAMS,
    P_DT,
    P_GMAX,
    P_HMAX,
    P_ITAUH,
    P_J,
    P_JINV,
    P_JW,
    P_MINV,
    STATE,
    STATE_SIZE,
    X_H,
    X_Q,
    X_W,
)

__all__ = [
    "STATE_SIZE",
    "MODES",
    "INTEGRATOR_MODES",
    "increment_command",
    "BLOCK",
    "ROW0",
    "body_momentum",
    "state_derivative",
    "limit_torque",
    "servo_torque",
    "held_law",
    "rk4_point",
    "rk4_sum",
    "rk4_finish",
    "rk4_substep",
    "integrate_block",
    "propagate",
    "total_momentum_inertial",
    "kinetic_energy",
]

FloatArray = NDArray[np.float64]
#: a state (or its derivative) as nine scalars, the form the inlined stage helpers pass around
State9 = tuple[float, float, float, float, float, float, float, float, float]

#: action modes and their kernel codes; every kernel dispatches on these explicitly. The integrator
#: knows only TORQUE and MOMENTUM: an INCREMENT action becomes a momentum command (:func:`increment_command`)
#: when it is issued, and is integrated as one.
MODES = {"torque": 0, "momentum": 1, "increment": 2}
TORQUE, MOMENTUM, INCREMENT = MODES["torque"], MODES["momentum"], MODES["increment"]
#: the modes :func:`propagate` integrates (a command held over an interval)
INTEGRATOR_MODES = {"torque": TORQUE, "momentum": MOMENTUM}

#: 0 as a run-time integer, for the first row or block of a serial call into a shared kernel. numba compiles
#: a separate copy of a callee for each literal argument value (``f(0, n)`` and ``f(lo, n)`` would be two), and
#: a numpy integer global is not a literal
ROW0: int = cast(int, np.intp(0))
#: envs per block (the lanes of the SIMD loop): 16 float64 lanes = four AVX2 or two AVX-512 registers per quantity
BLOCK = 16

# Block buffer fields (each BLOCK floats): the state, the held command, the parameters
# the stage needs, and the step accumulators.
B_X = 0
B_U = B_X + STATE_SIZE
B_J1, B_J2, B_J3, B_JW, B_GMAX, B_HMAX = B_U + 2, B_U + 3, B_U + 4, B_U + 5, B_U + 6, B_U + 7
B_MI1, B_MI2, B_MI3, B_JI1, B_JI2, B_ITAU = B_U + 8, B_U + 9, B_U + 10, B_U + 11, B_U + 12, B_U + 13
B_ACC = B_U + 14
#: step accumulators: [int |g1| dt, int |g2| dt, int |g|^2 dt, torque-limit flag, momentum-limit flag]
N_ACC = 5
B_FIELDS = B_ACC + N_ACC
BUFFER_SIZE = B_FIELDS * BLOCK


# ----------------------------------------------------------------------------- the physics, once
@kernel(inline=True)
def increment_command(h: float, a: float, gmax: float, hmax: float, tau_h: float, period: float) -> float:
    """Momentum command of an ``"increment"`` action a in [-1, 1]: clip(h + a^3 g_max (2 tau_h + period), +-h_max).

    The wheel drive adds the increment to its own wheel's momentum h when the command
    arrives. At |a| = 1 the servo's torque stays at g_max for the whole period (the gap
    g_max (2 tau_h + period) never closes below 2 g_max tau_h, a demand of 2 g_max that
    the small Jw coupling term cannot pull under the limit), so a = +-1 is as strong as
    any momentum command; the cube gives the fine steps near a = 0 that the paper's
    0.01 deg/s needs (a = 0.1 is 4.5e-5 N m s at the defaults). a = 0 holds the wheel.
    """
    u = h + a * a * a * gmax * (2.0 * tau_h + period)
    return min(hmax, max(-hmax, u))


@kernel(inline=True)
def body_momentum(w1: float, w2: float, w3: float, h1: float, h2: float, j1: float, j2: float,
                  j3: float) -> tuple[float, float, float]:
    """Total angular momentum in body components, H_B = J w + S h, N m s."""
    return j1 * w1 + h1, j2 * w2 + h2, j3 * w3


@kernel(inline=True)
def limit_torque_each(h1: float, h2: float, g1: float, g2: float, gm1: float, gm2: float,
                      hmax: float) -> tuple[float, float, float, float]:
    """Actuator limits with a torque limit per wheel (gm1, gm2); returns (g1, g2, torque_limited, momentum_limited).

    ``torque_limited`` is 1.0 when a wheel's torque is at its limit |g_i| = gm_i
    (clipped there, or commanded exactly there as a full torque-mode action is);
    ``momentum_limited`` when a wheel at |h_i| >= h_max was stopped from going further.
    Per-wheel limits serve the realistic path (faults, torque-speed curve).
    """
    tsat = 0.0
    if g1 >= gm1:
        g1, tsat = gm1, 1.0
    elif g1 <= -gm1:
        g1, tsat = -gm1, 1.0
    if g2 >= gm2:
        g2, tsat = gm2, 1.0
    elif g2 <= -gm2:
        g2, tsat = -gm2, 1.0
    hsat = 0.0
    if (h1 >= hmax and g1 > 0.0) or (h1 <= -hmax and g1 < 0.0):
        g1, hsat = 0.0, 1.0
    if (h2 >= hmax and g2 > 0.0) or (h2 <= -hmax and g2 < 0.0):
        g2, hsat = 0.0, 1.0
    return g1, g2, tsat, hsat


@kernel(inline=True)
def limit_torque(h1: float, h2: float, g1: float, g2: float, gmax: float,
                 hmax: float) -> tuple[float, float, float, float]:
    """:func:`limit_torque_each` with the same torque limit g_max on both wheels."""
    return limit_torque_each(h1, h2, g1, g2, gmax, gmax, hmax)


@kernel(inline=True)
def servo_torque(w1: float, w2: float, w3: float, h1: float, h2: float, hdot1: float, hdot2: float,
                 j1: float, j2: float, j3: float, jw: float, ji1: float, ji2: float) -> tuple[float, float]:
    """Motor torque that makes dh/dt equal (hdot1, hdot2) exactly, before limits.

    With dh/dt prescribed the body obeys J dw/dt = -S dh/dt - w x H_B, and then
    g = dh/dt + Jw S^T dw/dt (docs/errata.md item 4: g_em = hdot_cmd + Jw dw/dt).
    ``ji1, ji2`` = 1/J1, 1/J2.
    """
    hb1, hb2, hb3 = body_momentum(w1, w2, w3, h1, h2, j1, j2, j3)
    wd1 = (-hdot1 - (w2 * hb3 - w3 * hb2)) * ji1
    wd2 = (-hdot2 - (w3 * hb1 - w1 * hb3)) * ji2
    return hdot1 + jw * wd1, hdot2 + jw * wd2


@kernel(inline=True)
def state_derivative(x: State9, g1: float, g2: float, j1: float, j2: float, j3: float, jw: float, mi1: float,
                     mi2: float, mi3: float) -> State9:
    """dx/dt (a 9-tuple) of the state 9-tuple ``x`` for the (already limited) motor torque (g1, g2).

    ``mi1..mi3`` = 1 / diag(J - Jw S S^T), the coupled inertia solved exactly.
    """
    w1, w2, w3 = x[X_W], x[X_W + 1], x[X_W + 2]
    hb1, hb2, hb3 = body_momentum(w1, w2, w3, x[X_H], x[X_H + 1], j1, j2, j3)
    wd1 = (-g1 - (w2 * hb3 - w3 * hb2)) * mi1
    wd2 = (-g2 - (w3 * hb1 - w1 * hb3)) * mi2
    wd3 = (-(w1 * hb2 - w2 * hb1)) * mi3
    qd0, qd1, qd2, qd3 = qmul(x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3], 0.0, w1, w2, w3)
    return 0.5 * qd0, 0.5 * qd1, 0.5 * qd2, 0.5 * qd3, wd1, wd2, wd3, g1 - jw * wd1, g2 - jw * wd2


@kernel(inline=True)
def held_law(x: State9, u1: float, u2: float, mode: int, j1: float, j2: float, j3: float, jw: float, gmax: float,
             hmax: float, ji1: float, ji2: float, itau: float) -> tuple[float, float, float, float]:
    """Motor torque and limit flags of a held command at state ``x``: ``MOMENTUM`` (servo, Eq. 22) or ``TORQUE``."""
    h1, h2 = x[X_H], x[X_H + 1]
    if mode == MOMENTUM:
        g1, g2 = servo_torque(x[X_W], x[X_W + 1], x[X_W + 2], h1, h2, (u1 - h1) * itau, (u2 - h2) * itau,
                              j1, j2, j3, jw, ji1, ji2)
    else:
        g1, g2 = u1, u2
    return limit_torque_each(h1, h2, g1, g2, gmax, gmax, hmax)


# RK4, one step = four stages; each caller writes its stages out (the torque law differs) as
#     xs = rk4_point(x, k, c); (torque law at xs); k = state_derivative(xs, ...); s = rk4_sum(s, k, w)
# with (c, w) = (0, 1), (dt/2, 2), (dt/2, 2), (dt, 1), the first stage at x itself with s = RK4_ZERO,
# and finishes with rk4_finish(x, s, dt).
RK4_ZERO: State9 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@kernel(inline=True)
def rk4_point(x: State9, k: State9, c: float) -> State9:
    """Stage state x + c k (9-tuples)."""
    return (x[0] + c * k[0], x[1] + c * k[1], x[2] + c * k[2], x[3] + c * k[3], x[4] + c * k[4],
            x[5] + c * k[5], x[6] + c * k[6], x[7] + c * k[7], x[8] + c * k[8])


@kernel(inline=True)
def rk4_sum(s: State9, k: State9, w: float) -> State9:
    """Weighted sum of the stage derivatives, s + w k (9-tuples)."""
    return (s[0] + w * k[0], s[1] + w * k[1], s[2] + w * k[2], s[3] + w * k[3], s[4] + w * k[4],
            s[5] + w * k[5], s[6] + w * k[6], s[7] + w * k[7], s[8] + w * k[8])


@kernel(inline=True)
def rk4_finish(x: State9, s: State9, dt: float) -> State9:
    """x + dt/6 s, with the quaternion renormalized (RK4 does not keep its norm)."""
    d6 = dt / 6.0
    q0, q1, q2, q3 = x[0] + d6 * s[0], x[1] + d6 * s[1], x[2] + d6 * s[2], x[3] + d6 * s[3]
    n = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return (q0 * n, q1 * n, q2 * n, q3 * n, x[4] + d6 * s[4], x[5] + d6 * s[5], x[6] + d6 * s[6],
            x[7] + d6 * s[7], x[8] + d6 * s[8])


@kernel(inline=True)
def rk4_substep(x: State9, u1: float, u2: float, mode: int, dt: float, j1: float, j2: float, j3: float, jw: float,
                gmax: float, hmax: float, mi1: float, mi2: float, mi3: float, ji1: float, ji2: float,
                itau: float, e1: float, e2: float, e3: float, ft: float,
                fh: float) -> tuple[State9, float, float, float, float, float]:
    """One RK4 step of the state 9-tuple ``x`` with a held command, the stages written out.

    ``e1, e2, e3, ft, fh`` are the running accumulators of the env step: the RK4
    quadrature of int |g1| dt, int |g2| dt, int |g|^2 dt is added to them stage by
    stage (in that order, so that sums round as they always have), and the two limit
    flags take the max over the stages. Returns (new state, e1, e2, e3, ft, fh).
    """
    c = 0.5 * dt
    wq1 = 1.0 * dt / 6.0
    wq2 = 2.0 * dt / 6.0
    # stage 1, at x
    g1, g2, f1, f2 = held_law(x, u1, u2, mode, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
    ft, fh = max(ft, f1), max(fh, f2)
    k = state_derivative(x, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3)
    s = rk4_sum(RK4_ZERO, k, 1.0)
    e1, e2, e3 = e1 + wq1 * abs(g1), e2 + wq1 * abs(g2), e3 + wq1 * (g1 * g1 + g2 * g2)
    # stage 2
    xs = rk4_point(x, k, c)
    g1, g2, f1, f2 = held_law(xs, u1, u2, mode, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
    ft, fh = max(ft, f1), max(fh, f2)
    k = state_derivative(xs, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3)
    s = rk4_sum(s, k, 2.0)
    e1, e2, e3 = e1 + wq2 * abs(g1), e2 + wq2 * abs(g2), e3 + wq2 * (g1 * g1 + g2 * g2)
    # stage 3
    xs = rk4_point(x, k, c)
    g1, g2, f1, f2 = held_law(xs, u1, u2, mode, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
    ft, fh = max(ft, f1), max(fh, f2)
    k = state_derivative(xs, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3)
    s = rk4_sum(s, k, 2.0)
    e1, e2, e3 = e1 + wq2 * abs(g1), e2 + wq2 * abs(g2), e3 + wq2 * (g1 * g1 + g2 * g2)
    # stage 4
    xs = rk4_point(x, k, dt)
    g1, g2, f1, f2 = held_law(xs, u1, u2, mode, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
    ft, fh = max(ft, f1), max(fh, f2)
    k = state_derivative(xs, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3)
    s = rk4_sum(s, k, 1.0)
    e1, e2, e3 = e1 + wq1 * abs(g1), e2 + wq1 * abs(g2), e3 + wq1 * (g1 * g1 + g2 * g2)
    return rk4_finish(x, s, dt), e1, e2, e3, ft, fh


# ----------------------------------------------------------------------------- blocked SoA integrator
@kernel(inline=True)
def gather_block(buf: FloatArray, lo: int, count: int, x: FloatArray, p: FloatArray) -> None:
    """Copy ``count`` (<= BLOCK) state and parameter rows from ``lo`` into lanes 0.. of the block buffer.

    The accumulators start at zero; the caller fills the command lanes ``B_U``.
    """
    for lane in range(count):
        i = lo + lane
        for j in range(STATE_SIZE):
            buf[(B_X + j) * BLOCK + lane] = x[i, j]
        pi = p[i]
        buf[B_J1 * BLOCK + lane] = pi[P_J]
        buf[B_J2 * BLOCK + lane] = pi[P_J + 1]
        buf[B_J3 * BLOCK + lane] = pi[P_J + 2]
        buf[B_JW * BLOCK + lane] = pi[P_JW]
        buf[B_GMAX * BLOCK + lane] = pi[P_GMAX]
        buf[B_HMAX * BLOCK + lane] = pi[P_HMAX]
        buf[B_MI1 * BLOCK + lane] = pi[P_MINV]
        buf[B_MI2 * BLOCK + lane] = pi[P_MINV + 1]
        buf[B_MI3 * BLOCK + lane] = pi[P_MINV + 2]
        buf[B_JI1 * BLOCK + lane] = pi[P_JINV]
        buf[B_JI2 * BLOCK + lane] = pi[P_JINV + 1]
        buf[B_ITAU * BLOCK + lane] = pi[P_ITAUH]
        for j in range(N_ACC):
            buf[(B_ACC + j) * BLOCK + lane] = 0.0


@kernel(inline=True)
def integrate_block(buf: FloatArray, mode: int, n_sub: int, dt: float, count: int) -> None:
    """``n_sub`` RK4 steps of length ``dt`` of the first ``count`` lanes of a gathered block, held commands.

    The lane loop's trip count is ``count``, known only at run time: LLVM then vectorizes it
    (one SIMD lane per env, a scalar loop for the remainder), where a constant trip count
    made it unroll the loop 16 times instead and vectorize nothing. ``mode`` is a run-time
    value too: LLVM unswitches the loop on it (one vectorized loop per mode, as fast as
    separately compiled ones) while numba compiles the substep once. Each lane's arithmetic
    is the same in a SIMD lane or in the remainder loop (no FMA, no reassociation), so the
    results do not depend on how many envs share a block.
    """
    # the lane's RK4 step is written here, not in a helper: each compiled helper level costs numba and
    # LLVM another pass over the whole substep on a machine's first run
    for _ in range(n_sub):
        for lane in range(count):
            x = (buf[0 * BLOCK + lane], buf[1 * BLOCK + lane], buf[2 * BLOCK + lane], buf[3 * BLOCK + lane],
                 buf[4 * BLOCK + lane], buf[5 * BLOCK + lane], buf[6 * BLOCK + lane], buf[7 * BLOCK + lane],
                 buf[8 * BLOCK + lane])
            x, e1, e2, e3, ft, fh = rk4_substep(
                x, buf[B_U * BLOCK + lane], buf[(B_U + 1) * BLOCK + lane], mode, dt,
                buf[B_J1 * BLOCK + lane], buf[B_J2 * BLOCK + lane], buf[B_J3 * BLOCK + lane],
                buf[B_JW * BLOCK + lane], buf[B_GMAX * BLOCK + lane], buf[B_HMAX * BLOCK + lane],
                buf[B_MI1 * BLOCK + lane], buf[B_MI2 * BLOCK + lane], buf[B_MI3 * BLOCK + lane],
                buf[B_JI1 * BLOCK + lane], buf[B_JI2 * BLOCK + lane], buf[B_ITAU * BLOCK + lane],
                buf[B_ACC * BLOCK + lane], buf[(B_ACC + 1) * BLOCK + lane], buf[(B_ACC + 2) * BLOCK + lane],
                buf[(B_ACC + 3) * BLOCK + lane], buf[(B_ACC + 4) * BLOCK + lane])
            for j in range(STATE_SIZE):
                buf[j * BLOCK + lane] = x[j]
            buf[B_ACC * BLOCK + lane] = e1
            buf[(B_ACC + 1) * BLOCK + lane] = e2
            buf[(B_ACC + 2) * BLOCK + lane] = e3
            buf[(B_ACC + 3) * BLOCK + lane] = ft
            buf[(B_ACC + 4) * BLOCK + lane] = fh


@kernel(inline=True)
def scatter_state(buf: FloatArray, lo: int, count: int, x: FloatArray) -> None:
    """Copy the first ``count`` lanes' states back into rows ``lo...``."""
    for lane in range(count):
        for j in range(STATE_SIZE):
            x[lo + lane, j] = buf[(B_X + j) * BLOCK + lane]


@kernel
def _propagate_blocks(b_lo: int, b_hi: int, x: FloatArray, u: FloatArray, p: FloatArray, n_sub: int, dt: float,
                      mode: int, acc: FloatArray) -> None:
    buf = np.empty(BUFFER_SIZE)
    n = x.shape[0]
    for b in range(b_lo, b_hi):
        lo = b * BLOCK
        count = min(BLOCK, n - lo)
        gather_block(buf, lo, count, x, p)
        for lane in range(count):
            buf[B_U * BLOCK + lane] = u[lo + lane, 0]
            buf[(B_U + 1) * BLOCK + lane] = u[lo + lane, 1]
        integrate_block(buf, mode, n_sub, dt, count)
        scatter_state(buf, lo, count, x)
        for lane in range(count):
            for j in range(N_ACC):
                acc[lo + lane, j] = buf[(B_ACC + j) * BLOCK + lane]


@kernel(parallel=True)
def _propagate_parallel(x: FloatArray, u: FloatArray, p: FloatArray, n_sub: int, dt: float, mode: int,
                        acc: FloatArray, n_chunks: int) -> None:
    n_blocks = (x.shape[0] + BLOCK - 1) // BLOCK
    for c in prange(n_chunks):
        _propagate_blocks(c * n_blocks // n_chunks, (c + 1) * n_blocks // n_chunks, x, u, p, n_sub, dt, mode, acc)


# Below this many rows the thread start-up of a parallel kernel costs more than it saves.
PARALLEL_MIN_ROWS = 64


def check_mode(mode: str) -> int:
    """Kernel code of an action mode; raises naming the allowed ones."""
    if mode not in INTEGRATOR_MODES:
        raise ValueError(f"mode must be one of {sorted(INTEGRATOR_MODES)}, got {mode!r}")
    return INTEGRATOR_MODES[mode]


def propagate(x: FloatArray, command: FloatArray, params: FloatArray, duration: float, *,
              mode: str = "torque", integration_step: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Propagate a batch of states over ``duration`` s with a held command.

    Args:
        x: states, shape (N, 9) (see module docstring); not modified.
        command: (N, 2) motor torques in N m (``mode="torque"``) or commanded wheel
            momenta in N m s (``mode="momentum"``), held constant.
        params: (N, N_PARAMS) or (N_PARAMS,) packed parameter rows (``SpacecraftParams.as_row()``).
        duration: propagation time, s; split into equal RK4 steps no longer than the
            parameters' integration step (or ``integration_step``).

    Returns:
        (new states (N, 9), accumulators (N, 5)): [int |g1| dt, int |g2| dt,
        int |g|^2 dt, torque-limit flag, momentum-limit flag].
    """
    x = np.array(x, dtype=np.float64, order="C", copy=True)
    if x.ndim != 2 or x.shape[1] != STATE_SIZE:
        raise ValueError(f"Expected `x` to have shape (N, {STATE_SIZE}), got {x.shape}.")
    u = np.ascontiguousarray(np.broadcast_to(np.asarray(command, dtype=np.float64), (x.shape[0], 2)))
    p = np.ascontiguousarray(np.broadcast_to(np.asarray(params, dtype=np.float64), (x.shape[0], N_PARAMS)))
    code = check_mode(mode)
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive finite time in s, got {duration!r}")
    h = float(p[0, P_DT]) if integration_step is None else integration_step
    n_sub = max(1, math.ceil(duration / h - 1e-9))
    acc = np.zeros((x.shape[0], N_ACC))
    if x.shape[0] >= PARALLEL_MIN_ROWS:
        _propagate_parallel(x, u, p, n_sub, duration / n_sub, code, acc, 4 * numba.get_num_threads())
    else:
        _propagate_blocks(0, (x.shape[0] + BLOCK - 1) // BLOCK, x, u, p, n_sub, duration / n_sub, code, acc)
    return x, acc


def total_momentum_inertial(x: FloatArray, params: FloatArray) -> FloatArray:
    """Total angular momentum in inertial components, H_N = C_NB (J w + S h), N m s."""
    from ssap_env.attitude import rotate

    x = np.asarray(x, dtype=np.float64)
    p = np.broadcast_to(np.asarray(params, dtype=np.float64), (*x.shape[:-1], N_PARAMS))
    return rotate(x[..., STATE["attitude"]], momentum_body(x, p))


def momentum_body(x: FloatArray, params: FloatArray) -> FloatArray:
    """Total angular momentum in body components, H_B = J w + S h, N m s (batched)."""
    x = np.asarray(x, dtype=np.float64)
    p = np.broadcast_to(np.asarray(params, dtype=np.float64), (*x.shape[:-1], N_PARAMS))
    hb = p[..., P_J:P_J + 3] * x[..., STATE["rates"]]
    hb[..., 0:2] += x[..., STATE["wheel_momentum"]]
    out: FloatArray = hb
    return out


def kinetic_energy(x: FloatArray, params: FloatArray) -> FloatArray:
    """T = 1/2 w^T J w + h . (S^T w) + |h|^2 / (2 Jw), J (constant when g = 0)."""
    x = np.asarray(x, dtype=np.float64)
    p = np.broadcast_to(np.asarray(params, dtype=np.float64), (*x.shape[:-1], N_PARAMS))
    w = x[..., STATE["rates"]]
    h = x[..., STATE["wheel_momentum"]]
    energy: FloatArray = (0.5 * np.sum(p[..., P_J:P_J + 3] * w * w, axis=-1) + np.sum(h * w[..., 0:2], axis=-1)
                          + np.sum(h * h, axis=-1) / (2.0 * p[..., P_JW]))
    return energy


__all__ += ["momentum_body", "check_mode", "PARALLEL_MIN_ROWS", "X_Q", "X_W", "X_H"]
