"""The paper's pointing geometry: Eq. 5 frame, Eq. 11 feasibility, Eq. 13 rest attitudes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ssap_env.attitude import dcm_from_quat, euler313_from_dcm
from ssap_env.dynamics import propagate
from ssap_env.geometry import (
    check_feasible,
    feasibility_margin,
    rest_attitudes,
    sample_admissible_targets,
    sensor_angles,
    sensor_axis,
    target_elevation,
    target_frame,
)
from ssap_env.initial_states import rates_for_momentum
from ssap_env.params import SpacecraftParams

LAM, ALPHA = np.pi / 9, np.pi / 6
H = np.array([0.0, 0.0, 0.85])


def test_frame_eq5_has_o3_along_h_and_tau_in_o1_o3_plane(rng):
    for _ in range(50):
        h, tau = rng.normal(size=3), rng.normal(size=3)
        c = target_frame(h, tau)
        np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(c) == pytest.approx(1.0)
        np.testing.assert_allclose(c[2], h / np.linalg.norm(h), atol=1e-15)
        tau_i = c @ (tau / np.linalg.norm(tau))
        assert abs(tau_i[1]) < 1e-15 and tau_i[0] > 0
        alpha = target_elevation(h, tau)
        np.testing.assert_allclose(tau_i, [np.cos(alpha), 0, np.sin(alpha)], atol=1e-15)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_frame_with_tau_parallel_to_h(sign):
    c = target_frame(H, sign * H)
    np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(c[2], [0, 0, 1])
    assert target_elevation(H, sign * H) == pytest.approx(sign * np.pi / 2)


def test_feasibility_margin_eq11():
    sigma = sensor_axis(LAM)
    for alpha in np.linspace(-np.pi / 2, np.pi / 2, 41):
        tau = np.array([np.cos(alpha), 0.0, np.sin(alpha)])
        margin = feasibility_margin(sigma, H, tau)
        assert margin == pytest.approx(np.pi / 2 - LAM - abs(alpha), abs=1e-12)


def test_infeasible_target_error_names_the_bound():
    sigma = sensor_axis(LAM)
    tau = np.array([np.cos(1.3), 0.0, np.sin(1.3)])
    with pytest.raises(ValueError, match=r"\|alpha\| <= 90 - \|lambda\| = 70 deg"):
        check_feasible(sigma, H, tau)
    with pytest.raises(ValueError, match="not admissible"):
        rest_attitudes(sigma, H, tau)


def _check_rest(sigma, h, tau):
    geo = rest_attitudes(sigma, h, tau)
    p = SpacecraftParams()
    for k in range(2):
        c_nb = dcm_from_quat(geo.quat[0, k])
        np.testing.assert_allclose(c_nb @ (sigma / np.linalg.norm(sigma)), tau / np.linalg.norm(tau), atol=1e-12)
        # the wheels hold all of H at rest: H_B = S h
        hb = c_nb.T @ h
        np.testing.assert_allclose(hb, [*geo.wheel_momentum[0, k], 0.0], atol=1e-12)
        euler = euler313_from_dcm(np.einsum("ij,kj->ik", c_nb.T, geo.c_in[0]))
        assert euler[1] == pytest.approx(np.pi / 2, abs=1e-12)
        w = rates_for_momentum(geo.quat[0, k], geo.wheel_momentum[0, k], h, np.array(p.inertia))
        assert np.abs(w).max() < 1e-15
    return geo


def test_rest_attitudes_of_the_papers_problem():
    geo = _check_rest(sensor_axis(LAM), H, np.array([np.cos(ALPHA), 0, np.sin(ALPHA)]))
    psi_star = np.arcsin(np.sin(LAM) / np.cos(ALPHA))
    phi_star = np.arctan2(np.sin(ALPHA), np.cos(ALPHA) * np.cos(psi_star))
    np.testing.assert_allclose(geo.euler[0, 0], [psi_star, np.pi / 2, phi_star], atol=1e-14)
    np.testing.assert_allclose(geo.euler[0, 1], [np.pi - psi_star, np.pi / 2, np.pi - phi_star], atol=1e-14)


@pytest.mark.parametrize("eta", [0.0, 0.7, -2.5, np.pi])
@pytest.mark.parametrize("lam", [0.0, LAM, -0.4, 1.2])
def test_rest_attitudes_align_sigma_for_any_sensor_axis(lam, eta, rng):
    sigma = sensor_axis(lam, eta)
    h = rng.normal(size=3)
    h *= 0.85 / np.linalg.norm(h)
    for tau in sample_admissible_targets(rng, sigma, h, 20):
        _check_rest(sigma, h, tau)


def test_boundary_target_all_euler_angles_are_90_deg():
    alpha = np.pi / 2 - LAM
    geo = _check_rest(sensor_axis(LAM), H, np.array([np.cos(alpha), 0, np.sin(alpha)]))
    np.testing.assert_allclose(np.abs(geo.euler[0]), np.pi / 2, atol=1e-7)
    assert geo.margin[0] == pytest.approx(0.0, abs=1e-15)


def test_wheel_plane_sensor_admits_tau_parallel_to_h():
    geo = _check_rest(sensor_axis(0.0, 0.3), H, H)
    assert geo.margin[0] == pytest.approx(0.0)


def test_spacecraft_stays_at_rest_for_1000_s_with_zero_torque():
    p = SpacecraftParams()
    sigma = sensor_axis(LAM)
    geo = rest_attitudes(sigma, H, np.array([np.cos(ALPHA), 0, np.sin(ALPHA)]))
    for k in range(2):
        w = rates_for_momentum(geo.quat[0, k], geo.wheel_momentum[0, k], H, np.array(p.inertia))
        x = np.concatenate([geo.quat[0, k], w, geo.wheel_momentum[0, k]])[None]
        xs = [x]
        for _ in range(100):
            x, _ = propagate(x, np.zeros((1, 2)), p.as_row(), 10.0, mode="torque")
            xs.append(x)
        xs = np.concatenate(xs)
        assert np.abs(xs[:, 4:7]).max() < 1e-14
        tau = dcm_from_quat(xs[:, 0:4]) @ sigma
        np.testing.assert_allclose(tau, np.broadcast_to([np.cos(ALPHA), 0, np.sin(ALPHA)], tau.shape), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lam=st.floats(-np.pi / 2 + 1e-6, np.pi / 2 - 1e-6),
       eta=st.floats(-np.pi, np.pi))
def test_sampled_targets_are_always_admissible(seed, lam, eta):
    rng = np.random.default_rng(seed)
    sigma = sensor_axis(lam, eta)
    h = rng.normal(size=3)
    tau = sample_admissible_targets(rng, sigma, h, 200)
    np.testing.assert_allclose(np.linalg.norm(tau, axis=1), 1.0, atol=1e-14)
    assert np.all(feasibility_margin(sigma, h, tau) >= -1e-12)


def test_sampled_targets_are_uniform_over_the_admissible_band(rng):
    sigma = sensor_axis(LAM)
    tau = sample_admissible_targets(rng, sigma, H, 200_000)
    # uniform on the sphere <=> the component along H is uniform in [-sin a_max, sin a_max]
    z = tau[:, 2] / np.sin(np.pi / 2 - LAM)
    hist, _ = np.histogram(z, bins=20, range=(-1, 1))
    assert np.abs(hist / hist.mean() - 1).max() < 0.05
    az = np.arctan2(tau[:, 1], tau[:, 0])
    hist, _ = np.histogram(az, bins=20, range=(-np.pi, np.pi))
    assert np.abs(hist / hist.mean() - 1).max() < 0.05


def test_sensor_angles_round_trip(rng):
    for _ in range(20):
        lam, eta = rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        got = sensor_angles(sensor_axis(lam, eta))
        np.testing.assert_allclose(got, (lam, eta), atol=1e-14)


@pytest.mark.parametrize("bad", [[0, 0, 0], [np.nan, 0, 1], [1, 0]])
def test_bad_vectors(bad):
    with pytest.raises(ValueError, match="sigma_b"):
        sensor_angles(bad)
