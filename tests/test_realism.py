"""Realism physics (issue 11): external torque, friction, noise statistics, the ideal path untouched, Basilisk."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import DATA

import ssap_env  # noqa: F401  (registers the ids)
from ssap_env import UnderactuatedPointingEnv
from ssap_env.attitude import eigenaxis_angle, quat_conjugate, quat_multiply
from ssap_env.dynamics import (
    INTEGRATOR_MODES,
    MODES,
    TORQUE,
    kinetic_energy,
    propagate,
    total_momentum_inertial,
)
from ssap_env.ideal_path import IdealPath
from ssap_env.layout import OBS
from ssap_env.params import SpacecraftParams
from ssap_env.realism import ARCSEC, Realism
from ssap_env.realism.dynamics import propagate_realistic
from ssap_env.realism.knobs import N_REALISM, REALISM

BSK = DATA / "basilisk_realism"
BSK_CASES = json.loads((BSK / "cases.json").read_text())["cases"]
X0 = np.array([[0.5, 0.5, 0.5, 0.5, 0.05, 0.04, -0.06, -0.5, 0.6]])


def _row(**fields):
    r = np.zeros((1, N_REALISM))
    r[0, REALISM["friction_linear_speed"]] = 1e-4
    r[0, REALISM["fault_start"]] = r[0, REALISM["fault_end"]] = math.inf
    for k, v in fields.items():
        r[0, REALISM[k]] = v
    return r


def _run(x, row, params, seconds, command=(0.0, 0.0), mode=TORQUE, steps_per_call=20):
    """Propagate ``x`` in place on the realistic path in calls of ``steps_per_call`` RK4 steps; yields t after each."""
    dt = params.integration_step
    u = np.broadcast_to(np.asarray(command, dtype=float), (1, steps_per_call, 2)).copy()
    noise = np.zeros((1, steps_per_call, 2))
    t = 0.0
    for _ in range(round(seconds / (dt * steps_per_call))):
        propagate_realistic(x, u, noise, params.as_row()[None], row, np.array([t]), dt, mode)
        t += dt * steps_per_call
        yield t


# ----------------------------------------------------------------------------- every knob at zero: v0, bit for bit
def _rollout(env, steps=200, seed=3):
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=seed)
    out = [obs.tobytes()]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1.2, 1.2, 2).astype(np.float32))
        out.append(obs.tobytes() + np.float64(r).tobytes() + bytes([term, trunc]))
    return out


@pytest.mark.parametrize("realism", [None, Realism(), {}, "ideal", {"star_tracker_noise_arcsec": 0.0,
                                                                    "friction_coulomb_nm": 0.0, "fault": "none"}])
@pytest.mark.parametrize("mode", sorted(MODES))
def test_every_knob_at_zero_is_v0_bit_for_bit(realism, mode):
    ref = _rollout(gym.make("UnderactuatedPointing-v0", action_mode=mode))
    got = _rollout(gym.make("UnderactuatedPointing-v0", action_mode=mode, realism=realism))
    assert got == ref
    assert isinstance(gym.make("UnderactuatedPointing-v0", realism=realism).unwrapped._path, IdealPath)


@pytest.mark.parametrize("mode", sorted(INTEGRATOR_MODES))
def test_realistic_kernel_with_zero_knobs_equals_the_ideal_kernel(mode, rng):
    """The realistic path's arithmetic reduces to the ideal kernel's when its terms are zero."""
    p = SpacecraftParams()
    x_ideal = X0.copy()
    x_real = X0.copy()
    for _ in range(50):
        u = rng.uniform(-0.05, 0.05, (1, 2))
        x_ideal, acc_i = propagate(x_ideal, u, p.as_row(), 0.5, mode=mode)
        acc_r, _ = propagate_realistic(x_real, np.repeat(u[:, None], 10, axis=1), np.zeros((1, 10, 2)),
                                       p.as_row()[None], _row(), np.zeros(1), 0.05, INTEGRATOR_MODES[mode])
        assert x_real.tobytes() == x_ideal.tobytes()
        assert acc_r.tobytes() == acc_i.tobytes()


# ----------------------------------------------------------------------------- conservation laws
def test_inertial_external_torque_changes_h_n_at_exactly_tau():
    """dH_N/dt = tau_N: over 1,000 s H_N moves by tau T to RK4 accuracy, whatever the wheels do."""
    p = SpacecraftParams()
    tau = np.array([2e-4, -1e-4, 3e-4])
    row = _row(torque_inertial=tau, friction_coulomb=1e-4, friction_viscous=1e-7)
    x = X0.copy()
    h0 = total_momentum_inertial(x, p.as_row())[0]
    rng = np.random.default_rng(1)
    t = 0.0
    for _ in range(1000):  # 1 s calls with random held torques
        u = np.repeat(rng.uniform(-0.02, 0.02, (1, 1, 2)), 20, axis=1)
        propagate_realistic(x, u, np.zeros((1, 20, 2)), p.as_row()[None], row, np.array([t]), 0.05, TORQUE)
        t += 1.0
    drift = total_momentum_inertial(x, p.as_row())[0] - h0
    np.testing.assert_allclose(drift, tau * 1000.0, rtol=0, atol=1e-10)


def test_body_torque_changes_h_b_in_body_axes():
    """A constant body torque at rest with the body held still by nothing: d(H_B)/dt = tau - w x H_B."""
    p = SpacecraftParams()
    row = _row(torque_body=[1e-3, 0.0, 0.0])
    x = np.array([[1.0, 0, 0, 0, 0, 0, 0, 0, 0]])
    for _t in _run(x, row, p, 1.0):
        pass
    # from rest for 1 s: w x H_B is second order, so J1 w1 + h1 = 1e-3 N m s
    assert abs(p.inertia[0] * x[0, 4] + x[0, 7] - 1e-3) < 1e-9


def test_friction_keeps_h_n_and_never_adds_energy():
    p = SpacecraftParams()
    row = _row(friction_coulomb=5e-4, friction_viscous=1e-6)
    x = X0.copy()
    h0 = total_momentum_inertial(x, p.as_row())[0]
    e_prev = kinetic_energy(x, p.as_row())[0]
    for _t in _run(x, row, p, 600.0):
        e = kinetic_energy(x, p.as_row())[0]
        assert e <= e_prev + 1e-12 * e_prev
        e_prev = e
    np.testing.assert_allclose(total_momentum_inertial(x, p.as_row())[0], h0, rtol=0, atol=1e-10)
    assert e_prev < kinetic_energy(X0, p.as_row())[0] - 1e-3  # and friction did dissipate


def test_friction_near_zero_speed_is_linear_and_does_not_chatter():
    """A wheel coasting down to rest settles at 0 instead of oscillating about it (Basilisk's omegaLimitCycle)."""
    p = SpacecraftParams()
    row = Realism(friction_coulomb_nm=5e-4).draw_row(np.random.default_rng(0), p, 100.0)[None]
    x = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1e-3, 0]])  # wheel 1 at 1 rad/s
    hs = [x[0, 7] for _t in _run(x, row, p, 20.0, steps_per_call=1)]
    assert abs(hs[-1]) < 1e-7 and np.all(np.array(hs) > -1e-7)


