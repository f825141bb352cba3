"""The closed-loop engine: the analytic law in every RK4 stage, 8 runs per SIMD block.

This is the Monte Carlo engine behind :func:`baselines.montecarlo.closed_loop.run_closed_loop`, in
two builds of one source:

* ``libm`` (the default): the law with libm's atan2, asin and exp, no fastmath. Its
  per-run results are bit-identical to the row-by-row loop that came before it
  (``tests/test_slow.py`` pins all 50,000 Table 1 runs). libm's scalar calls stay
  scalar; everything around them runs on packed lanes.
* ``simd`` (opt-in): the law with :mod:`baselines.montecarlo.vector_math`'s functions (within 2 ulp
  of libm), and FMA contraction allowed, so that the whole stage vectorizes. The libm
  build cannot go below its libm calls, three atan2 and one asin per stage
  (``python -m baselines.montecarlo.bench`` prints that floor). Results differ in the last bits, so
  a run could end one step earlier or later. ``python -m baselines.montecarlo.bench --compare``
  checks it run by run on the Table 1 campaigns.

Layout (as in :mod:`ssap_env.dynamics`): a block holds :data:`BLOCK` runs in one flat
structure-of-arrays buffer, ``buf[field * BLOCK + lane]``. The lane loop of
:func:`_make_step` has a fixed trip count and constant offsets, so it compiles to packed
instructions, one lane per run, with the four RK4 stages of
:func:`baselines.montecarlo.closed_loop.make_closed_loop_step` inlined in it. Between
steps, a lane whose run has ended is refilled with the next run. Lanes left with no run
keep integrating their last state, and their results are thrown away. A lane's
arithmetic does not depend on its neighbours, so no result depends on the block, the
chunk or the thread a run lands in (tested).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import prange

from baselines.montecarlo.closed_loop import (
    FINAL_ATT,
    FINAL_RATE,
    INIT_ATT,
    MAX_H,
    N_PLANT,
    PLANT_COLUMNS,
    T_F,
    TORQUE_TIME,
    _attitude_error,
    _closed_loop_step,
    _row,
    make_closed_loop_step,
    momentum_norm,
    within_angle,
)
from baselines.montecarlo.law import wheel_momentum_command_simd
from ssap_env.jit import kernel
from ssap_env.layout import STATE_SIZE, X_H, X_W

__all__ = ["BLOCK", "CHUNKS_PER_THREAD", "run_parallel_libm", "run_parallel_simd"]

BLOCK = 8
#: chunks of runs per thread: a chunk keeps BLOCK runs in flight, so it needs many runs to keep
#: its lanes busy, and a few per thread share out the uneven run lengths (100-800 s)
CHUNKS_PER_THREAD = 4
# buffer fields (each BLOCK floats): state, plant constants (PLANT_COLUMNS' order), target frame rows,
# target angles, |H|, flag
_F_PLANT = STATE_SIZE
_F_CIN = _F_PLANT + N_PLANT
_F_PSIF, _F_PHIF, _F_H0, _F_FLAG = range(_F_CIN + 9, _F_CIN + 13)
_FIELDS = _F_FLAG + 1


def _make_step(closed_loop_step: Any, contract: bool = False) -> Any:
    """The block step over the given build of the closed-loop RK4 step (a closure, inlined by LLVM)."""

    @kernel(inline=True, contract=contract, cache=False)
    def step_lanes(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
        """One RK4 step of every lane of the block (the vectorized loop)."""
        for lane in range(BLOCK):
            x = (buf[0 * BLOCK + lane], buf[1 * BLOCK + lane], buf[2 * BLOCK + lane], buf[3 * BLOCK + lane],
                 buf[4 * BLOCK + lane], buf[5 * BLOCK + lane], buf[6 * BLOCK + lane], buf[7 * BLOCK + lane],
                 buf[8 * BLOCK + lane])
            plant = (buf[(_F_PLANT + 0) * BLOCK + lane], buf[(_F_PLANT + 1) * BLOCK + lane],
                     buf[(_F_PLANT + 2) * BLOCK + lane], buf[(_F_PLANT + 3) * BLOCK + lane],
                     buf[(_F_PLANT + 4) * BLOCK + lane], buf[(_F_PLANT + 5) * BLOCK + lane],
                     buf[(_F_PLANT + 6) * BLOCK + lane], buf[(_F_PLANT + 7) * BLOCK + lane],
                     buf[(_F_PLANT + 8) * BLOCK + lane], buf[(_F_PLANT + 9) * BLOCK + lane],
                     buf[(_F_PLANT + 10) * BLOCK + lane], buf[(_F_PLANT + 11) * BLOCK + lane],
                     buf[(_F_PLANT + 12) * BLOCK + lane])
            cn = (buf[(_F_CIN + 0) * BLOCK + lane], buf[(_F_CIN + 1) * BLOCK + lane],
                  buf[(_F_CIN + 2) * BLOCK + lane], buf[(_F_CIN + 3) * BLOCK + lane],
                  buf[(_F_CIN + 4) * BLOCK + lane], buf[(_F_CIN + 5) * BLOCK + lane],
                  buf[(_F_CIN + 6) * BLOCK + lane], buf[(_F_CIN + 7) * BLOCK + lane],
                  buf[(_F_CIN + 8) * BLOCK + lane])
            psi_f, phi_f, h0 = buf[_F_PSIF * BLOCK + lane], buf[_F_PHIF * BLOCK + lane], buf[_F_H0 * BLOCK + lane]
            x, f = closed_loop_step(x, cn, psi_f, phi_f, h0, plant, c, dt)
            for j in range(STATE_SIZE):
                buf[j * BLOCK + lane] = x[j]
            buf[_F_FLAG * BLOCK + lane] = f

    return step_lanes


_step_lanes_libm = _make_step(_closed_loop_step)
_step_lanes_simd = _make_step(make_closed_loop_step(wheel_momentum_command_simd, contract=True), contract=True)


@kernel
def _step_libm(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
    _step_lanes_libm(buf, c, dt)


# the opt-in build's step, compiled apart so that its flags reach no bookkeeping: "contract"
# alone of the fastmath flags (FMA; nothing reassociated, no finite-math assumptions)
@kernel(contract=True)
def _step_simd(buf: np.ndarray, c: tuple[float, ...], dt: float) -> None:
    _step_lanes_simd(buf, c, dt)


@kernel(inline=True)
def _load(buf: np.ndarray, lane: int, i: int, x0: np.ndarray, p: np.ndarray, cin: np.ndarray,
          target: np.ndarray) -> None:
    """Put run ``i`` into ``lane``."""
    pi = p[i]
    for j in range(STATE_SIZE):
        buf[j * BLOCK + lane] = x0[i, j]
    for j in range(N_PLANT):
        buf[(_F_PLANT + j) * BLOCK + lane] = pi[PLANT_COLUMNS[j]]
    for j in range(9):
        buf[(_F_CIN + j) * BLOCK + lane] = cin[i, j]
    buf[_F_PSIF * BLOCK + lane] = target[i, 0]
    buf[_F_PHIF * BLOCK + lane] = target[i, 1]
    buf[_F_H0 * BLOCK + lane] = momentum_norm(_row(x0[i]), pi)


def _make_rows(step_block: Any) -> Any:
    """The loop over a chunk's runs around the given block step (a closure, inlined by LLVM)."""

    @kernel(inline=True, cache=False)
    def run_rows(lo: int, hi: int, x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray,
                 qref: np.ndarray, c_row: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float,
                 tan_lo: float, tan_hi: float, stats: np.ndarray, final: np.ndarray) -> None:
        """Runs ``lo..hi`` through one block (stopping rule: see :mod:`baselines.montecarlo.closed_loop`)."""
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


