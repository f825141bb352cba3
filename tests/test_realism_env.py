"""Realism in the envs (issue 11): delays, faults, knowledge, H drift, vector = single, bad input, the variant."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env
from ssap_env import SpacecraftParams, UnderactuatedPointingEnv, UnderactuatedPointingVectorEnv
from ssap_env.layout import OBS
from ssap_env.realism import PRESETS, Realism
from ssap_env.realism.knobs import REALISM

REALISTIC_ID = "UnderactuatedPointingRealistic-v0"


def _steps(env, actions, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(np.asarray(a, dtype=np.float32))
        out.append((obs, info))
    return out


# ----------------------------------------------------------------------------- one implementation: vector = single
@pytest.mark.parametrize("realism", [
    "realistic",
    {"command_delay_s": 0.15, "sensor_delay_s": 0.6, "torque_noise_nm": 1e-3},
    {"fault": "stuck", "fault_window_s": (0.0, 5.0), "fault_duration_s": 3.0, "gyro_bias_rad_s": 1e-4},
    {"external_torque_inertial_nm": (1e-4, 0, 0), "parameter_knowledge": "nominal"},
    # a mixture: each copy draws its set (noise, torque noise, external torque and a fault in some sets only)
    [{"gyro_noise_rad_s_sqrt_hz": 1e-4, "torque_noise_nm": 1e-3}, {"external_torque_body_nm": (1e-4, 0, 0)},
     {"fault": "stuck", "fault_window_s": (0.0, 5.0), "fault_duration_s": 3.0, "star_tracker_noise_arcsec": 60.0}],
])
@pytest.mark.parametrize("num_envs", [3, 70])
def test_vector_env_agrees_with_single_envs(realism, num_envs):
    steps, max_steps = 14, 6
    kw = dict(realism=realism, randomize={"max_torque": 0.3, "inertia": 0.05}, target="random")
    venv = UnderactuatedPointingVectorEnv(num_envs, max_episode_steps=max_steps, **kw)
    singles = [gym.make("UnderactuatedPointing-v0", max_episode_steps=max_steps, **kw) for _ in range(num_envs)]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, num_envs, 2))
    vobs, _ = venv.reset(seed=10)
    sobs = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(vobs, sobs)
    done = np.zeros(num_envs, dtype=bool)
    for k in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = venv.step(actions[k])
        for i, e in enumerate(singles):
            if done[i]:
                obs_i, _ = e.reset()
                r_i = 0.0
                term_i = trunc_i = False
            else:
                obs_i, r_i, term_i, trunc_i, info_i = e.step(actions[k, i])
                np.testing.assert_array_equal(vinfo["measured_rates"][i], info_i["measured_rates"])
            np.testing.assert_array_equal(vobs[i], obs_i)
            assert vr[i] == r_i and vterm[i] == term_i and vtrunc[i] == trunc_i
        done = vterm | vtrunc


# ----------------------------------------------------------------------------- delays
def test_command_delay_shifts_the_torque_by_the_delay():
    """Torque mode from rest: with a 0.15 s delay the wheel momentum lags the undelayed run by exactly 0.15 s."""
    opts = {"attitude": [1.0, 0, 0, 0], "rates": [0.0, 0.0, 0.0], "wheel_momentum": [0.5, 0.0]}
    kw = dict(action_mode="torque", control_period=0.05, initial_state="paper")
    actions = [[0.5, -0.5]] * 20
    ref = _steps(UnderactuatedPointingEnv(realism={"friction_viscous_nms_rad": 0.0, "torque_noise_nm": 0.0,
                                                   "command_delay_s": 0.0, "sensor_delay_s": 0.0,
                                                   "gyro_bias_rad_s": 0.0}, **kw), actions, options=opts)
    got = _steps(UnderactuatedPointingEnv(realism={"command_delay_s": 0.15}, **kw), actions, options=opts)
    for k in range(3):
        np.testing.assert_array_equal(got[1 + k][1]["wheel_momentum"], opts["wheel_momentum"])
    for k in range(3, 20):
        np.testing.assert_allclose(got[1 + k][1]["wheel_momentum"], ref[1 + k - 3][1]["wheel_momentum"], atol=1e-12)


def test_sensor_delay_measures_the_state_of_delay_ago():
    env = UnderactuatedPointingEnv(realism={"sensor_delay_s": 1.0})  # 2 control periods
    out = _steps(env, [[0.4, -0.3]] * 8)
    for k in range(2, 9):
        np.testing.assert_array_equal(out[k][1]["measured_attitude"], out[k - 2][1]["attitude"])
        np.testing.assert_array_equal(out[k][1]["measured_rates"], out[k - 2][1]["rates"])
    np.testing.assert_array_equal(out[1][1]["measured_rates"], out[0][1]["rates"])  # before t = 0: the initial state


# ----------------------------------------------------------------------------- faults
def test_torque_drop_fault_limits_the_wheel_from_the_fault_time():
    kw = dict(action_mode="torque", control_period=0.05)
    real = {"fault": "torque_drop", "fault_wheel": 1, "fault_window_s": (1.0, 1.0), "fault_torque_fraction": 0.2}
    env = UnderactuatedPointingEnv(realism=real, **kw)
    out = _steps(env, [[1.0, 1.0]] * 40)
    p = env.params
    effort = np.array([i["effort_abs"] for _, i in out[1:]])
    np.testing.assert_allclose(effort[:20], p.max_torque * 0.05, rtol=1e-12)
    np.testing.assert_allclose(effort[20:, 0], p.max_torque * 0.05, rtol=1e-12)
    np.testing.assert_allclose(effort[20:, 1], 0.2 * p.max_torque * 0.05, rtol=1e-12)
    assert not out[20][1]["fault_active"] and out[21][1]["fault_active"]


def test_stuck_wheel_keeps_its_speed_for_the_duration():
    real = {"fault": "stuck", "fault_wheel": 0, "fault_window_s": (2.0, 2.0), "fault_duration_s": 3.0}
    env = UnderactuatedPointingEnv(realism=real)
    out = _steps(env, [[0.8, -0.8]] * 14)
    h1 = np.array([i["wheel_momentum"][0] for _, i in out])
    np.testing.assert_allclose(h1[4:11], h1[4], atol=1e-12)  # t = 2 ... 5 s
    assert abs(h1[12] - h1[10]) > 1e-3 and abs(h1[4] - h1[2]) > 1e-3  # moving before and after
    assert [i["fault_active"] for _, i in out[4:12]] == [False] + [True] * 6 + [False]


def test_fault_time_and_wheel_are_drawn_from_the_seed():
    real = Realism(fault="torque_drop", fault_torque_fraction=0.5)
    rows = []
    for seed in (0, 0, 1):
        env = UnderactuatedPointingEnv(realism=real)
        env.reset(seed=seed)
        rows.append(env._path.rows[0].copy())
    assert rows[0].tobytes() == rows[1].tobytes() and rows[0].tobytes() != rows[2].tobytes()


# ----------------------------------------------------------------------------- knowledge, H drift
def test_nominal_knowledge_shows_the_nominal_parameters():
    kw = dict(randomize={"residual_momentum": 0.5, "max_torque": 0.5, "inertia": 0.1})
    drawn, _ = UnderactuatedPointingEnv(realism={"parameter_knowledge": "drawn"}, **kw).reset(seed=4)
    env = UnderactuatedPointingEnv(realism={"parameter_knowledge": "nominal"}, **kw)
    nominal, info = env.reset(seed=4)
    p = SpacecraftParams()
    np.testing.assert_allclose(nominal[OBS["inertia"]], 1.0)
    assert nominal[OBS["max_torque"]] == 1.0
    assert nominal[OBS["residual_momentum"]] == np.float32(p.residual_momentum / p.max_wheel_momentum)
    assert not np.allclose(drawn[OBS["inertia"]], 1.0)
    assert info["residual_momentum"] != p.residual_momentum  # the truth is still in info


def test_geometry_follows_h_and_a_lost_target_truncates():
    """A strong inertial torque turns H until the target leaves the admissible band: flagged, then truncated."""
    target = UnderactuatedPointingEnv().reset(seed=0)[1]["target"]
    tau = tuple(4e-3 * target)  # turns H towards the target: its elevation alpha grows past 90 - lambda = 70 deg
    env = UnderactuatedPointingEnv(realism={"external_torque_inertial_nm": tau})
    obs, info = env.reset(seed=0)
    h0 = info["momentum_inertial"].copy()
    rest0 = env._task[0].copy()
    for k in range(2000):
        obs, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        np.testing.assert_allclose(info["momentum_inertial"], h0 + np.array(tau) * 0.5 * (k + 1), atol=1e-9)
        if trunc:
            break
    assert trunc and not info["target_admissible"] and not term
    assert not np.array_equal(env._task[0], rest0)  # rest attitudes were recomputed on the way


# ----------------------------------------------------------------------------- the registered variant
def test_realistic_variant_is_registered_and_runs():
    assert REALISTIC_ID in ssap_env.ENV_IDS
    env = gym.make(REALISTIC_ID)
    assert env.unwrapped.scenario.realism_knobs == PRESETS["realistic"]
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    for key in ("measured_attitude", "measured_rates", "gyro_bias", "momentum_inertial", "target_admissible"):
        assert key in info
    venv = gym.make_vec(REALISTIC_ID, num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    *_, vinfo = venv.step(np.zeros((4, 2)))
    assert vinfo["measured_rates"].shape == (4, 3)


def test_analytic_policy_still_succeeds_on_the_realistic_variant_hardware():
    """Smoke: the paper's law through the realistic hardware (ideal sensors) reaches 1 deg."""
    from baselines.policies.analytic import AnalyticPolicy

    real = PRESETS["realistic"].replace(star_tracker_noise_arcsec=0.0, gyro_noise_rad_s_sqrt_hz=0.0,
                                        gyro_bias_rad_s=0.0, gyro_bias_walk_rad_s_sqrt_s=0.0, sensor_delay_s=0.0)
    env = UnderactuatedPointingEnv(realism=real)
    policy = AnalyticPolicy(env)
    obs, info = env.reset(seed=1)
    best = math.inf
    for _ in range(2400):
        action, _ = policy.predict(obs, deterministic=True)
        obs, r, term, trunc, info = env.step(action)
        best = min(best, info["attitude_error_deg"])
        if term or trunc:
            break
    assert best < 1.0


