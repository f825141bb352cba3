"""Numerical edge cases: the feasibility boundary, extreme sensor axes, extreme momenta and torque limits.

Convergence is checked with the analytic law on the paper's Monte Carlo starts (16 per
case, seeded): the claim is "the law works there", not the statistics of Table 1.
"""

import math

import numpy as np
import pytest

from baselines.montecarlo.campaigns import run_states
from baselines.montecarlo.law import ControllerParams
from baselines.policies.analytic import AnalyticPolicy
from ssap_env import SpacecraftParams, UnderactuatedPointingEnv
from ssap_env.attitude import rotate
from ssap_env.dynamics import total_momentum_inertial
from ssap_env.geometry import (
    check_feasible,
    feasibility_margin,
    rest_attitudes,
    sample_admissible_targets,
    sensor_axis,
)
from ssap_env.initial_states import paper_states

H_DIR = np.array([0.0, 0.0, 1.0])
LAM20 = math.radians(20.0)


def _tau(alpha: float, beta: float = 0.3) -> np.ndarray:
    """Unit target at elevation alpha over the plane normal to H (= N3) and azimuth beta."""
    return np.array([math.cos(alpha) * math.cos(beta), math.cos(alpha) * math.sin(beta), math.sin(alpha)])


def _misalignment(geo, sigma, tau) -> float:
    """Largest angle between C_NB sigma and tau over both rest attitudes (atan2: exact near 0, unlike acos)."""
    out = 0.0
    for k in range(2):
        s_n = rotate(geo.quat[0, k], sigma)
        out = max(out, math.atan2(np.linalg.norm(np.cross(s_n, tau)), s_n @ tau))
    return out


def _converge(params: SpacecraftParams, sigma, tau, *, t_max: float = 3000.0, n: int = 16):
    geo = rest_attitudes(sigma, params.residual_momentum * H_DIR, tau)
    x0 = paper_states(np.random.default_rng(7), n, params.inertia, params.residual_momentum)
    return x0, run_states(x0, params, geo, ControllerParams(), t_max=t_max)


def test_targets_exactly_on_the_boundary_are_admissible_and_aligned():
    """|alpha| = pi/2 - |lambda| built in floating point: never rejected, sigma aligned to rounding."""
    rng = np.random.default_rng(0)
    worst, rounded_outside = 0.0, 0
    for _ in range(500):
        lam, eta, beta = rng.uniform(-math.pi / 2, math.pi / 2), rng.uniform(-math.pi, math.pi), rng.uniform(-3, 3)
        sigma, tau = sensor_axis(lam, eta), _tau(math.copysign(math.pi / 2 - abs(lam), rng.uniform(-1, 1)), beta)
        rounded_outside += int(feasibility_margin(sigma, H_DIR, tau) < 0)
        geo = rest_attitudes(sigma, 0.85 * H_DIR, tau)
        worst = max(worst, _misalignment(geo, sigma, tau))
    assert worst < 1e-14
    assert rounded_outside > 0  # why check_feasible has its FEASIBILITY_TOL slack


@pytest.mark.parametrize("lam", [0.1, LAM20, 1.0, math.radians(89.0)])
def test_one_picoradian_inside_the_boundary_is_admissible_and_outside_is_not(lam):
    sigma = sensor_axis(lam, 0.4)
    geo = rest_attitudes(sigma, 0.85 * H_DIR, _tau(math.pi / 2 - lam - 1e-12))
    assert geo.margin[0] == pytest.approx(1e-12, abs=1e-15)
    assert _misalignment(geo, sigma, _tau(math.pi / 2 - lam - 1e-12)) < 1e-14
    with pytest.raises(ValueError, match="not admissible"):
        check_feasible(sigma, H_DIR, _tau(math.pi / 2 - lam + 1e-12))
    with pytest.raises(ValueError, match="not admissible"):
        UnderactuatedPointingEnv(sensor_axis=tuple(sigma), target=tuple(_tau(-(math.pi / 2 - lam + 1e-12))))


