"""ssap_env.symmetry: the mirror through the body's e1-e3 plane maps maneuvers to maneuvers, exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the ids)
from ssap_env.geometry import feasibility_margin
from ssap_env.symmetry import mirror_actions, mirror_inertial, mirror_observations, mirror_states, observation_signs


def _twins(seed, **kw):
    a = gym.make("UnderactuatedPointing-v0", **kw).unwrapped
    b = gym.make("UnderactuatedPointing-v0", **kw).unwrapped
    obs, info = a.reset(seed=seed)
    x = mirror_states(np.r_[info["attitude"], info["rates"], info["wheel_momentum"]])
    obs_m, info_m = b.reset(seed=seed, options={"attitude": x[0:4], "rates": x[4:7], "wheel_momentum": x[7:9],
                                                "target": mirror_inertial(info["target"])})
    return a, b, obs, obs_m


@pytest.mark.parametrize("kw", [{"action_mode": "torque", "control_period": 0.1, "observation": "precision"},
                                {"action_mode": "momentum", "observation": "standard"}])
def test_a_mirrored_maneuver_is_a_maneuver(kw):
    rng = np.random.default_rng(5)
    for seed in (3, 11):
        a, b, obs, obs_m = _twins(seed, **kw)
        np.testing.assert_allclose(obs_m, mirror_observations(obs), atol=1e-6)
        for _ in range(150):
            act = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
            obs, r, term, trunc, info = a.step(act)
            obs_m, r_m, term_m, trunc_m, info_m = b.step(mirror_actions(act))
            np.testing.assert_allclose(obs_m, mirror_observations(obs), atol=1e-6)
            assert r_m == pytest.approx(r, abs=1e-12) and (term_m, trunc_m) == (term, trunc)
            assert info_m["attitude_error_deg"] == pytest.approx(info["attitude_error_deg"], abs=1e-9)
        # and the state itself, not only what the observation shows of it
        x = np.r_[info["attitude"], info["rates"], info["wheel_momentum"]]
        x_m = np.r_[info_m["attitude"], info_m["rates"], info_m["wheel_momentum"]]
        q = mirror_states(x)
        q[0:4] *= np.sign(q[0]) * np.sign(x_m[0])  # a quaternion and its negative are one attitude
        np.testing.assert_allclose(x_m, q, atol=1e-12)


def test_the_mirror_keeps_the_admissible_targets_and_is_its_own_inverse():
    rng = np.random.default_rng(0)
    tau = rng.normal(size=(50, 3))
    tau /= np.linalg.norm(tau, axis=1, keepdims=True)
    sigma = np.array([np.cos(np.pi / 9), 0.0, np.sin(np.pi / 9)])
    h = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(feasibility_margin(sigma, h, mirror_inertial(tau)), feasibility_margin(sigma, h, tau),
                               atol=1e-12)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    x = np.concatenate([q, rng.normal(size=(20, 5))], axis=1)
    np.testing.assert_allclose(mirror_states(mirror_states(x)), x, atol=1e-12)
    for name, size in (("standard", 30), ("precision", 38)):
        signs = observation_signs(name)
        assert signs.shape == (size,) and set(np.unique(signs)) == {-1.0, 1.0}
        obs = rng.uniform(-1, 1, (4, size)).astype(np.float32)
        obs[:, 15] = 0.0  # the sensor axis's e2 entry
        assert mirror_observations(obs).dtype == np.float32
        np.testing.assert_array_equal(mirror_observations(mirror_observations(obs)), obs)
    np.testing.assert_array_equal(mirror_actions(np.array([[0.5, -0.25]], dtype=np.float32)), [[-0.5, -0.25]])


def test_bad_inputs_name_what_breaks_the_mirror():
    obs = np.zeros((2, 38), dtype=np.float32)
    obs[1, 15] = 0.01
    with pytest.raises(ValueError, match=r"sensor axis must lie in the body's e1-e3 plane .*0\.01"):
        mirror_observations(obs)
    with pytest.raises(ValueError, match=r"obs must be one of the layouts .*'standard': 30.*got 33 entries"):
        mirror_observations(np.zeros((1, 33)))
    with pytest.raises(ValueError, match="observation must be one of"):
        observation_signs("fancy")
    with pytest.raises(ValueError, match=r"x must have 9 entries in its last axis, got shape \(8,\)"):
        mirror_states(np.zeros(8))
    with pytest.raises(ValueError, match=r"a must have 2 entries"):
        mirror_actions(np.zeros((3, 3)))


def test_the_mirror_flips_the_targets_elevation_over_the_plane_normal_to_h():
    from ssap_env.geometry import target_elevation

    h = np.array([0.0, 0.0, 1.0])
    tau = np.array([np.cos(np.pi / 6), 0.0, np.sin(np.pi / 6)])  # the paper's alpha = 30 deg
    assert target_elevation(h, mirror_inertial(tau)) == pytest.approx(-np.pi / 6)
