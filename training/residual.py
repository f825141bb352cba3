"""Residual RL: the agent's action is a bounded correction to the analytic controller's.

The env receives ``clip(a_analytic + residual_scale * clip(a_agent, -1, 1), -1, 1)``,
where ``a_analytic`` is :class:`baselines.policies.analytic.AnalyticPolicy` acting on the current
*raw* observation. With a zero agent action the env gets exactly the analytic action,
so training starts from the paper's controller (100 % success) and only has to learn
the improvement; ``residual_scale`` (default 0.2) bounds how far it can deviate.
:func:`zero_init_actor` (applied by ``training.train`` to new residual models) makes
the untrained agent's deterministic action exactly zero.

* :class:`ResidualVecEnvWrapper` for SB3 training. Put it directly on the raw vector
  env, *under* ``VecNormalize``, so the analytic policy sees unnormalized observations.
  rl_zoo3 applies its ``vec_env_wrapper`` key there, so
  ``vec_env_wrapper: training.residual.ResidualVecEnvWrapper`` works in both trainers.
* :class:`ResidualActionWrapper` for one env from ``gym.make``, to step a residual agent
  by hand::

      env = ResidualActionWrapper(gym.make("UnderactuatedPointing-v0"), residual_scale=0.2)
"""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines.montecarlo.law import ControllerParams
from baselines.policies.analytic import AnalyticPolicy
from ssap_env.layout import O_ATT

__all__ = ["DEFAULT_RESIDUAL_SCALE", "ResidualActionWrapper", "ResidualVecEnvWrapper", "residual_action",
           "update_latch",
           "zero_init_actor"]

DEFAULT_RESIDUAL_SCALE = 0.2


def update_latch(latched: NDArray[np.bool_], observation: Any, gate_deg: float) -> NDArray[np.bool_]:
    """Latch per episode: True from the first step the attitude error is below ``gate_deg``."""
    if gate_deg <= 0:
        return latched
    err_deg = 180.0 * np.asarray(observation, dtype=np.float32)[..., O_ATT]
    return np.asarray(latched | (err_deg < gate_deg))


def residual_action(analytic: NDArray[Any], agent: Any, residual_scale: float, observation: Any = None,
                    gate_deg: float = 0.0, latched: Any = None) -> NDArray[np.float32]:
    """``clip(analytic + s * clip(agent, -1, 1), -1, 1)`` as float32.

    ``s = residual_scale * clip(Delta-theta / gate_deg - 1, 0, 1)`` when ``gate_deg > 0``,
    with Delta-theta the attitude error read from the raw observation (entry
    ``attitude_error`` = Delta-theta / pi): no authority within ``gate_deg`` of the target, full authority
    beyond twice that. The paper's law alone finishes the maneuver, so the tight success
    criterion is met as by the analytic policy, and the agent can only change the
    large-angle part, where the law's saturation management makes it slow. (A gate
    linear from zero, tried first, left 30 % of the evaluation runs hovering just
    outside the criterion.) With ``latched`` (see :func:`update_latch`), the authority
    stays zero for the rest of an episode once the error has been within ``gate_deg``:
    without the latch, agents learned to hover on the gate's edge, where the residual
    fights the law (30 % of runs never converged).
    """
    scale: Any = residual_scale
    if gate_deg > 0:
        if observation is None:
            raise ValueError("a gated residual needs the raw observation")
        err_deg = 180.0 * np.asarray(observation, dtype=np.float32)[..., O_ATT:O_ATT + 1]
        scale = residual_scale * np.clip(err_deg / gate_deg - 1.0, 0.0, 1.0)
        if latched is not None:
            scale = np.where(np.asarray(latched)[..., None], 0.0, scale)
    correction = scale * np.clip(np.asarray(agent, dtype=np.float32), -1.0, 1.0)
    action: NDArray[np.float32] = np.clip(analytic + correction, -1.0, 1.0).astype(np.float32)
    return action


def zero_init_actor(model: Any) -> None:
    """Zero the last layer of a PPO/SAC actor's mean, so the untrained residual agent *is* the analytic policy.

    SB3's default init leaves a small nonzero mean action that, added to the analytic
    action, already costs successes at the tight criterion; gradients still flow into
    the zeroed layer, so learning is unaffected otherwise.
    """
    import torch

    layer = getattr(model.policy, "action_net", None)  # PPO
    if layer is None:
        layer = model.actor.mu  # SAC
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()


