"""ssap_env.layout: every packed row named once, and everything derived from it agrees with the kernel."""

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.info import single_step_info
from ssap_env.layout import (
    OBS,
    PARAMS,
    REWARD_TERMS,
    STATE,
    TASK,
    TERMS,
    Field,
    Layout,
    decode_observation,
)
from ssap_env.params import SpacecraftParams

#: UnderactuatedPointing-v0's published observation: (name, first index, width). Shipped agents
#: read these positions; a change here is a new env version, not an edit.
V0_OBSERVATION = [
    ("c_ib", 0, 9), ("rates", 9, 3), ("wheel_momentum", 12, 2), ("sensor_axis", 14, 3), ("target", 17, 3),
    ("momentum_direction", 20, 3), ("attitude_error", 23, 1), ("pointing_error", 24, 1), ("inertia", 25, 3),
    ("residual_momentum", 28, 1), ("max_torque", 29, 1),
]


def test_v0_observation_layout_is_frozen():
    assert [(f.name, OBS.at(f.name), f.size) for f in OBS.fields] == V0_OBSERVATION
    assert OBS.size == 30


@pytest.mark.parametrize("layout", [STATE, PARAMS, TASK, TERMS, OBS], ids=lambda lay: lay.title)
def test_fields_tile_the_row(layout):
    covered = np.zeros(layout.size, dtype=int)
    for f in layout.fields:
        covered[layout[f.name]] += 1
    assert (covered == 1).all()


def test_duplicate_field_is_refused():
    with pytest.raises(ValueError, match="declared twice"):
        Layout("x", [Field("a", 1, ""), Field("a", 2, "")])
    with pytest.raises(KeyError, match="no field 'b'"):
        Layout("x", [Field("a", 1, "")]).at("b")


def test_manual_table_and_bounds_come_from_the_layout():
    assert OBS.markdown().replace("\n", "\n    ") in UnderactuatedPointingEnv.__doc__
    env = gym.make("UnderactuatedPointing-v0")
    low, high = OBS.bounds(np.float32)
    np.testing.assert_array_equal(env.observation_space.low, low)
    np.testing.assert_array_equal(env.observation_space.high, high)


def test_parameter_row_by_name():
    p = SpacecraftParams(inertia=(11.0, 9.5, 8.5), max_torque=0.07)
    row = PARAMS.unpack(p.as_row())
    assert tuple(row["inertia"]) == p.inertia and row["max_torque"] == 0.07
    assert row["inv_max_torque"] == 1.0 / 0.07


def test_decode_observation_recovers_the_true_state(rng):
    env = gym.make("UnderactuatedPointingRandomized-v0")
    obs, info = env.reset(seed=3)
    for _ in range(5):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
    o = decode_observation(obs[None], env.unwrapped.scenario.observation_scales)
    state = env.unwrapped.state
    np.testing.assert_allclose(o.rates[0], state[STATE["rates"]], atol=1e-7)
    np.testing.assert_allclose(o.wheel_momentum[0], state[STATE["wheel_momentum"]], atol=1e-6)
    assert o.attitude_error[0] == pytest.approx(np.radians(info["attitude_error_deg"]), rel=1e-6)
    np.testing.assert_allclose(o.inertia[0], env.unwrapped.params.inertia, rtol=1e-6)
    assert o.max_torque[0] == pytest.approx(env.unwrapped.params.max_torque, rel=1e-6)
    with pytest.raises(ValueError, match="shape"):
        decode_observation(obs, env.unwrapped.scenario.observation_scales)


def test_reward_terms_sum_to_the_reward_and_reach_info():
    env = gym.make("UnderactuatedPointing-v0", effort_weight=0.3)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.4, -0.2], dtype=np.float32))
    assert sum(info[k] for k in REWARD_TERMS) == pytest.approx(reward, abs=1e-12)
    assert set(REWARD_TERMS) <= set(TERMS.names)
    terms = np.zeros(TERMS.size)
    terms[TERMS.at("is_success")] = 1.0
    built = single_step_info(terms, False, 0.0, np.zeros(STATE.size))
    assert built["is_success"] is True and isinstance(built["reward_time"], float)


def test_unknown_action_mode_code_is_refused_by_the_kernel():
    """The mode dispatch is explicit: a code outside MODES changes nothing and says so (not momentum mode)."""
    from ssap_env.transition import UNKNOWN_MODE, step_kernel

    env = gym.make("UnderactuatedPointing-v0").unwrapped
    env.reset(seed=0)
    before = env._x.copy()
    bad = step_kernel()(env._x, np.zeros((1, 2)), 7, env._p, env._task, env.scenario.reward_config,
                        env.scenario.n_substeps, env._obs, env._terms, env._clip)
    assert bad == UNKNOWN_MODE
    np.testing.assert_array_equal(env._x, before)
