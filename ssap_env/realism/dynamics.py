"""The realistic path's integrator: the ideal equations of motion plus actuators, disturbances and faults.

A kernel of its own, beside the ideal one of :mod:`ssap_env.dynamics`: the ideal kernel
integrates 16 envs per vectorized block with no time dependence, and adding friction, a time-
dependent disturbance or a fault to it would change its code (and the bits of every
``UnderactuatedPointing-v0`` rollout, pinned by the golden tests) and slow it. This one runs
env by env (the realistic path is not the hot path) on the same stage helpers (servo torque,
torque and momentum limits, RK4 steps), with per-substep commands so that a command delay can
switch the command inside a control period. Each RK4 stage (:func:`_realistic_stage`) composes
:mod:`~ssap_env.realism.faults`, :mod:`~ssap_env.realism.actuators` and
:mod:`~ssap_env.realism.disturbances`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import qmul
from ssap_env.dynamics import (
    MOMENTUM,
    N_ACC,
    RK4_ZERO,
    body_momentum,
    limit_torque_each,
    rk4_finish,
    rk4_point,
    rk4_sum,
    servo_torque,
)
from ssap_env.jit import kernel
from ssap_env.layout import P_GMAX, P_HMAX, P_ITAUH, P_J, P_JINV, P_JW, P_MINV, STATE_SIZE, X_H, X_Q, X_W
from ssap_env.realism.actuators import back_emf_limits, wheel_friction
from ssap_env.realism.disturbances import external_torque
from ssap_env.realism.faults import fault_active, stuck_wheel, torque_drop

__all__ = ["propagate_realistic", "state_derivative_ext", "realistic_substep"]

FloatArray = NDArray[np.float64]
State9 = tuple[float, float, float, float, float, float, float, float, float]


@kernel(inline=True)
def state_derivative_ext(x: State9, g1: float, g2: float, t1: float, t2: float, t3: float, j1: float, j2: float,
                         j3: float, jw: float, mi1: float, mi2: float, mi3: float) -> State9:
    """:func:`ssap_env.dynamics.state_derivative` with an external body torque (t1, t2, t3); (g1, g2) is the net
    wheel torque. Not shared with the ideal one: that computes ``-g1 - ...`` where this computes ``t1 - g1 - ...``,
    and ``0.0 - g1`` is not ``-g1`` when g1 is 0 (the sign of zero), which v0's pinned bits would see."""
    w1, w2, w3 = x[X_W], x[X_W + 1], x[X_W + 2]
    hb1, hb2, hb3 = body_momentum(w1, w2, w3, x[X_H], x[X_H + 1], j1, j2, j3)
    wd1 = (t1 - g1 - (w2 * hb3 - w3 * hb2)) * mi1
    wd2 = (t2 - g2 - (w3 * hb1 - w1 * hb3)) * mi2
    wd3 = (t3 - (w1 * hb2 - w2 * hb1)) * mi3
    qd0, qd1, qd2, qd3 = qmul(x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3], 0.0, w1, w2, w3)
    return 0.5 * qd0, 0.5 * qd1, 0.5 * qd2, 0.5 * qd3, wd1, wd2, wd3, g1 - jw * wd1, g2 - jw * wd2


