"""The analytic controller against the paper's equations, and its policy faces."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401
from baselines.montecarlo.campaigns import CASES, paper_problem, run_states
from baselines.montecarlo.closed_loop import simulate_history
from baselines.montecarlo.law import ControllerParams, wheel_momentum_command
from baselines.policies.analytic import AnalyticPolicy, analytic_actions, rest_targets_from_observations
from ssap_env.attitude import dcm_from_euler313
from ssap_env.initial_states import paper_states

J = np.array([10.0, 9.0, 8.0])
H0 = 0.85


def _eq17_18(psi_theta_phi, h):
    """Euler rates of Eqs. 17-18 for wheel momenta h."""
    _, th, ph = psi_theta_phi
    psi_dot = (H0 / J[0] * math.sin(ph) ** 2 + H0 / J[1] * math.cos(ph) ** 2
               - h[0] / J[0] * math.sin(ph) / math.sin(th) - h[1] / J[1] * math.cos(ph) / math.sin(th))
    theta_dot = ((H0 / J[0] - H0 / J[1]) * math.sin(ph) * math.cos(ph) * math.sin(th)
                 - h[0] / J[0] * math.cos(ph) + h[1] / J[1] * math.sin(ph))
    return psi_dot, theta_dot


def _command(angles, h, psi_f, phi_f, c, g_max=0.05):
    t = dcm_from_euler313(angles)
    return wheel_momentum_command(t[0, 0], t[0, 1], t[0, 2], t[1, 2], t[2, 0], t[2, 1], t[2, 2], h[0], h[1],
                                  J[0], J[1], J[2], H0, g_max, 0.2, psi_f, phi_f, c)


def test_eqs_17_18_are_the_true_euler_rates(rng):
    """Eq. 6 applied to w = J^-1 (T_BI H_I - h) gives Eqs. 17-18 (conservation + kinematics)."""
    for _ in range(50):
        angles = np.array([rng.uniform(-3, 3), rng.uniform(0.2, 2.9), rng.uniform(-3, 3)])
        h = rng.uniform(-1, 1, 2)
        t = dcm_from_euler313(angles)
        w = (t @ np.array([0, 0, H0]) - np.array([*h, 0])) / J
        _, th, ph = angles
        psi_dot = (math.sin(ph) * w[0] + math.cos(ph) * w[1]) / math.sin(th)
        theta_dot = math.cos(ph) * w[0] - math.sin(ph) * w[1]
        np.testing.assert_allclose(_eq17_18(angles, h), (psi_dot, theta_dot), atol=1e-12)


def test_eq21_inverts_eqs_17_18(rng):
    """Unsaturated (huge g_max): the commanded h gives exactly the commanded Euler rates."""
    ctrl = ControllerParams()
    c = ctrl.as_row()
    for _ in range(200):
        angles = np.array([rng.uniform(-3, 3), rng.uniform(0.2, 2.9), rng.uniform(-3, 3)])
        psi_f, phi_f = rng.uniform(-3, 3, 2)
        h = _command(angles, rng.uniform(-1, 1, 2), psi_f, phi_f, c, g_max=1e12)
        psi, th, ph = angles
        e_psi = (psi_f - psi + math.pi) % (2 * math.pi) - math.pi
        e_phi = (phi_f - ph + math.pi) % (2 * math.pi) - math.pi
        psi_dot = min(e_psi / ctrl.tau_psi, ctrl.k_psi * H0 / J[2])
        s_eps = np.clip(-(e_phi / ctrl.tau_phi) / (H0 / J[2] - psi_dot), -math.sin(math.radians(15)),
                        math.sin(math.radians(15)))
        theta_dot = (math.pi / 2 + math.asin(s_eps) - th) / ctrl.tau_theta
        np.testing.assert_allclose(_eq17_18(angles, h), (psi_dot, theta_dot), atol=1e-12)


def test_outer_loop_sign_drives_the_spin_angle_toward_phi_f():
    """With Psi, Theta at target, Theta* = pi/2 + eps gives Phi_dot of the sign of e_Phi (Eq. 19)."""
    c = ControllerParams().as_row()
    for e_phi in (-1.0, -0.1, 0.1, 1.0):
        angles = np.array([0.3, math.pi / 2, 0.5])
        h = _command(angles, np.zeros(2), 0.3, 0.5 + e_phi, c, g_max=1e12)
        # Theta_dot commanded toward Theta*; Eq. 19 at Theta*: Phi_dot = (H0/J3 - Psi_dot) cos(Theta*)
        _, theta_dot = _eq17_18(angles, h)
        theta_star = math.pi / 2 + theta_dot * 2.0
        assert np.sign((H0 / J[2]) * math.cos(theta_star)) == np.sign(e_phi)


def test_saturation_keeps_the_most_saturated_wheel_within_g_max(rng):
    """Eqs. 28-29: when the full command saturates, k_sat scales the rate terms so that the
    most saturated wheel asks for at most g_max -- whenever tracking the residual momentum
    alone (k_sat = 0) is within g_max; otherwise the K = 0 phase applies and the
    actuator clipping takes over (docs/errata.md item 5)."""
    c = ControllerParams().as_row()
    checked = 0
    for _ in range(2000):
        angles = np.array([rng.uniform(-3, 3), rng.uniform(0.2, 2.9), rng.uniform(-3, 3)])
        th_s, ph = math.sin(angles[1]), angles[2]
        # wheels near the residual-momentum components, so that k_sat = 0 is within g_max
        h = H0 * th_s * np.array([math.sin(ph), math.cos(ph)]) + rng.uniform(-0.012, 0.012, 2)
        u_full = (np.array(_command(angles, h, 0.4, 0.8, c, g_max=1e12)) - h) / 0.2
        if np.abs(u_full).max() <= 0.05:
            continue
        i = int(np.abs(u_full).argmax())
        u_zero = (H0 * th_s * np.array([math.sin(ph), math.cos(ph)]) - h) / 0.2
        u_sat = (np.array(_command(angles, h, 0.4, 0.8, c)) - h) / 0.2
        if abs(u_zero[i]) <= 0.05:
            assert abs(u_sat[i]) <= 0.05 * (1 + 1e-9)
            checked += 1
    assert checked > 200


def test_closed_loop_never_exceeds_g_max():
    p = CASES["nominal"].params()
    geo = paper_problem(H0)
    x0 = paper_states(np.random.default_rng(3), 5, p.inertia, H0)
    for x in x0:
        hist = simulate_history(x, p.as_row(), geo.c_in[0], geo.euler[0, 0, [0, 2]], duration=300.0)
        assert np.abs(hist["torque"]).max() <= p.max_torque


@pytest.mark.parametrize("mode", ["momentum", "torque"])
def test_policy_commands_zero_torque_at_rest_attitude(mode):
    env = gym.make("UnderactuatedPointing-v0", action_mode=mode)
    geo = paper_problem(H0)
    q, h = geo.quat[0, 0], geo.wheel_momentum[0, 0]
    obs, _ = env.reset(seed=0, options={"attitude": q, "rates": [0.0, 0.0, 0.0], "wheel_momentum": h})
    action, state = AnalyticPolicy(env).predict(obs)
    assert state is None
    if mode == "torque":
        np.testing.assert_allclose(action, 0.0, atol=1e-5)
    else:
        np.testing.assert_allclose(action, h / env.unwrapped.params.max_wheel_momentum, atol=1e-6)


@pytest.mark.parametrize("mode", ["momentum", "torque"])
def test_batched_actions_equal_predict(mode):
    venv = ssap_env.UnderactuatedPointingVectorEnv(16, action_mode=mode, target="random")
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        obs, *_ = venv.step(np.random.default_rng(0).uniform(-1, 1, (16, 2)))
    policy = AnalyticPolicy(venv)
    batch, _ = policy.predict(obs)
    singles = np.stack([policy.predict(o)[0] for o in obs])
    np.testing.assert_array_equal(batch, singles)
    direct = analytic_actions(obs, rest_targets_from_observations(obs.astype(np.float64))[:, 0], policy._consts,
                              policy._c, mode)
    np.testing.assert_array_equal(batch, direct)


def test_policy_targets_match_the_geometry():
    env = gym.make("UnderactuatedPointing-v0", target="random", sensor_axis=[0.3, -0.5, 0.4])
    obs, info = env.reset(seed=4)
    got = rest_targets_from_observations(obs[None].astype(np.float64))[0]
    geo = env.unwrapped._geometry
    np.testing.assert_allclose(np.cos(got - geo.euler[0][:, [0, 2]]), 1.0, atol=1e-9)


def test_small_seeded_monte_carlo():
    """200 nominal runs: all converge and the median t_f is near the 10,000-run median.

    The 10,000-run nominal median (seed 0, ``python -m baselines.montecarlo.paper --table1``) is
    266 s with std 69 s; the standard error of a 200-run median is about
    1.25 * 69 / sqrt(200) = 6 s, so +-26 s (about 4 standard errors) fails only for
    a real change of the controller or the plant. That band also lies within
    +-10 % of the paper's 257 s.
    """
    case = CASES["nominal"]
    p = case.params()
    x0 = paper_states(np.random.default_rng(2024), 200, p.inertia, p.residual_momentum)
    r = run_states(x0, p, paper_problem(p.residual_momentum), ControllerParams(), t_max=1500.0)
    assert r.converged.all()
    assert 240.0 <= np.median(r.t_f) <= 292.0


def test_results_do_not_depend_on_the_work_split():
    case = CASES["nominal"]
    p = case.params()
    x0 = paper_states(np.random.default_rng(1), 40, p.inertia, p.residual_momentum)
    geo = paper_problem(p.residual_momentum)
    a = run_states(x0, p, geo, ControllerParams(), t_max=1500.0, chunks=1)
    b = run_states(x0, p, geo, ControllerParams(), t_max=1500.0, chunks=7)
    np.testing.assert_array_equal(a.t_f, b.t_f)
    np.testing.assert_array_equal(a.final_state, b.final_state)


def test_evaluate_policy_scores_the_analytic_policy_like_an_agent():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("UnderactuatedPointing-v0"))
    env.reset(seed=0)
    successes = []

    def record(locals_, _globals):
        if locals_["done"]:
            successes.append(locals_["info"].get("is_success"))

    rewards, lengths = evaluate_policy(AnalyticPolicy(env), env, n_eval_episodes=3, callback=record,
                                       return_episode_rewards=True)
    assert len(rewards) == 3 and successes == [True, True, True]
    assert all(n < env.unwrapped.max_episode_steps for n in lengths)


@pytest.mark.parametrize("theta", [0.0, math.pi, 1e-9, math.pi - 1e-9])
def test_euler_singularity_start_converges(theta):
    """Theta = 0 or pi exactly (and 1e-9 away): the law still moves off the singularity."""
    from ssap_env.attitude import quat_from_dcm
    from ssap_env.initial_states import rates_for_momentum

    p = CASES["nominal"].params()
    geo = paper_problem(H0)
    c_nb = dcm_from_euler313(np.array([0.7, theta, -0.4])).T
    q = quat_from_dcm(c_nb)
    h = np.array([0.2, -0.3])
    w = rates_for_momentum(q, h, np.array([0.0, 0.0, H0]), J)
    x0 = np.concatenate([q, w, h])[None]
    r = run_states(x0, p, geo, ControllerParams(), t_max=1500.0)
    assert r.converged.all()


def test_controller_params_validation():
    with pytest.raises(ValueError, match="kappa"):
        ControllerParams(kappa=1.5)
    with pytest.raises(ValueError, match="eps_max_deg"):
        ControllerParams(eps_max_deg=0.0)
    with pytest.raises(ValueError, match="target_solution"):
        ControllerParams(target_solution="best")
    with pytest.raises(ValueError, match="tau_phi"):
        ControllerParams(tau_phi=-1.0)


def test_history_and_lanes_fly_the_same_run_bit_for_bit():
    """simulate_history (one run, one RK4 step at a time) and the Monte Carlo engine (runs flown in
    lanes, stage by stage) share the stage helpers: their final states agree to the last bit."""
    from ssap_env.initial_states import paper_states
    from ssap_env.params import SpacecraftParams

    p = SpacecraftParams()
    geo = paper_problem(p.residual_momentum)
    x0 = paper_states(np.random.default_rng(5), 6, p.inertia, p.residual_momentum)
    r = run_states(x0, p, geo, ControllerParams(), t_max=1500.0)
    for i in range(len(x0)):
        steps = int(round(r.t_f[i] / p.integration_step))
        hist = simulate_history(x0[i], p.as_row(), geo.c_in[0], geo.euler[0, 0, [0, 2]],
                                duration=steps * p.integration_step)
        assert hist["x"][-1].tobytes() == r.final_state[i].tobytes()
