"""Physics core: Basilisk reference trajectories, conservation laws, actuator limits."""

import json

import numpy as np
import pytest
from conftest import DATA

from ssap_env.attitude import eigenaxis_angle, quat_conjugate, quat_multiply
from ssap_env.dynamics import BLOCK, kinetic_energy, propagate, total_momentum_inertial
from ssap_env.params import SpacecraftParams

CASES = json.loads((DATA / "basilisk" / "cases.json").read_text())["cases"]


def _load(case):
    d = np.loadtxt(DATA / "basilisk" / CASES[case]["file"], delimiter=",", skiprows=1)
    return d[:, 0], d[:, 1:10], d[:, 10:12]


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_basilisk_with_recorded_torques(case):
    """Drive the physics with Basilisk's exact ZOH torques at the default 50 ms step."""
    meta = CASES[case]
    p = SpacecraftParams(inertia=tuple(np.diag(meta["J"])), wheel_inertia=meta["Jw"])
    t, ref, g = _load(case)
    x = ref[:1].copy()
    out = [x[0].copy()]
    for k in range(len(t) - 1):
        x, _ = propagate(x, g[k:k + 1], p.as_row(), meta["dt_ctrl"], mode="torque")
        out.append(x[0].copy())
    got = np.array(out)
    att_err = np.degrees(eigenaxis_angle(quat_multiply(quat_conjugate(ref[:, 0:4]), got[:, 0:4])))
    assert att_err.max() < 1e-7
    assert np.abs(got[:, 4:7] - ref[:, 4:7]).max() < 1e-10
    assert np.abs(got[:, 7:9] - ref[:, 7:9]).max() < 1e-12


def test_absolute_wheel_momentum_identity():
    """d/dt(h_i + Jw w_i) = g_i exactly: a sharp test of the torque sign and timing."""
    p = SpacecraftParams()
    t, ref, g = _load("p3")
    x = ref[:1].copy()
    habs0 = x[0, 7:9] + p.wheel_inertia * x[0, 4:6]
    for k in range(200):
        x, _ = propagate(x, g[k:k + 1], p.as_row(), 0.1, mode="torque")
    habs = x[0, 7:9] + p.wheel_inertia * x[0, 4:6]
    np.testing.assert_allclose(habs, habs0 + g[:200].sum(axis=0) * 0.1, atol=1e-13)


def test_total_momentum_conserved_under_random_torques(rng):
    p = SpacecraftParams()
    row = p.as_row()
    x = np.array([[0.5, 0.5, 0.5, 0.5, 0.05, 0.04, -0.06, -0.5, 0.6]])
    h0 = total_momentum_inertial(x, row)[0]
    norms = []
    for _ in range(10_000):  # 1,000 s at 0.1 s
        x, _ = propagate(x, rng.uniform(-0.05, 0.05, (1, 2)), row, 0.1, mode="torque")
        norms.append(np.linalg.norm(x[0, 0:4]))
    h1 = total_momentum_inertial(x, row)[0]
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < 1e-10
    assert np.abs(np.array(norms) - 1.0).max() < 1e-12


def test_energy_constant_in_free_motion():
    p = SpacecraftParams()
    row = p.as_row()
    x = np.array([[1.0, 0.0, 0.0, 0.0, 0.01, -0.02, 0.03, 0.3, -0.2]])
    e0 = kinetic_energy(x, row)[0]
    x, _ = propagate(x, np.zeros((1, 2)), row, 1000.0, mode="torque")
    assert abs(kinetic_energy(x, row)[0] - e0) / e0 < 1e-10


def test_torque_is_clipped_and_flagged():
    p = SpacecraftParams()
    x0 = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    x, acc = propagate(x0, np.array([[1.0, -1.0]]), p.as_row(), 1.0, mode="torque")
    assert acc[0, 3] == 1.0 and acc[0, 4] == 0.0
    # absolute wheel momentum grows at exactly g_max
    np.testing.assert_allclose(x[0, 7:9] + p.wheel_inertia * x[0, 4:6], [0.05, -0.05], atol=1e-15)
    _, acc = propagate(x0, np.array([[0.01, -0.01]]), p.as_row(), 1.0, mode="torque")
    assert acc[0, 3] == 0.0


def test_wheel_at_momentum_limit_is_not_driven_outward():
    p = SpacecraftParams()
    x0 = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p.max_wheel_momentum, 0.0]])
    x, acc = propagate(x0, np.array([[0.05, 0.0]]), p.as_row(), 1.0, mode="torque")
    assert acc[0, 4] == 1.0
    assert x[0, 7] <= p.max_wheel_momentum + 1e-12
    x, acc = propagate(x0, np.array([[-0.05, 0.0]]), p.as_row(), 1.0, mode="torque")
    assert x[0, 7] < p.max_wheel_momentum


