"""The ideal path of a step (``UnderactuatedPointing-v0``'s physics), in the shape the env shells call.

The shells (:mod:`ssap_env.env`, :mod:`ssap_env.vector_env`) hold one path and call it the same way
whatever it is: this one, when every realism knob is off, or
:class:`ssap_env.realism.runtime.RealisticPath`. Both take ``reset_one`` (start a copy's episode),
``observe`` (the reset observation of some rows), ``step`` (one control period of every copy, in place;
the first row with a non-finite action, or -1) and ``info`` (the keys the path adds), and the vector env's
``step_finished`` (the step and the episode bookkeeping of every copy). Here they are the compiled kernels
of the scenario's variant and nothing else: the ideal path remembers nothing between steps, and the vector
env's step and its bookkeeping are one kernel (:mod:`ssap_env.vector_step`), serial or parallel as its
:class:`~ssap_env.threads.KernelChooser` decides.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.compile_notice import FirstCall
from ssap_env.layout import TERM_SIZE
from ssap_env.scenario import Scenario
from ssap_env.transition import kernel_variant, observe_kernel, step_kernel

__all__ = ["IdealPath"]

FloatArray = NDArray[np.float64]


class IdealPath:
    """The ideal kernels of ``scenario``'s variant for the env copies (``finished``: the vector env's chooser of
    its fused step-and-bookkeeping kernels, None in the single env)."""

    #: H never drifts on the ideal path, so no target ever becomes inadmissible
    admissible = None

    def __init__(self, scenario: Scenario, finished: Any = None) -> None:
        self.scenario = scenario
        self.finished = finished
        #: the opt-in observation entries, written after the kernels' (ssap_env.observation_extras); None without
        #: them, so that the step pays one identity test
        self.extras = scenario.extras or None
        self._bind()

    def _bind(self) -> None:
        sc = self.scenario
        self.observe_kernel = FirstCall(self, "observe_kernel", observe_kernel(sc.observation),
                                        f"the env reset ({sc.observation} observation)")
        self.step_kernel = FirstCall(self, "step_kernel", step_kernel(*kernel_variant(sc.observation,
                                                                                      sc.shaping_weight)),
                                     f"the env step ({sc.observation} observation)")

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # the compiled kernels are found again by variant (numba's cache has them), not pickled
        del state["observe_kernel"], state["step_kernel"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def reset_one(self, i: int, rng: np.random.Generator, draw: dict[str, Any], mode: int) -> None:
        """Nothing to start: the episode is its state, parameters and task rows."""

    def observe(self, idx: NDArray[np.intp], x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray,
                obs: NDArray[np.float32], terms: FloatArray) -> None:
        """Reset observation and terms of rows ``idx``."""
        o = np.empty((len(idx), obs.shape[1]), dtype=np.float32)
        t = np.empty((len(idx), TERM_SIZE))
        self.observe_kernel(x[idx], p[idx], task[idx], rw, o, t)
        obs[idx] = o
        terms[idx] = t
        if self.extras is not None:
            self.extras.fill(obs, idx, x, p, task, None)

    def step(self, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
             obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray, rngs: Any = None,
             active: Any = None) -> int:
        """One control period of every copy, in place; the first row with a non-finite action, or -1."""
        bad: int = self.step_kernel(x, actions, mode, p, task, rw, self.scenario.n_substeps, obs, terms, clipped)
        if self.extras is not None and bad < 0:
            self.extras.fill(obs, None, x, p, task, actions)
        return bad

    def step_finished(self, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                      rw: FloatArray, obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray, rngs: Any,
                      active: Any, steps: NDArray[np.int64], max_steps: int, period: float, degrees: FloatArray,
                      flags: NDArray[np.bool_], effort: FloatArray, time: FloatArray, ends: NDArray[np.bool_]) -> int:
        """The vector env's step and its bookkeeping (steps, info columns, terminated / truncated) in one kernel."""
        bad: int = self.finished(x, actions, mode, p, task, rw, self.scenario.n_substeps, obs, terms, clipped, steps,
                                 max_steps, period, degrees, flags, effort, time, ends)
        if self.extras is not None and bad < 0:
            self.extras.fill(obs, None, x, p, task, actions)
        return bad

    def info(self) -> dict[str, Any]:
        """No keys beyond the shells' own."""
        return {}
