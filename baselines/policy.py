"""The analytic controller as a policy that acts from the env's observation alone.

:class:`AnalyticPolicy` has stable-baselines3's ``predict`` signature, so
``stable_baselines3.common.evaluation.evaluate_policy(AnalyticPolicy(env), env)`` scores
it exactly like a trained agent. :func:`analytic_actions` is the same computation on a
batch of observations (vector envs, Monte Carlo through the env).

From the observation (see :class:`ssap_env.env.UnderactuatedPointingEnv`) it rebuilds
T_BI (= C_IB^T), w, h, J, |H|, g_max, the sensor angles (lambda, eta) and the target
elevation alpha, hence the target rest angles of Eq. 13, and evaluates the compiled
law of :mod:`baselines.law`. In ``"momentum"`` mode the action is h_bar_des / h_max
(the env's wheel servo is the paper's Eq. 22); in ``"torque"`` mode it is the servo
torque g = (h_bar_des - h)/tau_h + Jw dw/dt, clipped to g_max, over g_max, held for
one control period.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numba import njit
from numpy.typing import NDArray

from baselines.law import ControllerParams, wheel_momentum_command
from ssap_env.dynamics import limit_torque, servo_torque
from ssap_env.params import N_PARAMS, PARAM_INDEX

__all__ = ["AnalyticPolicy", "analytic_actions", "rest_targets_from_observations"]

FloatArray = NDArray[np.float64]
# parameter-row columns the torque-mode servo below fills in
_J1, _J2, _J3, _JW, _GMAX, _HMAX, _JI1, _JI2 = (PARAM_INDEX[k] for k in
                                                ("J1", "J2", "J3", "Jw", "g_max", "h_max", "Jinv1", "Jinv2"))


def _scenario_of(env: Any) -> Any:
    for candidate in (env, getattr(env, "unwrapped", None), getattr(env, "venv", None)):
        sc = getattr(candidate, "scenario", None)
        if sc is not None:
            return sc
    raise TypeError(f"expected an ssap_env env (or vector env) with a .scenario, got {type(env).__name__}")


def rest_targets_from_observations(obs: FloatArray) -> FloatArray:
    """(N, 2, 2) target angles (Psi_f, Phi_f) of both Eq. 13 solutions, from observations."""
    c_ib = obs[:, 0:9].reshape(-1, 3, 3)
    sigma = obs[:, 14:17]
    tau_i = np.einsum("nij,nj->ni", c_ib, obs[:, 17:20])
    lam = np.arctan2(sigma[:, 2], np.hypot(sigma[:, 0], sigma[:, 1]))
    eta = np.arctan2(sigma[:, 1], sigma[:, 0])
    alpha = np.arctan2(tau_i[:, 2], np.hypot(tau_i[:, 0], tau_i[:, 1]))
    ca = np.cos(alpha)
    ratio = np.divide(np.sin(lam), ca, out=np.zeros_like(ca), where=ca > 1e-300)
    psi = np.arcsin(np.clip(ratio, -1.0, 1.0))
    phi = np.arctan2(np.sin(alpha), ca * np.cos(psi))
    first = np.stack([psi, phi - eta], axis=-1)
    second = np.stack([np.pi - psi, np.pi - phi - eta], axis=-1)
    return np.stack([first, second], axis=1)


def _nearest_solution(obs: FloatArray, targets: FloatArray) -> NDArray[np.int64]:
    """Index of the rest attitude (0/1) nearest to the current attitude."""
    from ssap_env.attitude import dcm_from_euler313

    c_ib = obs[:, 0:9].reshape(-1, 3, 3)
    best = np.zeros(len(obs), dtype=np.int64)
    cos_best = np.full(len(obs), -np.inf)
    for k in range(2):
        angles = np.stack([targets[:, k, 0], np.full(len(obs), np.pi / 2), targets[:, k, 1]], axis=-1)
        t_rest = dcm_from_euler313(angles)  # T_BI of the rest attitude
        cos_angle = np.einsum("nij,nji->n", t_rest, c_ib)  # trace(T_rest C_IB) = 1 + 2 cos(angle)
        better = cos_angle > cos_best
        best[better] = k
        cos_best[better] = cos_angle[better]
    return best


@njit(cache=True, error_model="numpy")
def _actions_kernel(obs: FloatArray, targets: FloatArray, consts: FloatArray, c: FloatArray, torque_mode: bool,
                    out: FloatArray) -> None:
    j_nom1, j_nom2, j_nom3, g_nom, h_max, w_scale, tau_h, jw = consts[0], consts[1], consts[2], consts[3], \
        consts[4], consts[5], consts[6], consts[7]
    x = np.zeros(9)
    p = np.zeros(N_PARAMS)
    for i in range(obs.shape[0]):
        o = obs[i]
        j1, j2, j3 = o[25] * j_nom1, o[26] * j_nom2, o[27] * j_nom3
        h0 = o[28] * h_max
        g_max = o[29] * g_nom
        h1, h2 = o[12] * h_max, o[13] * h_max
        # T_BI = C_IB^T: t_ij = C_IB[j, i] = o[3 j + i]
        h1d, h2d = wheel_momentum_command(o[0], o[3], o[6], o[7], o[2], o[5], o[8], h1, h2, j1, j2, j3, h0,
                                          g_max, tau_h, targets[i, 0], targets[i, 1], c)
        if not torque_mode:
            out[i, 0] = min(1.0, max(-1.0, h1d / h_max))
            out[i, 1] = min(1.0, max(-1.0, h2d / h_max))
            continue
        for k in range(3):
            x[4 + k] = o[9 + k] * w_scale
        x[7], x[8] = h1, h2
        p[_J1], p[_J2], p[_J3], p[_JW] = j1, j2, j3, jw
        p[_GMAX], p[_HMAX] = g_max, h_max
        p[_JI1], p[_JI2] = 1.0 / j1, 1.0 / j2
        g1, g2 = servo_torque(x, (h1d - h1) / tau_h, (h2d - h2) / tau_h, p)
        g1, g2, _, _ = limit_torque(x, g1, g2, p)
        out[i, 0] = g1 / g_max
        out[i, 1] = g2 / g_max


def analytic_actions(observations: Any, targets: FloatArray, consts: FloatArray, controller_row: FloatArray,
                     action_mode: str) -> NDArray[np.float32]:
    """Batched actions (N, 2) in [-1, 1] from observations (N, 30) and target angles (N, 2)."""
    obs = np.ascontiguousarray(observations, dtype=np.float64)
    out = np.empty((obs.shape[0], 2))
    _actions_kernel(obs, np.ascontiguousarray(targets, dtype=np.float64), consts, controller_row,
                    action_mode == "torque", out)
    return out.astype(np.float32)


class AnalyticPolicy:
    """The paper's controller acting from observations, with SB3's ``predict`` signature.

    Args:
        env: the env (single, vector, or wrapped) whose observations it will read; only
            its fixed configuration is used (nominal parameters, scales, action mode).
        controller: the law's tunables (defaults reproduce the paper's Table 1).
    """

    def __init__(self, env: gym.Env[Any, Any] | Any, controller: ControllerParams | None = None) -> None:
        sc = _scenario_of(env)
        p = sc.params
        self.controller = controller or ControllerParams()
        self.action_mode: str = sc.action_mode
        self._c = self.controller.as_row()
        self._consts = np.array([*p.inertia, p.max_torque, p.max_wheel_momentum, sc.w_scale,
                                 p.wheel_time_constant, p.wheel_inertia])

    def _targets(self, obs: FloatArray, state: Any, episode_start: Any) -> tuple[FloatArray, Any]:
        both = rest_targets_from_observations(obs)
        mode = self.controller.target_solution
        if mode in ("first", "second"):
            return both[:, 0 if mode == "first" else 1], None
        choice = None if state is None else np.array(state, dtype=np.int64)
        fresh = _nearest_solution(obs, both)
        if choice is None or choice.shape != (len(obs),):
            choice = fresh
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(len(obs))
            choice[starts] = fresh[starts]
        return both[np.arange(len(obs)), choice], choice

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        """Actions for one observation (30,) or a batch (N, 30); deterministic always.

        Returns ``(actions, state)``: ``state`` is None except with
        ``target_solution="nearest"``, where it carries the chosen solution per env.
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.shape[-1] != 30 or obs.ndim not in (1, 2):
            raise ValueError(f"observation must have shape (30,) or (N, 30), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation must be finite")
        obs2 = obs[None] if single else obs
        targets, new_state = self._targets(obs2, state, episode_start)
        actions = analytic_actions(obs2, targets, self._consts, self._c, self.action_mode)
        return (actions[0] if single else actions), new_state