def test_law_converges_to_a_boundary_target():
    _, r = _converge(SpacecraftParams(), sensor_axis(LAM20), _tau(math.pi / 2 - LAM20, 0.0))
    assert r.converged.all()


def test_wheel_plane_sensor_admits_every_direction_including_along_h():
    """lambda = 0: every target is admissible (Eq. 11), tau = +-H included."""
    rng = np.random.default_rng(1)
    sigma = sensor_axis(0.0, 1.1)
    taus = np.vstack([rng.normal(size=(300, 3)), H_DIR, -H_DIR])
    taus /= np.linalg.norm(taus, axis=1, keepdims=True)
    for tau in taus:
        assert _misalignment(rest_attitudes(sigma, 0.85 * H_DIR, tau), sigma, tau) < 1e-14
    sampled = sample_admissible_targets(rng, sigma, H_DIR, 20_000)
    assert sampled[:, 2].max() > 0.999 and sampled[:, 2].min() < -0.999  # the whole sphere
    _, r = _converge(SpacecraftParams(), sigma, H_DIR)
    assert r.converged.all()


def test_sensor_along_the_failed_wheel_axis_admits_only_targets_normal_to_h():
    """lambda = pi/2 (sigma = e3): only alpha = 0 is admissible; sampled targets have alpha = 0."""
    sigma = np.array([0.0, 0.0, 1.0])
    for beta in np.linspace(-3, 3, 7):
        assert _misalignment(rest_attitudes(sigma, 0.85 * H_DIR, _tau(0.0, beta)), sigma, _tau(0.0, beta)) < 1e-14
    for alpha in (1e-12, -1e-12, 0.3):
        with pytest.raises(ValueError, match=r"<= 90 - \|lambda\| = 0 deg"):
            check_feasible(sigma, H_DIR, _tau(alpha))
    sampled = sample_admissible_targets(np.random.default_rng(2), sigma, H_DIR, 1000)
    assert np.abs(sampled[:, 2]).max() == 0.0
    _, r = _converge(SpacecraftParams(), sigma, _tau(0.0, 0.7))
    assert r.converged.all()


@pytest.mark.parametrize("eta", [1.0, 3.5, -2.2])
def test_sensor_with_arbitrary_azimuth(eta):
    """sigma off the e1-e3 plane: rest attitudes align it, the law converges, the env's policy succeeds."""
    sigma = sensor_axis(LAM20, eta)
    tau = _tau(math.radians(30.0), 0.0)
    assert _misalignment(rest_attitudes(sigma, 0.85 * H_DIR, tau), sigma, tau) < 1e-14
    _, r = _converge(SpacecraftParams(), sigma, tau)
    assert r.converged.all()
    env = UnderactuatedPointingEnv(sensor_axis=tuple(sigma), target="random")
    policy = AnalyticPolicy(env)
    obs, _ = env.reset(seed=int(10 * eta) + 100)
    for _ in range(env.max_episode_steps):
        obs, _, terminated, _, info = env.step(policy.predict(obs, deterministic=True)[0])
        if terminated:
            break
    assert terminated and info["pointing_error_deg"] < 0.1


