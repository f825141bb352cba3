"""The analytic controller in continuous time: the law evaluated inside every RK4 stage.

This is the paper's set-up (Section 4: the controller is part of the integrated
dynamics, maximum step 50 ms) and the engine of the Monte Carlo tools. The physics is
:mod:`ssap_env.dynamics` (its RK4 stage helpers and the wheel-servo law); only the
torque law differs from the env's: at every stage the wheel-momentum command of
:func:`baselines.law.wheel_momentum_command` is recomputed and fed to the servo.

A run ends at t_f, the first step end where the eigenaxis error to the target rest
attitude is below ``angle_tol`` and |w| below ``rate_tol`` (paper: 0.1 deg and
0.01 deg/s), or at ``t_max`` (t_f = NaN: not converged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from baselines.law import ControllerParams, wheel_momentum_command
from ssap_env.attitude import _dcm_product_entries, _error_angle
from ssap_env.dynamics import (
    MOMENTUM,
    RK4_ZERO,
    State9,
    body_momentum,
    held_law,
    rk4_finish,
    rk4_point,
    rk4_sum,
    state_derivative,
)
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
    P_TAUH,
    STATE_SIZE,
    X_H,
    X_Q,
    X_W,
)
from ssap_env.scenario import DEFAULT_TIME_LIMIT

__all__ = ["stage_command", "CampaignResult", "run_closed_loop", "simulate_history", "N_RUN_STATS"]

FloatArray = NDArray[np.float64]
# per-run statistics columns
T_F, FINAL_ATT, FINAL_RATE, MAX_H, INIT_ATT, TORQUE_TIME = range(6)
N_RUN_STATS = 6


@njit(cache=True, inline="always", error_model="numpy")
def stage_command(x: State9, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float,
                  c: FloatArray, h0: float) -> tuple[float, float]:
    """Wheel-momentum command for the state 9-tuple ``x`` (target frame rows ``cin``, (9,)).

    ``h0`` = |H|, constant along a run (computed once by :func:`momentum_norm`).
    """
    # C_IB = C_IN C_NB; T_BI = C_IB^T, so t_ij = C_IB[j, i]
    m = _dcm_product_entries(cin, 0, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])
    t11, t12, t13, t23, t31, t32, t33 = m[0], m[3], m[6], m[7], m[2], m[5], m[8]
    return wheel_momentum_command(t11, t12, t13, t23, t31, t32, t33, x[X_H], x[X_H + 1], p[P_J], p[P_J + 1],
                                  p[P_J + 2], h0, p[P_GMAX], p[P_TAUH], psi_f, phi_f, c)


@njit(cache=True, inline="always", error_model="numpy")
def momentum_norm(x: State9, p: FloatArray) -> float:
    """|H| = |J w + S h| of a state row, N m s."""
    hb1, hb2, hb3 = body_momentum(x[X_W], x[X_W + 1], x[X_W + 2], x[X_H], x[X_H + 1], p[P_J], p[P_J + 1],
                                  p[P_J + 2])
    return math.sqrt(hb1 * hb1 + hb2 * hb2 + hb3 * hb3)


@njit(cache=True, inline="always", error_model="numpy")
def _stage(xs: State9, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float,
           c: FloatArray, h0: float) -> tuple[State9, float]:
    """The law at one RK4 stage: command, servo torque, limits, derivative; returns (k, torque flag)."""
    u1, u2 = stage_command(xs, p, cin, psi_f, phi_f, c, h0)
    j1, j2, j3, jw = p[P_J], p[P_J + 1], p[P_J + 2], p[P_JW]
    g1, g2, tsat, _ = held_law(xs, u1, u2, MOMENTUM, j1, j2, j3, jw, p[P_GMAX], p[P_HMAX], p[P_JINV],
                               p[P_JINV + 1], p[P_ITAUH])
    k = state_derivative(xs, g1, g2, j1, j2, j3, jw, p[P_MINV], p[P_MINV + 1], p[P_MINV + 2])
    return k, tsat


@njit(cache=True, inline="always", error_model="numpy")
def _closed_loop_step(x: State9, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float,
                      c: FloatArray, h0: float, dt: float) -> tuple[State9, float]:
    """One RK4 step of the closed loop (the law in every stage); returns (x, torque-limit flag)."""
    half = 0.5 * dt
    k, f = _stage(x, p, cin, psi_f, phi_f, c, h0)
    s = rk4_sum(RK4_ZERO, k, 1.0)
    k, f2 = _stage(rk4_point(x, k, half), p, cin, psi_f, phi_f, c, h0)
    s = rk4_sum(s, k, 2.0)
    f = max(f, f2)
    k, f2 = _stage(rk4_point(x, k, half), p, cin, psi_f, phi_f, c, h0)
    s = rk4_sum(s, k, 2.0)
    f = max(f, f2)
    k, f2 = _stage(rk4_point(x, k, dt), p, cin, psi_f, phi_f, c, h0)
    s = rk4_sum(s, k, 1.0)
    f = max(f, f2)
    return rk4_finish(x, s, dt), f


@njit(cache=True, inline="always", error_model="numpy")
def _row(x: FloatArray) -> State9:
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])


@njit(cache=True, inline="always", error_model="numpy")
def _attitude_error(x: State9, qref: FloatArray) -> float:
    """Eigenaxis angle between the attitude of the state ``x`` and ``qref``, rad."""
    return _error_angle(qref[0], qref[1], qref[2], qref[3], x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])


#: runs advanced together, stage by stage: the law is a long chain of dependent libm calls
#: (three atan2, asin, exp), so one run leaves the core waiting on latency; the stages of
#: independent runs overlap in the out-of-order window instead (same arithmetic per run)
LANES = 4


@njit(cache=True, inline="always", error_model="numpy")
def _lane_stage(xs: State9, p: FloatArray, cin: FloatArray, tgt: FloatArray,
                c: FloatArray, h0: float, ka: FloatArray, lane: int) -> float:
    k, f = _stage(xs, p, cin, tgt[0], tgt[1], c, h0)
    for j in range(STATE_SIZE):
        ka[lane, j] = k[j]
    return f


@njit(cache=True, error_model="numpy")
def _run_rows(lo: int, hi: int, x0: FloatArray, p: FloatArray, cin: FloatArray, target: FloatArray,
               qref: FloatArray, c: FloatArray, t_max: float, dt: float, angle_tol: float, rate_tol: float,
               stats: FloatArray, final: FloatArray) -> None:
    """Runs ``lo..hi`` with ``LANES`` in flight; a lane whose run ends takes the next one.

    Each run's arithmetic is the single-run RK4 of :func:`_closed_loop_step` stage for
    stage, so results do not depend on which lane or in which company a run is flown.
    """
    n_steps = int(math.ceil(t_max / dt - 1e-9))
    rate_tol_sq = rate_tol * rate_tol
    half = 0.5 * dt
    xa = np.empty((LANES, STATE_SIZE))
    ka = np.empty((LANES, STATE_SIZE))
    sa = np.empty((LANES, STATE_SIZE))
    run = np.full(LANES, -1)
    step = np.zeros(LANES, dtype=np.int64)
    h0 = np.zeros(LANES)
    max_h = np.zeros(LANES)
    torque_time = np.zeros(LANES)
    flag = np.zeros(LANES)
    nxt = lo
    active = 0
    for lane in range(LANES):  # fill the lanes
        if nxt < hi:
            run[lane] = nxt
            nxt += 1
            active += 1
    started = np.zeros(LANES, dtype=np.bool_)
    while active > 0:
        for lane in range(LANES):  # start the runs just loaded
            i = run[lane]
            if i >= 0 and not started[lane]:
                x = _row(x0[i])
                for j in range(STATE_SIZE):
                    xa[lane, j] = x[j]
                stats[i, INIT_ATT] = _attitude_error(x, qref[i])
                stats[i, T_F] = np.nan
                max_h[lane] = max(abs(x[X_H]), abs(x[X_H + 1]))
                torque_time[lane] = 0.0
                h0[lane] = momentum_norm(x, p[i])
                step[lane] = 0
                started[lane] = True
        # one RK4 step of every active lane, stage by stage
        for lane in range(LANES):
            i = run[lane]
            if i >= 0:
                x = _row(xa[lane])
                flag[lane] = _lane_stage(x, p[i], cin[i], target[i], c, h0[lane], ka, lane)
                k = _row(ka[lane])
                s = rk4_sum(RK4_ZERO, k, 1.0)
                for j in range(STATE_SIZE):
                    sa[lane, j] = s[j]
        for w, cc in ((2.0, half), (2.0, half), (1.0, dt)):
            for lane in range(LANES):
                i = run[lane]
                if i >= 0:
                    xs = rk4_point(_row(xa[lane]), _row(ka[lane]), cc)
                    flag[lane] = max(flag[lane], _lane_stage(xs, p[i], cin[i], target[i], c, h0[lane], ka, lane))
                    s = rk4_sum(_row(sa[lane]), _row(ka[lane]), w)
                    for j in range(STATE_SIZE):
                        sa[lane, j] = s[j]
        for lane in range(LANES):
            i = run[lane]
            if i < 0:
                continue
            x = rk4_finish(_row(xa[lane]), _row(sa[lane]), dt)
            for j in range(STATE_SIZE):
                xa[lane, j] = x[j]
            step[lane] += 1
            max_h[lane] = max(max_h[lane], abs(x[X_H]), abs(x[X_H + 1]))
            torque_time[lane] += flag[lane] * dt
            done = step[lane] >= n_steps
            # the attitude error costs an atan2: test the (cheap) rate first
            if (x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2] < rate_tol_sq
                    and _attitude_error(x, qref[i]) < angle_tol):
                stats[i, T_F] = step[lane] * dt
                done = True
            if done:
                stats[i, FINAL_ATT] = _attitude_error(x, qref[i])
                stats[i, FINAL_RATE] = math.sqrt(x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2])
                stats[i, MAX_H] = max_h[lane]
                stats[i, TORQUE_TIME] = torque_time[lane]
                for j in range(STATE_SIZE):
                    final[i, j] = x[j]
                started[lane] = False
                if nxt < hi:
                    run[lane] = nxt
                    nxt += 1
                else:
                    run[lane] = -1
                    active -= 1


@njit(cache=True, parallel=True, error_model="numpy")
def _run_parallel(x0: FloatArray, p: FloatArray, cin: FloatArray, target: FloatArray, qref: FloatArray,
                  c: FloatArray, t_max: float, dt: float, angle_tol: float, rate_tol: float, stats: FloatArray,
                  final: FloatArray, n_chunks: int) -> None:
    n = x0.shape[0]
    for k in prange(n_chunks):
        _run_rows(k * n // n_chunks, (k + 1) * n // n_chunks, x0, p, cin, target, qref, c, t_max, dt,
                  angle_tol, rate_tol, stats, final)


@dataclass(frozen=True)
class CampaignResult:
    """Per-run outcome of a batch of closed-loop runs (arrays over runs).

    t_f is in s (NaN where the run did not converge by t_max); angles in rad,
    rates in rad/s, max_wheel_momentum in N m s, torque_limited_time in s.
    """

    t_f: FloatArray
    initial_attitude_error: FloatArray
    final_attitude_error: FloatArray
    final_rate: FloatArray
    max_wheel_momentum: FloatArray
    torque_limited_time: FloatArray
    final_state: FloatArray

    @property
    def converged(self) -> NDArray[np.bool_]:
        return np.isfinite(self.t_f)


def run_closed_loop(x0: FloatArray, params: FloatArray, c_in: FloatArray, target_euler: FloatArray,
                    target_quat: FloatArray, controller: ControllerParams | None = None, *,
                    t_max: float = DEFAULT_TIME_LIMIT, angle_tol_deg: float = 0.1, rate_tol_deg_s: float = 0.01,
                    chunks: int | None = None) -> CampaignResult:
    """Run the continuous-time closed loop from each initial state until convergence.

    Args:
        x0: (N, 9) initial states. params: (N, N_PARAMS) or (N_PARAMS,) parameter rows.
        c_in: (N, 3, 3) target frames F_I. target_euler: (N, 2) (Psi_f, Phi_f) of the
            target rest attitude. target_quat: (N, 4) the same attitude (for Delta-theta).
        chunks: work split for the cores (default 32 per thread). Results do not depend on it.
    """
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    n = x0.shape[0]
    p = np.ascontiguousarray(np.broadcast_to(params, (n, N_PARAMS)), dtype=np.float64)
    cin = np.ascontiguousarray(np.asarray(c_in, dtype=np.float64).reshape(n, 9))
    tgt = np.ascontiguousarray(target_euler, dtype=np.float64).reshape(n, 2)
    qref = np.ascontiguousarray(target_quat, dtype=np.float64).reshape(n, 4)
    c = (controller or ControllerParams()).as_row()
    stats = np.empty((n, N_RUN_STATS))
    final = np.empty((n, STATE_SIZE))
    n_chunks = max(1, min(n, chunks or 32 * numba.get_num_threads()))
    dt = float(p[0, P_DT])
    # Runs differ in length (100-800 s): hand chunks out one at a time rather than
    # splitting them statically between the threads, so no core idles at the end.
    with numba.parallel_chunksize(1):
        _run_parallel(x0, p, cin, tgt, qref, c, float(t_max), dt, math.radians(angle_tol_deg),
                      math.radians(rate_tol_deg_s), stats, final, n_chunks)
    return CampaignResult(t_f=stats[:, T_F], initial_attitude_error=stats[:, INIT_ATT],
                          final_attitude_error=stats[:, FINAL_ATT], final_rate=stats[:, FINAL_RATE],
                          max_wheel_momentum=stats[:, MAX_H], torque_limited_time=stats[:, TORQUE_TIME],
                          final_state=final)


@njit(cache=True, error_model="numpy")
def _history(x0: FloatArray, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float, c: FloatArray,
             n_steps: int, dt: float, every: int, out_x: FloatArray, out_u: FloatArray, out_g: FloatArray) -> None:
    x = _row(x0)
    h0 = momentum_norm(x, p)
    r = 0
    for k in range(n_steps + 1):
        if k % every == 0:
            for j in range(STATE_SIZE):
                out_x[r, j] = x[j]
            u1, u2 = stage_command(x, p, cin, psi_f, phi_f, c, h0)
            out_u[r, 0], out_u[r, 1] = u1, u2
            g1, g2, _, _ = held_law(x, u1, u2, MOMENTUM, p[P_J], p[P_J + 1], p[P_J + 2], p[P_JW], p[P_GMAX],
                                    p[P_HMAX], p[P_JINV], p[P_JINV + 1], p[P_ITAUH])
            out_g[r, 0], out_g[r, 1] = g1, g2
            r += 1
        if k < n_steps:
            x, _ = _closed_loop_step(x, p, cin, psi_f, phi_f, c, h0, dt)


def simulate_history(x0: FloatArray, params: FloatArray, c_in: FloatArray, target_euler: FloatArray,
                     controller: ControllerParams | None = None, *, duration: float = 600.0,
                     every: int = 1) -> dict[str, FloatArray]:
    """Time history of one closed-loop run (every ``every`` integration steps).

    Returns ``t`` (s), ``x`` (states), ``h_cmd`` (wheel-momentum command, N m s) and
    ``torque`` (motor torque, N m) at the sample instants.
    """
    p = np.ascontiguousarray(params, dtype=np.float64)
    dt = float(p[P_DT])
    n_steps = int(math.ceil(duration / dt - 1e-9))
    rows = n_steps // every + 1
    out_x, out_u, out_g = np.empty((rows, STATE_SIZE)), np.empty((rows, 2)), np.empty((rows, 2))
    c = (controller or ControllerParams()).as_row()
    _history(np.asarray(x0, dtype=np.float64), p, np.ascontiguousarray(c_in, dtype=np.float64).reshape(9),
             float(target_euler[0]), float(target_euler[1]), c, n_steps, dt, every, out_x, out_u, out_g)
    t: FloatArray = np.asarray(np.arange(rows) * dt * every, dtype=np.float64)
    return {"t": t, "x": out_x, "h_cmd": out_u, "torque": out_g}
