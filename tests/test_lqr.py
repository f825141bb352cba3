"""The linearization of Eq. 15, the controllability matrix of Eq. 16 and the LQR baseline."""

import numpy as np
import pytest

from baselines.montecarlo.campaigns import paper_problem
from baselines.policies.lqr import controllability_matrix, linear_model, lqr_design

J = np.array([10.0, 9.0, 8.0])


def test_linear_model_matches_finite_differences_of_the_nonlinear_dynamics():
    """d(w)/dt = J^-1 [S u - w x (J w + h)]: Jacobians about w = 0, h = h_f."""
    hf = np.array([0.5, 0.6])
    m = linear_model(J, hf)

    def wdot(w, u):
        h = np.array([*hf, 0.0])
        return (np.array([*u, 0.0]) - np.cross(w, J * w + h)) / J

    eps = 1e-7
    jac_w = np.stack([(wdot(eps * e, np.zeros(2)) - wdot(-eps * e, np.zeros(2))) / (2 * eps) for e in np.eye(3)], 1)
    np.testing.assert_allclose(m.a[1:4, 1:4], jac_w, atol=1e-9)
    jac_u = np.stack([(wdot(np.zeros(3), eps * e) - wdot(np.zeros(3), -eps * e)) / (2 * eps) for e in np.eye(2)], 1)
    np.testing.assert_allclose(m.b[1:4], jac_u, atol=1e-9)


def test_controllability_matrix_entries_of_eq16():
    hf1, hf2 = 0.5, 0.6
    h0 = np.hypot(hf1, hf2)
    c = controllability_matrix(linear_model(J, [hf1, hf2]))
    j1, j2, j3 = J
    ks = (j2 * hf2**2 + j1 * hf1**2) / (j1 * j2 * j3)
    kd = (j1 - j2) / (h0 * j1 * j2 * j3)
    np.testing.assert_allclose(c[0, 2:4], [hf1 / (h0 * j1), hf2 / (h0 * j2)])
    np.testing.assert_allclose(c[3, 2:4], [-hf2 / (j1 * j3), hf1 / (j2 * j3)])
    np.testing.assert_allclose(c[1, 4:6], [-hf2**2 / (j1**2 * j3), hf1 * hf2 / (j1 * j2 * j3)])
    np.testing.assert_allclose(c[0, 6:8], [kd * hf1 * hf2**2 / j1, -kd * hf1**2 * hf2 / j2])
    np.testing.assert_allclose(c[3, 6:8], [ks * hf2 / (j1 * j3), -ks * hf1 / (j2 * j3)])
    np.testing.assert_allclose(c[4, 0:2], [-1.0, 0.0])
    assert np.linalg.matrix_rank(c) == 5


def test_rank_loss_at_phi_f_90_deg_and_the_dual_state_choice():
    h_boundary = [0.85, 0.0]  # Phi_f = pi/2: h_f2 = 0
    assert np.linalg.matrix_rank(controllability_matrix(linear_model(J, h_boundary, wheel=1))) < 5
    assert np.linalg.matrix_rank(controllability_matrix(linear_model(J, h_boundary, wheel=2))) == 5
    h_alpha0 = [0.0, 0.85]  # Phi_f = 0: h_f1 = 0
    assert np.linalg.matrix_rank(controllability_matrix(linear_model(J, h_alpha0, wheel=2))) < 5
    assert np.linalg.matrix_rank(controllability_matrix(linear_model(J, h_alpha0, wheel=1))) == 5
    k, m = lqr_design(J, h_boundary)
    assert m.wheel == 2 and k.shape == (2, 5)


def test_lqr_closed_loop_is_stable():
    geo = paper_problem(0.85)
    k, m = lqr_design(J, geo.wheel_momentum[0, 0])
    assert np.all(np.linalg.eigvals(m.a - m.b @ k).real < 0)


def test_lqr_policy_converges_from_a_small_error():
    from scipy.spatial.transform import Rotation

    import ssap_env
    from baselines.policies.lqr import LQRPolicy
    from ssap_env.attitude import quat_multiply
    from ssap_env.initial_states import rates_for_momentum

    geo = paper_problem(0.85)
    venv = ssap_env.UnderactuatedPointingVectorEnv(1, action_mode="torque", control_period=0.1)
    q = quat_multiply(geo.quat[0, 0], Rotation.from_rotvec([0.1, -0.05, 0.08]).as_quat(scalar_first=True))
    h = geo.wheel_momentum[0, 0]
    w = rates_for_momentum(q, h, np.array([0, 0, 0.85]), J)
    obs, _ = venv.reset(seed=0, options={"attitude": q, "rates": w, "wheel_momentum": h})
    policy = LQRPolicy(venv)
    for _ in range(3000):
        obs, _, term, _, _ = venv.step(policy.predict(obs)[0])
        if term[0]:
            break
    assert term[0]
    with pytest.raises(ValueError, match="torque"):
        LQRPolicy(ssap_env.UnderactuatedPointingVectorEnv(1))