# ----------------------------------------------------------------------------- per-wheel knobs
PER_WHEEL = {"friction_coulomb_nm": 1e-4, "friction_viscous_nms_rad": 2e-7, "friction_linear_speed_rad_s": 2e-4,
             "friction_static_nm": 3e-4, "friction_stribeck_speed_rad_s": 0.4, "max_wheel_speed_rpm": 30_000.0,
             "torque_noise_nm": 1e-4, "fault_torque_fraction": 0.3, "fault_duration_s": 5.0}


@pytest.mark.parametrize("knob", sorted(PER_WHEEL))
def test_a_pair_of_equal_values_is_the_one_value(knob):
    v = PER_WHEEL[knob]
    one, pair = Realism(**{knob: v}), Realism(**{knob: (v, v)})
    assert one == pair and getattr(pair, knob) == v
    assert Realism(**{knob: [v, 2 * v]}) == Realism(**{knob: (v, 2 * v)})  # a list, a tuple or an array
    assert getattr(Realism(**{knob: np.array([v, 2 * v])}), knob) == (v, 2 * v)


@pytest.mark.parametrize("knob, rows", [
    ("friction_coulomb_nm", ["friction_coulomb"]), ("friction_viscous_nms_rad", ["friction_viscous"]),
    ("friction_static_nm", ["friction_static"]), ("max_wheel_speed_rpm", ["inv_max_wheel_speed"]),
])
def test_each_wheel_gets_its_own_value_in_the_row(knob, rows):
    base = {"friction_stribeck_speed_rad_s": 0.4} if knob == "friction_static_nm" else {}
    v = PER_WHEEL[knob]
    row = Realism(**base, **{knob: (v, 2 * v)}).draw_row(np.random.default_rng(0), SpacecraftParams(), 100.0)
    for name in rows:
        a, b = row[REALISM[name]]
        assert a != b and a != 0 and b != 0


