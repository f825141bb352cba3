"""Native vector env: one compiled call steps every copy (adapter for SB3: :mod:`ssap_env.sb3`).

Same physics, observations, rewards and reset draws as the single env: copy i seeded
with ``seed + i`` follows exactly the trajectory of ``UnderactuatedPointingEnv``
reset with ``seed + i`` and driven by the same actions (tested bit for bit).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from ssap_env.dynamics import MODES, PARALLEL_MIN_ROWS
from ssap_env.env import DEFAULT_CONTROL_PERIOD, DEFAULT_TIME_LIMIT
from ssap_env.hold import advance_hold, check_hold_bonus, check_hold_time, pay_bonus_when_declared, start_hold
from ssap_env.ideal_path import IdealPath
from ssap_env.increment_shape import shape_increment
from ssap_env.info import derived_buffers, info_from_columns, step_info
from ssap_env.keywords import check_keywords, keyword_names
from ssap_env.layout import N_PARAMS, STATE_SIZE, T_REWARD, T_SUCCESS, TASK_SIZE, TERM_SIZE
from ssap_env.params import SpacecraftParams
from ssap_env.realism.runtime import RealisticPath
from ssap_env.scenario import Scenario
from ssap_env.threads import KernelChooser, parse_threads
from ssap_env.transition import kernel_variant
from ssap_env.vector_step import finish_rows, step_finished_kernels

__all__ = ["UnderactuatedPointingVectorEnv"]

RESET_OPTION_SIZES = {"attitude": 4, "rates": 3, "wheel_momentum": 2, "target": 3}



class UnderactuatedPointingVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` copies of :class:`~ssap_env.env.UnderactuatedPointingEnv` stepped together.

    Takes the single env's keywords plus ``num_envs``, ``max_episode_steps`` (default
    ``time_limit / control_period``; copies are truncated there) and ``autoreset_mode``:

    * ``AutoresetMode.NEXT_STEP`` (default, Gymnasium's convention): the step after an
      episode ends resets that copy, ignores its action and returns reward 0.
    * ``AutoresetMode.SAME_STEP``: a copy that ends is reset in the same step; the
      returned observation is the new episode's first, and the last one is in
      ``info["final_obs"]`` (its info in ``info["final_info"]``). Used by
      :class:`SB3VecEnv`.

    ``info`` holds arrays over the copies with the single env's per-step keys
    (:mod:`ssap_env.info`: errors, success, the reward terms, limit flags, effort, ``time``),
    each with its ``_key`` mask (all True); the true states are :attr:`states`.

    ``threads``: ``"auto"`` (default, or the ``SSAP_THREADS`` environment variable) times
    the serial and the parallel kernel now and then and uses the faster, which keeps the
    throughput when another process loads a core; ``1`` always serial; ``k`` the parallel
    kernel on k numba threads (:mod:`ssap_env.threads`). Results are the same bits either way.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        params: SpacecraftParams | Mapping[str, Any] | None = None,
        action_mode: str = "momentum",
        control_period: float = DEFAULT_CONTROL_PERIOD,
        time_limit: float = DEFAULT_TIME_LIMIT,
        threads: int | str | None = None,
        hold_time: float = 0.0,
        hold_bonus: str = "every",
        **scenario_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        scenario_fields = [f.name for f in dataclasses.fields(Scenario) if f.init]
        own = keyword_names(UnderactuatedPointingVectorEnv.__init__)
        check_keywords(type(self).__name__, scenario_kwargs, [*own, *scenario_fields, "render_mode"])
        if "render_mode" in scenario_kwargs and scenario_kwargs.pop("render_mode") is not None:
            raise ValueError("the native vector env does not render; use gym.make for pictures")
        self.scenario = Scenario(params=SpacecraftParams.coerce(params), action_mode=action_mode,
                                 control_period=control_period, **scenario_kwargs)
        allowed_modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        try:
            mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        except ValueError:
            mode = None
        if mode not in allowed_modes:
            raise ValueError(f"autoreset_mode must be AutoresetMode.NEXT_STEP or SAME_STEP (or "
                             f"{[m.value for m in allowed_modes]}), got {autoreset_mode!r}")
        assert isinstance(mode, AutoresetMode)
        self.autoreset_mode = mode  # Gymnasium >= 1.1 vector envs have it as an attribute (torchrl reads it)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        period = self.scenario.control_period
        if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float, np.integer, np.floating)) or not (
                np.isfinite(time_limit) and time_limit >= period):
            raise ValueError(f"time_limit must be a finite time in s >= control_period = {period:g}, "
                             f"got {time_limit!r}")
        if max_episode_steps is None:  # an explicit max_episode_steps takes precedence, as in gym.make
            max_episode_steps = int(np.ceil(time_limit / period - 1e-9))
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
                or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be a positive integer, got {max_episode_steps!r}")
        self.max_episode_steps = int(max_episode_steps)
        self.num_envs = int(num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        layout = self.scenario.observation_layout
        low, high = layout.bounds(np.float32)
        self.single_observation_space = spaces.Box(low, high, shape=(layout.size,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        n = self.num_envs
        self._mode = MODES[action_mode]
        self._variant = kernel_variant(self.scenario.observation, self.scenario.shaping_weight)
        self.threads = parse_threads(threads)
        self._kernel = KernelChooser(*step_finished_kernels(*self._variant), self.threads,
                                     enabled=n >= PARALLEL_MIN_ROWS,
                                     what="the vector env step ({way}, " + f"{self.scenario.observation} observation)")
        self._x = np.zeros((n, STATE_SIZE))
        self._p = np.zeros((n, N_PARAMS))
        self._task = np.zeros((n, TASK_SIZE))
        self._obs = np.zeros((n, layout.size), dtype=np.float32)
        self._terms = np.zeros((n, TERM_SIZE))
        self._clip = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._needs_reset = np.zeros(n, dtype=bool)
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]
        self._mask = np.ones(n, dtype=bool)
        self._started = False
        sets = self.scenario.realism_sets
        # all knobs off: the ideal kernels, the step and its bookkeeping fused (ssap_env.ideal_path); any on: the
        # realistic path (ssap_env.realism.runtime); both shared with the single env and called the same way
        self._path: IdealPath | RealisticPath = (
            IdealPath(self.scenario, self._kernel) if all(r.is_ideal for r in sets)
            else RealisticPath(sets, self.scenario, float(time_limit), n))
        #: success must hold this long, s (ssap_env.hold; 0: the first step end inside the criterion, v0's)
        self.hold_time = check_hold_time(hold_time, float(time_limit))
        #: where the success bonus is paid under hold_time > 0: "every" step end inside, or once, "declared"
        self.hold_bonus = check_hold_bonus(hold_bonus)
        self._held = np.full(n, np.nan)

    # ------------------------------------------------------------------ resets
    def _reset_one(self, i: int, options: dict[str, Any] | None) -> None:
        d = self.scenario.reset_draw(self._rngs[i], options)
        self._x[i] = d["x"]
        self._p[i] = d["p"]
        self._task[i] = d["task"]
        self._steps[i] = 0
        self._path.reset_one(i, self._rngs[i], d, self._mode)

    def _observe(self, idx: NDArray[np.intp]) -> None:
        self._path.observe(idx, self._x, self._p, self._task, self.scenario.reward_config, self._obs, self._terms)
        self._start_hold(idx)

    def _start_hold(self, idx: NDArray[np.intp]) -> None:
        if self.hold_time > 0:
            held = self._held[idx]
            start_hold(held, self._terms[idx, T_SUCCESS] > 0)
            self._held[idx] = held

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset every copy (copy i seeded with ``seed + i``), or those in ``options["reset_mask"]``.

        ``options`` takes the single env's keys; a value with one row per copy (e.g.
        ``attitude`` of shape (num_envs, 4)) gives each copy its own.
        """
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        per_env = {k: np.asarray(v) for k, v in options.items()
                   if k in RESET_OPTION_SIZES and np.ndim(v) == 2}
        for k, v in per_env.items():
            if v.shape != (self.num_envs, RESET_OPTION_SIZES[k]):
                raise ValueError(f"reset option {k!r} must have shape ({RESET_OPTION_SIZES[k]},) or "
                                 f"({self.num_envs}, {RESET_OPTION_SIZES[k]}), got {v.shape}")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"reset option 'reset_mask' must be a bool array of shape ({self.num_envs},), "
                                 f"got dtype {mask.dtype} and shape {mask.shape}")
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
            for i in idx:
                if seeds[i] is not None:
                    self._rngs[i] = np.random.default_rng(seeds[i])
        for i in idx:
            self._reset_one(int(i), {**options, **{k: v[i] for k, v in per_env.items()}})
        self._observe(idx)
        self._needs_reset[idx] = False
        self._started = True
        self._clip[:] = 0.0
        return self._obs.copy(), self._info()

    # ------------------------------------------------------------------ stepping
    def step(self, actions: Any) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_],
                                          NDArray[np.bool_], dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"actions must be a numeric array of shape ({self.num_envs}, 2) in [-1, 1], "
                            f"got {actions!r}") from None
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        a = np.ascontiguousarray(a)
        pending = np.flatnonzero(self._needs_reset)
        saved = None
        if len(pending):
            a = a.copy()
            a[pending] = 0.0  # ignored: these copies are reset below instead of stepped
            saved = self._x[pending].copy()
        # Fresh output buffers every step: what step() returns (observations, rewards, info
        # columns) are views of them, never overwritten by a later step, so nothing is copied.
        self._obs = np.empty_like(self._obs)
        self._terms = np.empty_like(self._terms)
        # fresh too: info's derived columns and the flags (what step() returns holds them)
        degrees, flags, effort, time = derived_buffers(self.num_envs)
        ends = np.empty((3, self.num_envs), dtype=np.bool_)
        terminated, truncated, ended = ends
        period = self.scenario.control_period
        # the step and its bookkeeping: one kernel on the ideal path, the step then finish_rows on the realistic one
        given = a
        a = shape_increment(a, self.scenario.increment_linear)  # a itself unless increment_linear > 0
        bad = self._path.step_finished(self._x, a, self._mode, self._p, self._task, self.scenario.reward_config,
                                       self._obs, self._terms, self._clip, self._rngs, ~self._needs_reset,
                                       self._steps, self.max_episode_steps, period, degrees, flags, effort, time, ends)
        if bad >= 0:
            raise ValueError(f"actions must be finite (allowed range [-1, 1]); row {bad} is {given[bad].tolist()}")
        if self.hold_time > 0:  # success only once the criterion has held for hold_time (ssap_env.hold)
            success = advance_hold(self._held, self._terms[:, T_SUCCESS] > 0, period, self.hold_time)
            if self.hold_bonus == "declared":  # before the rewards and info columns are read from the terms
                pay_bonus_when_declared(self._terms, success, self.scenario.success_bonus)
            lost = truncated & (self._steps < self.max_episode_steps)  # truncated before the time limit: target lost
            truncated[:] = ((self._steps >= self.max_episode_steps) | lost) & ~success
            terminated[:] = success
            np.logical_or(terminated, truncated, out=ended)
            flags[0] = success  # info["is_success"]
        rewards = self._terms[:, T_REWARD]
        if len(pending):
            self._x[pending] = saved
            for i in pending:
                self._reset_one(int(i), None)
            self._observe(pending)
            rewards[pending] = 0.0
            self._needs_reset[pending] = False
            self._clip[pending] = 0.0
            # their flags False and their info columns those of the reset
            finish_rows(pending, self._terms, self._clip, self._steps, self.max_episode_steps, period, False,
                        degrees, flags, effort, time, ends)
        info = info_from_columns(self._terms, degrees, flags, effort, time)
        self._add_masks(info)
        done = np.flatnonzero(ended)
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            obs = self._obs
            if len(done):
                final_obs = np.full(self.num_envs, None, dtype=object)  # 1-D even when every copy ends
                for i in done:
                    final_obs[i] = obs[i]
                info["final_obs"] = final_obs
                info["_final_obs"] = terminated | truncated
                info["final_info"] = dict(info)  # computed before the resets below
                info["_final_info"] = terminated | truncated
                # the resets write new buffers: the returned rewards and info keep this step's values
                self._obs, self._terms = self._obs.copy(), self._terms.copy()
                for i in done:
                    self._reset_one(int(i), None)
                self._observe(done)
                obs = self._obs
            return obs, rewards, terminated, truncated, info
        self._needs_reset[done] = True
        return self._obs, rewards, terminated, truncated, info

    @property
    def kernel_choice(self) -> dict[str, Any]:
        """Which step kernel runs (serial or parallel) and why: the ``threads`` setting, the measured seconds per
        call of each way, and the recent switches (:meth:`ssap_env.threads.KernelChooser.explain`)."""
        return self._kernel.explain()

    def _info(self) -> dict[str, Any]:
        info = step_info(self._terms, self._clip, self._steps, self.scenario.control_period)
        self._add_masks(info)
        return info

    def _add_masks(self, info: dict[str, Any]) -> None:
        """The realistic path's entries, and Gymnasium's ``_key`` masks (every copy has every key)."""
        info.update(self._path.info())  # the realistic path's keys (none on the ideal one)
        if self.hold_time > 0:
            info["in_criterion"] = self._terms[:, T_SUCCESS] > 0
            info["held_s"] = np.nan_to_num(self._held)
        info.update(dict.fromkeys(["_" + key for key in info], self._mask))

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        # compiled kernels are found again by variant, not pickled (the ideal path rebinds its own)
        self._kernel.rebind(*step_finished_kernels(*self._variant))

    @property
    def states(self) -> NDArray[np.float64]:
        """Copy of the true states, (num_envs, 9)."""
        return self._x.copy()

    @property
    def parameter_rows(self) -> NDArray[np.float64]:
        """Copy of each copy's drawn spacecraft parameters, (num_envs, len(PARAMS)) packed as
        :data:`ssap_env.layout.PARAMS` (the true ones, whatever ``parameter_knowledge`` shows)."""
        return self._p.copy()