def test_tiny_residual_momentum_is_well_behaved():
    """H0 = 1e-4 N m s: precession needs H, so the law is ~1e4 times slower than nominal (no
    convergence within 3000 s, expected); nothing blows up and |H| is kept."""
    params = SpacecraftParams(residual_momentum=1e-4)
    x0, r = _converge(params, sensor_axis(LAM20), _tau(math.radians(30.0)))
    assert np.isfinite(r.final_state).all()
    assert np.abs(r.final_state[:, 7:9]).max() <= params.max_wheel_momentum
    h_end = np.linalg.norm(total_momentum_inertial(r.final_state, params.as_row()), axis=-1)
    np.testing.assert_allclose(h_end, 1e-4, rtol=1e-9)
    # The env: a rest start is a success at once, random actions keep everything finite.
    env = UnderactuatedPointingEnv(params=params)
    tau = _tau(math.radians(30.0))
    geo = rest_attitudes(sensor_axis(LAM20), 1e-4 * H_DIR, tau)
    h_rest = geo.wheel_momentum[0, 0]
    env.reset(seed=3, options={"attitude": geo.quat[0, 0], "rates": np.zeros(3), "wheel_momentum": h_rest,
                               "target": tau})
    _, _, terminated, _, _ = env.step(h_rest / params.max_wheel_momentum)  # hold the wheels
    assert terminated
    rng = np.random.default_rng(3)
    env.reset(seed=4)
    for _ in range(500):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 2))
        assert env.observation_space.contains(obs) and math.isfinite(reward)
    h_n = total_momentum_inertial(env.state[None], env.params.as_row())[0]
    assert np.linalg.norm(h_n) == pytest.approx(1e-4, rel=1e-9)


def test_residual_momentum_close_to_the_wheel_capacity():
    """H0 = 0.995 h_max: a rest attitude needs up to H0 on one wheel; the law still converges and
    the wheels pass h_max by less than the documented one step of full torque (g_max dt)."""
    params = SpacecraftParams(residual_momentum=0.995 * 2.0)
    _, r = _converge(params, sensor_axis(LAM20), _tau(math.radians(30.0)))
    assert r.converged.all()
    assert r.max_wheel_momentum.max() <= params.max_wheel_momentum + params.max_torque * params.integration_step


def test_very_small_torque_limit():
    """g_max = 1e-3 N m (50x below nominal): slower, still converges; 1e-7 N m: applied exactly, finite."""
    params = SpacecraftParams(max_torque=1e-3)
    _, r = _converge(params, sensor_axis(LAM20), _tau(math.radians(30.0)), t_max=20_000.0)
    assert r.converged.all()
    env = UnderactuatedPointingEnv(params=SpacecraftParams(max_torque=1e-7), action_mode="torque")
    env.reset(seed=0)
    for _ in range(200):
        obs, reward, _, _, info = env.step(np.array([1.0, -1.0]))
        assert env.observation_space.contains(obs) and math.isfinite(reward)
        np.testing.assert_allclose(info["effort_abs"], [1e-7 * 0.5, 1e-7 * 0.5], rtol=1e-12)  # |g| dt per step
        assert info["torque_limited"]  # a full action holds the wheel exactly at g_max: at the limit
    obs, reward, _, _, info = env.step(np.array([0.5, -0.5]))
    assert not info["torque_limited"]
    h_n = total_momentum_inertial(env.state[None], env.params.as_row())[0]
    assert np.linalg.norm(h_n) == pytest.approx(env.params.residual_momentum, rel=1e-10)


@pytest.mark.parametrize("mode", ["momentum", "torque"])
def test_wheels_held_at_their_momentum_limit(mode):
    """Both wheels start at +-h_max and are pushed outward for 50 s: they stay within one step of
    full torque of the limit and the env flags the limit (in momentum mode too: the servo's
    first-order approach to h_cmd = +-h_max touches the stop)."""
    env = UnderactuatedPointingEnv(action_mode=mode)
    p = env.params
    env.reset(seed=0, options={"wheel_momentum": (p.max_wheel_momentum, -p.max_wheel_momentum)})
    flagged = False
    for _ in range(100):
        obs, _, _, _, info = env.step([1.0, -1.0])
        assert env.observation_space.contains(obs)
        assert np.abs(env.state[7:9]).max() <= p.max_wheel_momentum + p.max_torque * p.integration_step
        flagged |= info["momentum_limited"]
    assert flagged
    h_n = total_momentum_inertial(env.state[None], p.as_row())[0]
    assert np.linalg.norm(h_n) == pytest.approx(p.residual_momentum, rel=1e-10)
