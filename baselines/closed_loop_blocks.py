"""The closed-loop engine: the analytic law in every RK4 stage, 8 runs per SIMD block.

This is the Monte Carlo engine behind :func:`baselines.closed_loop.run_closed_loop`, in
two builds of one source:

* ``libm`` (the default): the law with libm's atan2, asin and exp, no fastmath. Its
  per-run results are bit-identical to the row-by-row loop that came before it
  (``tests/test_slow.py`` pins all 50,000 Table 1 runs). libm's scalar calls stay
  scalar; everything around them runs on packed lanes.
* ``simd`` (opt-in): the law with :mod:`baselines.vector_math`'s functions (within 2 ulp
  of libm), and FMA contraction allowed, so that the whole stage vectorizes. The libm
  build cannot go below its libm calls, three atan2 and one asin per stage
  (``python -m baselines.bench`` prints that floor). Results differ in the last bits, so
  a run could end one step earlier or later. ``python -m baselines.bench --compare``
  checks it run by run on the Table 1 campaigns.

Layout (as in :mod:`ssap_env.dynamics`): a block holds :data:`BLOCK` runs in one flat
structure-of-arrays buffer, ``buf[field * BLOCK + lane]``. The lane loop of
:func:`_step_lanes` has a fixed trip count and constant offsets, so it compiles to packed
instructions, one lane per run, with the four RK4 stages written out inside it. Between
steps, a lane whose run has ended is refilled with the next run. Lanes left with no run
keep integrating their last state, and their results are thrown away. A lane's
arithmetic does not depend on its neighbours, so no result depends on the block, the
chunk or the thread a run lands in (tested).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange

from baselines.closed_loop import (
    FINAL_ATT,
    FINAL_RATE,
    INIT_ATT,
    MAX_H,
    T_F,
    TORQUE_TIME,
    _attitude_error,
    _row,
    momentum_norm,
    within_angle,
)
from baselines.law import wheel_momentum_command, wheel_momentum_command_simd
from ssap_env.attitude import frame_product_entries
from ssap_env.dynamics import MOMENTUM, RK4_ZERO, State9, held_law, rk4_finish, rk4_point, rk4_sum, state_derivative
from ssap_env.layout import (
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

__all__ = ["BLOCK", "CHUNKS_PER_THREAD", "run_parallel_libm", "run_parallel_simd"]

BLOCK = 8
#: chunks of runs per thread: a chunk keeps BLOCK runs in flight, so it needs many runs to keep
#: its lanes busy, and a few per thread share out the uneven run lengths (100-800 s)
CHUNKS_PER_THREAD = 4
# buffer fields (each BLOCK floats): state, plant constants, target frame rows, target angles, |H|, flag
(_F_J1, _F_J2, _F_J3, _F_JW, _F_GMAX, _F_HMAX, _F_MI1, _F_MI2, _F_MI3, _F_JI1, _F_JI2, _F_ITAU,
 _F_TAUH) = range(STATE_SIZE, STATE_SIZE + 13)
_F_CIN = STATE_SIZE + 13
_F_PSIF, _F_PHIF, _F_H0, _F_FLAG = range(_F_CIN + 9, _F_CIN + 13)
_FIELDS = _F_FLAG + 1


def _make_step(law: Any) -> Any:
    """The block step over the given build of the law (a closure, inlined by numba)."""

    @njit(inline="always", error_model="numpy")
    def stage(xs: State9, cn: tuple[float, ...], psi_f: float, phi_f: float, h0: float, plant: tuple[float, ...],
              c: tuple[float, ...]) -> tuple[State9, float]:
        """:func:`baselines.closed_loop._stage` on scalars (``plant``: see step_lanes)."""
        j1, j2, j3, jw, gmax, hmax, mi1, mi2, mi3, ji1, ji2, itau, tau_h = plant
        m = frame_product_entries(cn[0], cn[1], cn[2], cn[3], cn[4], cn[5], cn[6], cn[7], cn[8],
                                  xs[X_Q], xs[X_Q + 1], xs[X_Q + 2], xs[X_Q + 3])
        u1, u2 = law(m[0], m[3], m[6], m[7], m[2], m[5], m[8], xs[X_H], xs[X_H + 1], j1, j2, j3, h0, gmax, tau_h,
                     psi_f, phi_f, c)
        g1, g2, tsat, _ = held_law(xs, u1, u2, MOMENTUM, j1, j2, j3, jw, gmax, hmax, ji1, ji2, itau)
        return state_derivative(xs, g1, g2, j1, j2, j3, jw, mi1, mi2, mi3), tsat

    @njit(inline="always", error_model="numpy")
    def step_lanes(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
        """One RK4 step of every lane of the block (the vectorized loop)."""
        half = 0.5 * dt
        for lane in range(BLOCK):
            x = (buf[0 * BLOCK + lane], buf[1 * BLOCK + lane], buf[2 * BLOCK + lane], buf[3 * BLOCK + lane],
                 buf[4 * BLOCK + lane], buf[5 * BLOCK + lane], buf[6 * BLOCK + lane], buf[7 * BLOCK + lane],
                 buf[8 * BLOCK + lane])
            j1, j2, j3, jw = buf[_F_J1 * BLOCK + lane], buf[_F_J2 * BLOCK + lane], buf[_F_J3 * BLOCK + lane], \
                buf[_F_JW * BLOCK + lane]
            gmax, hmax, tau_h, itau = buf[_F_GMAX * BLOCK + lane], buf[_F_HMAX * BLOCK + lane], \
                buf[_F_TAUH * BLOCK + lane], buf[_F_ITAU * BLOCK + lane]
            mi1, mi2, mi3 = buf[_F_MI1 * BLOCK + lane], buf[_F_MI2 * BLOCK + lane], buf[_F_MI3 * BLOCK + lane]
            ji1, ji2 = buf[_F_JI1 * BLOCK + lane], buf[_F_JI2 * BLOCK + lane]
            cn = (buf[(_F_CIN + 0) * BLOCK + lane], buf[(_F_CIN + 1) * BLOCK + lane],
                  buf[(_F_CIN + 2) * BLOCK + lane], buf[(_F_CIN + 3) * BLOCK + lane],
                  buf[(_F_CIN + 4) * BLOCK + lane], buf[(_F_CIN + 5) * BLOCK + lane],
                  buf[(_F_CIN + 6) * BLOCK + lane], buf[(_F_CIN + 7) * BLOCK + lane],
                  buf[(_F_CIN + 8) * BLOCK + lane])
            psi_f, phi_f, h0 = buf[_F_PSIF * BLOCK + lane], buf[_F_PHIF * BLOCK + lane], buf[_F_H0 * BLOCK + lane]
            plant = (j1, j2, j3, jw, gmax, hmax, mi1, mi2, mi3, ji1, ji2, itau, tau_h)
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
            x = rk4_finish(x, s, dt)
            for j in range(STATE_SIZE):
                buf[j * BLOCK + lane] = x[j]
            buf[_F_FLAG * BLOCK + lane] = f

    return step_lanes


_step_lanes_libm = _make_step(wheel_momentum_command)
_step_lanes_simd = _make_step(wheel_momentum_command_simd)


@njit(cache=True, error_model="numpy")
def _step_libm(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
    _step_lanes_libm(buf, c, dt)


# the opt-in build's step, compiled apart so that its flags reach no bookkeeping: "contract"
# alone of the fastmath flags (FMA; nothing reassociated, no finite-math assumptions)
@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _step_simd(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
    _step_lanes_simd(buf, c, dt)


@njit(cache=True, inline="always", error_model="numpy")
def _load(buf: np.ndarray, lane: int, i: int, x0: np.ndarray, p: np.ndarray, cin: np.ndarray,
          target: np.ndarray) -> None:
    """Put run ``i`` into ``lane``."""
    pi = p[i]
    for j in range(STATE_SIZE):
        buf[j * BLOCK + lane] = x0[i, j]
    for f, col in ((_F_J1, P_J), (_F_J2, P_J + 1), (_F_J3, P_J + 2), (_F_JW, P_JW), (_F_GMAX, P_GMAX),
                   (_F_HMAX, P_HMAX), (_F_MI1, P_MINV), (_F_MI2, P_MINV + 1), (_F_MI3, P_MINV + 2),
                   (_F_JI1, P_JINV), (_F_JI2, P_JINV + 1), (_F_ITAU, P_ITAUH), (_F_TAUH, P_TAUH)):
        buf[f * BLOCK + lane] = pi[col]
    for j in range(9):
        buf[(_F_CIN + j) * BLOCK + lane] = cin[i, j]
    buf[_F_PSIF * BLOCK + lane] = target[i, 0]
    buf[_F_PHIF * BLOCK + lane] = target[i, 1]
    buf[_F_H0 * BLOCK + lane] = momentum_norm(_row(x0[i]), pi)


def _make_rows(step_block: Any) -> Any:
    """The loop over a chunk's runs around the given block step (a closure, inlined by numba)."""

    @njit(inline="always", error_model="numpy")
    def run_rows(lo: int, hi: int, x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray,
                 qref: np.ndarray, c_row: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float,
                 tan_lo: float, tan_hi: float, stats: np.ndarray, final: np.ndarray) -> None:
        """Runs ``lo..hi`` through one block (stopping rule: see :mod:`baselines.closed_loop`)."""
        if hi <= lo:
            return
        c = (c_row[0], c_row[1], c_row[2], c_row[3], c_row[4], c_row[5], c_row[6])
        n_steps = int(math.ceil(t_max / dt - 1e-9))
        rate_tol_sq = rate_tol * rate_tol
        buf = np.empty(_FIELDS * BLOCK)
        run = np.full(BLOCK, -1)
        step = np.zeros(BLOCK, dtype=np.int64)
        max_h = np.zeros(BLOCK)
        torque_time = np.zeros(BLOCK)
        nxt = lo
        active = 0
        for lane in range(BLOCK):
            # a lane with no run flies a copy of the first one (results discarded)
            i = nxt if nxt < hi else lo
            _load(buf, lane, i, x0, p, cin, target)
            if nxt < hi:
                run[lane] = i
                nxt += 1
                active += 1
        for lane in range(BLOCK):
            i = run[lane]
            if i >= 0:
                stats[i, INIT_ATT] = _attitude_error(_row(x0[i]), qref[i])
                stats[i, T_F] = np.nan
                max_h[lane] = max(abs(x0[i, X_H]), abs(x0[i, X_H + 1]))
        while active > 0:
            step_block(buf, c, dt)
            for lane in range(BLOCK):
                i = run[lane]
                if i < 0:
                    continue
                x = (buf[0 * BLOCK + lane], buf[1 * BLOCK + lane], buf[2 * BLOCK + lane], buf[3 * BLOCK + lane],
                     buf[4 * BLOCK + lane], buf[5 * BLOCK + lane], buf[6 * BLOCK + lane], buf[7 * BLOCK + lane],
                     buf[8 * BLOCK + lane])
                step[lane] += 1
                max_h[lane] = max(max_h[lane], abs(x[X_H]), abs(x[X_H + 1]))
                torque_time[lane] += buf[_F_FLAG * BLOCK + lane] * dt
                done = step[lane] >= n_steps
                if (x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2] < rate_tol_sq
                        and within_angle(x, qref[i], angle_tol, tan_lo, tan_hi)):
                    stats[i, T_F] = step[lane] * dt
                    done = True
                if not done:
                    continue
                stats[i, FINAL_ATT] = _attitude_error(x, qref[i])
                stats[i, FINAL_RATE] = math.sqrt(x[X_W] * x[X_W] + x[X_W + 1] * x[X_W + 1] + x[X_W + 2] * x[X_W + 2])
                stats[i, MAX_H] = max_h[lane]
                stats[i, TORQUE_TIME] = torque_time[lane]
                for j in range(STATE_SIZE):
                    final[i, j] = x[j]
                if nxt < hi:
                    i = nxt
                    nxt += 1
                    run[lane] = i
                    _load(buf, lane, i, x0, p, cin, target)
                    stats[i, INIT_ATT] = _attitude_error(_row(x0[i]), qref[i])
                    stats[i, T_F] = np.nan
                    step[lane] = 0
                    torque_time[lane] = 0.0
                    max_h[lane] = max(abs(x0[i, X_H]), abs(x0[i, X_H + 1]))
                else:
                    run[lane] = -1
                    active -= 1

    return run_rows