def test_torque_speed_limit_stops_acceleration_at_top_speed():
    p = SpacecraftParams()
    wmax = 1200.0  # rad/s
    row = _row(inv_max_wheel_speed=1.0 / wmax)
    x = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1.0, -1.0]])  # both wheels at 1000 rad/s, |g| allowed 1/6 g_max outward
    _, trace = propagate_realistic(x, np.full((1, 1, 2), [0.05, -0.05]), np.zeros((1, 1, 2)), p.as_row()[None], row,
                                   np.zeros(1), 0.05, TORQUE)
    habs = x[0, 7:9] + p.wheel_inertia * x[0, 4:6]
    np.testing.assert_allclose(np.abs(habs - [1.0, -1.0]), 0.05 * 0.05 * (1 - 1000.0 / wmax), rtol=0.02)
    # braking keeps the full torque
    x = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1.0, -1.0]])
    propagate_realistic(x, np.full((1, 1, 2), [-0.05, 0.05]), np.zeros((1, 1, 2)), p.as_row()[None], row,
                        np.zeros(1), 0.05, TORQUE)
    habs = x[0, 7:9] + p.wheel_inertia * x[0, 4:6]
    np.testing.assert_allclose(np.abs(habs - [1.0, -1.0]), 0.05 * 0.05, rtol=1e-9)


