"""Training and evaluation vector envs: the native vector env, timed, optionally residual.

Stack (innermost first): :class:`TimedVecEnv` (``SB3VecEnv`` whose ``step_wait`` is
timed) -> :class:`~training.residual.ResidualVecEnvWrapper` (residual agents) ->
``VecMonitor`` -> ``VecNormalize`` (when the hyperparameters ask for it). The
residual wrapper sits under the normalization so the analytic policy reads raw
observations.
"""

from __future__ import annotations

import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from ssap_env.sb3 import SB3VecEnv
from training.residual import ResidualVecEnvWrapper

__all__ = ["FixedStartsVecEnv", "TimedVecEnv", "make_vec_env", "load_statistics", "appended_entries"]


class TimedVecEnv(SB3VecEnv):
    """``SB3VecEnv`` that accumulates the wall time of its ``step_wait`` calls (the env stepping)."""

    def __init__(self, num_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> None:
        super().__init__(num_envs, seed=seed, **env_kwargs)
        self.step_time = 0.0

    def step_wait(self) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], list[dict[str, Any]]]:
        t0 = time.perf_counter()
        out = super().step_wait()
        self.step_time += time.perf_counter() - t0
        return out


class FixedStartsVecEnv(TimedVecEnv):
    """Reseeded with the same seed at every ``reset``: each evaluation sees the same starts.

    Copy i draws its episodes from ``seed + i``; episode k of copy i is the same in
    every evaluation, whatever the policy does (reset draws are the only randomness).
    """

    def __init__(self, num_envs: int, seed: int, **env_kwargs: Any) -> None:
        super().__init__(num_envs, seed=seed, **env_kwargs)
        self.fixed_seed = int(seed)

    def reset(self) -> NDArray[Any]:
        self.seed(self.fixed_seed)
        return super().reset()


def appended_entries(old: Any, new: Any) -> int:
    """How many observation entries the Box ``new`` appends to the Box ``old`` (0: the same space); -1 when
    ``new`` does not start with ``old`` (same bounds)."""
    if old == new:
        return 0
    n = old.shape[0] if len(old.shape) == 1 else -1
    if n < 0 or len(new.shape) != 1 or new.shape[0] <= n or old.dtype != new.dtype \
            or not (np.array_equal(old.low, new.low[:n]) and np.array_equal(old.high, new.high[:n])):
        return -1
    return int(new.shape[0] - n)


def load_statistics(path: str | Path, env: VecEnv) -> VecNormalize:
    """A saved ``VecNormalize`` around ``env``; when ``env``'s observation appends entries to the saved one's
    (``--init-from`` an agent without the ``observation_extras``), they start at mean 0 and variance 1."""
    with open(path, "rb") as f:
        vn = pickle.load(f)  # noqa: S301  (the project's own run folders and shipped agents)
    k = appended_entries(vn.observation_space, env.observation_space)
    if k < 0:
        raise ValueError(f"the saved statistics' observation_space (shape {vn.observation_space.shape}) differs "
                         f"from the env's (shape {env.observation_space.shape}) other than by entries appended at "
                         "its end")
    if k > 0:
        vn.obs_rms.mean = np.concatenate([vn.obs_rms.mean, np.zeros(k)])
        vn.obs_rms.var = np.concatenate([vn.obs_rms.var, np.ones(k)])
        vn.observation_space = env.observation_space
    vn.set_venv(env)
    assert isinstance(vn, VecNormalize)
    return vn


def make_vec_env(n_envs: int, seed: int, env_kwargs: dict[str, Any], residual: dict[str, Any] | None,
                 normalize: dict[str, Any] | None, evaluation: bool = False,
                 stats: str | Path | None = None) -> tuple[VecEnv, TimedVecEnv]:
    """The wrapped env and its innermost timed env.

    Evaluation envs have fixed starts and frozen statistics; ``stats`` (a saved
    ``vecnormalize.pkl``, for resuming) replaces a fresh ``VecNormalize``.
    """
    base: TimedVecEnv = (FixedStartsVecEnv if evaluation else TimedVecEnv)(n_envs, seed=seed, **env_kwargs)
    env: VecEnv = base
    if residual is not None:
        env = ResidualVecEnvWrapper(env, **residual)
    env = VecMonitor(env)
    if stats is not None:
        return load_statistics(stats, env), base
    if normalize is not None:
        kwargs = dict(normalize)
        if evaluation:  # statistics are synced from the training env; report raw rewards
            kwargs.update(training=False, norm_reward=False)
        env = VecNormalize(env, **kwargs)
    return env, base