def test_per_wheel_friction_slows_each_wheel_by_its_own_friction():
    """Coasting wheels at the same speed: each loses its own f_c T of momentum (viscous off, far from rest)."""
    env = UnderactuatedPointingEnv(realism={"friction_coulomb_nm": (1e-4, 4e-4)}, action_mode="torque")
    env.reset(seed=0)
    h0 = env._x[0, 7:9] + env.params.wheel_inertia * env._x[0, 4:6]
    for _ in range(10):
        env.step(np.zeros(2, dtype=np.float32))
    lost = np.abs(h0 - (env._x[0, 7:9] + env.params.wheel_inertia * env._x[0, 4:6]))
    np.testing.assert_allclose(lost, [1e-4 * 5.0, 4e-4 * 5.0], rtol=1e-9)


def test_a_pair_of_faults_faults_each_wheel():
    real = {"fault": ("torque_drop", "stuck"), "fault_window_s": (1.0, 1.0), "fault_torque_fraction": (0.2, 0.0),
            "fault_duration_s": (math.inf, 1.0)}
    env = UnderactuatedPointingEnv(realism=real, action_mode="torque", control_period=0.05)
    out = _steps(env, [[1.0, 1.0]] * 60)
    p = env.params
    effort = np.array([i["effort_abs"] for _, i in out[1:]])
    np.testing.assert_allclose(effort[:20, 0], p.max_torque * 0.05, rtol=1e-12)
    np.testing.assert_allclose(effort[21:, 0], 0.2 * p.max_torque * 0.05, rtol=1e-12)  # e1: dropped for good
    h2 = np.array([i["wheel_momentum"][1] for _, i in out])
    np.testing.assert_allclose(h2[21:41], h2[20], atol=1e-12)  # e2 stuck for 1 s from t = 1 s
    assert abs(h2[45] - h2[41]) > 1e-4
    assert not out[20][1]["fault_active"] and out[21][1]["fault_active"] and out[50][1]["fault_active"]


