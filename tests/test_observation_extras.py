"""The opt-in observation entries (ssap_env.observation_extras): rate estimate and last command."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the env ids)
from ssap_env.layout import OBS_PRECISION, PRECISION_RATE_FLOOR
from ssap_env.observation_extras import EXTRAS, check_observation_extras
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

BOTH = ("rate_estimate", "last_command")


def _unsymlog(m: np.ndarray, w_scale: float) -> np.ndarray:
    """Inverse of symlog(x; 1e-5 rad/s, w_scale) below saturation."""
    return np.sign(m) * PRECISION_RATE_FLOOR * np.expm1(np.abs(m) * math.log1p(w_scale / PRECISION_RATE_FLOOR))


def _w_scale(env: gym.Env) -> float:
    return float(env.unwrapped.scenario.w_scale)


def test_layout_appends_the_extras_in_their_order_and_v0_is_unchanged() -> None:
    plain = gym.make("UnderactuatedPointing-v0")
    env = gym.make("UnderactuatedPointingPrecision-v0", observation_extras=["last_command", "rate_estimate"])
    assert env.unwrapped.scenario.observation_extras == BOTH  # canonical order whatever the order given
    n = OBS_PRECISION.size
    assert env.observation_space.shape == (n + EXTRAS.size,)
    assert plain.observation_space.shape == (30,)
    obs, _ = env.reset(seed=3)
    ref, _ = gym.make("UnderactuatedPointingPrecision-v0").reset(seed=3)
    np.testing.assert_array_equal(obs[:n], ref)  # the layout's own entries are untouched
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[n + 3:], 0.0)  # no command yet


def test_rate_estimate_is_the_true_rate_when_j_and_h0_are_known() -> None:
    """Ideal path, drawn parameters shown: H_B = J w + S h exactly, so the estimate is the rate (to rounding)."""
    env = gym.make("UnderactuatedPointingRandomized-v0", observation_extras="rate_estimate")
    n = env.unwrapped.scenario.observation_layout.size - 3
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(30):
        w = env.unwrapped.state[4:7]
        est = _unsymlog(obs[n:n + 3].astype(np.float64), _w_scale(env))
        # float32 symlog entries: relative resolution ~1e-7 of the log scale
        np.testing.assert_allclose(est, w, rtol=2e-5, atol=1e-9)
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))


def test_rate_estimate_ignores_the_gyro_and_last_command_is_the_applied_action() -> None:
    noisy = {"gyro_noise_rad_s_sqrt_hz": 4.4e-3, "gyro_bias_rad_s": 4.8e-4}
    env = gym.make("UnderactuatedPointingRandomized-v0", realism={**noisy, "parameter_knowledge": "drawn"},
                   observation_extras=BOTH)
    n = env.unwrapped.scenario.observation_layout.size - EXTRAS.size
    obs, info = env.reset(seed=5)
    for a in ([0.3, -0.2], [2.0, -7.0], [-0.5, 0.25]):
        obs, _, _, _, info = env.step(np.array(a, dtype=np.float32))
        w_true = env.unwrapped.state[4:7]
        est = _unsymlog(obs[n:n + 3].astype(np.float64), _w_scale(env))
        np.testing.assert_allclose(est, w_true, rtol=2e-5, atol=1e-9)  # exact tachometers, no star tracker noise
        assert np.max(np.abs(info["measured_rates"] - w_true)) > 1e-4  # while the gyro is far off
        np.testing.assert_array_equal(obs[n + 3:], np.clip(np.array(a, dtype=np.float32), -1, 1))
        assert env.observation_space.contains(obs)


def test_nominal_knowledge_biases_the_estimate_as_the_law_sees_it() -> None:
    env = gym.make("UnderactuatedPointingRealistic-v0", observation_extras="rate_estimate")
    n = env.unwrapped.scenario.observation_layout.size - 3
    errs = []
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        est = _unsymlog(obs[n:n + 3].astype(np.float64), _w_scale(env))
        errs.append(np.max(np.abs(est - env.unwrapped.state[4:7])))
    assert max(errs) > 1e-4  # told the nominal |H| and J (up to 50 % off), it is wrong


@pytest.mark.parametrize("env_id", ["UnderactuatedPointingPrecision-v0", "UnderactuatedPointingRealistic-v0"])
def test_vector_env_equals_single_envs_with_extras(env_id: str) -> None:
    n_envs, steps = 3, 40
    kw = {"observation_extras": BOTH, "time_limit": 8.0}
    if env_id.endswith("Realistic-v0"):
        kw.update(action_mode="increment", observation="precision")
    vec = UnderactuatedPointingVectorEnv(n_envs, **gym.spec(env_id).kwargs, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n_envs)]
    obs, _ = vec.reset(seed=100)
    rng = np.random.default_rng(1)
    got = [obs]
    want = [np.stack([e.reset(seed=100 + i)[0] for i, e in enumerate(singles)])]
    pending = np.zeros(n_envs, dtype=bool)
    for _ in range(steps):
        a = rng.uniform(-1.2, 1.2, (n_envs, 2)).astype(np.float32)
        obs, _, term, trunc, _ = vec.step(a)
        got.append(obs)
        row = []
        for i, e in enumerate(singles):
            if pending[i]:
                row.append(e.reset()[0])
            else:
                o, _, t, tr, _ = e.step(a[i])
                row.append(o)
        pending = term | trunc
        want.append(np.stack(row))
        assert vec.single_observation_space.contains(obs[0])
    # the singles' autoresets draw from their own generators as the vector env's copies do
    np.testing.assert_array_equal(np.stack(got)[:, :, -EXTRAS.size:], np.stack(want)[:, :, -EXTRAS.size:])
    np.testing.assert_array_equal(np.stack(got), np.stack(want))


@pytest.mark.parametrize(("value", "error", "words"), [
    ("rates", ValueError, "observation_extras must be among ['rate_estimate', 'last_command'], got 'rates'"),
    (["last_command", "last_command"], ValueError, "at most once"),
    (3, TypeError, "observation_extras must be a name or a sequence of names"),
    ([1.0], TypeError, "observation_extras must be a name or a sequence of names"),
])
def test_bad_extras_are_named(value: object, error: type, words: str) -> None:
    with pytest.raises(error, match=words.replace("[", r"\[").replace("]", r"\]")):
        check_observation_extras(value)
    with pytest.raises(error):
        gym.make("UnderactuatedPointing-v0", observation_extras=value)
