"""Exact coupled body/wheel dynamics and the RK4 integrator (compiled, batched).

State row ``x`` (float64, 9): ``q0 q1 q2 q3 | w1 w2 w3 | h1 h2`` -- attitude
quaternion of B relative to N (scalar first, see :mod:`ssap_env.attitude`), body rate
in rad/s (body components), wheel momenta relative to the body in N m s.

Equations (paper Eqs. 1-4 with the wheel inertia coupling solved exactly)::

    H_B = J w + S h                                  (total momentum, body comps)
    (J - Jw S S^T) dw/dt = -S g - w x H_B            (g: motor torque on the wheels)
    dh/dt = g - Jw S^T dw/dt                         (so d/dt(h_i + Jw w_i) = g_i)
    dq/dt = 1/2 q (x) (0, w)

A *law* turns the state and a command row ``u`` into the motor torque ``g``:
``torque_law`` (u = motor torque, N m, zero-order hold), ``momentum_law`` (u =
commanded wheel momentum, N m s, tracked by the wheel servo of paper Eq. 22) or any
compiled function of the same signature (the analytic controller of
:mod:`baselines` plugs in here). Every law goes through :func:`limit_torque`:
``|g_i| <= g_max`` and a wheel at ``|h_i| >= h_max`` is not driven further outward.
Laws are evaluated at every RK4 stage.

All kernels take arrays with a leading batch axis; the parameter rows come from
:meth:`ssap_env.params.SpacecraftParams.as_row` (one row per batch element, so the
batch may mix parameter values).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ssap_env.attitude import _qmul
from ssap_env.params import N_PARAMS

__all__ = [
    "STATE_SIZE",
    "derivatives",
    "limit_torque",
    "torque_law",
    "momentum_law",
    "servo_torque",
    "rk4_step",
    "rk4_stage_state",
    "rk4_stage_update",
    "rk4_finish",
    "propagate",
    "total_momentum_inertial",
    "kinetic_energy",
]

FloatArray = NDArray[np.float64]
STATE_SIZE = 9

# parameter row columns (see ssap_env.params.PARAM_INDEX)
_J1, _J2, _J3, _JW, _GMAX, _HMAX, _TAUH, _H0, _DT, _MI1, _MI2, _MI3, _JI1, _JI2, _ITAUH, _IGMAX = range(16)


@njit(cache=True, inline="always", error_model="numpy")
def _rate_derivative(x: FloatArray, g1: float, g2: float, p: FloatArray) -> tuple[float, float, float]:
    """dw/dt from (J - Jw S S^T) dw/dt = -S g - w x (J w + S h)."""
    w1, w2, w3 = x[4], x[5], x[6]
    hb1 = p[_J1] * w1 + x[7]
    hb2 = p[_J2] * w2 + x[8]
    hb3 = p[_J3] * w3
    return (
        (-g1 - (w2 * hb3 - w3 * hb2)) * p[_MI1],
        (-g2 - (w3 * hb1 - w1 * hb3)) * p[_MI2],
        (-(w1 * hb2 - w2 * hb1)) * p[_MI3],
    )


@njit(cache=True, inline="always", error_model="numpy")
def limit_torque(x: FloatArray, g1: float, g2: float, p: FloatArray) -> tuple[float, float, float, float]:
    """Apply the actuator limits; returns (g1, g2, torque_limited, momentum_limited).

    Flags are 1.0 when the limit changed the torque of at least one wheel.
    """
    gmax = p[_GMAX]
    hmax = p[_HMAX]
    tsat = 0.0
    if g1 > gmax:
        g1, tsat = gmax, 1.0
    elif g1 < -gmax:
        g1, tsat = -gmax, 1.0
    if g2 > gmax:
        g2, tsat = gmax, 1.0
    elif g2 < -gmax:
        g2, tsat = -gmax, 1.0
    hsat = 0.0
    if (x[7] >= hmax and g1 > 0.0) or (x[7] <= -hmax and g1 < 0.0):
        g1, hsat = 0.0, 1.0
    if (x[8] >= hmax and g2 > 0.0) or (x[8] <= -hmax and g2 < 0.0):
        g2, hsat = 0.0, 1.0
    return g1, g2, tsat, hsat


@njit(cache=True, inline="always", error_model="numpy")
def servo_torque(x: FloatArray, hdot1: float, hdot2: float, p: FloatArray) -> tuple[float, float]:
    """Motor torque that makes dh/dt equal (hdot1, hdot2) exactly, before limits.

    With dh/dt prescribed the body obeys J dw/dt = -S dh/dt - w x H_B, and then
    g = dh/dt + Jw S^T dw/dt (NOTES.md item 4: g_em = hdot_cmd + Jw dw/dt).
    """
    w1, w2, w3 = x[4], x[5], x[6]
    hb1 = p[_J1] * w1 + x[7]
    hb2 = p[_J2] * w2 + x[8]
    hb3 = p[_J3] * w3
    wd1 = (-hdot1 - (w2 * hb3 - w3 * hb2)) * p[_JI1]
    wd2 = (-hdot2 - (w3 * hb1 - w1 * hb3)) * p[_JI2]
    return hdot1 + p[_JW] * wd1, hdot2 + p[_JW] * wd2


@njit(cache=True, error_model="numpy")
def torque_law(x: FloatArray, u: FloatArray, p: FloatArray) -> tuple[float, float, float, float]:
    """Zero-order-hold motor torque: u = (g1, g2) in N m."""
    return limit_torque(x, u[0], u[1], p)


@njit(cache=True, error_model="numpy")
def momentum_law(x: FloatArray, u: FloatArray, p: FloatArray) -> tuple[float, float, float, float]:
    """Wheel servo of paper Eq. 22: dh/dt = (h_cmd - h) / tau_h, u = h_cmd in N m s."""
    inv_tau = p[_ITAUH]
    g1, g2 = servo_torque(x, (u[0] - x[7]) * inv_tau, (u[1] - x[8]) * inv_tau, p)
    return limit_torque(x, g1, g2, p)


@njit(cache=True, inline="always", error_model="numpy")
def derivatives(x: FloatArray, g1: float, g2: float, p: FloatArray, dx: FloatArray) -> None:
    """Write dx/dt for motor torque (g1, g2) (already limited) into ``dx``."""
    wd1, wd2, wd3 = _rate_derivative(x, g1, g2, p)
    qd = _qmul(x[0], x[1], x[2], x[3], 0.0, x[4], x[5], x[6])
    dx[0] = 0.5 * qd[0]
    dx[1] = 0.5 * qd[1]
    dx[2] = 0.5 * qd[2]
    dx[3] = 0.5 * qd[3]
    dx[4] = wd1
    dx[5] = wd2
    dx[6] = wd3
    dx[7] = g1 - p[_JW] * wd1
    dx[8] = g2 - p[_JW] * wd2


_RK4_OFFSETS = (0.0, 0.5, 0.5, 1.0)
_RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


@njit(cache=True, inline="always", error_model="numpy")
def rk4_stage_state(x: FloatArray, work: FloatArray, s: int, dt: float) -> FloatArray:
    """State at RK4 stage ``s`` (0..3) into ``work[1]``, which it returns.

    An RK4 step is written by each integrator as a four-stage loop::

        for s in range(4):
            xs = rk4_stage_state(x, work, s, dt)
            g1, g2, f1, f2 = some_law(xs, ...)        # motor torque at this stage
            rk4_stage_update(xs, g1, g2, f1, f2, p, work, s, dt, acc)
        rk4_finish(x, work, dt)

    so that the stepping arithmetic and the physics live here once, while each
    caller (env laws, analytic controller) chooses the torque law at every stage
    without passing functions around (which numba cannot cache).
    ``work`` is scratch of shape (3, 9): stage derivative, stage state, weighted sum.
    """
    k = work[0]
    xs: FloatArray = work[1]
    if s == 0:
        for j in range(STATE_SIZE):
            xs[j] = x[j]
            work[2, j] = 0.0
    else:
        c = _RK4_OFFSETS[s] * dt
        for j in range(STATE_SIZE):
            xs[j] = x[j] + c * k[j]
    return xs


@njit(cache=True, inline="always", error_model="numpy")
def rk4_stage_update(xs: FloatArray, g1: float, g2: float, f1: float, f2: float, p: FloatArray,
                     work: FloatArray, s: int, dt: float, acc: FloatArray) -> None:
    """Derivative at the stage state for the (limited) torque, and the bookkeeping.

    ``acc`` (5,) accumulates [int |g1| dt, int |g2| dt, int |g|^2 dt] with the RK4
    quadrature weights, and the max over stages of the two limit flags.
    """
    k = work[0]
    derivatives(xs, g1, g2, p, k)
    w = _RK4_WEIGHTS[s]
    for j in range(STATE_SIZE):
        work[2, j] += w * k[j]
    wq = w * dt / 6.0
    acc[0] += wq * abs(g1)
    acc[1] += wq * abs(g2)
    acc[2] += wq * (g1 * g1 + g2 * g2)
    acc[3] = max(acc[3], f1)
    acc[4] = max(acc[4], f2)


@njit(cache=True, inline="always", error_model="numpy")
def rk4_finish(x: FloatArray, work: FloatArray, dt: float) -> None:
    """Complete the step in place and renormalize the quaternion (RK4 does not keep its norm)."""
    for j in range(STATE_SIZE):
        x[j] += dt / 6.0 * work[2, j]
    n = 1.0 / math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
    for j in range(4):
        x[j] *= n


@njit(cache=True, error_model="numpy")
def rk4_step(x: FloatArray, u: FloatArray, p: FloatArray, dt: float, mode: int, work: FloatArray,
             acc: FloatArray) -> None:
    """One RK4 step in place with a held command: mode 0 = torque_law, 1 = momentum_law."""
    for s in range(4):
        xs = rk4_stage_state(x, work, s, dt)
        if mode == 0:
            g1, g2, f1, f2 = torque_law(xs, u, p)
        else:
            g1, g2, f1, f2 = momentum_law(xs, u, p)
        rk4_stage_update(xs, g1, g2, f1, f2, p, work, s, dt, acc)
    rk4_finish(x, work, dt)


@njit(cache=True, error_model="numpy")
def _propagate_rows(lo: int, hi: int, x: FloatArray, u: FloatArray, p: FloatArray, n_sub: int, dt: float,
                    mode: int, acc: FloatArray) -> None:
    work = np.empty((3, STATE_SIZE))
    for i in range(lo, hi):
        for _ in range(n_sub):
            rk4_step(x[i], u[i], p[i], dt, mode, work, acc[i])


@njit(cache=True, parallel=True, error_model="numpy")
def _propagate_parallel(x: FloatArray, u: FloatArray, p: FloatArray, n_sub: int, dt: float, mode: int,
                        acc: FloatArray, n_chunks: int) -> None:
    n = x.shape[0]
    for c in prange(n_chunks):
        _propagate_rows(c * n // n_chunks, (c + 1) * n // n_chunks, x, u, p, n_sub, dt, mode, acc)


# Below this many rows the thread start-up of a parallel kernel costs more than it saves.
PARALLEL_MIN_ROWS = 64


MODES = {"torque": 0, "momentum": 1}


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
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive finite time in s, got {duration!r}")
    h = float(p[0, _DT]) if integration_step is None else integration_step
    n_sub = max(1, math.ceil(duration / h - 1e-9))
    acc = np.zeros((x.shape[0], 5))
    if x.shape[0] >= PARALLEL_MIN_ROWS:
        _propagate_parallel(x, u, p, n_sub, duration / n_sub, MODES[mode], acc, 4 * numba.get_num_threads())
    else:
        _propagate_rows(0, x.shape[0], x, u, p, n_sub, duration / n_sub, MODES[mode], acc)
    return x, acc


def total_momentum_inertial(x: FloatArray, params: FloatArray) -> FloatArray:
    """Total angular momentum in inertial components, H_N = C_NB (J w + S h), N m s."""
    from ssap_env.attitude import rotate

    x = np.asarray(x, dtype=np.float64)
    p = np.broadcast_to(np.asarray(params, dtype=np.float64), (*x.shape[:-1], N_PARAMS))
    hb = p[..., 0:3] * x[..., 4:7]
    hb = hb + np.concatenate([x[..., 7:9], np.zeros((*x.shape[:-1], 1))], axis=-1)
    return rotate(x[..., 0:4], hb)


def kinetic_energy(x: FloatArray, params: FloatArray) -> FloatArray:
    """T = 1/2 w^T J w + h . (S^T w) + |h|^2 / (2 Jw), J (constant when g = 0)."""
    x = np.asarray(x, dtype=np.float64)
    p = np.broadcast_to(np.asarray(params, dtype=np.float64), (*x.shape[:-1], N_PARAMS))
    w = x[..., 4:7]
    h = x[..., 7:9]
    energy: FloatArray = (0.5 * np.sum(p[..., 0:3] * w * w, axis=-1) + np.sum(h * w[..., 0:2], axis=-1)
                          + np.sum(h * h, axis=-1) / (2.0 * p[..., 3]))
    return energy
