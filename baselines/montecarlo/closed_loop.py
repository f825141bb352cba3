"""The analytic controller in continuous time: the law evaluated inside every RK4 stage.

This is the paper's set-up (Section 4: the controller is part of the integrated
dynamics, maximum step 50 ms) and the engine of the Monte Carlo tools. The physics is
:mod:`ssap_env.dynamics` (its RK4 stage helpers and the wheel-servo law); only the
torque law differs from the env's: at every stage the wheel-momentum command of
:func:`baselines.montecarlo.law.wheel_momentum_command` is recomputed and fed to the servo.

A run ends at t_f, the first step end where the eigenaxis error to the target rest
attitude is below ``angle_tol`` and |w| below ``rate_tol`` (paper: 0.1 deg and
0.01 deg/s), or at ``t_max`` (t_f = NaN: not converged).

This module holds the public entry points and the one-run helpers (:func:`simulate_history`
flies a run step by step and records it). The Monte Carlo engine behind
:func:`run_closed_loop` is :mod:`baselines.montecarlo.blocks`. It flies blocks of runs on
SIMD lanes, in the exact libm build (the default) or in the opt-in ``simd`` build.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from baselines.montecarlo.law import ControllerParams, wheel_momentum_command
from ssap_env.attitude import dcm_product_entries, error_angle, frame_product_entries, qmul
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
    P_TAUH,
    STATE_SIZE,
    X_H,
    X_Q,
    X_W,
)
from ssap_env.scenario import DEFAULT_TIME_LIMIT

__all__ = ["stage_command", "CampaignResult", "run_closed_loop", "simulate_history", "N_RUN_STATS", "MATH_LIBS"]

FloatArray = NDArray[np.float64]
# per-run statistics columns
T_F, FINAL_ATT, FINAL_RATE, MAX_H, INIT_ATT, TORQUE_TIME = range(6)
N_RUN_STATS = 6


@kernel(inline=True)
def stage_command(x: State9, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float,
                  c: FloatArray, h0: float) -> tuple[float, float]:
    """Wheel-momentum command for the state 9-tuple ``x`` (target frame rows ``cin``, (9,)).

    ``h0`` = |H|, constant along a run (computed once by :func:`momentum_norm`).
    """
    # C_IB = C_IN C_NB; T_BI = C_IB^T, so t_ij = C_IB[j, i]
    m = dcm_product_entries(cin, 0, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])
    t11, t12, t13, t23, t31, t32, t33 = m[0], m[3], m[6], m[7], m[2], m[5], m[8]
    h1d, h2d = wheel_momentum_command(t11, t12, t13, t23, t31, t32, t33, x[X_H], x[X_H + 1], p[P_J], p[P_J + 1],
                                      p[P_J + 2], h0, p[P_GMAX], p[P_TAUH], psi_f, phi_f, c)
    return h1d, h2d


@kernel(inline=True)
def momentum_norm(x: State9, p: FloatArray) -> float:
    """|H| = |J w + S h| of a state row, N m s."""
    hb1, hb2, hb3 = body_momentum(x[X_W], x[X_W + 1], x[X_W + 2], x[X_H], x[X_H + 1], p[P_J], p[P_J + 1],
                                  p[P_J + 2])
    return math.sqrt(hb1 * hb1 + hb2 * hb2 + hb3 * hb3)


#: the plant constants a closed-loop stage reads, as columns of a parameter row, in the order of
#: :func:`plant_constants` (J, J_w, g_max, h_max, 1/J_i, 1/J_1..2 of the servo, 1/tau_h, tau_h)
PLANT_COLUMNS = (P_J, P_J + 1, P_J + 2, P_JW, P_GMAX, P_HMAX, P_MINV, P_MINV + 1, P_MINV + 2, P_JINV, P_JINV + 1,
                 P_ITAUH, P_TAUH)
N_PLANT = len(PLANT_COLUMNS)


@kernel(inline=True)
def plant_constants(p: FloatArray) -> tuple[float, ...]:
    """The entries :data:`PLANT_COLUMNS` of the parameter row ``p``, as a tuple."""
    return (p[P_J], p[P_J + 1], p[P_J + 2], p[P_JW], p[P_GMAX], p[P_HMAX], p[P_MINV], p[P_MINV + 1], p[P_MINV + 2],
            p[P_JINV], p[P_JINV + 1], p[P_ITAUH], p[P_TAUH])


@kernel(inline=True)
def frame_rows(cin: FloatArray) -> tuple[float, ...]:
    """The target frame C_IN, stored row-major in ``cin`` (9,), as a tuple."""
    return (cin[0], cin[1], cin[2], cin[3], cin[4], cin[5], cin[6], cin[7], cin[8])


def make_closed_loop_step(law: Any, contract: bool = False) -> Any:
    """One RK4 step of the closed loop over the given build of the law (closures, inlined by LLVM).

    The step takes scalars only, so the same code serves one run (:func:`simulate_history`)
    and the SIMD lanes of :mod:`baselines.montecarlo.blocks`: ``step(x, cn, psi_f, phi_f,
    h0, plant, c, dt) -> (x, torque-limit flag)``, ``cn`` = :func:`frame_rows`, ``plant`` =
    :func:`plant_constants`, ``c`` the controller row (array or tuple).
    """

    @kernel(inline=True, contract=contract, cache=False)
    def stage(xs: State9, cn: tuple[float, ...], psi_f: float, phi_f: float, h0: float, plant: tuple[float, ...],
              c: Any) -> tuple[State9, float]:
        """The law at one RK4 stage: command, servo torque, limits, derivative; returns (k, torque flag)."""
        j1, j2, j3, jw, gmax, hmax, mi1, mi2, mi3, ji1, ji2, itau, tau_h = plant
        # C_IB = C_IN C_NB; T_BI = C_IB^T, so t_ij = C_IB[j, i]
        m = frame_product_entries(cn[0], cn[1], cn[2], cn[3], cn[4], cn[5], cn[6], cn[7], cn[8],
                                  xs[X_Q], xs[X_Q + 1], xs[X_Q + 2], xs[X_Q + 3])
        u1, u2 = law(m[0], m[3], m[6], m[7], m[2], m[5], m[8], xs[X_H], xs[X_H + 1], j1, j2, j3, h0, gmax, tau_h,
                     psi_f, phi_f, c)
        g1, g2, tsat, _ = held_law(xs, u1, u2, MOMENTUM, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
        return state_derivative(xs, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3), tsat

    @kernel(inline=True, contract=contract, cache=False)
    def step(x: State9, cn: tuple[float, ...], psi_f: float, phi_f: float, h0: float, plant: tuple[float, ...],
             c: Any, dt: float) -> tuple[State9, float]:
        half = 0.5 * dt
        # the four stages written out: (point, weight) = (x, 1), (x + dt/2 k, 2), (x + dt/2 k, 2), (x + dt k, 1)
        k, f = stage(x, cn, psi_f, phi_f, h0, plant, c)
        s = rk4_sum(RK4_ZERO, k, 1.0)
        k, f2 = stage(rk4_point(x, k, half), cn, psi_f, phi_f, h0, plant, c)
        s = rk4_sum(s, k, 2.0)
        f = max(f, f2)
        k, f2 = stage(rk4_point(x, k, half), cn, psi_f, phi_f, h0, plant, c)
        s = rk4_sum(s, k, 2.0)
        f = max(f, f2)
        k, f2 = stage(rk4_point(x, k, dt), cn, psi_f, phi_f, h0, plant, c)
        s = rk4_sum(s, k, 1.0)
        f = max(f, f2)
        return rk4_finish(x, s, dt), f

    return step


_closed_loop_step = make_closed_loop_step(wheel_momentum_command)


@kernel(inline=True)
def _row(x: FloatArray) -> State9:
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8])


@kernel(inline=True)
def _attitude_error(x: State9, qref: FloatArray) -> float:
    """Eigenaxis angle between the attitude of the state ``x`` and ``qref``, rad."""
    return error_angle(qref[0], qref[1], qref[2], qref[3], x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])


@kernel(inline=True)
def within_angle(x: State9, qref: FloatArray, angle_tol: float, lo: float, hi: float) -> bool:
    """``_attitude_error(x, qref) < angle_tol``, with the atan2 only where the answer is close.

    The error angle is 2 atan2(|e_v|, |e0|), e = qref* (x) q, so it is below angle_tol
    where |e_v|^2 < tan^2(angle_tol / 2) e0^2. ``(lo, hi)`` = :func:`angle_test_bounds`
    brackets that threshold 1e-6 apart in relative terms, far wider than any rounding.
    Outside the bracket the answer is certain, and inside it the exact test decides. So
    the answer is always the exact test's, at the cost of one quaternion product.
    """
    e0, e1, e2, e3 = qmul(qref[0], -qref[1], -qref[2], -qref[3], x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_Q + 3])
    v = e1 * e1 + e2 * e2 + e3 * e3
    s = e0 * e0
    if v < lo * s:
        return True
    if v > hi * s:
        return False
    return _attitude_error(x, qref) < angle_tol


def angle_test_bounds(angle_tol: float) -> tuple[float, float]:
    """The bracket (lo, hi) of :func:`within_angle` for ``angle_tol`` (rad)."""
    if not 0.0 < angle_tol < math.pi:  # no useful bracket: always the exact test
        return -1.0, math.inf
    t2 = math.tan(0.5 * angle_tol) ** 2
    return t2 * (1.0 - 1e-6), t2 * (1.0 + 1e-6)


#: the ``math_lib`` choices of :func:`run_closed_loop`
MATH_LIBS = ("libm", "simd")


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
                    chunks: int | None = None, math_lib: str = "libm") -> CampaignResult:
    """Run the continuous-time closed loop from each initial state until convergence.

    Args:
        x0: (N, 9) initial states. params: (N, N_PARAMS) or (N_PARAMS,) parameter rows.
        c_in: (N, 3, 3) target frames F_I. target_euler: (N, 2) (Psi_f, Phi_f) of the
            target rest attitude. target_quat: (N, 4) the same attitude (for Delta-theta).
        chunks: work split for the cores (default 4 per thread). Results do not depend on it.
        math_lib: ``"libm"`` (default; bit-identical, the reference) or ``"simd"``, the
            opt-in build of :mod:`baselines.montecarlo.blocks` (vectorized atan2, asin and
            exp within 2 ulp of libm, FMA contraction: faster, not bit-identical).
    """
    if math_lib not in MATH_LIBS:
        raise ValueError(f"math_lib must be one of {MATH_LIBS}, got {math_lib!r}")
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    n = x0.shape[0]
    p = np.ascontiguousarray(np.broadcast_to(params, (n, N_PARAMS)), dtype=np.float64)
    cin = np.ascontiguousarray(np.asarray(c_in, dtype=np.float64).reshape(n, 9))
    tgt = np.ascontiguousarray(target_euler, dtype=np.float64).reshape(n, 2)
    qref = np.ascontiguousarray(target_quat, dtype=np.float64).reshape(n, 4)
    c = (controller or ControllerParams()).as_row()
    stats = np.empty((n, N_RUN_STATS))
    final = np.empty((n, STATE_SIZE))
    # the engine is built on this module's stage helpers, hence imported here
    from baselines.montecarlo import blocks

    n_chunks = max(1, min(n, chunks or blocks.CHUNKS_PER_THREAD * numba.get_num_threads()))
    dt = float(p[0, P_DT])
    kernel = blocks.run_parallel_libm if math_lib == "libm" else blocks.run_parallel_simd
    # Runs differ in length (100-800 s): hand chunks out one at a time rather than
    # splitting them statically between the threads, so no core idles at the end.
    with numba.parallel_chunksize(1):
        angle_tol = math.radians(angle_tol_deg)
        kernel(x0, p, cin, tgt, qref, c, float(t_max), dt, angle_tol, math.radians(rate_tol_deg_s),
               *angle_test_bounds(angle_tol), stats, final, n_chunks)
    return CampaignResult(t_f=stats[:, T_F], initial_attitude_error=stats[:, INIT_ATT],
                          final_attitude_error=stats[:, FINAL_ATT], final_rate=stats[:, FINAL_RATE],
                          max_wheel_momentum=stats[:, MAX_H], torque_limited_time=stats[:, TORQUE_TIME],
                          final_state=final)


@kernel
def _history(x0: FloatArray, p: FloatArray, cin: FloatArray, psi_f: float, phi_f: float, c: FloatArray,
             n_steps: int, dt: float, every: int, out_x: FloatArray, out_u: FloatArray, out_g: FloatArray) -> None:
    x = _row(x0)
    h0 = momentum_norm(x, p)
    cn, plant = frame_rows(cin), plant_constants(p)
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
            x, _ = _closed_loop_step(x, cn, psi_f, phi_f, h0, plant, c, dt)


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
