"""The ``increment_linear`` keyword: a linear share under the increment mode's cube (ssap_env.increment_shape)."""

import numpy as np
import pytest

from baselines.policies.analytic import AnalyticPolicy
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.increment_shape import increment_action, shape_increment
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

C = 0.2
PRECISION = {"action_mode": "increment", "observation": "precision"}


@pytest.mark.parametrize("c", [0.0, 1e-6, 0.05, 0.2, 0.5, 0.999, 1.0])
def test_the_step_shape_is_odd_increasing_full_scale_and_inverted_exactly(c):
    a = np.concatenate([np.linspace(-1.0, 1.0, 4001), [1e-9, -3e-7, 2e-4]])
    s = (1.0 - c) * a**3 + c * a
    np.testing.assert_allclose(shape_increment(a, c) ** 3, s, rtol=0, atol=2e-15)  # what the cube kernel applies
    np.testing.assert_allclose(increment_action(s, c), a, rtol=1e-14, atol=1e-300)
    assert shape_increment(np.array([1.0, -1.0]), c).tolist() == [1.0, -1.0]
    assert np.all(np.diff(shape_increment(np.linspace(-1, 1, 4001), c)) > 0)
    np.testing.assert_array_equal(shape_increment(-a, c), -shape_increment(a, c))
    # steps beyond full scale are full scale, as the clipped action is
    assert increment_action(np.array([1.5, -7.0]), c).tolist() == [1.0, -1.0]


def test_outside_the_box_and_nan_reach_the_kernel_unchanged():
    a = np.array([1.5, -2.0, np.nan, 0.5])
    out = shape_increment(a, C)
    assert out[:2].tolist() == [1.5, -2.0] and np.isnan(out[2]) and out[3] != 0.5


def test_an_increment_with_a_linear_share_is_the_momentum_command_it_names():
    """h_cmd = clip(h + ((1 - c) a^3 + c a) g_max (2 tau_h + dt), +-h_max), then tracked as a momentum command."""
    inc = UnderactuatedPointingEnv(**PRECISION, increment_linear=C, target="random")
    mom = UnderactuatedPointingEnv(action_mode="momentum", observation="precision", target="random")
    inc.reset(seed=4)
    mom.reset(seed=4)
    p, dt = inc.params, inc.scenario.control_period
    step = p.max_torque * (2 * p.wheel_time_constant + dt)
    rng = np.random.default_rng(0)
    for k in range(60):
        a = rng.uniform(-1, 1, 2) * (1.0 if k % 3 else 1e-3)  # large and fine steps
        h = inc.state[7:9]
        u = np.clip(h + ((1 - C) * a**3 + C * a) * step, -p.max_wheel_momentum, p.max_wheel_momentum)
        inc.step(a)
        mom.step(u / p.max_wheel_momentum)
        np.testing.assert_allclose(inc.state, mom.state, rtol=0, atol=1e-12)


def test_zero_is_the_cube_bit_for_bit():
    a, b = (UnderactuatedPointingEnv(**PRECISION, **kw) for kw in ({}, {"increment_linear": 0.0}))
    a.reset(seed=2)
    b.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        act = rng.uniform(-1, 1, 2)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa, ob) and ra == rb and np.array_equal(a.state, b.state)


def test_a_clipped_action_is_full_scale_and_flagged():
    a, b = (UnderactuatedPointingEnv(**PRECISION, increment_linear=C) for _ in range(2))
    a.reset(seed=3)
    b.reset(seed=3)
    *_, info_a = a.step(np.array([1.5, -0.3]))
    *_, info_b = b.step(np.array([1.0, -0.3]))
    assert info_a["action_clipped"] and not info_b["action_clipped"]
    assert np.array_equal(a.state, b.state)
    with pytest.raises(ValueError, match="finite"):
        a.step(np.array([np.nan, 0.0]))


@pytest.mark.parametrize("realism", [None, "realistic"])
def test_the_vector_env_equals_single_envs_with_autoresets(realism):
    n, steps = 3, 10  # 2 s episodes: every copy autoresets twice
    kw = dict(**PRECISION, increment_linear=C, time_limit=2.0, target="random", realism=realism)
    venv = UnderactuatedPointingVectorEnv(n, **kw)
    singles = [UnderactuatedPointingEnv(**kw) for _ in range(n)]
    actions = np.random.default_rng(5).uniform(-1, 1, (steps, n, 2))
    vobs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(vobs, np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]))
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


def test_the_analytic_law_flies_the_same_maneuver_through_either_step_shape():
    """The law's momentum command, written as an increment action of each shape, gives one trajectory."""
    errs = []
    for c in (0.0, C):
        env = UnderactuatedPointingVectorEnv(2, **PRECISION, increment_linear=c, target="random")
        policy = AnalyticPolicy(env)
        obs, _ = env.reset(seed=21)
        err = []
        for _ in range(400):
            a, _ = policy.predict(obs)
            obs, _, _, _, info = env.step(a)
            err.append(np.asarray(info["pointing_error_deg"]))
        errs.append(np.array(err))
    # the actions are float32: the two shapes round the same command differently, by ~1e-7 of a step
    np.testing.assert_allclose(errs[0], errs[1], rtol=0, atol=1e-4)
    assert np.ptp(errs[0], axis=0).min() > 10  # a real slew, not a rest


@pytest.mark.parametrize("value, kind, words", [
    (-0.1, ValueError, ("increment_linear", "[0, 1]", "-0.1")),
    (1.5, ValueError, ("increment_linear", "[0, 1]", "1.5")),
    (float("nan"), ValueError, ("increment_linear", "[0, 1]")),
    ("0.1", TypeError, ("increment_linear", "real number", "'0.1'")),
    (True, TypeError, ("increment_linear", "real number")),
])
def test_bad_values_are_named(value, kind, words):
    with pytest.raises(kind) as exc:
        UnderactuatedPointingEnv(action_mode="increment", increment_linear=value)
    assert all(w in str(exc.value) for w in words)


@pytest.mark.parametrize("mode", ["momentum", "torque"])
def test_a_linear_share_outside_the_increment_mode_is_refused(mode):
    with pytest.raises(ValueError, match="increment_linear applies to action_mode='increment' only"):
        UnderactuatedPointingVectorEnv(2, action_mode=mode, increment_linear=0.1)
    UnderactuatedPointingEnv(action_mode=mode, increment_linear=0.0)  # 0 is every mode's value