def _stribeck_slope(fc, fs, beta, band):
    """Steepest slope of Basilisk's Stribeck friction (viscous off) outside |Omega| < band, N m s/rad, x = Omega/beta:
    hump sqrt(e) (f_s - f_c) (1 - x^2) exp(-x^2/2) / beta, smoothed Coulomb 10 f_c (1 - tanh^2(10 x)) / beta."""
    x = np.linspace(band / beta, band / beta + 10.0, 2001)
    hump = math.sqrt(math.e) * abs(fs - fc) * np.max(np.abs((1.0 - x * x) * np.exp(-x * x / 2.0))) / beta
    return hump + 10.0 * fc * (1.0 - math.tanh(10.0 * band / beta) ** 2) / beta


def test_the_widened_band_keeps_any_stribeck_law_resolved_by_the_step():
    """The band 2 max(f_c, f_s) dt / Jw leaves outside it a slope under 0.67 Jw / dt for every f_c, f_s >= f_c and
    beta (RK4 is stable below 2.78 Jw / dt), so the env needs no limit on the Stribeck speed."""
    p = SpacecraftParams()
    worst = 0.0
    for fc in np.geomspace(1e-6, 1e-2, 9):
        for ratio in (1.0, 1.5, 3.0, 10.0, 100.0):
            for beta in np.geomspace(1e-5, 1e3, 80):
                r = Realism(friction_coulomb_nm=fc, friction_static_nm=fc * ratio, friction_stribeck_speed_rad_s=beta)
                band = r.draw_row(np.random.default_rng(0), p, 100.0)[REALISM.at("friction_linear_speed")]
                worst = max(worst, _stribeck_slope(fc, fc * ratio, beta, band) * p.integration_step / p.wheel_inertia)
    assert 0.5 < worst < 0.7