def _check_scale(residual_scale: float) -> float:
    if isinstance(residual_scale, bool) or not isinstance(residual_scale, (int, float)) \
            or not (np.isfinite(residual_scale) and residual_scale >= 0):
        raise ValueError(f"residual_scale must be a finite number >= 0, got {residual_scale!r}")
    return float(residual_scale)


class ResidualVecEnvWrapper(VecEnvWrapper):
    """SB3 ``VecEnv`` wrapper adding the analytic action to the agent's (see the module doc).

    Args:
        venv: a raw ssap vector env (``ssap_env.sb3.SB3VecEnv``, or a ``DummyVecEnv`` of
            ``gym.make`` envs as rl_zoo3 builds); not normalized.
        residual_scale: weight of the agent's action, >= 0.
        controller: the analytic law's tunables (paper defaults).

    ``analytic_time`` accumulates the seconds spent computing analytic actions and
    ``last_env_actions`` holds the actions last sent to the env.
    """

    def __init__(self, venv: VecEnv, residual_scale: float = DEFAULT_RESIDUAL_SCALE,
                 controller: ControllerParams | None = None, gate_deg: float = 0.0) -> None:
        super().__init__(venv)
        self.residual_scale = _check_scale(residual_scale)
        self.gate_deg = _check_scale(gate_deg)
        # get_attr reaches the scenario through SB3VecEnv, DummyVecEnv/Monitor/TimeLimit and subprocesses alike.
        scenario = venv.get_attr("scenario", [0])[0]
        self.analytic = AnalyticPolicy(SimpleNamespace(scenario=scenario), controller)
        self._obs: NDArray[Any] | None = None
        self._state: Any = None
        self._starts = np.ones(self.num_envs, dtype=bool)
        self._latched = np.zeros(self.num_envs, dtype=bool)
        self.analytic_time = 0.0
        self.last_env_actions: NDArray[np.float32] | None = None

    def reset(self) -> Any:
        obs = self.venv.reset()
        assert isinstance(obs, np.ndarray)  # the env's observation is a Box
        self._obs, self._state = obs, None
        self._starts = np.ones(self.num_envs, dtype=bool)
        self._latched = np.zeros(self.num_envs, dtype=bool)
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        t0 = time.perf_counter()
        analytic, self._state = self.analytic.predict(self._obs, self._state, self._starts)
        self.analytic_time += time.perf_counter() - t0
        self._starts[:] = False
        self._latched = update_latch(self._latched, self._obs, self.gate_deg)
        self.last_env_actions = residual_action(analytic, np.reshape(actions, analytic.shape), self.residual_scale,
                                                self._obs, self.gate_deg, self._latched)
        self.venv.step_async(self.last_env_actions)

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        assert isinstance(obs, np.ndarray)  # the env's observation is a Box
        # After a same-step autoreset obs is the new episode's first observation: the right input for the next action.
        self._obs = obs
        self._starts = np.asarray(dones, dtype=bool).copy()
        self._latched = self._latched & ~self._starts
        return obs, rewards, dones, infos


class ResidualActionWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """Single-env version of :class:`ResidualVecEnvWrapper` (wrap ``gym.make(...)``).

    ``info`` of each step also holds ``analytic_action`` and ``env_action``.
    """

    def __init__(self, env: gym.Env[Any, Any], residual_scale: float = DEFAULT_RESIDUAL_SCALE,
                 controller: ControllerParams | None = None, gate_deg: float = 0.0) -> None:
        super().__init__(env)
        self.residual_scale = _check_scale(residual_scale)
        self.gate_deg = _check_scale(gate_deg)
        self.analytic = AnalyticPolicy(env, controller)
        self._obs: NDArray[Any] | None = None
        self._state: Any = None
        self._start = True
        self._latched = np.array(False)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs, self._state, self._start = obs, None, True
        self._latched = np.array(False)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        analytic, self._state = self.analytic.predict(self._obs, self._state, np.array([self._start]))
        self._start = False
        self._latched = update_latch(self._latched, self._obs, self.gate_deg)
        env_action = residual_action(analytic, action, self.residual_scale, self._obs, self.gate_deg, self._latched)
        obs, reward, terminated, truncated, info = self.env.step(env_action)
        self._obs = obs
        info = {**info, "analytic_action": analytic, "env_action": env_action}
        return obs, reward, terminated, truncated, info
