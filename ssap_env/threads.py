"""How many cores a batched kernel uses: measured, not assumed.

numba's parallel kernels split the work statically between their threads and wait for
the slowest. On a machine where another process keeps one core busy, the thread that
shares that core holds everyone up: measured on 2 cores at 4096 envs, the parallel vector
env fell from 2.85 M to 0.52 M env-steps/s, a third of what one thread did under the same
load (1.49 M). Results are bit-identical whichever way a step runs, so the choice can
follow the machine: :class:`KernelChooser` times both ways now and then and uses the faster.

The knob: ``threads="auto"`` (default) chooses as above; ``threads=1`` always runs serially;
``threads=k`` runs the parallel kernel on k numba threads. The environment variable
``SSAP_THREADS`` sets the default for every env of the process (same values).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numba

from ssap_env.compile_notice import FirstCall

__all__ = ["KernelChooser", "parse_threads"]

#: every how many calls the way not in use is timed again (the machine's load changes); the
#: interval doubles each time a probe confirms the choice, up to PROBE_MAX, and falls back
#: to PROBE_EVERY when the choice flips, so a clearly slower way costs almost nothing
PROBE_EVERY = 50
PROBE_MAX = 3200
#: chunks handed to each thread of the parallel kernel (dynamic scheduling, one chunk at a time)
CHUNKS_PER_THREAD = 8
#: smoothing of the per-call times
_EMA = 0.3


def parse_threads(value: Any, name: str = "threads") -> int | None:
    """``None`` for "auto", else a positive number of threads; the env variable fills in a ``None``."""
    if value is None:
        value = os.environ.get("SSAP_THREADS", "auto")
        name = "SSAP_THREADS"
    if isinstance(value, str):
        if value.strip().lower() == "auto":
            return None
        try:
            value = int(value)
        except ValueError:
            raise ValueError(f"{name} must be 'auto' or a positive integer, got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be 'auto' or a positive integer, got {value!r}")
    most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    if value > most:
        raise ValueError(f"{name} = {value} exceeds the {most} threads numba was started with "
                         f"(allowed range 1..{most}, or 'auto')")
    return value


class KernelChooser:
    """Run a step either serially or in parallel, whichever is faster right now.

    Args:
        serial: the serial kernel, called with ``*args``.
        parallel: the parallel kernel, called with ``*args, n_chunks``.
        threads: ``None`` (auto), 1 (serial only) or the numba thread count for ``parallel``.
        enabled: False for batches too small to gain from threads (always serial).
        what: what the kernels compute, with ``{way}`` where "serial" or "parallel" goes, for the
            line that announces a slow first compile (:mod:`ssap_env.compile_notice`).
    """

    def __init__(self, serial: Callable[..., int], parallel: Callable[..., int], threads: int | None,
                 enabled: bool = True, what: str = "a {way} step kernel") -> None:
        self.what = what
        self.rebind(serial, parallel)
        self.threads = threads
        self.enabled = enabled and threads != 1
        self._cost = [0.0, 0.0]  # smoothed seconds per call: serial, parallel
        self._calls = 0
        self._interval = PROBE_EVERY
        self._next_probe = PROBE_EVERY
        self._probing = False

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["serial"], state["parallel"]  # compiled kernels: the owner hands them back (rebind)
        return state

    def rebind(self, serial: Callable[..., int], parallel: Callable[..., int]) -> None:
        """Set the kernels (again, after unpickling: the timings and probe schedule are kept); each is
        compiled, announced if that takes a while, on its first call."""
        self.serial: Callable[..., int] = FirstCall(self, "serial", serial, self.what.format(way="serial"))
        self.parallel: Callable[..., int] = FirstCall(self, "parallel", parallel, self.what.format(way="parallel"))

    @property
    def mode(self) -> str:
        """``"serial"`` or ``"parallel"``: what the next ordinary call will use."""
        if not self.enabled:
            return "serial"
        if self.threads is not None:
            return "parallel"
        return "parallel" if self._cost[1] <= self._cost[0] else "serial"

    def __call__(self, *args: Any) -> int:
        if not self.enabled:
            return self.serial(*args)
        if self.threads is not None:
            return self._run_parallel(args, self.threads)
        self._calls += 1
        # calls 1-2 warm both ways up (compilation, thread start), 3-4 time them; then the way
        # not in use is timed afresh: twice in a row, the second call counting (the first wakes
        # the pool's threads up, which a step in the middle of a parallel stretch does not pay)
        k = self._calls
        warm = k <= 4
        probe = warm or k >= self._next_probe
        before = self.mode
        if warm:
            use = (k - 1) % 2
        elif probe:
            use = 0 if before == "parallel" else 1
        else:
            use = 1 if before == "parallel" else 0
        t0 = time.perf_counter()
        out = self.serial(*args) if use == 0 else self._run_parallel(args, numba.get_num_threads())
        dt = time.perf_counter() - t0
        if warm:
            if k > 2:
                self._cost[use] = dt
        elif probe:
            if not self._probing:  # the first of the two probe calls: not counted
                self._probing = True
            else:
                self._probing = False
                self._cost[use] = dt
                self._interval = min(PROBE_MAX, 2 * self._interval) if self.mode == before else PROBE_EVERY
                self._next_probe = k + self._interval
        else:
            self._cost[use] = (1 - _EMA) * self._cost[use] + _EMA * dt
        return out

    def _run_parallel(self, args: tuple[Any, ...], threads: int) -> int:
        previous = numba.get_num_threads()
        if threads != previous:
            numba.set_num_threads(threads)
        try:
            # many more chunks than threads, handed out one at a time: a thread slowed by
            # another process takes fewer of them instead of holding the others up
            with numba.parallel_chunksize(1):
                return self.parallel(*args, CHUNKS_PER_THREAD * threads)
        finally:
            if threads != previous:
                numba.set_num_threads(previous)
