"""The tracking policy (baselines.policies.tracking): near the bound on a paper start, helpers, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the env ids)
from baselines.optimal.solve import Solve
from baselines.policies.tracking import TrackingOptions, TrackingPolicy, average_torque, decode_observation, plan_states
from ssap_env.params import SpacecraftParams


def test_average_torque_of_piecewise_constant_plan() -> None:
    g = np.array([[1.0, -1.0], [-1.0, 1.0]])
    assert np.allclose(average_torque(g, 2.0, 0.0, 1.0), [1.0, -1.0])
    assert np.allclose(average_torque(g, 2.0, 0.5, 1.5), [0.0, 0.0])
    assert np.allclose(average_torque(g, 2.0, 1.5, 2.5), [-1.0, 1.0])  # past the end: the last half step
    assert np.allclose(average_torque(g, 2.0, 3.0, 4.0), [0.0, 0.0])


def test_plan_states_match_the_nodes() -> None:
    params = SpacecraftParams()
    x0 = np.array([1.0, 0, 0, 0, 0.001, 0, 0, 0.5, 0.1])
    g = np.array([[0.05, 0.0], [-0.05, 0.02], [0.0, -0.05]])
    from baselines.optimal.solve import replay

    s = Solve("Solve_Succeeded", 0, 0.0, 3.0, np.zeros((4, 9)), g, 4, "test")
    nodes = replay(x0, s, params)
    assert np.allclose(plan_states(x0, s, params, np.array([0.0, 1.0, 2.0, 3.0])), nodes, atol=1e-12)


def test_tracking_policy_reaches_the_paper_criterion_near_its_plan() -> None:
    env = gym.make("UnderactuatedPointing-v0", action_mode="torque", control_period=0.1, max_episode_steps=3000)
    policy = TrackingPolicy(env)
    obs, info = env.reset(seed=12345)
    d = decode_observation(obs, env.unwrapped.params, env.unwrapped.scenario.w_scale)
    assert abs(d["h0"] - info["residual_momentum"]) < 1e-5
    done, start = False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    assert info["is_success"]
    t_plan = policy.stats["plan_t"][0]
    assert info["time"] <= 1.3 * t_plan
    assert all(s == "Solve_Succeeded" for s in policy.stats["statuses"][:1])


def test_tracking_policy_needs_torque_mode() -> None:
    env = gym.make("UnderactuatedPointing-v0")
    with pytest.raises(ValueError, match="action_mode"):
        TrackingPolicy(env)


@pytest.mark.parametrize(("field", "value"), [("replan_angle_deg", 0.0), ("replan_rate_deg_s", math.nan),
                                              ("min_replan_horizon", -1.0), ("retry_period", 0.0)])
def test_bad_options_name_the_parameter(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        TrackingOptions(**{field: value})


def test_bad_observation_is_rejected() -> None:
    with pytest.raises(ValueError, match="observation"):
        decode_observation(np.zeros(29), SpacecraftParams(), 1.0)


def test_analytic_fallback_when_no_plan_converges() -> None:
    from baselines.optimal.solve import OptimalOptions

    env = gym.make("UnderactuatedPointing-v0", action_mode="torque", control_period=0.1)
    bad = OptimalOptions(intervals=10, substeps=1, refine=False, multistart=0, max_iter=1)
    policy = TrackingPolicy(env, TrackingOptions(plan=bad, retry_period=1000.0))
    obs, _ = env.reset(seed=12346)
    for _ in range(3):
        action, _ = policy.predict(obs)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        obs, *_ = env.step(action)
    assert policy.stats["fallback_steps"] == 3
    assert "Solve_Succeeded" not in policy.stats["statuses"]
