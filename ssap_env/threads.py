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

import collections
import logging
import math
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numba

from ssap_env.compile_notice import FirstCall

__all__ = ["KernelChooser", "parse_threads", "format_switches", "PARALLEL_MARGIN", "TRIAL_CALLS", "PARALLEL_MEMORY",
           "FIRST_TRIAL", "PROBE_EVERY"]

_WAYS = ("serial", "parallel")

#: the first trial of the way not in use starts at this call; later trials every PROBE_EVERY calls, an
#: interval that doubles each time a trial confirms the choice, up to PROBE_MAX, and falls back to PROBE_EVERY
#: when the choice flips, so a clearly slower way costs almost nothing
FIRST_TRIAL = 10
PROBE_EVERY = 50
PROBE_MAX = 3200
#: calls of a trial: one that wakes the way's threads up (not counted), then TRIAL_CALLS timed ones. A way's
#: cost is the mean of its last calls: the serial kernel's last TRIAL_CALLS, the parallel kernel's last
#: PARALLEL_MEMORY, across trials. Under a busy core the parallel kernel is fast on most calls and very slow on the
#: few where the other process holds one of its threads' cores (measured here: 0.44 ms typical, 0.95 ms mean, the
#: serial kernel 0.82 ms), so its median, one call, or one short trial makes it look fast while it loses
#: throughput; a memory of several trials keeps those calls in view
TRIAL_CALLS = 15
PARALLEL_MEMORY = 60
#: the parallel kernel is taken only when its mean and its median are below this share of the serial one's
#: (a 25 % gain), and left as soon as either is above the serial one's: its times vary far more, and a machine
#: whose cores give no parallel gain (or that has one busy core) must settle on serial, not flip on noise
PARALLEL_MARGIN = 0.8
#: chunks handed to each thread of the parallel kernel (dynamic scheduling, one chunk at a time)
CHUNKS_PER_THREAD = 8
#: the switches an explanation keeps (the newest last)
_HISTORY = 20
_log = logging.getLogger(__name__)


def format_switches(choice: dict[str, Any]) -> str:
    """The switches of a :meth:`KernelChooser.explain` result in words ("parallel at call 40, ..." or "none")."""
    return ", ".join(f"{s['to']} at call {s['call']}" for s in choice.get("switches", [])) or "none"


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
                 enabled: bool = True, what: str = "a {way} step kernel",
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.what = what
        self.rebind(serial, parallel)
        self.threads = threads
        self.enabled = enabled and threads != 1
        self._clock = clock
        self._recent: tuple[collections.deque[float], collections.deque[float]] = (
            collections.deque(maxlen=TRIAL_CALLS), collections.deque(maxlen=PARALLEL_MEMORY))
        self._mode = 0  # 0 serial, 1 parallel: serial until a trial shows parallel pays
        self._calls = 0
        self._interval = PROBE_EVERY
        self._next_trial = FIRST_TRIAL
        self._trial_left = 0  # calls left in the running trial (its first wakes the threads up)
        self._trial_started = False
        self._switches: list[dict[str, Any]] = []

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # compiled kernels (the owner hands them back: rebind) and the clock (the default one after unpickling)
        del state["serial"], state["parallel"], state["_clock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._clock = time.perf_counter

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
        return _WAYS[self._mode]

    def _cost(self, way: int) -> float:
        """Mean seconds per call over the way's last timed calls (inf before any): the throughput."""
        recent = self._recent[way]
        return sum(recent) / len(recent) if recent else math.inf

    def explain(self) -> dict[str, Any]:
        """What runs and why: the setting, the way in use, the measured seconds per call of each way (means of
        their last calls), the calls so far, and the recent switches (each with the call it happened at and the
        costs it was decided on)."""
        s, p = self._cost(0), self._cost(1)
        if not self.enabled:
            why = "threads=1" if self.threads == 1 else "batch too small for threads"
        elif self.threads is not None:
            why = f"threads={self.threads}"
        elif math.isinf(p):
            why = "auto: serial until the first trial of the parallel kernel"
        else:
            why = (f"auto: parallel {p * 1e3:.3g} ms/call against serial {s * 1e3:.3g} ms/call "
                   f"({'below' if self._mode else 'not below'} {PARALLEL_MARGIN:g}x serial)")
        return {"setting": "auto" if self.threads is None else self.threads, "mode": self.mode, "why": why,
                "serial_s_per_call": None if math.isinf(s) else s, "parallel_s_per_call": None if math.isinf(p) else p,
                "calls": self._calls, "switches": list(self._switches)}

    def __call__(self, *args: Any) -> int:
        if not self.enabled:
            return self.serial(*args)
        if self.threads is not None:
            return self._run_parallel(args, self.threads)
        self._calls += 1
        if self._trial_left == 0 and self._calls >= self._next_trial:
            # the first trial of the parallel kernel is twice as long: nothing is known of its slow calls yet
            first = self._mode == 0 and not self._recent[1]
            self._trial_left = (2 if first else 1) * TRIAL_CALLS + 1
            self._trial_started = True
        if self._trial_left:
            use, count = 1 - self._mode, not self._trial_started  # the first call only wakes threads up
            self._trial_started = False
            self._trial_left -= 1
        else:
            use, count = self._mode, self._calls > 1  # the very first call compiles or loads the kernel
        t0 = self._clock()
        out = self.serial(*args) if use == 0 else self._run_parallel(args, numba.get_num_threads())
        if count:
            self._recent[use].append(self._clock() - t0)
        if self._trial_left == 0 and use != self._mode:  # a trial just ended: decide, plan the next one
            before = self._mode
            self._decide()
            self._interval = min(PROBE_MAX, 2 * self._interval) if self._mode == before else PROBE_EVERY
            self._next_trial = self._calls + self._interval
        elif use == self._mode == 1:
            self._decide()  # parallel is left as soon as it is slower
        return out

    def _typical(self, way: int) -> float:
        """Median seconds per call over the way's last calls (inf before any)."""
        recent = self._recent[way]
        return statistics.median(recent) if recent else math.inf

    def _decide(self) -> None:
        # throughput is the mean; the median keeps a few stretched calls of the serial kernel from making
        # parallel look better than it is: parallel is taken when both say it pays, left when either says not
        s, p = self._cost(0), self._cost(1)
        ts, tp = self._typical(0), self._typical(1)
        if self._mode == 0:
            new = 1 if p < PARALLEL_MARGIN * s and tp < PARALLEL_MARGIN * ts else 0
        else:
            new = 0 if p > s or tp > ts else 1
        if new != self._mode:
            self._mode = new
            entry = {"call": self._calls, "to": _WAYS[new], "serial_s_per_call": s, "parallel_s_per_call": p}
            self._switches = [*self._switches[-(_HISTORY - 1):], entry]
            _log.debug("%s: %s from call %d (serial %.3g ms/call, parallel %.3g ms/call)", self.what.format(way="step"),
                       _WAYS[new], self._calls, 1e3 * s, 1e3 * p)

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
