"""Near-target starts (``initial_state="near_target"``) and mixtures of start distributions."""

import numpy as np
import pytest

from ssap_env.attitude import dcm_from_quat
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.geometry import feasibility_margin
from ssap_env.initial_states import H_DIRECTION, near_target_states
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

MIX = {"paper": 0.6, "near_target": 0.4}


def _pointing_deg(env: UnderactuatedPointingEnv, target: np.ndarray) -> float:
    sigma_n = dcm_from_quat(env.state[:4]) @ env.scenario.sigma_b  # sigma in N (the manual's convention)
    return float(np.degrees(np.arccos(np.clip(sigma_n @ target, -1.0, 1.0))))


@pytest.mark.parametrize("target", ["paper", "random"])
def test_near_target_starts_are_at_rest_within_the_range(target):
    env = UnderactuatedPointingEnv(initial_state="near_target", target=target, near_target_deg=(0.5, 3.0),
                                   randomize={"residual_momentum": 0.5})
    branches = set()
    for seed in range(40):
        _, info = env.reset(seed=seed)
        x = env.state
        assert np.all(x[4:7] == 0.0)  # at rest
        err = _pointing_deg(env, info["target"])
        assert 0.5 - 1e-9 <= err <= 3.0 + 1e-9
        assert info["pointing_error_deg"] == pytest.approx(err, abs=1e-6)
        assert info["residual_momentum"] == pytest.approx(env.params.residual_momentum, rel=1e-12)
        assert "initial_state" not in info  # only a mixture says which start it drew
        branches.add(int(np.argmin([min(np.linalg.norm(x[:4] - q), np.linalg.norm(x[:4] + q))
                                    for q in info["rest_attitudes"]])))
    assert branches == {0, 1} or target == "paper"  # both rest attitudes of Eq. 13 are drawn


def test_near_target_angles_are_uniform_in_the_range():
    rng = np.random.default_rng(3)
    sigma_b = np.array([np.cos(np.pi / 9), 0.0, np.sin(np.pi / 9)])
    tau = np.array([np.cos(np.pi / 6), 0.0, np.sin(np.pi / 6)])
    x = near_target_states(rng, 2000, sigma_b, 0.85, tau, (np.radians(1.0), np.radians(5.0)))
    sigma_n = np.einsum("nij,j->ni", dcm_from_quat(x[:, :4]), sigma_b)
    deg = np.degrees(np.arccos(np.clip(sigma_n @ tau, -1, 1)))
    counts, _ = np.histogram(deg, bins=8, range=(1.0, 5.0))
    assert counts.sum() == 2000
    assert np.all(np.abs(counts - 250) < 5 * np.sqrt(250))  # uniform within 5 sigma per bin


def test_near_target_starts_at_the_edge_of_the_admissible_region_stay_admissible():
    sigma_b = np.array([np.cos(np.pi / 9), 0.0, np.sin(np.pi / 9)])
    a = np.radians(70.0) - 1e-9  # Eq. 11's edge for lambda = 20 deg
    tau = np.array([np.cos(a), 0.0, np.sin(a)])
    x = near_target_states(np.random.default_rng(0), 200, sigma_b, 0.85, tau, (np.radians(2), np.radians(4)))
    sigma_n = np.einsum("nij,j->ni", dcm_from_quat(x[:, :4]), sigma_b)
    assert np.all(feasibility_margin(sigma_b, H_DIRECTION, sigma_n) >= -1e-9)
    with pytest.raises(ValueError, match="near_target_deg"):  # no admissible direction at all: named
        far = np.array([0.0, 0.0, 1.0])
        near_target_states(np.random.default_rng(0), 1, sigma_b, 0.85, far, (np.radians(1), np.radians(2)))


def test_a_mixture_draws_each_start_by_weight():
    env = UnderactuatedPointingEnv(initial_state=MIX)
    names = []
    for seed in range(400):
        _, info = env.reset(seed=seed)
        names.append(info["initial_state"])
        moving = np.any(env.state[4:7] != 0.0)
        assert moving == (info["initial_state"] == "paper")
    share = names.count("near_target") / len(names)
    assert abs(share - 0.4) < 4 * np.sqrt(0.4 * 0.6 / 400)


def test_a_single_start_distribution_draws_as_before():
    a, b = UnderactuatedPointingEnv(), UnderactuatedPointingEnv(initial_state={"paper": 1.0})
    r, s = UnderactuatedPointingEnv(initial_state="rest"), UnderactuatedPointingEnv(initial_state={"rest": 2.0})
    for seed in range(5):
        np.testing.assert_array_equal(a.reset(seed=seed)[0], b.reset(seed=seed)[0])
        np.testing.assert_array_equal(r.reset(seed=seed)[0], s.reset(seed=seed)[0])


def test_explicit_reset_options_take_precedence_over_near_target():
    env = UnderactuatedPointingEnv(initial_state="near_target")
    q = np.array([1.0, 0.0, 0.0, 0.0])
    env.reset(seed=0, options={"attitude": q})  # the rest is drawn as the paper's distribution would
    np.testing.assert_array_equal(env.state[:4], q)
    assert np.any(env.state[4:7] != 0.0)


@pytest.mark.parametrize("realism", [None, "realistic"])
def test_vector_env_matches_single_envs_with_a_start_mixture(realism):
    n, steps = 4, 10  # 2 s episodes: every copy autoresets twice, drawing new starts
    kw = dict(time_limit=2.0, initial_state=MIX, target="random", realism=realism)
    venv = UnderactuatedPointingVectorEnv(n, **kw)
    singles = [UnderactuatedPointingEnv(**kw) for _ in range(n)]
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, n, 2))
    vobs, _ = venv.reset(seed=20)
    np.testing.assert_array_equal(vobs, np.stack([e.reset(seed=20 + i)[0] for i, e in enumerate(singles)]))
    done = np.zeros(n, dtype=bool)
    age = np.zeros(n, dtype=int)  # steps into the episode (the raw env leaves truncation to its wrapper)
    for k in range(steps):
        vobs, vr, vterm, vtrunc, _ = venv.step(actions[k])
        for i, e in enumerate(singles):
            if done[i]:  # next-step autoreset: this step is the new episode's reset
                o, r, term, trunc = e.reset()[0], 0.0, False, False
                age[i] = 0
            else:
                o, r, term, _, _ = e.step(actions[k, i])
                age[i] += 1
                trunc = bool(age[i] == 4 and not term)
            np.testing.assert_array_equal(vobs[i], o)
            assert (vr[i], vterm[i], vtrunc[i]) == (r, term, trunc)
            done[i] = term or trunc
        assert venv.single_observation_space.contains(vobs[0])