def test_torque_speed_limit_is_per_wheel():
    """A top speed on e1 only: e1's outward torque falls to g_max (1 - |Omega|/Omega_max), e2 keeps g_max."""
    p = SpacecraftParams()
    row = _row(inv_max_wheel_speed=[1.0 / 1200.0, 0.0])
    x = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1.0, -1.0]])
    propagate_realistic(x, np.full((1, 1, 2), [0.05, -0.05]), np.zeros((1, 1, 2)), p.as_row()[None], row,
                        np.zeros(1), 0.05, TORQUE)
    habs = np.abs(x[0, 7:9] + p.wheel_inertia * x[0, 4:6] - [1.0, -1.0])
    np.testing.assert_allclose(habs[0], 0.05 * 0.05 * (1 - 1000.0 / 1200.0), rtol=0.02)
    np.testing.assert_allclose(habs[1], 0.05 * 0.05, rtol=1e-9)


# ----------------------------------------------------------------------------- Basilisk
def _basilisk_row(meta, *, friction=True, torque=True, gravity=True):
    row = _row()
    if friction:
        row[0, REALISM["friction_coulomb"]] = meta["friction"]["fCoulomb"]
        row[0, REALISM["friction_viscous"]] = meta["friction"]["cViscous"]
    if torque and meta["torque_body"]:
        row[0, REALISM["torque_body"]] = meta["torque_body"]
    if gravity and meta["gravity_gradient"]:
        r0, v0 = np.array(meta["r0"]), np.array(meta["v0"])
        row[0, REALISM["gravity_gradient"]] = 3.0 * meta["orbit_rate"] ** 2
        row[0, REALISM["orbit_rate"]] = meta["orbit_rate"]
        row[0, REALISM["orbit_axes"]] = np.concatenate([r0 / np.linalg.norm(r0), v0 / np.linalg.norm(v0)])
    return row


def _replay(meta, row):
    d = np.loadtxt(BSK / meta["file"], delimiter=",", skiprows=1)
    t, ref, g = d[:, 0], d[:, 1:10], d[:, 10:12]
    p = SpacecraftParams(inertia=tuple(meta["J"]), wheel_inertia=meta["Jw"])
    n_sub = round(meta["dt_ctrl"] / p.integration_step)
    x = ref[:1].copy()
    out = [x[0].copy()]
    for k in range(len(t) - 1):
        propagate_realistic(x, np.repeat(g[k][None, None], n_sub, axis=1), np.zeros((1, n_sub, 2)),
                            p.as_row()[None], row, np.array([t[k]]), p.integration_step, TORQUE)
        out.append(x[0].copy())
    got = np.array(out)
    att = np.degrees(eigenaxis_angle(quat_multiply(quat_conjugate(ref[:, 0:4]), got[:, 0:4])))
    return att.max(), np.abs(got[:, 4:7] - ref[:, 4:7]).max(), np.abs(got[:, 7:9] - ref[:, 7:9]).max(), ref


@pytest.mark.parametrize("case", sorted(BSK_CASES))
def test_matches_basilisk_with_friction_and_external_torque(case):
    """Basilisk's recorded ZOH torques through the realistic kernel at its 50 ms step (README.md there)."""
    meta = BSK_CASES[case]
    att, dw, dh, ref = _replay(meta, _basilisk_row(meta))
    assert np.abs(ref[:, 7:9]).min() > 1e-2  # no wheel crosses zero speed (Coulomb's switch)
    assert att < 1e-8 and dw < 1e-11 and dh < 1e-13


