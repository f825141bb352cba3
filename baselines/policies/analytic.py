"""The analytic controller as a policy that acts from the env's observation alone.

:class:`AnalyticPolicy` has stable-baselines3's ``predict`` signature, so
``stable_baselines3.common.evaluation.evaluate_policy(AnalyticPolicy(env), env)`` scores
it exactly like a trained agent. :func:`analytic_actions` is the same computation on a
batch of observations (vector envs, Monte Carlo through the env).

From the observation (see :class:`ssap_env.env.UnderactuatedPointingEnv`) it rebuilds
T_BI (= C_IB^T), w, h, J, |H|, g_max, the sensor angles (lambda, eta) and the target
elevation alpha, hence the target rest angles of Eq. 13, and evaluates the compiled
law of :mod:`baselines.montecarlo.law`. In ``"momentum"`` mode the action is h_bar_des / h_max
(the env's wheel servo is the paper's Eq. 22); in ``"torque"`` mode it is the servo
torque g = (h_bar_des - h)/tau_h + Jw dw/dt, clipped to g_max, over g_max, held for
one control period.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from baselines.montecarlo.law import ControllerParams, wheel_momentum_command
from ssap_env.attitude import quat_error_angle, quat_from_dcm
from ssap_env.dynamics import INCREMENT, MODES, MOMENTUM, limit_torque, servo_torque
from ssap_env.geometry import rest_euler_angles, sensor_angles, target_elevation
from ssap_env.increment_shape import increment_action
from ssap_env.jit import kernel
from ssap_env.layout import (
    O_CIB,
    O_GMAX,
    O_H,
    O_H0,
    O_J,
    O_W,
    OBS_SIZE,
    Observation,
    ObservationScales,
    decode_observation,
)

__all__ = ["AnalyticPolicy", "analytic_actions", "rest_targets_from_observations", "scenario_of"]

FloatArray = NDArray[np.float64]
_F_I_MOMENTUM = np.array([0.0, 0.0, 1.0])  # H along o3 of the target frame F_I
_UNIT_SCALES = ObservationScales(w_scale=1.0, max_wheel_momentum=1.0, inertia=(1.0, 1.0, 1.0), max_torque=1.0)


def scenario_of(env: Any) -> Any:
    """The :class:`~ssap_env.scenario.Scenario` of an ssap env, vector env, wrapper or SB3 adapter."""
    for candidate in (env, getattr(env, "unwrapped", None), getattr(env, "venv", None)):
        sc = getattr(candidate, "scenario", None)
        if sc is not None:
            return sc
    raise TypeError(f"expected an ssap_env env (or vector env) with a .scenario, got {type(env).__name__}")


def rest_euler_from_observations(o: Observation) -> FloatArray:
    """(N, 2, 3) Eq. 13 rest attitudes (3-1-3 angles relative to F_I) of decoded observations."""
    lam, eta = sensor_angles(o.sensor_axis)
    alpha = target_elevation(_F_I_MOMENTUM, o.target_frame_target)
    return rest_euler_angles(lam, eta, alpha)


def rest_targets_from_observations(obs: FloatArray, observation: str = "standard") -> FloatArray:
    """(N, 2, 2) target angles (Psi_f, Phi_f) of both Eq. 13 solutions, from observations of the
    named layout.

    Only direction entries are read, so no scales are needed.
    """
    o = decode_observation(obs, _UNIT_SCALES, observation)
    return rest_euler_from_observations(o)[..., [0, 2]]


def _nearest_solution(o: Observation) -> NDArray[np.int64]:
    """Index of the rest attitude (0/1) nearest to the current attitude (eigenaxis angle)."""
    from ssap_env.attitude import dcm_from_euler313

    q_now = quat_from_dcm(o.c_ib)  # B relative to F_I
    t_rest = dcm_from_euler313(rest_euler_from_observations(o))  # (N, 2, 3, 3) T_BI
    q_rest = quat_from_dcm(np.swapaxes(t_rest, -1, -2))
    err = quat_error_angle(q_now[:, None, :], q_rest)
    nearest: NDArray[np.int64] = np.argmin(err, axis=1).astype(np.int64)
    return nearest


@kernel
def _actions_kernel(obs: FloatArray, targets: FloatArray, consts: FloatArray, c: FloatArray, mode: int,
                    out: FloatArray) -> None:
    j_nom1, j_nom2, j_nom3, g_nom, h_max, w_scale, tau_h, jw = consts[0], consts[1], consts[2], consts[3], \
        consts[4], consts[5], consts[6], consts[7]
    period = consts[8]
    for i in range(obs.shape[0]):
        o = obs[i]
        j1, j2, j3 = o[O_J] * j_nom1, o[O_J + 1] * j_nom2, o[O_J + 2] * j_nom3
        h0 = o[O_H0] * h_max
        g_max = o[O_GMAX] * g_nom
        h1, h2 = o[O_H] * h_max, o[O_H + 1] * h_max
        # T_BI = C_IB^T: t_ij = C_IB[j, i] = o[O_CIB + 3 j + i]
        h1d, h2d = wheel_momentum_command(o[O_CIB], o[O_CIB + 3], o[O_CIB + 6], o[O_CIB + 7], o[O_CIB + 2],
                                          o[O_CIB + 5], o[O_CIB + 8], h1, h2, j1, j2, j3, h0, g_max, tau_h,
                                          targets[i, 0], targets[i, 1], c)
        if mode == MOMENTUM:
            out[i, 0] = min(1.0, max(-1.0, h1d / h_max))
            out[i, 1] = min(1.0, max(-1.0, h2d / h_max))
            continue
        if mode == INCREMENT:  # the increment that makes the same momentum command (the env manual's Action Space)
            step = g_max * (2.0 * tau_h + period)
            for k in range(2):
                u = min(h_max, max(-h_max, h1d if k == 0 else h2d))
                v = (u - (h1 if k == 0 else h2)) / step
                out[i, k] = min(1.0, max(-1.0, math.copysign(abs(v) ** (1.0 / 3.0), v)))
            continue
        g1, g2 = servo_torque(o[O_W] * w_scale, o[O_W + 1] * w_scale, o[O_W + 2] * w_scale, h1, h2,
                              (h1d - h1) / tau_h, (h2d - h2) / tau_h, j1, j2, j3, jw, 1.0 / j1, 1.0 / j2)
        g1, g2, _, _ = limit_torque(h1, h2, g1, g2, g_max, h_max)
        out[i, 0] = g1 / g_max
        out[i, 1] = g2 / g_max


def analytic_actions(observations: Any, targets: FloatArray, consts: FloatArray, controller_row: FloatArray,
                     action_mode: str, increment_linear: float = 0.0) -> NDArray[np.float32]:
    """Batched actions (N, 2) in [-1, 1] from observations (N, OBS_SIZE) and target angles (N, 2).

    ``increment_linear``: the env's linear share of an increment step (ssap_env.increment_shape).
    """
    obs = np.ascontiguousarray(observations, dtype=np.float64)
    out = np.empty((obs.shape[0], 2))
    _actions_kernel(obs, np.ascontiguousarray(targets, dtype=np.float64), consts, controller_row,
                    MODES[action_mode], out)
    if increment_linear:  # the kernel's cube action a0 moves a wheel by a0^3 of a full step: the same step here
        out = increment_action(out * out * out, increment_linear)
    return out.astype(np.float32)


class AnalyticPolicy:
    """The paper's controller acting from observations, with SB3's ``predict`` signature.

    Args:
        env: the env (single, vector, or wrapped) whose observations it will read; only
            its fixed configuration is used (nominal parameters, scales, action mode).
        controller: the law's tunables (defaults reproduce the paper's Table 1).
    """

    def __init__(self, env: gym.Env[Any, Any] | Any, controller: ControllerParams | None = None) -> None:
        sc = scenario_of(env)
        p = sc.params
        self.controller = controller or ControllerParams()
        self.action_mode: str = sc.action_mode
        #: the env's linear share of an increment step (ssap_env.increment_shape); 0 for the cube
        self.increment_linear: float = sc.increment_linear
        self._c = self.controller.as_row()
        self.scales = sc.observation_scales
        #: the observation layout of the env it was built for (its standard entries are read)
        self.observation: str = sc.observation
        self._width = sc.observation_layout.size
        self._consts = np.array([*p.inertia, p.max_torque, p.max_wheel_momentum, sc.w_scale,
                                 p.wheel_time_constant, p.wheel_inertia, sc.control_period])

    def _targets(self, obs: FloatArray, state: Any, episode_start: Any) -> tuple[FloatArray, Any]:
        decoded = decode_observation(obs, self.scales)
        both = rest_euler_from_observations(decoded)[..., [0, 2]]
        mode = self.controller.target_solution
        if mode in ("first", "second"):
            return both[:, 0 if mode == "first" else 1], None
        choice = None if state is None else np.array(state, dtype=np.int64)
        fresh = _nearest_solution(decoded)
        if choice is None or choice.shape != (len(obs),):
            choice = fresh
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(len(obs))
            choice[starts] = fresh[starts]
        return both[np.arange(len(obs)), choice], choice

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        """Actions for one observation or a batch (N, ...) of the env's layout; deterministic always.

        Every layout is read through its first OBS_SIZE entries, the standard ones.

        Returns ``(actions, state)``: ``state`` is None except with
        ``target_solution="nearest"``, where it carries the chosen solution per env.
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.ndim not in (1, 2) or obs.shape[-1] != self._width:
            raise ValueError(f"observation must have shape ({self._width},) or (N, {self._width}) (the "
                             f"{self.observation!r} observation of the env this policy was built for), got {obs.shape}")
        obs = obs[..., :OBS_SIZE]
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation must be finite")
        obs2 = obs[None] if single else obs
        targets, new_state = self._targets(obs2, state, episode_start)
        actions = analytic_actions(obs2, targets, self._consts, self._c, self.action_mode, self.increment_linear)
        return (actions[0] if single else actions), new_state