@kernel(inline=True)
def _realistic_stage(x: State9, t: float, u1: float, u2: float, n1: float, n2: float, mode: int, fault1: bool,
                     fault2: bool, h1_start: float, h2_start: float, p: FloatArray, r: FloatArray, l1: float,
                     l2: float) -> tuple[State9, float, float, float, float, float, float]:
    """Derivative at one RK4 stage; returns (dx/dt, motor g1, motor g2, torque flag, momentum flag, the wheels'
    Stribeck latches after the stage (l1, l2) given before it: they change stage by stage, as in Basilisk).

    (h1_start, h2_start) are the wheel momenta at the step's start.
    """
    j1, j2, j3, jw = p[P_J], p[P_J + 1], p[P_J + 2], p[P_JW]
    gmax, hmax = p[P_GMAX], p[P_HMAX]
    h1, h2 = x[X_H], x[X_H + 1]
    if mode == MOMENTUM:
        g1, g2 = servo_torque(x[X_W], x[X_W + 1], x[X_W + 2], h1, h2, (u1 - h1) * p[P_ITAUH], (u2 - h2) * p[P_ITAUH],
                              j1, j2, j3, jw, p[P_JINV], p[P_JINV + 1])
    else:
        g1, g2 = u1, u2
    gm1, gm2 = torque_drop(gmax, gmax, gmax, r, fault1, fault2)
    gm1, gm2 = back_emf_limits(gm1, gm2, g1, g2, h1, h2, jw, r)
    g1, g2, ft, fh = limit_torque_each(h1, h2, g1, g2, gm1, gm2, hmax)
    g1 = g1 + n1
    g2 = g2 + n2
    f1, f2, l1, l2 = wheel_friction(h1, h2, h1_start, h2_start, jw, r, l1, l2)
    t1, t2, t3 = external_torque(x, t, r, j1, j2, j3)
    e1, e2, g1, g2 = stuck_wheel(x, g1 + f1, g2 + f2, g1, g2, t1, t2, j1, j2, j3, jw, p, r, fault1, fault2)
    k = state_derivative_ext(x, e1, e2, t1, t2, t3, j1, j2, j3, jw, p[P_MINV], p[P_MINV + 1], p[P_MINV + 2])
    return k, g1, g2, ft, fh, l1, l2


@kernel(inline=True)
def _add_stage(acc: FloatArray, w: float, g1: float, g2: float, f1: float, f2: float) -> None:
    """One stage's share of the step accumulators: the RK4 quadrature (weight ``w``) of |g1|, |g2|, |g|^2, and
    the max of the torque and momentum flags."""
    acc[0] += w * abs(g1)
    acc[1] += w * abs(g2)
    acc[2] += w * (g1 * g1 + g2 * g2)
    acc[3], acc[4] = max(acc[3], f1), max(acc[4], f2)


@kernel(inline=True)
def realistic_substep(x: State9, t: float, u1: float, u2: float, n1: float, n2: float, mode: int, dt: float,
                      p: FloatArray, r: FloatArray, acc: FloatArray, l1: float, l2: float
                      ) -> tuple[State9, float, float]:
    """One RK4 step from time ``t`` with held command (u1, u2) and torque noise (n1, n2); adds to ``acc``.

    Returns the state and the wheels' Stribeck latches (l1, l2) after the step, given before it.

    The fault state is taken at the step's start (a fault begins on the integration grid).
    """
    fault1 = fault_active(r, t, 0)
    fault2 = fault_active(r, t, 1)
    h1, h2 = x[X_H], x[X_H + 1]
    c = 0.5 * dt
    wq1 = 1.0 * dt / 6.0
    wq2 = 2.0 * dt / 6.0
    k, g1, g2, f1, f2, l1, l2 = _realistic_stage(x, t, u1, u2, n1, n2, mode, fault1, fault2, h1, h2, p, r, l1, l2)
    s = rk4_sum(RK4_ZERO, k, 1.0)
    _add_stage(acc, wq1, g1, g2, f1, f2)
    xs = rk4_point(x, k, c)
    k, g1, g2, f1, f2, l1, l2 = _realistic_stage(xs, t + c, u1, u2, n1, n2, mode, fault1, fault2, h1, h2, p, r, l1, l2)
    s = rk4_sum(s, k, 2.0)
    _add_stage(acc, wq2, g1, g2, f1, f2)
    xs = rk4_point(x, k, c)
    k, g1, g2, f1, f2, l1, l2 = _realistic_stage(xs, t + c, u1, u2, n1, n2, mode, fault1, fault2, h1, h2, p, r, l1, l2)
    s = rk4_sum(s, k, 2.0)
    _add_stage(acc, wq2, g1, g2, f1, f2)
    xs = rk4_point(x, k, dt)
    k, g1, g2, f1, f2, l1, l2 = _realistic_stage(xs, t + dt, u1, u2, n1, n2, mode, fault1, fault2, h1, h2, p, r, l1, l2)
    s = rk4_sum(s, k, 1.0)
    _add_stage(acc, wq1, g1, g2, f1, f2)
    return rk4_finish(x, s, dt), l1, l2


