"""The vector env's step kernel: the transition, then each chunk's episode bookkeeping and info columns.

The transition is :mod:`ssap_env.transition`'s, unchanged. After a chunk of rows is
stepped, the same thread goes over those rows again while they are still in its cache.
It counts the step, sets the terminated, truncated and ended flags, and writes the
derived info columns (:func:`ssap_env.info.derived_row`).

Why: done in numpy after the kernel, that work read the terms back from memory, serially.
At 4096 envs it cost ~75 us per step, measured with line_profiler: the info columns 52,
``terminated`` 15, the done indices 10. That was about a tenth of a step on one core, and
the part that did not scale on two. The values are the same expressions, so the results
are bit-identical to the unfused step (tests/test_vector_env.py).

``ends`` rows: terminated, truncated, ended (= terminated or truncated).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ssap_env.dynamics import BLOCK
from ssap_env.info import derived_row
from ssap_env.layout import T_SUCCESS
from ssap_env.transition import _step_blocks, check_step

__all__ = ["step_finished", "step_finished_parallel", "finish_rows"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@njit(cache=True, inline="always", error_model="numpy")
def _finish_row(i: int, terms: FloatArray, clipped: FloatArray, steps: NDArray[np.int64], max_steps: int,
                period: float, advance: bool, degrees: FloatArray, flags: BoolArray, effort: FloatArray,
                time: FloatArray, ends: BoolArray) -> None:
    """Row ``i`` after a step (``advance``: count it and set the flags) or after a reset (flags False)."""
    if advance:
        steps[i] += 1
        terminated = terms[i, T_SUCCESS] > 0.0
        truncated = steps[i] >= max_steps and not terminated
    else:
        terminated = False
        truncated = False
    ends[0, i] = terminated
    ends[1, i] = truncated
    ends[2, i] = terminated or truncated
    derived_row(i, terms, clipped, steps, period, degrees, flags, effort, time)


@njit(cache=True, error_model="numpy")
def finish_rows(rows: NDArray[np.intp], terms: FloatArray, clipped: FloatArray, steps: NDArray[np.int64],
                max_steps: int, period: float, advance: bool, degrees: FloatArray, flags: BoolArray,
                effort: FloatArray, time: FloatArray, ends: BoolArray) -> None:
    """:func:`_finish_row` for the given rows (the realistic path's step, and rows just reset)."""
    for i in rows:
        _finish_row(i, terms, clipped, steps, max_steps, period, advance, degrees, flags, effort, time, ends)


@njit(cache=True, inline="always", error_model="numpy")
def _step_and_finish(b_lo: int, b_hi: int, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray,
                     task: FloatArray, rw: FloatArray, n_sub: int, obs: NDArray[np.float32], terms: FloatArray,
                     clipped: FloatArray, steps: NDArray[np.int64], max_steps: int, period: float,
                     degrees: FloatArray, flags: BoolArray, effort: FloatArray, time: FloatArray,
                     ends: BoolArray) -> None:
    _step_blocks(b_lo, b_hi, x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
    for i in range(b_lo * BLOCK, min(x.shape[0], b_hi * BLOCK)):
        _finish_row(i, terms, clipped, steps, max_steps, period, True, degrees, flags, effort, time, ends)


@njit(cache=True, error_model="numpy")
def step_finished(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
                  n_sub: int, obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray,
                  steps: NDArray[np.int64], max_steps: int, period: float, degrees: FloatArray, flags: BoolArray,
                  effort: FloatArray, time: FloatArray, ends: BoolArray) -> int:
    """:func:`ssap_env.transition.step`, then every row finished (serial); same return codes."""
    bad = check_step(actions, mode)
    if bad != -1:
        return bad
    _step_and_finish(0, (x.shape[0] + BLOCK - 1) // BLOCK, x, actions, mode, p, task, rw, n_sub, obs, terms,
                     clipped, steps, max_steps, period, degrees, flags, effort, time, ends)
    return -1


@njit(cache=True, parallel=True, error_model="numpy")
def step_finished_parallel(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                           rw: FloatArray, n_sub: int, obs: NDArray[np.float32], terms: FloatArray,
                           clipped: FloatArray, steps: NDArray[np.int64], max_steps: int, period: float,
                           degrees: FloatArray, flags: BoolArray, effort: FloatArray, time: FloatArray,
                           ends: BoolArray, n_chunks: int) -> int:
    """:func:`step_finished` with the blocks split in ``n_chunks`` chunks over the cores (bit-identical)."""
    bad = check_step(actions, mode)
    if bad != -1:
        return bad
    n_blocks = (x.shape[0] + BLOCK - 1) // BLOCK
    chunks = max(1, min(n_blocks, n_chunks))
    for c in prange(chunks):
        _step_and_finish(c * n_blocks // chunks, (c + 1) * n_blocks // chunks, x, actions, mode, p, task, rw, n_sub,
                         obs, terms, clipped, steps, max_steps, period, degrees, flags, effort, time, ends)
    return -1
