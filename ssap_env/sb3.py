"""stable-baselines3 adapter for the native vector env (imports SB3, hence its own module)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv

from ssap_env.vector_env import UnderactuatedPointingVectorEnv

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """stable-baselines3 ``VecEnv`` over the native vector env (same-step autoreset).

    ``infos[i]`` holds ``terminal_observation``, ``TimeLimit.truncated`` and
    ``is_success`` for copies whose episode ended at this step (what SB3's
    ``Monitor``/``EvalCallback`` read), and is empty otherwise.
    """

    def __init__(self, num_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> None:
        env_kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
        self.venv = UnderactuatedPointingVectorEnv(num_envs, **env_kwargs)
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        if seed is not None:
            self.seed(seed)
        self._actions: NDArray[np.float64] | None = None

    def reset(self) -> NDArray[np.float32]:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict[str, Any]]]:
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i] = {
                "terminal_observation": info["final_obs"][i],
                "TimeLimit.truncated": bool(trunc[i]),
                "is_success": bool(term[i]),
            }
        return obs, rew.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
