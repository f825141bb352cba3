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

import functools
from typing import Any

import numpy as np
from numba import prange
from numpy.typing import NDArray

from ssap_env.dynamics import BLOCK, ROW0
from ssap_env.info import derived_row
from ssap_env.jit import kernel
from ssap_env.layout import T_SUCCESS
from ssap_env.transition import check_step, observation_code, potentials, step_blocks, variant_rows

__all__ = ["step_finished_kernels", "finish_rows"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@kernel(inline=True)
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


@kernel
def finish_rows(rows: NDArray[np.intp], terms: FloatArray, clipped: FloatArray, steps: NDArray[np.int64],
                max_steps: int, period: float, advance: bool, degrees: FloatArray, flags: BoolArray,
                effort: FloatArray, time: FloatArray, ends: BoolArray) -> None:
    """:func:`_finish_row` for the given rows (the realistic path's step, and rows just reset)."""
    for i in rows:
        _finish_row(i, terms, clipped, steps, max_steps, period, advance, degrees, flags, effort, time, ends)


@kernel(inline=True)
def _finish_rows(lo: int, hi: int, terms: FloatArray, clipped: FloatArray, steps: NDArray[np.int64], max_steps: int,
                 period: float, degrees: FloatArray, flags: BoolArray, effort: FloatArray, time: FloatArray,
                 ends: BoolArray) -> None:
    for i in range(lo, hi):
        _finish_row(i, terms, clipped, steps, max_steps, period, True, degrees, flags, effort, time, ends)


def _make_step_finished(code: int, shaping: bool) -> tuple[Any, Any]:
    @kernel
    def step_finished(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                      rw: FloatArray, n_sub: int, obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray,
                      steps: NDArray[np.int64], max_steps: int, period: float, degrees: FloatArray, flags: BoolArray,
                      effort: FloatArray, time: FloatArray, ends: BoolArray) -> int:
        bad = check_step(actions, mode)
        if bad != -1:
            return bad
        n = x.shape[0]
        # as in ssap_env.transition.step_kernel's step
        phi = potentials(ROW0, n, x, task, rw) if shaping else np.empty(0)
        step_blocks(ROW0, (n + BLOCK - 1) // BLOCK, x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
        if shaping or code != 0:
            variant_rows(ROW0, n, x, p, task, rw, obs, terms, shaping, phi, code)
        _finish_rows(ROW0, n, terms, clipped, steps, max_steps, period, degrees, flags, effort, time, ends)
        return -1

    @kernel(parallel=True)
    def step_finished_parallel(x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                               rw: FloatArray, n_sub: int, obs: NDArray[np.float32], terms: FloatArray,
                               clipped: FloatArray, steps: NDArray[np.int64], max_steps: int, period: float,
                               degrees: FloatArray, flags: BoolArray, effort: FloatArray, time: FloatArray,
                               ends: BoolArray, n_chunks: int) -> int:
        bad = check_step(actions, mode)
        if bad != -1:
            return bad
        n = x.shape[0]
        n_blocks = (n + BLOCK - 1) // BLOCK
        chunks = max(1, min(n_blocks, n_chunks))
        for c in prange(chunks):
            b_lo, b_hi = c * n_blocks // chunks, (c + 1) * n_blocks // chunks
            lo, hi = b_lo * BLOCK, min(n, b_hi * BLOCK)
            phi = potentials(lo, hi, x, task, rw) if shaping else np.empty(0)
            step_blocks(b_lo, b_hi, x, actions, mode, p, task, rw, n_sub, obs, terms, clipped)
            if shaping or code != 0:
                variant_rows(lo, hi, x, p, task, rw, obs, terms, shaping, phi, code)
            _finish_rows(lo, hi, terms, clipped, steps, max_steps, period, degrees, flags, effort, time, ends)
        return -1

    return step_finished, step_finished_parallel


@functools.cache
def step_finished_kernels(observation: str = "standard", shaping: bool = False) -> tuple[Any, Any]:
    """(serial, parallel) kernels of one variant: :func:`ssap_env.transition.step_kernel`'s step, then
    every row finished; the parallel one takes ``n_chunks`` last and splits the blocks over the cores
    (bit-identical). Same arguments before those and the same return codes as the transition's step;
    built per variant on first use, like it.
    """
    return _make_step_finished(observation_code(observation), bool(shaping))