@pytest.mark.parametrize("case, off", [("f1", "friction"), ("f2", "torque"), ("f3", "gravity")])
def test_basilisk_cases_are_sensitive_to_the_model(case, off):
    """Negative control: leaving the case's model out misses Basilisk by far more than the tolerance."""
    meta = BSK_CASES[case]
    att, dw, dh, _ = _replay(meta, _basilisk_row(meta, **{off: False}))
    assert att > 1e-5 or dw > 1e-8 or dh > 1e-8


# ----------------------------------------------------------------------------- Basilisk, per-wheel friction
WHEEL_CASES = json.loads((BSK / "wheels.json").read_text())["cases"]
ROW_KEYS = {"fCoulomb": "friction_coulomb", "cViscous": "friction_viscous", "omegaLimitCycle": "friction_linear_speed",
            "fStatic": "friction_static", "betaStatic": "friction_stribeck_speed"}


def _wheel_row(meta, *, mean=False, stribeck=True):
    """The case's realism row: each wheel's Basilisk friction (``mean``: both wheels get the mean of the two)."""
    row = _row()
    for key, field in ROW_KEYS.items():
        v = np.array([w[key] for w in meta["wheels"]])
        if key == "betaStatic":
            v = np.maximum(v, 0.0) if stribeck else np.zeros(2)
        row[0, REALISM[field]] = v.mean() if mean and key != "omegaLimitCycle" else v
    if meta["torque_body"]:
        row[0, REALISM["torque_body"]] = meta["torque_body"]
    return row


def _wheel_replay(meta, row):
    """Basilisk's recorded ZOH torques through the realistic kernel at Basilisk's own 1 ms RK4 step, the wheels'
    Stribeck latches carried across calls; returns (max attitude error deg, max |dw|, max |dh|, data, latched)."""
    d = np.loadtxt(BSK / meta["file"], delimiter=",", skiprows=1)
    t, ref, g = d[:, 0], d[:, 1:10], d[:, 10:12]
    p = SpacecraftParams(inertia=tuple(meta["J"]), wheel_inertia=meta["Jw"], integration_step=meta["step"])
    n_sub = round(meta["dt_ctrl"] / meta["step"])
    x = ref[:1].copy()
    latch = np.zeros((1, 2))
    out, latched = [x[0].copy()], [latch[0].copy()]
    for k in range(len(t) - 1):
        propagate_realistic(x, np.repeat(g[k][None, None], n_sub, axis=1), np.zeros((1, n_sub, 2)),
                            p.as_row()[None], row, np.array([t[k]]), meta["step"], TORQUE, latch)
        out.append(x[0].copy())
        latched.append(latch[0].copy())
    got = np.array(out)
    att = np.degrees(eigenaxis_angle(quat_multiply(quat_conjugate(ref[:, 0:4]), got[:, 0:4])))
    return (att.max(), np.abs(got[:, 4:7] - ref[:, 4:7]).max(), np.abs(got[:, 7:9] - ref[:, 7:9]).max(), d,
            np.array(latched))


@pytest.mark.parametrize("case", sorted(WHEEL_CASES))
def test_matches_basilisk_with_per_wheel_friction(case):
    """Per-wheel Coulomb, viscous and Stribeck friction, different J and Jw, 300 s (README.md there)."""
    meta = WHEEL_CASES[case]
    att, dw, dh, d, _ = _wheel_replay(meta, _wheel_row(meta))
    assert d[-1, 0] >= 300.0
    assert att < 1e-9 and dw < 1e-12 and dh < 1e-12, (att, dw, dh)


@pytest.mark.parametrize("case", sorted(WHEEL_CASES))
def test_mean_friction_on_both_wheels_misses_basilisk_by_degrees(case):
    """Negative control: the two wheels' mean friction on both ends degrees away."""
    meta = WHEEL_CASES[case]
    att, _, _, _, _ = _wheel_replay(meta, _wheel_row(meta, mean=True))
    assert att > 1.0


