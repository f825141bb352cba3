"""Quaternion, DCM and 3-1-3 Euler helpers against scipy.spatial.transform.Rotation."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ssap_env.attitude import (
    dcm_from_euler313,
    dcm_from_quat,
    eigenaxis_angle,
    euler313_from_dcm,
    quat_conjugate,
    quat_error_angle,
    quat_from_dcm,
    quat_multiply,
    quat_normalize,
    rotate,
)


@pytest.fixture
def quats(rng):
    return Rotation.random(200, random_state=7).as_quat(scalar_first=True)


def test_dcm_is_c_nb_of_scipy(quats):
    np.testing.assert_allclose(dcm_from_quat(quats), Rotation.from_quat(quats, scalar_first=True).as_matrix(),
                               atol=1e-15)


def test_rotation_convention_v_n_equals_q_v_q_conj(quats):
    v = np.array([0.3, -1.2, 2.0])
    vq = np.concatenate([[0.0], v])
    expect = quat_multiply(quat_multiply(quats, vq), quat_conjugate(quats))[:, 1:]
    np.testing.assert_allclose(rotate(quats, v), expect, atol=1e-14)


def test_product_matches_scipy_composition(quats):
    a, b = quats[:100], quats[100:]
    r = Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)
    got = quat_multiply(a, b)
    expect = r.as_quat(scalar_first=True)
    np.testing.assert_allclose(np.abs(np.sum(got * expect, axis=1)), 1.0, atol=1e-14)


def test_batch_shapes_and_broadcast(quats):
    q = quats[:6].reshape(2, 3, 4)
    assert dcm_from_quat(q).shape == (2, 3, 3, 3)
    assert quat_multiply(q, quats[0]).shape == (2, 3, 4)
    np.testing.assert_allclose(dcm_from_quat(quats[0]), dcm_from_quat(quats[:1])[0])


def test_quat_from_dcm_round_trip(quats):
    back = quat_from_dcm(dcm_from_quat(quats))
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.abs(np.sum(back * quats, axis=1)), 1.0, atol=1e-14)


def test_euler313_matches_scipy_and_paper_extraction(rng):
    angles = np.stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(0.01, np.pi - 0.01, 300),
                       rng.uniform(-np.pi, np.pi, 300)], axis=1)
    t_bn = dcm_from_euler313(angles)
    c_nb = Rotation.from_euler("ZXZ", angles).as_matrix()
    np.testing.assert_allclose(np.swapaxes(t_bn, -1, -2), c_nb, atol=1e-14)
    back = euler313_from_dcm(t_bn)
    np.testing.assert_allclose(back, angles, atol=1e-12)
    # the paper's formulas, literally
    np.testing.assert_allclose(back[:, 0], np.arctan2(t_bn[:, 2, 0], -t_bn[:, 2, 1]), atol=1e-15)
    np.testing.assert_allclose(back[:, 1], np.arccos(t_bn[:, 2, 2]), atol=1e-7)
    np.testing.assert_allclose(back[:, 2], np.arctan2(t_bn[:, 0, 2], t_bn[:, 1, 2]), atol=1e-15)


def test_eigenaxis_angle_is_accurate_for_tiny_angles():
    for angle in (1e-14, 1e-10, 1e-6, 1.0, 3.0, np.pi):
        r = Rotation.from_rotvec([angle, 0.0, 0.0])
        q = r.as_quat(scalar_first=True)
        assert eigenaxis_angle(q) == pytest.approx(angle, rel=1e-12)
        assert eigenaxis_angle(-q) == pytest.approx(angle, rel=1e-12)


def test_error_angle_against_scipy_magnitude(quats):
    a, b = quats[:100], quats[100:]
    expect = (Rotation.from_quat(b, scalar_first=True).inv() * Rotation.from_quat(a, scalar_first=True)).magnitude()
    np.testing.assert_allclose(quat_error_angle(a, b), expect, atol=1e-12)


def test_bad_shapes_and_zero_norm():
    with pytest.raises(ValueError, match=r"Expected `q` to have shape \(\.\.\., 4\), got \(3,\)"):
        dcm_from_quat([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="nonzero norm"):
        quat_normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="nonzero norm"):
        quat_normalize([np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        euler313_from_dcm(np.eye(2))
