"""What the three recipes of docs/extending.md promise, checked for every entry that exists (and so for a new one).

1. a baseline policy: one class and a ``register`` call, in a module of its own, gets a row in the comparison;
2. an observation layout: space, bounds and manual follow from ``ssap_env.layout``; the standard entries are v0's
   bit for bit; the extra entries are written, finite and in bounds, on the ideal and the realistic path;
3. a disturbance: every entry of the realism row is written by some knob, and every disturbance knob makes the
   geometry follow H and moves the inertial angular momentum.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ssap_env  # noqa: F401  (registers the ids)
from baselines import policies
from ssap_env.dynamics import total_momentum_inertial
from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.layout import OBS, OBSERVATIONS
from ssap_env.params import SpacecraftParams
from ssap_env.realism import REALISM, Realism

ROOT = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- 1. a baseline policy
def test_recipes_page_names_the_tests_that_back_it() -> None:
    page = (ROOT / "docs" / "extending.md").read_text()
    for name in ("test_a_policy_in_its_own_module_gets_a_row_in_the_comparison",
                 "test_every_observation_layout_is_complete", "test_every_disturbance_moves_h"):
        assert name in page and name in globals(), name


def test_a_policy_in_its_own_module_gets_a_row_in_the_comparison(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "my_policies.py").write_text(textwrap.dedent('''
        import numpy as np
        from baselines.policies import register


        class Hold:
            def __init__(self, env):
                pass

            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                obs = np.asarray(observation)
                return np.zeros((*obs.shape[:-1], 2), np.float32), None


        register("hold", Hold, description="holds the wheels")
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    from training import compare

    try:
        out = tmp_path / "out"
        assert compare.main(["--episodes", "2", "--policies", "analytic", "my_policies:hold", "--agents",
                             "--no-optimal", "--quiet", "--out", str(out)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert list(summary["policies"]) == ["analytic", "hold"]
        with pytest.raises(SystemExit):  # a module that is not there is named
            compare.main(["--episodes", "1", "--policies", "no_such_module:hold", "--agents", "--out", str(out)])
    finally:
        policies._REGISTRY.pop("hold", None)
        sys.modules.pop("my_policies", None)


# ---------------------------------------------------------------- 2. an observation layout
def _rollout(observation: str, realism: Any, steps: int = 40) -> list[np.ndarray]:
    env = UnderactuatedPointingEnv(observation=observation, action_mode="momentum", realism=realism)
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(2)
    seen = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, 2))
        seen.append(obs)
    return seen


@pytest.mark.parametrize("realism", [None, "realistic"])
@pytest.mark.parametrize("observation", sorted(OBSERVATIONS))
def test_every_observation_layout_is_complete(observation: str, realism: Any) -> None:
    layout = OBSERVATIONS[observation]
    assert layout.fields[:len(OBS.fields)] == OBS.fields
    env = gym.make("UnderactuatedPointing-v0", observation=observation, realism=realism)
    low, high = layout.bounds()
    assert env.observation_space.shape == (layout.size,)
    np.testing.assert_array_equal(env.observation_space.low, low)
    np.testing.assert_array_equal(env.observation_space.high, high)
    vec = gym.make_vec("UnderactuatedPointing-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       observation=observation, realism=realism)
    assert vec.single_observation_space.shape == (layout.size,)
    manual = UnderactuatedPointingEnv.__doc__ or ""
    for f in layout.fields:
        assert f.doc in manual, f"{observation}: the manual lacks {f.name}"
    seen = np.array(_rollout(observation, realism))
    standard = np.array(_rollout("standard", realism))
    np.testing.assert_array_equal(seen[:, :OBS.size], standard)  # v0's entries, bit for bit
    extra = seen[:, OBS.size:]
    assert np.all(np.isfinite(extra)) and np.all(extra >= low[OBS.size:]) and np.all(extra <= high[OBS.size:])
    if extra.shape[1]:  # written, not left as the buffer was: they move with the state
        assert np.any(extra != 0.0) and np.any(np.diff(extra, axis=0) != 0.0)


# ---------------------------------------------------------------- 3. a disturbance
#: a value for every knob that writes the realism row (the test names the row entries no knob writes)
ROW_SAMPLES: dict[str, Any] = {
    "friction_coulomb_nm": 1e-4, "friction_viscous_nms_rad": 1e-7, "max_wheel_speed_rpm": 30_000.0,
    "friction_static_nm": 2e-4, "friction_stribeck_speed_rad_s": 0.5,
    "external_torque_body_nm": (1e-5, 0.0, 0.0), "external_torque_inertial_nm": (0.0, 1e-5, 0.0),
    "gravity_gradient_altitude_km": 500.0, "fault": "torque_drop", "fault_torque_fraction": 0.5,
}
#: every disturbance (external torque) knob, with a value to fly it at
DISTURBANCE_SAMPLES: dict[str, Any] = {
    "external_torque_body_nm": (2e-5, -1e-5, 1e-5),
    "external_torque_inertial_nm": (1e-5, 2e-5, 0.0),
    "gravity_gradient_altitude_km": 400.0,
}


def test_every_realism_row_entry_is_written_by_a_knob() -> None:
    params = SpacecraftParams()
    row = Realism(**ROW_SAMPLES).draw_row(np.random.default_rng(0), params, 1500.0)
    default = Realism().draw_row(np.random.default_rng(0), params, 1500.0)
    unwritten = [f.name for f in REALISM.fields if np.array_equal(row[REALISM[f.name]], default[REALISM[f.name]])
                 and f.name not in ("friction_linear_speed", "fault_end")]  # default on; inf for a torque drop
    assert not unwritten, f"no knob of ROW_SAMPLES writes {unwritten}: add the new knob to ROW_SAMPLES"


@pytest.mark.parametrize("knob", sorted(DISTURBANCE_SAMPLES))
def test_every_disturbance_moves_h(knob: str) -> None:
    realism = Realism(**{knob: DISTURBANCE_SAMPLES[knob]})
    assert not realism.is_ideal and realism.changes_momentum
    env = UnderactuatedPointingEnv(realism=realism, action_mode="torque", control_period=0.5)
    env.reset(seed=4)
    p = env.params.as_row()[None]
    h0 = total_momentum_inertial(env.state[None], p)[0]
    for _ in range(40):  # free motion: the wheels hold, only the disturbance changes H_N
        env.step(np.zeros(2))
    drift = np.linalg.norm(total_momentum_inertial(env.state[None], p)[0] - h0)
    assert drift > 1e-7, f"{knob}: H_N moved by {drift:.3g} N m s in 20 s"
    ideal = UnderactuatedPointingEnv(action_mode="torque", control_period=0.5)
    ideal.reset(seed=4)
    h0 = total_momentum_inertial(ideal.state[None], p)[0]
    for _ in range(40):
        ideal.step(np.zeros(2))
    assert np.linalg.norm(total_momentum_inertial(ideal.state[None], p)[0] - h0) < 1e-9  # without it, none