def test_stribeck_latch_is_carried_across_steps_and_reset():
    """A wheel starting at rest latches the Stribeck branch while a torque between f_c and f_s speeds it up; the
    env keeps the latch from step to step, and a reset clears it."""
    kw = {"friction_coulomb_nm": 2e-4, "friction_static_nm": 1e-3, "friction_stribeck_speed_rad_s": 1.0}
    real = UnderactuatedPointingEnv(realism=kw, action_mode="torque")
    real.reset(seed=0)
    real._x[0, 7:9] = 0.0  # both wheels at rest relative to the body
    real.step(np.full(2, 0.01, dtype=np.float32))
    assert real._path.latch[0].tolist() == [1.0, 1.0]
    real.reset(seed=0)
    assert real._path.latch[0].tolist() == [0.0, 0.0]


# ----------------------------------------------------------------------------- bad input
BAD = [
    ({"star_tracker_noise_arcsec": -1.0}, ValueError, ["star_tracker_noise_arcsec", "-1.0", "[0, inf]"]),
    ({"gyro_noise_rad_s_sqrt_hz": math.nan}, ValueError, ["gyro_noise_rad_s_sqrt_hz", "nan", "[0, inf]"]),
    ({"sensor_delay_s": 0.07}, ValueError, ["sensor_delay_s", "0.07", "multiple", "0.05"]),
    ({"command_delay_s": 0.12}, ValueError, ["command_delay_s", "0.12", "multiple"]),
    ({"friction_coulomb_nm": 0.06}, ValueError, ["friction_coulomb_nm", "0.06", "hold", "allowed range"]),
    ({"friction_viscous_nms_rad": 1e-4}, ValueError, ["friction_viscous_nms_rad", "0.0001", "allowed range"]),
    ({"max_wheel_speed_rpm": 5000.0}, ValueError, ["max_wheel_speed_rpm", "5000", "allowed range"]),
    ({"fault": "torque_drop", "fault_window_s": (100.0, 2000.0)}, ValueError,
     ["fault_window_s", "2000", "time_limit = 1500"]),
    ({"fault": "torque_drop", "fault_window_s": (-5.0, 10.0)}, ValueError, ["fault_window_s", "-5", "0 <= start"]),
    ({"fault": "broken"}, ValueError, ["fault", "broken", "stuck", "torque_drop"]),
    ({"fault_torque_fraction": 1.5}, ValueError, ["fault_torque_fraction", "1.5", "[0, 1)"]),
    ({"fault_wheel": 2}, ValueError, ["fault_wheel", "2", "0 (e1), 1 (e2)"]),
    ({"parameter_knowledge": "exact"}, ValueError, ["parameter_knowledge", "exact", "nominal"]),
    ({"star_tracker_noise": 5.0}, TypeError, ["star_tracker_noise", "did you mean 'star_tracker_noise_arcsec'"]),
    ({"external_torque_body_nm": (1.0, 2.0)}, ValueError, ["external_torque_body_nm", "three finite numbers"]),
    ("realistc", ValueError, ["realistc", "ideal", "realistic"]),
    # per-wheel forms: one number or a pair (e1, e2)
    ({"friction_coulomb_nm": (1e-4, 2e-4, 3e-4)}, ValueError, ["friction_coulomb_nm", "pair (e1, e2)", "3 values"]),
    ({"friction_viscous_nms_rad": (1e-7, -1e-7)}, ValueError, ["friction_viscous_nms_rad", "[0, inf)", "-1e-07"]),
    ({"torque_noise_nm": (1e-4, math.nan)}, ValueError, ["torque_noise_nm", "nan", "pair (e1, e2)"]),
    ({"friction_coulomb_nm": "1e-4"}, TypeError, ["friction_coulomb_nm", "'1e-4'", "a number in [0, inf) N m"]),
    ({"friction_linear_speed_rad_s": (1e-4, 0.0)}, ValueError, ["friction_linear_speed_rad_s", "(0, inf)"]),
    ({"max_wheel_speed_rpm": (30_000.0, 5000.0)}, ValueError, ["max_wheel_speed_rpm", "5000", "(wheel e2)",
                                                               "allowed range"]),
    ({"friction_coulomb_nm": (1e-4, 0.06)}, ValueError, ["friction_coulomb_nm = 0.06", "(wheel e2)", "allowed range"]),
    ({"fault_torque_fraction": (0.5, 1.0)}, ValueError, ["fault_torque_fraction", "[0, 1)", "pair (e1, e2)"]),
    ({"fault": ("stuck", "broken")}, ValueError, ["fault", "'broken'", "pair (e1, e2)"]),
    ({"fault": ("stuck", "none"), "fault_wheel": 1}, ValueError, ["fault_wheel", "None", "pair"]),
    ({"friction_stribeck_speed_rad_s": 0.5, "friction_coulomb_nm": 2e-4, "friction_static_nm": 1e-4}, ValueError,
     ["friction_static_nm", ">= friction_coulomb_nm", "Stribeck"]),
]


