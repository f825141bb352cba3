"""Mixtures of knob sets (``realism=[...]``, ``realism="realistic_wide"``): each episode draws one set, each copy
flies its own set's knobs, and the sets share the delays and the knowledge (issue 24's wider randomization)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the ids)
from ssap_env import UnderactuatedPointingEnv, UnderactuatedPointingVectorEnv
from ssap_env.realism import MIXTURES, PRESETS, REALISTIC_WIDE, Realism, as_realism_sets
from ssap_env.scenario import Scenario

QUIET = {"friction_viscous_nms_rad": 1e-9}  # a set with a knob on (so the realistic path) and no noise
NOISY = {"gyro_noise_rad_s_sqrt_hz": 1e-3, "star_tracker_noise_arcsec": 60.0}


def test_a_list_of_one_set_is_that_set_and_a_mixture_a_tuple():
    assert as_realism_sets(["realistic"]) is PRESETS["realistic"]
    mix = as_realism_sets([QUIET, Realism(**NOISY)])
    assert isinstance(mix, tuple) and mix == (Realism(**QUIET), Realism(**NOISY))
    assert as_realism_sets("realistic_wide") is MIXTURES["realistic_wide"] is REALISTIC_WIDE
    scenario = Scenario(realism=[QUIET, NOISY])
    assert scenario.realism_sets == (Realism(**QUIET), Realism(**NOISY))
    with pytest.raises(TypeError, match="mixture of 2 knob sets; use realism_sets"):
        scenario.realism_knobs  # noqa: B018


def test_each_episode_draws_a_set_uniformly_and_flies_its_knobs():
    """Copies of the quiet set measure the true state exactly; the noisy set's do not; the draw is uniform."""
    n = 64
    venv = UnderactuatedPointingVectorEnv(n, realism=[QUIET, NOISY])
    _, info = venv.reset(seed=3)
    chosen = [info["realism_set"].copy()]
    actions = np.zeros((n, 2), dtype=np.float32)
    for _ in range(3):
        _, _, _, _, info = venv.step(actions)
        quiet = info["realism_set"] == 0
        assert quiet.any() and (~quiet).any()
        rates = venv.states[:, 4:7]  # (q0..q3, w1..w3, h1, h2)
        np.testing.assert_array_equal(info["measured_rates"][quiet], rates[quiet])
        assert np.all(np.abs(info["measured_rates"][~quiet] - rates[~quiet]).max(axis=1) > 0)
    for seed in range(4, 12):
        chosen.append(venv.reset(seed=seed)[1]["realism_set"].copy())
    share = np.concatenate(chosen).mean()
    assert abs(share - 0.5) < 4 * math.sqrt(0.25 / (9 * n))  # 9 resets of 64 copies: a binomial's 4 sigma


def test_external_torque_moves_h_only_in_its_sets_copies():
    n = 16
    venv = UnderactuatedPointingVectorEnv(n, realism=[QUIET, {"external_torque_inertial_nm": (1e-3, 0.0, 0.0)}])
    _, info = venv.reset(seed=0)
    h0 = info["momentum_inertial"].copy()
    for _ in range(10):
        _, _, _, _, info = venv.step(np.zeros((n, 2), dtype=np.float32))
    pushed = info["realism_set"] == 1
    assert pushed.any() and (~pushed).any()
    np.testing.assert_array_equal(info["momentum_inertial"][~pushed], h0[~pushed])
    np.testing.assert_allclose(info["momentum_inertial"][pushed] - h0[pushed], [[5e-3, 0, 0]] * pushed.sum(),
                               atol=1e-9)  # 1e-3 N m for 10 control periods of 0.5 s


def test_a_single_env_draws_its_set_per_episode():
    env = gym.make("UnderactuatedPointing-v0", realism=[QUIET, {"fault": "stuck", "fault_window_s": (0.0, 1.0)}])
    seen = set()
    for seed in range(20):
        _, info = env.reset(seed=seed)
        seen.add(int(info["realism_set"]))
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        assert bool(info["fault_active"]) == (info["realism_set"] == 1)
    assert seen == {0, 1}


def test_the_wide_mixture_runs_on_the_realistic_variant():
    """Every set of realistic_wide is valid for the variant's drawn spacecraft and shares the realistic delays."""
    assert len(REALISTIC_WIDE) == 12 and sum(r == PRESETS["realistic"] for r in REALISTIC_WIDE) == 3
    for r in REALISTIC_WIDE:
        assert (r.sensor_delay_s, r.command_delay_s, r.parameter_knowledge) == (0.1, 0.05, "nominal")
    venv = UnderactuatedPointingVectorEnv(24, **{**ssap_env.ENV_IDS["UnderactuatedPointingRealistic-v0"],
                                                 "realism": "realistic_wide"})
    obs, info = venv.reset(seed=1)
    for _ in range(5):
        obs, _, _, _, info = venv.step(np.zeros((24, 2), dtype=np.float32))
        assert np.all(np.isfinite(obs)) and venv.single_observation_space.contains(obs[0])
    assert set(np.unique(info["realism_set"])) <= set(range(12))


def test_the_ideal_and_single_set_envs_are_unchanged():
    """No realism_set key without a mixture; a mixture of ideal sets is the ideal path."""
    _, info = UnderactuatedPointingEnv(realism="realistic").reset(seed=0)
    assert "realism_set" not in info
    env = UnderactuatedPointingEnv(realism=[None, "ideal"])
    assert type(env._path).__name__ == "IdealPath"