def test_stribeck_case_enters_the_stribeck_branch():
    """w3 exercises the latch: Basilisk's own latch and friction above the Coulomb law in the data, the replay's
    latch on at the same rows, and leaving the Stribeck branch out misses by degrees."""
    meta = WHEEL_CASES["w3"]
    _, _, _, d, latched = _wheel_replay(meta, _wheel_row(meta))
    basilisk_latch = d[:, 14:16]
    assert np.all(basilisk_latch.sum(axis=0) > 10)  # both wheels, at many row instants
    np.testing.assert_array_equal(latched, basilisk_latch)
    assert all(e["steps_above_coulomb_law"] > 1000 for e in meta["evidence"])  # 1 ms task steps
    att, _, _, _, _ = _wheel_replay(meta, _wheel_row(meta, stribeck=False))
    assert att > 1.0


# ----------------------------------------------------------------------------- noise statistics
def _long_run(realism, steps, **kw):
    env = UnderactuatedPointingEnv(realism=realism, time_limit=1e7, **kw)
    env.reset(seed=7)
    out = []
    for _ in range(steps):
        *_, info = env.step(np.zeros(2, dtype=np.float32))
        out.append(info)
    return env, out


def test_star_tracker_noise_statistics():
    sigma = 20.0
    _, infos = _long_run(Realism(star_tracker_noise_arcsec=sigma), 4000)
    err = []
    for i in infos:
        e = quat_multiply(quat_conjugate(i["attitude"]), i["measured_attitude"])
        err.append(2.0 * e[1:4] * np.sign(e[0]))
    std = np.array(err).std(axis=0) / ARCSEC
    np.testing.assert_allclose(std, sigma, rtol=0.05)


def test_gyro_white_noise_and_bias_walk_statistics():
    arw, walk, period = 1e-4, 2e-6, 0.5
    _, infos = _long_run(Realism(gyro_noise_rad_s_sqrt_hz=arw, gyro_bias_walk_rad_s_sqrt_s=walk), 6000)
    bias = np.array([i["gyro_bias"] for i in infos])
    white = np.array([i["measured_rates"] - i["rates"] for i in infos]) - bias
    np.testing.assert_allclose(white.std(axis=0), arw / math.sqrt(period), rtol=0.05)
    np.testing.assert_allclose(np.diff(bias, axis=0).std(axis=0) / math.sqrt(period), walk, rtol=0.05)


def test_initial_gyro_bias_statistics():
    sd = 1e-5
    biases = []
    for seed in range(1500):
        env = UnderactuatedPointingEnv(realism=Realism(gyro_bias_rad_s=sd))
        _, info = env.reset(seed=seed)
        biases.append(env._path.bias[0].copy())
    np.testing.assert_allclose(np.array(biases).std(axis=0), sd, rtol=0.05)


@pytest.mark.parametrize("sd", [1e-3, (1e-3, 3e-3)], ids=["both", "per_wheel"])
def test_torque_noise_statistics(sd):
    """The absolute wheel momentum h + Jw w integrates motor torque: its per-step increments show the noise."""
    env, infos = _long_run(Realism(torque_noise_nm=sd), 3000, action_mode="torque")
    p = env.params
    habs = np.array([i["wheel_momentum"] + p.wheel_inertia * i["rates"][:2] for i in infos])
    n_sub = env.scenario.n_substeps
    got = np.diff(habs, axis=0).std(axis=0) / (p.integration_step * math.sqrt(n_sub))
    np.testing.assert_allclose(got, sd, rtol=0.05)


def test_observation_is_built_from_the_measured_state():
    env = UnderactuatedPointingEnv(realism=Realism(gyro_bias_rad_s=1e-3))
    obs, info = env.reset(seed=0)
    w_obs = obs[OBS["rates"]] * env.scenario.w_scale
    np.testing.assert_allclose(w_obs, info["measured_rates"], rtol=1e-6)
    assert np.abs(info["measured_rates"] - info["rates"]).max() > 1e-4