@pytest.mark.parametrize("realism, error, names", BAD, ids=[str(b[0])[:40] for b in BAD])
def test_bad_realism_is_named(realism, error, names):
    with pytest.raises(error) as exc:
        UnderactuatedPointingEnv(realism=realism)
    for name in names:
        assert name in str(exc.value), (name, str(exc.value))
    with pytest.raises(error):
        UnderactuatedPointingVectorEnv(2, realism=realism)


def test_fault_window_is_checked_against_the_time_limit():
    UnderactuatedPointingEnv(realism={"fault": "stuck", "fault_window_s": (0.0, 100.0)}, time_limit=100.0)
    with pytest.raises(ValueError, match="time_limit = 50"):
        UnderactuatedPointingEnv(realism={"fault": "stuck", "fault_window_s": (0.0, 100.0)}, time_limit=50.0)


def test_compiled_geometry_matches_rest_attitudes(rng):
    """ssap_env.realism.geometry recomputes exactly what geometry.rest_attitudes gives for the current H."""
    from ssap_env.geometry import rest_attitudes, sample_admissible_targets, sensor_angles
    from ssap_env.initial_states import shoemake_quaternions
    from ssap_env.layout import TASK
    from ssap_env.realism.geometry import follow_momentum

    n = 200
    sigma = np.array([math.cos(0.4), math.sin(0.4) * 0.3, math.sin(0.4)])
    sigma /= np.linalg.norm(sigma)
    p = np.tile(SpacecraftParams().as_row(), (n, 1))
    x = np.zeros((n, 9))
    x[:, 0:4] = shoemake_quaternions(rng.random((n, 3)))
    x[:, 4:7] = rng.uniform(-0.05, 0.05, (n, 3))
    x[:, 7:9] = rng.uniform(-0.8, 0.8, (n, 2))
    from ssap_env.dynamics import total_momentum_inertial

    h_n = total_momentum_inertial(x, p)
    tau = np.stack([sample_admissible_targets(rng, sigma, h_n[i], 1)[0] for i in range(n)])
    tau[:20] = h_n[:20] / np.linalg.norm(h_n[:20], axis=1, keepdims=True)  # tau along H: not admissible here
    task = np.zeros((n, TASK.size))
    got_h = np.zeros((n, 3))
    adm = np.zeros(n, dtype=bool)
    lam, eta = sensor_angles(sigma)
    follow_momentum(x, p, float(lam), float(eta), tau, True, task, got_h, adm)
    np.testing.assert_allclose(got_h, h_n, rtol=0, atol=1e-15)
    assert not adm[:20].any() and adm[20:].all()
    geo = rest_attitudes(sigma, h_n[20:], tau[20:])
    np.testing.assert_allclose(task[20:, TASK["c_in"]], geo.c_in.reshape(-1, 9), atol=1e-14)
    np.testing.assert_allclose(task[20:, TASK["rest_attitudes"]], geo.quat.reshape(-1, 8), atol=1e-12)
    tau_i = task[20:, TASK["target"]]
    np.testing.assert_allclose(tau_i[:, 0], np.cos(geo.alpha), atol=1e-15)
    np.testing.assert_allclose(tau_i[:, 2], np.sin(geo.alpha), atol=1e-15)
