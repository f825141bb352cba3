"""UnderactuatedPointingPrecision-v0: increment actions, the precision observation, log-potential shaping."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env
from baselines.policies.analytic import AnalyticPolicy
from baselines.policies.evaluation import rollout_from_states
from ssap_env.attitude import dcm_from_quat, quat_conjugate, quat_multiply
from ssap_env.ideal_path import IdealPath
from ssap_env.layout import (
    OBS_PRECISION,
    OBS_SIZE,
    PRECISION_ANGLE_FLOOR,
    PRECISION_MOMENTUM_FLOOR,
    PRECISION_RATE_FLOOR,
)
from ssap_env.realism.runtime import RealisticPath
from training.compare import initial_conditions

ENV_ID = "UnderactuatedPointingPrecision-v0"


def _unsymlog(y, floor, x_max):
    return np.sign(y) * floor * np.expm1(np.abs(y) * math.log1p(x_max / floor))


def test_registered_as_v0_with_the_precision_interface_only():
    assert ssap_env.ENV_IDS[ENV_ID] == ssap_env.PRECISION_INTERFACE
    env = gym.make(ENV_ID)
    assert env.observation_space.shape == (OBS_PRECISION.size,) and OBS_PRECISION.size == OBS_SIZE + 8
    assert env.unwrapped.scenario.action_mode == "increment"
    # the same seed draws the same start as v0
    _, a = env.reset(seed=7)
    base = gym.make("UnderactuatedPointing-v0")
    _, b = base.reset(seed=7)
    np.testing.assert_array_equal(env.unwrapped.state, base.unwrapped.state)
    np.testing.assert_array_equal(a["target"], b["target"])


def test_zero_increment_holds_the_wheels_and_full_increment_is_full_torque():
    env = gym.make(ENV_ID, shaping_weight=0.0)
    env.reset(seed=3)
    ref = gym.make("UnderactuatedPointing-v0")
    ref.reset(seed=3)
    h = env.unwrapped.state[7:9]
    env.step(np.zeros(2, np.float32))
    ref.step(h / 2.0)  # momentum mode: command the wheels' own momentum
    np.testing.assert_allclose(env.unwrapped.state, ref.unwrapped.state, rtol=0, atol=1e-12)
    env.reset(seed=3)
    _, _, _, _, info = env.step(np.ones(2, np.float32))
    # a = 1: the servo stays at the torque limit for the whole period, int |g| dt = g_max dt per wheel
    np.testing.assert_allclose(info["effort_abs"], [0.05 * 0.5] * 2, rtol=1e-12)
    assert info["torque_limited"]


def test_precision_entries_decode_to_the_error_vector_rates_and_wheel_offset():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=11)
    rest = info["rest_attitudes"]
    w_scale = env.unwrapped.scenario.w_scale
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = env.unwrapped.state
        q, w, h = x[:4], x[4:7], x[7:9]
        errs = []
        for r in rest:
            p = quat_multiply(quat_conjugate(q), r)
            p = p if p[0] >= 0 else -p
            errs.append((2 * math.atan2(np.linalg.norm(p[1:]), p[0]), p))
        angle, p = min(errs, key=lambda e: e[0])
        e_vec = _unsymlog(obs[OBS_PRECISION["error_vector"]].astype(np.float64), PRECISION_ANGLE_FLOOR, math.pi)
        np.testing.assert_allclose(np.linalg.norm(e_vec), angle, rtol=2e-5)
        np.testing.assert_allclose(e_vec, p[1:] / np.linalg.norm(p[1:]) * angle, rtol=2e-5, atol=1e-9)
        np.testing.assert_allclose(np.degrees(angle), info["attitude_error_deg"], rtol=1e-9)
        w_dec = _unsymlog(obs[OBS_PRECISION["rates_fine"]].astype(np.float64), PRECISION_RATE_FLOOR, w_scale)
        np.testing.assert_allclose(w_dec, w, rtol=2e-5, atol=1e-12)
        h_b = np.array([10.0, 9.0, 8.0]) * w + np.array([h[0], h[1], 0.0])
        h_rest = dcm_from_quat(p).T @ h_b  # H in the rest attitude's body axes
        off = _unsymlog(obs[OBS_PRECISION["wheel_momentum_offset"]].astype(np.float64), PRECISION_MOMENTUM_FLOOR,
                        2.2 * 2.0)
        np.testing.assert_allclose(off, h - h_rest[:2], rtol=2e-5, atol=1e-9)
        assert abs(h_rest[2]) < 1e-9  # at a rest attitude H lies in the wheel plane
        obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        assert not (term or trunc)


def test_the_standard_entries_are_v0s_observation():
    env, ref = gym.make(ENV_ID, action_mode="momentum"), gym.make("UnderactuatedPointing-v0")
    o1, _ = env.reset(seed=5)
    o2, _ = ref.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(50):
        np.testing.assert_array_equal(o1[:OBS_SIZE], o2)
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        o1, *_ = env.step(a)
        o2, *_ = ref.step(a)


def _potential(info, tol_deg=0.1, tol_rate_deg_s=0.01):
    if info["is_success"]:
        return 0.0
    rate = math.degrees(np.linalg.norm(info["rates"]))
    return -(math.log1p(info["attitude_error_deg"] / tol_deg) + math.log1p(rate / tol_rate_deg_s))


def test_shaping_is_gamma_phi_next_minus_phi_and_zero_on_success():
    env = gym.make(ENV_ID, shaping_weight=2.0, shaping_gamma=0.9)
    _, info = env.reset(seed=2)
    q_r = info["rest_attitudes"][0]
    rng = np.random.default_rng(2)
    for _ in range(30):
        phi = _potential(info)
        _, r, _, _, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        assert info["reward_shaping"] == pytest.approx(2.0 * (0.9 * _potential(info) - phi), rel=1e-9)
        rest = r - info["reward_shaping"]
        assert rest == pytest.approx(info["reward_attitude"] + info["reward_rate"] + info["reward_effort"]
                                     + info["reward_success"] + info["reward_time"], rel=1e-12)
    # at rest in a rest attitude (H along N3 with |H| = H0, held by the wheels): success at once, Phi(s') = 0
    h_rest = (dcm_from_quat(q_r).T @ np.array([0.0, 0.0, 0.85]))[:2]
    _, info = env.reset(seed=2, options={"attitude": q_r, "rates": np.zeros(3), "wheel_momentum": h_rest})
    phi = _potential(info)
    assert phi > -1e-6
    _, _, term, _, info = env.step(np.zeros(2, np.float32))
    assert term and info["is_success"]
    assert info["reward_shaping"] == pytest.approx(-2.0 * phi, abs=1e-12)


def test_analytic_policy_through_the_increment_interface_flies_as_in_v0():
    states, targets = initial_conditions(6, 12345, {})
    a = rollout_from_states(AnalyticPolicy, states, targets=targets, env_kwargs={}, seed=12345)
    b = rollout_from_states(AnalyticPolicy, states, targets=targets, env_kwargs=dict(ssap_env.PRECISION_INTERFACE),
                            seed=12345)
    assert np.all(np.isfinite(a["t_f"]))
    np.testing.assert_array_equal(a["t_f"], b["t_f"])
    np.testing.assert_allclose(a["final_attitude_error"], b["final_attitude_error"], rtol=1e-4)


def test_vector_env_agrees_with_the_single_env():
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    obs_v, _ = venv.reset(seed=[4, 5, 6])
    envs = [gym.make(ENV_ID) for _ in range(3)]
    obs_s = np.stack([e.reset(seed=s)[0] for e, s in zip(envs, [4, 5, 6], strict=True)])
    np.testing.assert_array_equal(obs_v, obs_s)
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        obs_v, r_v, *_ = venv.step(a)
        outs = [e.step(a[i]) for i, e in enumerate(envs)]
        np.testing.assert_array_equal(obs_v, np.stack([o[0] for o in outs]))
        np.testing.assert_array_equal(r_v, [o[1] for o in outs])


def test_realistic_path_with_no_effect_runs_the_increment_as_the_ideal_kernel():
    # parameter_knowledge="nominal" without randomization changes nothing, but takes the realistic path
    env = gym.make(ENV_ID, realism={"parameter_knowledge": "nominal"})
    ref = gym.make(ENV_ID)
    assert isinstance(env.unwrapped._path, RealisticPath) and isinstance(ref.unwrapped._path, IdealPath)
    o1, _ = env.reset(seed=9)
    o2, _ = ref.reset(seed=9)
    rng = np.random.default_rng(4)
    for _ in range(40):
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = ref.step(a)
        assert r1 == pytest.approx(r2, rel=1e-9)


@pytest.mark.parametrize("knowledge", ["drawn", "nominal"])
def test_wheel_offset_uses_the_inertia_the_observation_shows(knowledge):
    env = gym.make(ENV_ID, randomize={"inertia": 0.1}, realism={"parameter_knowledge": knowledge})
    obs, info = env.reset(seed=21)
    drawn = np.asarray(info["inertia"])
    assert np.abs(drawn - [10.0, 9.0, 8.0]).max() > 0.05
    j = drawn if knowledge == "drawn" else np.array([10.0, 9.0, 8.0])
    x = env.unwrapped.state
    rests = info["rest_attitudes"]
    q = x[:4]
    p = min((quat_multiply(quat_conjugate(q), r) for r in rests), key=lambda p: 2 * math.atan2(
        np.linalg.norm(p[1:]), abs(p[0])))
    p = p if p[0] >= 0 else -p
    h_b = j * x[4:7] + np.array([x[7], x[8], 0.0])
    want = x[7:9] - (dcm_from_quat(p).T @ h_b)[:2]
    got = _unsymlog(obs[OBS_PRECISION["wheel_momentum_offset"]].astype(np.float64), PRECISION_MOMENTUM_FLOOR, 4.4)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-9)