@kernel(parallel=True)
def run_parallel_libm(x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray, qref: np.ndarray,
                      c: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float, tan_lo: float,
                      tan_hi: float, stats: np.ndarray, final: np.ndarray, n_chunks: int) -> None:
    """All runs with the libm build, in ``n_chunks`` chunks shared out between the threads."""
    n = x0.shape[0]
    for k in prange(n_chunks):
        _rows_libm(k * n // n_chunks, (k + 1) * n // n_chunks, x0, p, cin, target, qref, c, t_max, dt,
                   angle_tol, rate_tol, tan_lo, tan_hi, stats, final)


@kernel(parallel=True)
def run_parallel_simd(x0: np.ndarray, p: np.ndarray, cin: np.ndarray, target: np.ndarray, qref: np.ndarray,
                      c: np.ndarray, t_max: float, dt: float, angle_tol: float, rate_tol: float, tan_lo: float,
                      tan_hi: float, stats: np.ndarray, final: np.ndarray, n_chunks: int) -> None:
    """:func:`run_parallel_libm` with the opt-in SIMD build."""
    n = x0.shape[0]
    for k in prange(n_chunks):
        _rows_simd(k * n // n_chunks, (k + 1) * n // n_chunks, x0, p, cin, target, qref, c, t_max, dt,
                   angle_tol, rate_tol, tan_lo, tan_hi, stats, final)
