"""One compiled env transition for a batch: act, integrate, observe, reward.

Shared by :class:`~ssap_env.env.UnderactuatedPointingEnv` (a batch of one) and
:class:`~ssap_env.vector_env.UnderactuatedPointingVectorEnv`. Per-episode constants
(target frame, rest attitudes, sensor axis, observation scales) live in a *task row*
built by :func:`task_rows`; the physics is :mod:`ssap_env.dynamics`.

Observation (float32, ``OBS_SIZE`` = 30); every entry lies in its declared bound:

====== ================================================================ ============== ==========
index  quantity                                                         scaling        bound
====== ================================================================ ============== ==========
0-8    C_IB, body -> target frame F_I rotation matrix, row-major        none           [-1, 1]
9-11   body rate w_B                                                    / w_scale      [-1, 1]
12-13  wheel momenta h1, h2                                             / h_max        [-1.1, 1.1]
14-16  sensor axis sigma_B (body components)                            unit vector    [-1, 1]
17-19  target tau_B (body components)                                   unit vector    [-1, 1]
20-22  direction of H in body components                                unit vector    [-1, 1]
23     attitude error Delta-theta to the nearest rest attitude          / pi           [0, 1]
24     pointing error angle(sigma, tau)                                 / pi           [0, 1]
25-27  inertia J1, J2, J3                                               / nominal      [0, 2]
28     residual momentum |H|                                            / h_max        [0, 1]
29     torque limit g_max                                               / nominal      [0, 2]
====== ================================================================ ============== ==========

w_scale = 2.6 h_max / min(J) bounds every reachable rate (|J w| <= |H| + |h| <=
h_max + 1.1 sqrt(2) h_max); it is ``task[W_SCALE]``.

Output terms (float64 ``TERM_SIZE`` columns, names in ``TERM_NAMES``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ssap_env.attitude import _angle, _dcm_entries, _qmul
from ssap_env.dynamics import STATE_SIZE, rk4_step

FloatArray = NDArray[np.float64]
#: observations are float32 (the Gymnasium space's dtype); everything else is float64
ObsArray = NDArray[np.float32]

OBS_SIZE = 30
OBS_LOW = np.full(OBS_SIZE, -1.0, dtype=np.float32)
OBS_HIGH = np.full(OBS_SIZE, 1.0, dtype=np.float32)
OBS_LOW[12:14], OBS_HIGH[12:14] = -1.1, 1.1
OBS_LOW[23:], OBS_HIGH[23:25] = 0.0, 1.0
OBS_HIGH[25:28], OBS_HIGH[28], OBS_HIGH[29] = 2.0, 1.0, 2.0

# task row layout
C_IN, Q_REST1, Q_REST2, SIGMA, TAU_I, PARAM_OBS, W_SCALE = 0, 9, 13, 17, 20, 23, 28
TASK_SIZE = 29

TERM_NAMES = (
    "reward", "reward_attitude", "reward_rate", "reward_effort", "reward_success",
    "attitude_error", "pointing_error", "rate_norm", "is_success",
    "torque_limited", "momentum_limited", "effort_abs_1", "effort_abs_2", "effort_sq", "reward_time",
)
TERM_SIZE = len(TERM_NAMES)
T = {name: i for i, name in enumerate(TERM_NAMES)}

# reward-config vector layout
RW_ATT, RW_RATE, RW_EFFORT, RW_BONUS, RW_ANGLE, RW_RATE_TOL, RW_DT, RW_TIME = range(8)
N_REWARD_CONFIG = 8


@njit(cache=True, error_model="numpy")
def _evaluate(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, acc: FloatArray,
              obs: ObsArray, terms: FloatArray, a_sq: float) -> None:
    """Write the observation and reward terms of one state row (``acc`` already accumulated).

    Allocation-free: this runs once per env step on the hot path.
    """
    q0, q1, q2, q3 = x[0], x[1], x[2], x[3]
    n00, n01, n02, n10, n11, n12, n20, n21, n22 = _dcm_entries(q0, q1, q2, q3)
    ta, tb, tc = task[TAU_I], task[TAU_I + 1], task[TAU_I + 2]
    s0, s1, s2 = task[SIGMA], task[SIGMA + 1], task[SIGMA + 2]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for r in range(3):
        a0, a1, a2 = task[C_IN + 3 * r], task[C_IN + 3 * r + 1], task[C_IN + 3 * r + 2]
        # row r of C_IB = C_IN C_NB
        b0 = a0 * n00 + a1 * n10 + a2 * n20
        b1 = a0 * n01 + a1 * n11 + a2 * n21
        b2 = a0 * n02 + a1 * n12 + a2 * n22
        obs[3 * r] = b0
        obs[3 * r + 1] = b1
        obs[3 * r + 2] = b2
        # tau_B = C_IB^T tau_I
        tr = ta if r == 0 else (tb if r == 1 else tc)
        t0 += b0 * tr
        t1 += b1 * tr
        t2 += b2 * tr
        if r == 2:  # direction of H in body components = row 3 of C_IB
            obs[20] = b0
            obs[21] = b1
            obs[22] = b2
    wsc = task[W_SCALE]
    obs[9] = x[4] / wsc
    obs[10] = x[5] / wsc
    obs[11] = x[6] / wsc
    obs[12] = x[7] / p[5]
    obs[13] = x[8] / p[5]
    obs[14] = s0
    obs[15] = s1
    obs[16] = s2
    obs[17] = t0
    obs[18] = t1
    obs[19] = t2
    c0 = s1 * t2 - s2 * t1
    c1 = s2 * t0 - s0 * t2
    c2 = s0 * t1 - s1 * t0
    pointing = math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), s0 * t0 + s1 * t1 + s2 * t2)
    best = math.pi
    for k in range(2):
        o = Q_REST1 + 4 * k
        e = _qmul(task[o], -task[o + 1], -task[o + 2], -task[o + 3], q0, q1, q2, q3)
        best = min(best, _angle(e[0], e[1], e[2], e[3]))
    obs[23] = best / math.pi
    obs[24] = pointing / math.pi
    for j in range(5):
        obs[25 + j] = task[PARAM_OBS + j]
    rate = math.sqrt(x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
    success = 1.0 if (best < rw[RW_ANGLE] and rate < rw[RW_RATE_TOL]) else 0.0
    dt = rw[RW_DT]
    r_att = -rw[RW_ATT] * best / math.pi * dt
    r_rate = -rw[RW_RATE] * rate * dt
    r_eff = -rw[RW_EFFORT] * 0.5 * a_sq * dt
    r_suc = rw[RW_BONUS] * success
    r_time = -rw[RW_TIME] * dt
    terms[0] = r_att + r_rate + r_eff + r_suc + r_time
    terms[1] = r_att
    terms[2] = r_rate
    terms[3] = r_eff
    terms[4] = r_suc
    terms[5] = best
    terms[6] = pointing
    terms[7] = rate
    terms[8] = success
    terms[9] = acc[3]
    terms[10] = acc[4]
    terms[11] = acc[0]
    terms[12] = acc[1]
    terms[13] = acc[2]
    terms[14] = r_time


@njit(cache=True, error_model="numpy")
def observe(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, obs: ObsArray,
            terms: FloatArray) -> None:
    """Observation and terms of a batch without moving it (used at reset; reward 0; serial: cheap)."""
    for i in range(x.shape[0]):
        acc = np.zeros(5)
        _evaluate(x[i], p[i], task[i], rw, acc, obs[i], terms[i], 0.0)
        for j in range(5):
            terms[i, j] = 0.0
        terms[i, 14] = 0.0


@njit(cache=True, error_model="numpy")
def _step_rows(lo: int, hi: int, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray,
               task: FloatArray, rw: FloatArray, n_sub: int, obs: ObsArray, terms: FloatArray,
               clipped: FloatArray) -> None:
    u = np.empty(2)
    work = np.empty((3, STATE_SIZE))
    acc = np.empty(5)
    dt = rw[RW_DT] / n_sub
    for i in range(lo, hi):
        a1 = min(1.0, max(-1.0, actions[i, 0]))
        a2 = min(1.0, max(-1.0, actions[i, 1]))
        clipped[i] = 1.0 if (a1 != actions[i, 0] or a2 != actions[i, 1]) else 0.0
        scale = p[i, 4] if mode == 0 else p[i, 5]
        u[0] = a1 * scale
        u[1] = a2 * scale
        acc[:] = 0.0
        xi = x[i]
        pi = p[i]
        for _ in range(n_sub):
            rk4_step(xi, u, pi, dt, mode, work, acc)
        _evaluate(xi, pi, task[i], rw, acc, obs[i], terms[i], a1 * a1 + a2 * a2)


@njit(cache=True, error_model="numpy")
def _first_nonfinite(actions: FloatArray) -> int:
    for i in range(actions.shape[0]):
        if not (math.isfinite(actions[i, 0]) and math.isfinite(actions[i, 1])):
            return i
    return -1


@njit(cache=True, error_model="numpy")
def step(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
         n_sub: int, obs: ObsArray, terms: FloatArray, clipped: FloatArray) -> int:
    """Apply normalized actions in [-1, 1]^2 for one control period, in place (serial).

    Returns the index of the first row whose action is not finite (nothing is
    changed then), or -1. Actions outside [-1, 1] are clipped and flagged in
    ``clipped``. Mode 0 scales actions by g_max (motor torque), mode 1 by h_max
    (commanded wheel momentum). The period is ``rw[RW_DT]``, in ``n_sub`` RK4 steps.
    """
    bad = _first_nonfinite(actions)
    if bad >= 0:
        return bad
    _step_rows(0, x.shape[0], x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
    return -1


@njit(cache=True, parallel=True, error_model="numpy")
def step_parallel(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                  rw: FloatArray, n_sub: int, obs: ObsArray, terms: FloatArray, clipped: FloatArray,
                  n_chunks: int) -> int:
    """:func:`step` with the rows split in ``n_chunks`` chunks over the CPU cores (bit-identical)."""
    bad = _first_nonfinite(actions)
    if bad >= 0:
        return bad
    n = x.shape[0]
    chunks = max(1, min(n, n_chunks))
    for c in prange(chunks):
        _step_rows(c * n // chunks, (c + 1) * n // chunks, x, actions, mode, p, task, rw, n_sub, obs, terms,
                   clipped)
    return -1


def task_rows(geo_c_in: FloatArray, geo_quat: FloatArray, sigma_b: FloatArray, alpha: FloatArray,
              param_obs: FloatArray, w_scale: FloatArray) -> FloatArray:
    """Pack per-episode constants (batched) into task rows of length ``TASK_SIZE``."""
    n = geo_c_in.shape[0]
    task = np.empty((n, TASK_SIZE))
    task[:, C_IN:C_IN + 9] = geo_c_in.reshape(n, 9)
    task[:, Q_REST1:Q_REST1 + 8] = geo_quat.reshape(n, 8)
    task[:, SIGMA:SIGMA + 3] = sigma_b
    task[:, TAU_I] = np.cos(alpha)
    task[:, TAU_I + 1] = 0.0
    task[:, TAU_I + 2] = np.sin(alpha)
    task[:, PARAM_OBS:PARAM_OBS + 5] = param_obs
    task[:, W_SCALE] = w_scale
    return task