@kernel(inline=True)
def _realistic_row(i: int, x: FloatArray, u: FloatArray, noise: FloatArray, p: FloatArray, r: FloatArray,
                   t0: FloatArray, mode: int, dt: float, acc: FloatArray, trace: FloatArray, latch: FloatArray) -> None:
    xi = x[i]
    s9 = (xi[0], xi[1], xi[2], xi[3], xi[4], xi[5], xi[6], xi[7], xi[8])
    for j in range(N_ACC):
        acc[i, j] = 0.0
    l1, l2 = latch[i, 0], latch[i, 1]  # scalars over the steps: a store to the array would make every stage reload r
    for k in range(u.shape[1]):
        s9, l1, l2 = realistic_substep(s9, t0[i] + k * dt, u[i, k, 0], u[i, k, 1], noise[i, k, 0], noise[i, k, 1],
                                       mode, dt, p[i], r[i], acc[i], l1, l2)
        for j in range(STATE_SIZE):
            trace[i, k, j] = s9[j]
    for j in range(STATE_SIZE):
        xi[j] = s9[j]
    latch[i, 0], latch[i, 1] = l1, l2


@kernel
def _realistic_rows(lo: int, hi: int, x: FloatArray, u: FloatArray, noise: FloatArray, p: FloatArray,
                    r: FloatArray, t0: FloatArray, mode: int, dt: float, acc: FloatArray, trace: FloatArray,
                    latch: FloatArray) -> None:
    for i in range(lo, hi):
        _realistic_row(i, x, u, noise, p, r, t0, mode, dt, acc, trace, latch)


def propagate_realistic(x: FloatArray, commands: FloatArray, noise: FloatArray, params: FloatArray,
                        realism: FloatArray, t0: FloatArray, dt: float, mode: int, latch: FloatArray | None = None
                        ) -> tuple[FloatArray, FloatArray]:
    """Advance states ``x`` (N, 9) in place by ``commands.shape[1]`` RK4 steps of ``dt`` on the realistic path.

    ``commands`` (N, K, 2): the held physical command of each step (torque N m or wheel
    momentum N m s by ``mode``, a kernel code of :data:`MODES`); ``noise`` (N, K, 2) the motor
    torque noise of each step, N m; ``params`` (N, N_PARAMS); ``realism`` (N, N_REALISM)
    rows of :data:`ssap_env.layout.REALISM`; ``t0`` (N,) the time of the first step, s; ``latch``
    (N, 2) the wheels' Stribeck latches (1: on), updated in place, which a caller keeps from one
    call to the next (None: all off at the start, forgotten after; the same unless a Stribeck
    branch is on). Serial.
    Returns (accumulators (N, 5) as :func:`propagate`'s, states after each step (N, K, 9)).
    """
    n, k = commands.shape[0], commands.shape[1]
    acc = np.zeros((n, N_ACC))
    trace = np.empty((n, k, STATE_SIZE))
    # serial: measured on 2 cores, numba's parallel version of this loop took 11 ms a call at any batch size
    # (serial: 0.8 ms at 64 copies, 4.4 ms at 1024), and the Python around the kernel costs more anyway
    if latch is None:
        latch = np.zeros((n, 2))
    _realistic_rows(0, n, x, commands, noise, params, realism, t0, mode, dt, acc, trace, latch)
    return acc, trace
