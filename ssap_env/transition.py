"""One compiled env transition for a batch: act, integrate, observe, reward.

Shared by :class:`~ssap_env.env.UnderactuatedPointingEnv` (a batch of one) and
:class:`~ssap_env.vector_env.UnderactuatedPointingVectorEnv`. Per-episode constants
(target frame, rest attitudes, sensor axis, observation scales) live in a *task row*
built by :func:`task_rows`; the physics is :mod:`ssap_env.dynamics` (its blocked SIMD
integrator); every row layout is :mod:`ssap_env.layout`.

A step takes a block of :data:`~ssap_env.dynamics.BLOCK` envs at a time: the actions are
clipped and scaled into the block buffer, the block is integrated (SIMD across envs),
and then each env's observation and reward terms are written by :func:`_evaluate`
(scalar: it takes three atan2, which do not vectorize).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ssap_env.attitude import _dcm_product_entries, _error_angle
from ssap_env.dynamics import (
    B_ACC,
    B_U,
    BLOCK,
    BUFFER_SIZE,
    MOMENTUM,
    N_ACC,
    TORQUE,
    gather_block,
    integrate_block,
    scatter_state,
)
from ssap_env.layout import (
    K_CIN,
    K_POBS,
    K_REST,
    K_SIGMA,
    K_TAU,
    K_WSCALE,
    N_REWARD_CONFIG,
    O_ATT,
    O_CIB,
    O_H,
    O_HDIR,
    O_J,
    O_POINT,
    O_SIGMA,
    O_TAU,
    O_W,
    OBS,
    OBS_HIGH,
    OBS_LOW,
    OBS_SIZE,
    P_GMAX,
    P_HMAX,
    RW_ANGLE,
    RW_ATT,
    RW_BONUS,
    RW_DT,
    RW_EFFORT,
    RW_RATE,
    RW_RATE_TOL,
    RW_TIME,
    T_ATT,
    T_EFF1,
    T_EFF2,
    T_EFFSQ,
    T_HSAT,
    T_POINT,
    T_R_ATT,
    T_R_EFFORT,
    T_R_RATE,
    T_R_SUCCESS,
    T_R_TIME,
    T_RATE,
    T_REWARD,
    T_SUCCESS,
    T_TSAT,
    TASK,
    TASK_SIZE,
    TERM_NAMES,
    TERM_SIZE,
    TERMS,
    X_H,
    X_Q,
    X_W,
)

__all__ = ["OBS_SIZE", "OBS_LOW", "OBS_HIGH", "TASK_SIZE", "TERM_SIZE", "TERM_NAMES", "N_REWARD_CONFIG",
           "observe", "step", "step_parallel", "task_rows", "OBS", "TERMS", "TASK"]

FloatArray = NDArray[np.float64]
#: observations are float32 (the Gymnasium space's dtype); everything else is float64
ObsArray = NDArray[np.float32]
N_PARAM_OBS = TASK.field("param_obs").size


@njit(cache=True, inline="always", error_model="numpy")
def _evaluate(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, e1: float, e2: float, esq: float,
              tsat: float, hsat: float, obs: ObsArray, terms: FloatArray, a_sq: float) -> None:
    """Write the observation and reward terms of one state row (the step's accumulators given).

    Allocation-free: this runs once per env step on the hot path.
    """
    q0, q1, q2, q3 = x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3]
    c_ib = _dcm_product_entries(task, K_CIN, q0, q1, q2, q3)  # C_IB = C_IN C_NB
    ta, tb, tc = task[K_TAU], task[K_TAU + 1], task[K_TAU + 2]
    s0, s1, s2 = task[K_SIGMA], task[K_SIGMA + 1], task[K_SIGMA + 2]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for r in range(3):
        b0, b1, b2 = c_ib[3 * r], c_ib[3 * r + 1], c_ib[3 * r + 2]
        obs[O_CIB + 3 * r] = b0
        obs[O_CIB + 3 * r + 1] = b1
        obs[O_CIB + 3 * r + 2] = b2
        # tau_B = C_IB^T tau_I
        tr = ta if r == 0 else (tb if r == 1 else tc)
        t0 += b0 * tr
        t1 += b1 * tr
        t2 += b2 * tr
        if r == 2:  # direction of H in body components = row 3 of C_IB
            obs[O_HDIR] = b0
            obs[O_HDIR + 1] = b1
            obs[O_HDIR + 2] = b2
    wsc = task[K_WSCALE]
    obs[O_W] = x[X_W] / wsc
    obs[O_W + 1] = x[X_W + 1] / wsc
    obs[O_W + 2] = x[X_W + 2] / wsc
    obs[O_H] = x[X_H] / p[P_HMAX]
    obs[O_H + 1] = x[X_H + 1] / p[P_HMAX]
    obs[O_SIGMA] = s0
    obs[O_SIGMA + 1] = s1
    obs[O_SIGMA + 2] = s2
    obs[O_TAU] = t0
    obs[O_TAU + 1] = t1
    obs[O_TAU + 2] = t2
    c0 = s1 * t2 - s2 * t1
    c1 = s2 * t0 - s0 * t2
    c2 = s0 * t1 - s1 * t0
    pointing = math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), s0 * t0 + s1 * t1 + s2 * t2)
    best = math.pi
    for k in range(2):
        o = K_REST + 4 * k
        best = min(best, _error_angle(task[o], task[o + 1], task[o + 2], task[o + 3], q0, q1, q2, q3))
    obs[O_ATT] = best / math.pi
    obs[O_POINT] = pointing / math.pi
    for j in range(N_PARAM_OBS):
        obs[O_J + j] = task[K_POBS + j]
    rate = math.sqrt(x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2])
    success = 1.0 if (best < rw[RW_ANGLE] and rate < rw[RW_RATE_TOL]) else 0.0
    dt = rw[RW_DT]
    r_att = -rw[RW_ATT] * best / math.pi * dt
    r_rate = -rw[RW_RATE] * rate * dt
    r_eff = -rw[RW_EFFORT] * 0.5 * a_sq * dt
    r_suc = rw[RW_BONUS] * success
    r_time = -rw[RW_TIME] * dt
    terms[T_REWARD] = r_att + r_rate + r_eff + r_suc + r_time
    terms[T_R_ATT] = r_att
    terms[T_R_RATE] = r_rate
    terms[T_R_EFFORT] = r_eff
    terms[T_R_SUCCESS] = r_suc
    terms[T_ATT] = best
    terms[T_POINT] = pointing
    terms[T_RATE] = rate
    terms[T_SUCCESS] = success
    terms[T_TSAT] = tsat
    terms[T_HSAT] = hsat
    terms[T_EFF1] = e1
    terms[T_EFF2] = e2
    terms[T_EFFSQ] = esq
    terms[T_R_TIME] = r_time


@njit(cache=True, error_model="numpy")
def observe(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, obs: ObsArray,
            terms: FloatArray) -> None:
    """Observation and terms of a batch without moving it (used at reset; reward 0; serial: cheap)."""
    for i in range(x.shape[0]):
        _evaluate(x[i], p[i], task[i], rw, 0.0, 0.0, 0.0, 0.0, 0.0, obs[i], terms[i], 0.0)
        for name in (T_REWARD, T_R_ATT, T_R_RATE, T_R_EFFORT, T_R_SUCCESS, T_R_TIME):
            terms[i, name] = 0.0


@njit(cache=True, error_model="numpy")
def _step_blocks(b_lo: int, b_hi: int, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray,
                 task: FloatArray, rw: FloatArray, n_sub: int, obs: ObsArray, terms: FloatArray,
                 clipped: FloatArray) -> None:
    buf = np.empty(BUFFER_SIZE)
    n = x.shape[0]
    dt = rw[RW_DT] / n_sub
    for b in range(b_lo, b_hi):
        lo = b * BLOCK
        count = min(BLOCK, n - lo)
        gather_block(buf, lo, count, x, p)
        for lane in range(BLOCK):
            i = lo + min(lane, count - 1)
            a1 = min(1.0, max(-1.0, actions[i, 0]))
            a2 = min(1.0, max(-1.0, actions[i, 1]))
            if lane < count:
                clipped[i] = 1.0 if (a1 != actions[i, 0] or a2 != actions[i, 1]) else 0.0
            # an explicit dispatch: a mode added to MODES must be handled here too
            if mode == TORQUE:
                scale = p[i, P_GMAX]
            elif mode == MOMENTUM:
                scale = p[i, P_HMAX]
            else:
                scale = math.nan
            buf[B_U * BLOCK + lane] = a1 * scale
            buf[(B_U + 1) * BLOCK + lane] = a2 * scale
        integrate_block(buf, mode, n_sub, dt)
        scatter_state(buf, lo, count, x)
        for lane in range(count):
            i = lo + lane
            a1 = min(1.0, max(-1.0, actions[i, 0]))
            a2 = min(1.0, max(-1.0, actions[i, 1]))
            _evaluate(x[i], p[i], task[i], rw, buf[B_ACC * BLOCK + lane], buf[(B_ACC + 1) * BLOCK + lane],
                      buf[(B_ACC + 2) * BLOCK + lane], buf[(B_ACC + 3) * BLOCK + lane],
                      buf[(B_ACC + 4) * BLOCK + lane], obs[i], terms[i], a1 * a1 + a2 * a2)


@njit(cache=True, error_model="numpy")
def _first_nonfinite(actions: FloatArray) -> int:
    for i in range(actions.shape[0]):
        if not (math.isfinite(actions[i, 0]) and math.isfinite(actions[i, 1])):
            return i
    return -1


#: what the step kernels return for an action-mode code they do not know (nothing is changed then)
UNKNOWN_MODE = -2


@njit(cache=True, error_model="numpy")
def step(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
         n_sub: int, obs: ObsArray, terms: FloatArray, clipped: FloatArray) -> int:
    """Apply normalized actions in [-1, 1]^2 for one control period, in place (serial).

    Returns the index of the first row whose action is not finite (nothing is
    changed then), ``UNKNOWN_MODE`` for a mode code not in ``MODES``, or -1. Actions
    outside [-1, 1] are clipped and flagged in ``clipped``. Mode ``MODES["torque"]``
    scales actions by g_max (motor torque), ``MODES["momentum"]`` by h_max (commanded
    wheel momentum). The period is ``rw[RW_DT]``, in ``n_sub`` RK4 steps. A compiled
    function called directly: the single env's step pays no Python wrapper.
    """
    if mode != TORQUE and mode != MOMENTUM:
        return UNKNOWN_MODE
    bad = _first_nonfinite(actions)
    if bad >= 0:
        return bad
    _step_blocks(0, (x.shape[0] + BLOCK - 1) // BLOCK, x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
    return -1


@njit(cache=True, parallel=True, error_model="numpy")
def step_parallel(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                  rw: FloatArray, n_sub: int, obs: ObsArray, terms: FloatArray, clipped: FloatArray,
                  n_chunks: int) -> int:
    """:func:`step` with the blocks split in ``n_chunks`` chunks over the CPU cores (bit-identical)."""
    if mode != TORQUE and mode != MOMENTUM:
        return UNKNOWN_MODE
    bad = _first_nonfinite(actions)
    if bad >= 0:
        return bad
    n_blocks = (x.shape[0] + BLOCK - 1) // BLOCK
    chunks = max(1, min(n_blocks, n_chunks))
    for c in prange(chunks):
        _step_blocks(c * n_blocks // chunks, (c + 1) * n_blocks // chunks, x, actions, mode, p, task, rw, n_sub,
                     obs, terms, clipped)
    return -1


def task_rows(geo_c_in: FloatArray, geo_quat: FloatArray, sigma_b: FloatArray, alpha: FloatArray,
              param_obs: FloatArray, w_scale: FloatArray) -> FloatArray:
    """Pack per-episode constants (batched) into task rows (:data:`ssap_env.layout.TASK`)."""
    n = geo_c_in.shape[0]
    task = np.empty((n, TASK_SIZE))
    task[:, TASK["c_in"]] = geo_c_in.reshape(n, 9)
    task[:, TASK["rest_attitudes"]] = geo_quat.reshape(n, 8)
    task[:, TASK["sensor_axis"]] = sigma_b
    tau = TASK["target"]
    task[:, tau.start] = np.cos(alpha)
    task[:, tau.start + 1] = 0.0
    task[:, tau.start + 2] = np.sin(alpha)
    task[:, TASK["param_obs"]] = param_obs
    task[:, K_WSCALE] = w_scale
    return task


assert N_ACC == 5 and OBS_SIZE == OBS.size


@njit(cache=True, error_model="numpy")
def evaluate_rows(x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray, acc: FloatArray,
                  a_sq: FloatArray, obs: ObsArray, terms: FloatArray) -> None:
    """:func:`_evaluate` for a batch with the step's accumulators ``acc`` (N, N_ACC) given (the realistic path).

    The realistic path calls it twice: with the true state for the terms, and with the
    measured state for the observation.
    """
    for i in range(x.shape[0]):
        _evaluate(x[i], p[i], task[i], rw, acc[i, 0], acc[i, 1], acc[i, 2], acc[i, 3], acc[i, 4], obs[i], terms[i],
                  a_sq[i])


__all__ += ["evaluate_rows"]