def test_momentum_servo_tracks_command_first_order():
    """Unsaturated servo: dh/dt = (h_cmd - h)/tau_h exactly.

    At rest with no rate the servo ODE is linear, so RK4 multiplies h - h_cmd by its
    stability polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, z = -dt/tau_h, per step
    (and R^n approximates exp(-t/tau_h) to 2e-6).
    """
    p = SpacecraftParams()
    x0 = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    x, acc = propagate(x0, np.array([[0.005, -0.002]]), p.as_row(), 1.0, mode="momentum")
    assert acc[0, 3] == 0.0
    z = -p.integration_step / p.wheel_time_constant
    decay = (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** round(1.0 / p.integration_step)
    cmd = np.array([0.005, -0.002])
    # the body reacts (w != 0 after the first stage), so allow that coupling's tiny effect
    np.testing.assert_allclose(x[0, 7:9], cmd * (1 - decay), rtol=1e-9)
    np.testing.assert_allclose(x[0, 7:9], cmd * (1 - np.exp(-1.0 / p.wheel_time_constant)), rtol=2e-6)


def test_batch_equals_rows_and_mixed_parameters(rng):
    rows = np.stack([SpacecraftParams().as_row(), SpacecraftParams(max_torque=0.01).as_row()])
    x = np.tile([[0.5, 0.5, 0.5, 0.5, 0.05, 0.04, -0.06, -0.5, 0.6]], (2, 1))
    u = rng.uniform(-0.05, 0.05, (2, 2))
    xb, _ = propagate(x, u, rows, 3.0)
    for i in range(2):
        xi, _ = propagate(x[i:i + 1], u[i:i + 1], rows[i], 3.0)
        np.testing.assert_array_equal(xb[i], xi[0])


@pytest.mark.parametrize("mode", ["torque", "momentum"])
def test_rows_integrated_alone_match_their_simd_lanes_bit_for_bit(rng, mode):
    """A row alone (the vectorized loop's scalar remainder) gets the same bits as in a full SIMD block."""
    n = BLOCK + 3  # a full block and a remainder block of 3
    x = np.empty((n, 9))
    q = rng.normal(size=(n, 4))
    x[:, :4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    x[:, 4:7] = rng.normal(0, 0.05, (n, 3))
    x[:, 7:9] = rng.uniform(-1.9, 1.9, (n, 2))
    u = rng.uniform(-0.05, 0.05, (n, 2)) if mode == "torque" else rng.uniform(-2.4, 2.4, (n, 2))
    x[[0, BLOCK], 7] = 2.0  # at the wheel-momentum limit (2 N m s), driven outward: that branch too
    u[[0, BLOCK], 0] = 0.05 if mode == "torque" else 2.4
    rows = np.stack([SpacecraftParams(max_torque=g).as_row() for g in rng.uniform(0.005, 0.02, n)])
    xb, accb = propagate(x, u, rows, 2.0, mode=mode)
    assert accb[:, 3].any() and accb[:, 4].any()  # some rows hit the torque limit, some the momentum limit
    for i in range(n):
        xs, accs = propagate(x[i:i + 1], u[i:i + 1], rows[i:i + 1], 2.0, mode=mode)
        np.testing.assert_array_equal(xs[0], xb[i])
        np.testing.assert_array_equal(accs[0], accb[i])


def test_propagate_rejects_bad_input():
    row = SpacecraftParams().as_row()
    with pytest.raises(ValueError, match=r"shape \(N, 9\)"):
        propagate(np.zeros((1, 7)), np.zeros((1, 2)), row, 1.0)
    with pytest.raises(ValueError, match="mode"):
        propagate(np.zeros((1, 9)), np.zeros((1, 2)), row, 1.0, mode="thrust")
    with pytest.raises(ValueError, match="duration"):
        propagate(np.zeros((1, 9)), np.zeros((1, 2)), row, -1.0)


def test_long_horizon_free_motion_drift():
    """100,000 s of free motion: |H| relative drift <= 1e-10, quaternion norm error <= 1e-12."""
    from ssap_env.tools.reliability import long_horizon_drift

    d = long_horizon_drift(100_000.0)
    assert d["momentum_drift"] <= 1e-10
    assert d["quaternion_norm_error"] <= 1e-12