_rows_libm = _make_rows(_step_libm)
_rows_simd = _make_rows(_step_simd)


@njit(cache=True, parallel=True, error_model="numpy")
def run_parallel_libm(x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray, qref: np.ndarray,
                      c: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float, tan_lo: float,
                      tan_hi: float, stats: np.ndarray, final: np.ndarray, n_chunks: int) -> None:
    """All runs with the libm build, in ``n_chunks`` chunks shared out between the threads."""
    n = x0.shape[0]
    for k in prange(n_chunks):
        _rows_libm(k * n // n_chunks, (k + 1) * n // n_chunks, x0, p, cin, target, qref, c, t_max, dt,
                   angle_tol, rate_tol, tan_lo, tan_hi, stats, final)


@njit(cache=True, parallel=True, error_model="numpy")
def run_parallel_simd(x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray, qref: np.ndarray,
                      c: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float, tan_lo: float,
                      tan_hi: float, stats: np.ndarray, final: np.ndarray, n_chunks: int) -> None:
    """:func:`run_parallel_libm` with the opt-in SIMD build."""
    n = x0.shape[0]
    for k in prange(n_chunks):
        _rows_simd(k * n // n_chunks, (k + 1) * n // n_chunks, x0, p, cin, target, qref, c, t_max, dt,
                   angle_tol, rate_tol, tan_lo, tan_hi, stats, final)
