"""Property-based fuzz of the env: random parameters, states and action sequences.

Short version in the default suite; ``-m slow`` runs the long one (10^6 env steps).
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ssap_env.dynamics import total_momentum_inertial
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.params import SpacecraftParams

params_strategy = st.builds(
    lambda j1, j2, j3, g, h0, hmax: SpacecraftParams(inertia=(j1, j2, j3), max_torque=g, residual_momentum=h0 * hmax,
                                                     max_wheel_momentum=hmax),
    st.floats(6.0, 12.0), st.floats(6.0, 12.0), st.floats(6.0, 12.0), st.floats(1e-3, 0.2),
    st.floats(1e-3, 0.95), st.floats(0.5, 4.0),
)


def _run(params, seed, mode, steps):
    env = UnderactuatedPointingEnv(params=params, action_mode=mode, target="random")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    h_start = np.linalg.norm(total_momentum_inertial(env.state, params.as_row()))
    for _ in range(steps):
        a = rng.uniform(-1.5, 1.5, 2)  # also outside [-1, 1]: clipped and flagged
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs), obs
        assert np.isfinite(r)
        assert all(np.all(np.isfinite(v)) for v in info.values() if isinstance(v, (float, np.ndarray)))
        if term:
            obs, _ = env.reset()
            h_start = np.linalg.norm(total_momentum_inertial(env.state, params.as_row()))
    h_end = np.linalg.norm(total_momentum_inertial(env.state, params.as_row()))
    # RK4 conserves |H| only to its truncation error; with up to 4x the paper's torque on a
    # lighter body that reaches ~1e-9 (see test_momentum_drift_is_rk4_truncation_error)
    assert abs(h_end - h_start) <= 1e-7 * h_start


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
