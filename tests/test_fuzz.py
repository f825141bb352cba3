"""Property-based fuzz of the env: random parameters, states and action sequences.

Short version in the default suite (10^4 env steps); ``-m slow`` runs the long one (10^6), and 10^6 more
steps on the realistic path with random realism knobs (``realism_fuzz``).
``python -m ssap_env.tools.reliability`` reports the same checks as figures.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ssap_env.dynamics import total_momentum_inertial
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.params import SpacecraftParams
from ssap_env.tools.reliability import Episode, realism_fuzz, run_episode

params_strategy = st.builds(
    lambda j1, j2, j3, g, h0, hmax: SpacecraftParams(inertia=(j1, j2, j3), max_torque=g, residual_momentum=h0 * hmax,
                                                     max_wheel_momentum=hmax),
    st.floats(6.0, 12.0), st.floats(6.0, 12.0), st.floats(6.0, 12.0), st.floats(1e-3, 0.2),
    st.floats(1e-3, 0.95), st.floats(0.5, 4.0),
)


def _run(params, seed, mode, steps):
    rng = np.random.default_rng(seed)
    ep = Episode(params, mode, {"attitude": rng.normal(size=4),
                                "wheel_momentum": rng.uniform(-1, 1, 2) * params.max_wheel_momentum},
                 seed, rng.uniform(-1.5, 1.5, (steps, 2)))  # also outside [-1, 1]: clipped and flagged
    nonfinite, outside, drift = run_episode(ep)
    assert nonfinite == 0 and outside == 0
    # RK4 keeps |H| only to its truncation error, which grows with the tumble rate (8e-8 worst over the
    # 10^6 steps of `python -m ssap_env.tools.reliability`, more at the corners of the ranges). Above 1e-8,
    # check that it is truncation error: it must shrink at least 8x (4th order: 16x) at half the step.
    assert drift <= 1e-6
    if drift > 1e-8:
        assert run_episode(ep, params.integration_step / 2)[2] < drift / 8


def test_momentum_drift_is_rk4_truncation_error():
    """The fuzz's worst |H| drift shrinks as dt^4 when the integration step is halved."""
    drifts = []
    for dt in (0.05, 0.025, 0.0125):
        p = SpacecraftParams(inertia=(6.0, 6.0, 6.0), max_torque=0.1875, residual_momentum=0.5,
                             max_wheel_momentum=1.0, integration_step=dt)
        env = UnderactuatedPointingEnv(params=p, action_mode="momentum", target="random")
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        h0 = np.linalg.norm(total_momentum_inertial(env.state, p.as_row()))
        for _ in range(250):
            env.step(rng.uniform(-1.5, 1.5, 2))
        drifts.append(abs(np.linalg.norm(total_momentum_inertial(env.state, p.as_row())) - h0) / h0)
    assert drifts[0] > 0
    assert drifts[1] < drifts[0] / 8 and drifts[2] < drifts[1] / 8


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=params_strategy, seed=st.integers(0, 2**31 - 1), mode=st.sampled_from(["momentum", "torque"]))
def test_fuzz_short(params, seed, mode):
    _run(params, seed, mode, 250)


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=params_strategy, seed=st.integers(0, 2**31 - 1), mode=st.sampled_from(["momentum", "torque"]))
def test_fuzz_long(params, seed, mode):
    _run(params, seed, mode, 2500)


def test_fuzz_short_with_realism():
    """2 x 10^4 realistic-path steps, random knobs (per-wheel friction, Stribeck, faults, delays, noise)."""
    report = realism_fuzz(20_000, seed=1)
    assert report.steps == 20_000 and report.nonfinite == 0 and report.outside_space == 0


@pytest.mark.slow
def test_fuzz_long_with_realism():
    """10^6 realistic-path steps of the vector env in 40 batches, each with its own random parameters and realism
    knobs: no non-finite value, every observation inside the observation space."""
    report = realism_fuzz(10**6, seed=0)
    assert report.steps == 10**6 and report.episodes > 0
    assert report.nonfinite == 0 and report.outside_space == 0


def test_reliability_command_counts_no_failures(capsys):
    """The figures' command on a small budget: every count zero, drift within RK4 accuracy."""
    from ssap_env.tools.reliability import fuzz, long_horizon_drift, main

    report = fuzz(3000, seed=1, episode_steps=1000)
    assert (report.steps, report.episodes, report.nonfinite, report.outside_space) == (3000, 3, 0, 0)
    assert report.worst_momentum_drift < 1e-7
    drift = long_horizon_drift(2000.0)
    assert drift["momentum_drift"] <= 1e-10 and drift["quaternion_norm_error"] <= 1e-12  # the 100,000 s targets
    main(["--fuzz-steps", "500", "--horizon", "1000", "--realism-fuzz-steps", "2000"])
    out = capsys.readouterr().out
    assert "fuzz: 500 env steps" in out and "non-finite 0, outside the observation space 0" in out
    assert "realism fuzz: 2,000 env steps" in out and out.count("non-finite 0, outside the observation space 0") == 2
