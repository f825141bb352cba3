"""UnderactuatedPointing-v0: API checks, determinism, reward, resets, bad input."""

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ssap_env
from ssap_env.geometry import rest_attitudes, sensor_axis
from ssap_env.initial_states import rates_for_momentum
from ssap_env.layout import decode_observation

ENV_ID = "UnderactuatedPointing-v0"
MODES = ["momentum", "torque", "increment"]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", list(ssap_env.ENV_IDS))
def test_checkers_pass_without_warnings(env_id, mode):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        gym_check_env(gym.make(env_id, action_mode=mode).unwrapped)
        sb3_check_env(gym.make(env_id, action_mode=mode), warn=True)
    assert [str(w.message) for w in record] == []


def test_make_without_import_and_registration():
    code = ("import gymnasium as gym; e = gym.make('ssap_env:UnderactuatedPointing-v0'); "
            "print(e.spec.max_episode_steps, type(e.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["3000", "UnderactuatedPointingEnv"]
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == 3000


def _rollout(env, seed, steps=150, actions_seed=0):
    rng = np.random.default_rng(actions_seed)
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(np.concatenate([obs, [r, term, trunc]]))
        if term or trunc:
            obs, info = env.reset()
    return out


@pytest.mark.parametrize("env_id", list(ssap_env.ENV_IDS))
def test_same_seed_gives_bit_identical_rollouts(env_id):
    a = _rollout(gym.make(env_id), seed=3)
    b = _rollout(gym.make(env_id), seed=3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _rollout(gym.make(env_id), seed=4)
    assert not np.array_equal(a[0], c[0])


def test_pickle_round_trip_mid_episode():
    env = gym.make(ENV_ID)
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.array([0.3, -0.2], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = np.array([-0.1, 0.4], dtype=np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", list(ssap_env.ENV_IDS))
def test_observations_stay_in_space_and_reward_is_sum_of_terms(env_id, mode):
    env = gym.make(env_id, action_mode=mode)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    for _ in range(300):
        assert env.observation_space.contains(obs), obs
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        parts = (info["reward_attitude"] + info["reward_rate"] + info["reward_effort"] + info["reward_success"]
                 + info["reward_time"] + info["reward_shaping"])
        assert r == pytest.approx(parts, rel=1e-12, abs=1e-15)
        assert info["reward_attitude"] <= 0 and info["reward_rate"] <= 0
        if term or trunc:
            obs, info = env.reset()


def test_info_carries_the_true_state_and_errors():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=2)
    for key in ("attitude", "rates", "wheel_momentum", "pointing_error_deg", "attitude_error_deg", "is_success",
                "target", "residual_momentum", "max_torque", "inertia", "rest_attitudes"):
        assert key in info
    np.testing.assert_array_equal(np.concatenate([info["attitude"], info["rates"], info["wheel_momentum"]]),
                                  env.unwrapped.state)
    o = decode_observation(obs[None], env.unwrapped.scenario.observation_scales)
    assert o.attitude_error[0] == pytest.approx(np.radians(info["attitude_error_deg"]), rel=1e-6)
    assert o.pointing_error[0] == pytest.approx(np.radians(info["pointing_error_deg"]), rel=1e-6)
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert info["time"] == pytest.approx(0.5)


def test_observation_carries_the_state_relative_to_the_target():
    env = gym.make(ENV_ID, target="random")
    obs, info = env.reset(seed=5)
    u = env.unwrapped
    o = decode_observation(obs[None], u.scenario.observation_scales)
    c_ib = o.c_ib[0]
    np.testing.assert_allclose(c_ib @ c_ib.T, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(o.rates[0], info["rates"], atol=1e-7)
    np.testing.assert_allclose(o.wheel_momentum[0], info["wheel_momentum"], atol=1e-7)
    # tau_B = C_IB^T tau_I and H_B direction = third row of C_IB
    np.testing.assert_allclose(o.momentum_direction[0], c_ib[2], atol=1e-7)
    sigma, tau = o.sensor_axis[0], o.target[0]
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(sigma, tau)), sigma @ tau))
    assert angle == pytest.approx(info["pointing_error_deg"], abs=1e-4)
    assert o.residual_momentum[0] == pytest.approx(info["residual_momentum"], rel=1e-6)
    np.testing.assert_allclose(o.inertia[0], info["inertia"], rtol=1e-6)
    assert o.max_torque[0] == pytest.approx(info["max_torque"], rel=1e-6)


def _rest_options(k=0):
    lam, alpha = np.pi / 9, np.pi / 6
    h = np.array([0.0, 0.0, 0.85])
    geo = rest_attitudes(sensor_axis(lam), h, [np.cos(alpha), 0, np.sin(alpha)])
    q, hw = geo.quat[0, k], geo.wheel_momentum[0, k]
    w = rates_for_momentum(q, hw, h, np.array([10.0, 9.0, 8.0]))
    return {"attitude": q, "rates": w, "wheel_momentum": hw}


@pytest.mark.parametrize("k", [0, 1])
def test_start_at_rest_attitude_succeeds_at_once(k):
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0, options=_rest_options(k))
    assert info["attitude_error_deg"] < 1e-9 and info["pointing_error_deg"] < 1e-9
    _, r, term, trunc, info = env.step(np.array(_rest_options(k)["wheel_momentum"] / 2.0, dtype=np.float32))
    assert term and not trunc and info["is_success"]
    assert r == pytest.approx(10.0 - 0.1 * 0.5, abs=1e-6)


