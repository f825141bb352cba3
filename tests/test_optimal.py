"""Minimum-time maneuvers (baselines.optimal): an analytic bang-bang case, the paper's starts, env replay."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the env ids)
from baselines.optimal.solve import (
    PAPER_ANGLE_DEG,
    PAPER_RATE_DEG_S,
    OptimalOptions,
    criterion_errors,
    replay,
    solve_min_time,
    solve_to_attitude,
)
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.params import SpacecraftParams

THETA = math.radians(30.0)


def _slew(options: OptimalOptions) -> tuple[float, float]:
    """Rest-to-rest rotation by THETA about body e1, H tiny and along e1; (t_opt, t_star)."""
    params = SpacecraftParams()
    h0 = 1e-6
    x0 = np.array([1.0, 0, 0, 0, 0, 0, 0, h0, 0])
    q_f = np.array([math.cos(THETA / 2), math.sin(THETA / 2), 0.0, 0.0])
    man = solve_to_attitude(x0, q_f, params, options)
    assert man.solves and all(s.status for s in man.solves)
    assert man.best is not None and man.best.ok, [s.status for s in man.solves]
    # About e1 with w = (w1, 0, 0) the gyroscopic term vanishes: (J1 - Jw) dw1/dt = -g1 (the wheel's own
    # inertia is not accelerated with the body: d/dt(h1 + Jw w1) = g1), so J_eff = J1 - Jw.
    j_eff = params.inertia[0] - params.wheel_inertia
    t_star = 2.0 * math.sqrt(THETA * j_eff / params.max_torque)
    xr = replay(x0, man.best, params)
    att, rate = criterion_errors(xr[-1], q_f)
    assert att < 1e-3 and rate < 1e-4
    return man.t_opt, t_star


def test_bang_bang_slew_with_wheel_1_only() -> None:
    t_opt, t_star = _slew(OptimalOptions(intervals=20, substeps=4, wheel2=False, refine=False))
    assert abs(t_opt - t_star) / t_star < 0.01


def test_both_wheels_not_slower_than_wheel_1() -> None:
    t1, t_star = _slew(OptimalOptions(intervals=20, substeps=4, wheel2=False, refine=False))
    t2, _ = _slew(OptimalOptions(intervals=20, substeps=4, wheel2=True, refine=False))
    assert t2 <= t1 * (1 + 1e-6)
    assert abs(t2 - t_star) / t_star < 0.01


def _paper_start(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, SpacecraftParams]:
    env = UnderactuatedPointingEnv()
    _, info = env.reset(seed=12345 + i)
    return env.state, info["target"], np.asarray(env.scenario.sigma_b), info["rest_attitudes"], env.params


def test_paper_start_faster_than_analytic_and_replays() -> None:
    x0, tau, sigma, rests, params = _paper_start(0)
    opts = OptimalOptions(intervals=30, substeps=4, refine=False, multistart=0)
    mans = solve_min_time(x0, tau, sigma, params, opts)
    assert [m.rest for m in mans] == [0, 1]
    for m in mans:
        assert m.best is not None and m.best.ok
        assert m.t_opt <= m.analytic_t_f
        xr = replay(x0, m.best, params)
        att, rate = criterion_errors(xr[-1], rests[m.rest])
        assert att < PAPER_ANGLE_DEG and rate < PAPER_RATE_DEG_S
        assert np.all(np.abs(m.best.g) <= params.max_torque * (1 + 1e-9))
        assert np.all(np.abs(xr[:, 7:9]) <= params.max_wheel_momentum)


@pytest.mark.slow  # end to end, > 10 s cold: the default suite keeps its budget
def test_replay_through_gym_env_meets_the_paper_criterion() -> None:
    x0, tau, sigma, rests, params = _paper_start(1)
    opts = OptimalOptions(intervals=30, substeps=16, refine=False, multistart=0)
    (m,) = solve_min_time(x0, tau, sigma, params, opts, rests=(1,))
    s = m.best
    assert s is not None and s.ok
    period = s.t / len(s.g)
    p = params.replace(integration_step=period / s.substeps)
    env = gym.make("UnderactuatedPointing-v0", action_mode="torque", control_period=period, params=p,
                   max_episode_steps=len(s.g) + 1)
    env.reset(options={"attitude": x0[0:4], "rates": x0[4:7], "wheel_momentum": x0[7:9], "target": tau})
    for k, g in enumerate(s.g):  # noqa: B007  (k is checked after the loop)
        _, _, terminated, truncated, info = env.step(g / params.max_torque)
        if terminated:
            break
    assert info["is_success"], (info["attitude_error_deg"], np.degrees(np.linalg.norm(info["rates"])))
    assert (k + 1) * period <= s.t + 1e-9


@pytest.mark.parametrize(("field", "value"), [("intervals", 2), ("substeps", 0), ("multistart", -1),
                                              ("tol", 0.5), ("max_cpu_time", -1.0)])
def test_bad_options_name_the_parameter(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        OptimalOptions(**{field: value})


def test_bad_state_is_rejected() -> None:
    with pytest.raises(ValueError, match="x0"):
        solve_to_attitude(np.zeros(9), np.array([1.0, 0, 0, 0]))
    with pytest.raises(ValueError, match="q_target"):
        solve_to_attitude(np.array([1.0, 0, 0, 0, 0, 0, 0, 0.1, 0]), np.array([2.0, 0, 0, 0]))


@pytest.mark.slow
def test_never_slower_than_the_analytic_law_on_paper_starts() -> None:
    for i in range(8):
        x0, tau, sigma, rests, params = _paper_start(i)
        mans = solve_min_time(x0, tau, sigma, params, OptimalOptions(), seed=i)
        for m in mans:
            assert m.best is not None and m.best.ok
            assert m.fine is not None and m.fine.t <= m.coarse.t * (1 + 1e-6)  # type: ignore[union-attr]
            if math.isfinite(m.analytic_t_f):
                assert m.t_opt <= m.analytic_t_f


@pytest.mark.slow
def test_wheel_limit_is_respected() -> None:
    x0, tau, sigma, rests, params = _paper_start(0)
    params = params.replace(max_wheel_momentum=1.0)
    for m in solve_min_time(x0, tau, sigma, params, OptimalOptions(multistart=2)):
        assert m.best is not None and m.best.ok
        xr = replay(x0, m.best, params)
        assert np.max(np.abs(xr[:, 7:9])) <= 1.0


@pytest.mark.slow  # end to end, > 10 s cold: the default suite keeps its budget
def test_cli_solves_at_another_wheel_limit_and_records_it(tmp_path, capsys) -> None:
    import json

    from baselines.optimal.ceiling import load_bound
    from baselines.optimal.cli import main
    from training.compare import initial_conditions

    with pytest.raises(SystemExit):
        main(["--starts", "1", "--out", str(tmp_path / "bad"), "--max-wheel-momentum", "0.5"])
    err = capsys.readouterr().err
    assert "--max-wheel-momentum" in err and "below max_wheel_momentum = 0.5" in err
    out = tmp_path / "h1"
    assert main(["--starts", "1", "--out", str(out), "--max-wheel-momentum", "1.0", "--multistart", "1",
                 "--no-refine"]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["meta"]["params"]["max_wheel_momentum"] == 1.0
    assert data["starts"][0]["peak_wheel_momentum"] <= 1.0 + 1e-9
    states, _ = initial_conditions(1, 12345, {})
    with pytest.raises(ValueError, match="other spacecraft parameters"):
        load_bound(out, states)
    assert np.isfinite(load_bound(out, states, SpacecraftParams(max_wheel_momentum=1.0)).t[0])