def test_step_never_truncates_and_time_limit_wrapper_does():
    env = gym.make(ENV_ID, control_period=1.0, time_limit=3.0, max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]
    raw = ssap_env.UnderactuatedPointingEnv(control_period=1.0, time_limit=3.0)
    raw.reset(seed=0)
    assert not any(raw.step(np.zeros(2))[3] for _ in range(10))


def test_explicit_reset_options_and_randomization_info():
    env = gym.make("UnderactuatedPointingRandomized-v0")
    _, info = env.reset(seed=0)
    assert info["residual_momentum"] != pytest.approx(0.85)
    assert info["inertia"] != (10.0, 9.0, 8.0)
    opts = _rest_options()
    _, info = gym.make(ENV_ID).reset(seed=0, options={"attitude": opts["attitude"]})
    np.testing.assert_allclose(info["attitude"], opts["attitude"])
    assert info["residual_momentum"] == pytest.approx(0.85)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"target": [0.0, 0.0, 1.0]}, ValueError, r"\|alpha\| <= 90 - \|lambda\| = 70"),
        ({"target": [0.0, 0.0, 0.0]}, ValueError, "nonzero length"),
        ({"target": [1.0, 0.0]}, ValueError, "target"),
        ({"attitude": [0.0, 0.0, 0.0, 0.0]}, ValueError, "nonzero norm"),
        ({"attitude": [1.0, 0.0, 0.0]}, ValueError, r"'attitude' must have shape \(4,\)"),
        ({"rates": [np.nan, 0.0, 0.0]}, ValueError, "'rates' must be finite"),
        ({"wheel_momentum": [5.0, 0.0]}, ValueError, "max_wheel_momentum"),
        ({"rates": [0.0, 0.0, 0.0], "wheel_momentum": [0.0, 0.0]}, ValueError, r"\|H\|"),
        ({"speed": 1.0}, ValueError, "unknown reset option"),
    ],
)
def test_bad_reset_options(options, error, match):
    env = gym.make(ENV_ID)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options=options)


def test_bad_actions():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.inf, 0.0]))
    np.testing.assert_array_equal(env.unwrapped.state, before)  # nothing moved
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.zeros(3))
    _, _, _, _, info = env.step(np.array([2.0, -0.5]))
    assert info["action_clipped"]
    _, _, _, _, info = env.step(np.array([1.0, -0.5]))
    assert not info["action_clipped"]


def test_clipped_action_equals_the_bound():
    a, b = gym.make(ENV_ID), gym.make(ENV_ID)
    a.reset(seed=9)
    b.reset(seed=9)
    np.testing.assert_array_equal(a.step(np.array([7.0, -3.0]))[0], b.step(np.array([1.0, -1.0]))[0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"action_mode": "thrust"}, "action_mode"),
        ({"control_period": 0.07}, "multiple of params.integration_step"),
        ({"control_period": 0.0}, "control_period"),
        ({"control_period": -0.5}, "control_period"),
        ({"time_limit": 0.1}, "time_limit"),
        ({"target": "north"}, "target"),
        ({"target": [0.0, 0.0, 1.0]}, "not admissible"),
        ({"initial_state": "tumbling"}, "initial_state"),
        ({"sensor_axis": [0.0, 0.0, 0.0]}, "sensor_axis"),
        ({"sensor_axis": [np.nan, 0.0, 1.0]}, "sensor_axis"),
        ({"randomize": {"mass": 0.1}}, "randomize keys"),
        ({"randomize": {"residual_momentum": 3.0}}, "randomize"),
        ({"randomize": {"inertia": 0.5}}, "triangle inequality"),
        ({"rate_weight": -1.0}, "rate_weight"),
        ({"success_angle_deg": 0.0}, "success_angle_deg"),
        ({"render_mode": "human"}, "render_mode"),
        ({"params": 3}, "SpacecraftParams"),
        ({"params": {"max_torque": -1.0}}, "max_torque"),
        ({"params": {"max_torqe": 0.1}}, "did you mean 'max_torque'"),
        ({"observation": "fine"}, "observation"),
        ({"shaping_weight": -1.0}, "shaping_weight"),
        ({"shaping_gamma": 1.5}, "shaping_gamma"),
        ({"action_mode": "incremental"}, "action_mode"),
    ],
)
def test_bad_env_keywords(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        ssap_env.UnderactuatedPointingEnv(**kwargs)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="colour"):
        gym.make(ENV_ID, colour="red")


def test_render_rgb_array():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # a drawing, not a blank frame


def test_tau_parallel_to_h_with_sensor_in_wheel_plane():
    env = gym.make(ENV_ID, sensor_axis=[1.0, 0.0, 0.0], target=[0.0, 0.0, 1.0])
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["feasibility_margin_deg"] == pytest.approx(0.0, abs=1e-9)
