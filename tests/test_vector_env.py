"""Native vector env: same physics as N single envs, autoreset modes, SB3 adapter."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ssap_env  # noqa: F401
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

ENV_ID = "UnderactuatedPointing-v0"


@pytest.mark.parametrize("num_envs", [3, 70])  # serial and parallel kernels
def test_vector_env_agrees_with_single_envs_bit_for_bit(num_envs):
    steps, max_steps = 12, 5  # episodes end (truncation) and autoreset inside the run
    venv = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        max_episode_steps=max_steps)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    singles = [gym.make(ENV_ID, max_episode_steps=max_steps) for _ in range(num_envs)]
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, num_envs, 2))
    vobs, _ = venv.reset(seed=10)
    sobs = np.stack([e.reset(seed=10 + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(vobs, sobs)
    done = np.zeros(num_envs, dtype=bool)
    ends = 0
    for k in range(steps):
        vobs, vr, vterm, vtrunc, _ = venv.step(actions[k])
        ends += int((vterm | vtrunc).sum())
        for i, e in enumerate(singles):
            if done[i]:
                o, _ = e.reset()
                r, term, trunc = 0.0, False, False
            else:
                o, r, term, trunc, _ = e.step(actions[k, i])
            np.testing.assert_array_equal(vobs[i], o)
            assert vr[i] == r and vterm[i] == term and vtrunc[i] == trunc
            done[i] = term or trunc
    assert ends == 2 * num_envs


def test_same_step_autoreset_returns_final_obs():
    venv = UnderactuatedPointingVectorEnv(4, max_episode_steps=3, autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=0)
    for _ in range(2):
        _, _, term, trunc, info = venv.step(np.zeros((4, 2)))
        assert not (term | trunc).any()
    obs, _, term, trunc, info = venv.step(np.zeros((4, 2)))
    assert trunc.all()
    assert "final_obs" in info and info["final_obs"][0].shape == (30,)
    assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is already the new episode's


def test_vector_env_bad_input():
    with pytest.raises(ValueError, match="num_envs"):
        UnderactuatedPointingVectorEnv(0)
    venv = UnderactuatedPointingVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="autoreset_mode"):
        UnderactuatedPointingVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)


def test_sb3_adapter_runs_and_reports_episode_ends():
    from stable_baselines3.common.vec_env import VecMonitor

    from ssap_env.sb3 import SB3VecEnv

    venv = VecMonitor(SB3VecEnv(4, seed=0, max_episode_steps=5))
    obs = venv.reset()
    assert obs.shape == (4, 30)
    for _ in range(5):
        obs, rew, dones, infos = venv.step(np.zeros((4, 2), dtype=np.float32))
    assert dones.all()
    assert all("terminal_observation" in i and i["TimeLimit.truncated"] and "episode" in i for i in infos)
    assert rew.dtype == np.float32


def test_final_obs_is_one_row_per_copy_when_every_copy_ends():
    """SB3 and torchrl index info["final_obs"] per copy: a 1-D object array even when all copies end together."""
    from gymnasium.vector import AutoresetMode

    from ssap_env import UnderactuatedPointingVectorEnv

    venv = UnderactuatedPointingVectorEnv(3, autoreset_mode=AutoresetMode.SAME_STEP, time_limit=1.0)
    venv.reset(seed=0)
    venv.step(np.zeros((3, 2)))
    _, _, _, trunc, info = venv.step(np.zeros((3, 2)))
    assert trunc.all()
    assert info["final_obs"].shape == (3,) and info["final_obs"][0].shape == (30,)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_returned_arrays_are_not_overwritten_by_later_steps(mode):
    """step() hands out views of per-step buffers: what a caller keeps stays as it was returned."""
    venv = UnderactuatedPointingVectorEnv(3, autoreset_mode=mode, time_limit=1.0)
    obs0, _ = venv.reset(seed=0)
    kept = [obs0.copy()]
    out = [obs0]
    for _ in range(5):  # episodes end every 2 steps: resets in between
        obs, reward, term, trunc, info = venv.step(np.full((3, 2), 0.3))
        out.append((obs, reward, info["reward_time"], info["attitude_error"]))
        kept.append((obs.copy(), reward.copy(), info["reward_time"].copy(), info["attitude_error"].copy()))
    np.testing.assert_array_equal(out[0], kept[0])
    for got, want in zip(out[1:], kept[1:], strict=True):
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
    # the ending step's reward is the episode's last reward, not the reset's zero
    assert (kept[2][1] != 0).all()


@pytest.mark.parametrize("num_envs", [3, 70])  # serial and parallel kernels
@pytest.mark.parametrize("env_id", [ENV_ID, "UnderactuatedPointingRealistic-v0"])
def test_vector_info_is_the_single_envs_info_across_resets(num_envs, env_id):
    """The kernel-written info columns and flags (ssap_env.vector_step), resets included, realistic path too."""
    from ssap_env.info import DEGREE_KEYS, FLAG_KEYS, VALUE_KEYS

    steps, max_steps = 9, 4
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        max_episode_steps=max_steps)
    singles = [gym.make(env_id, max_episode_steps=max_steps) for _ in range(num_envs)]
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.2, 1.2, (steps, num_envs, 2))  # some clipped
    venv.reset(seed=20)
    for i, e in enumerate(singles):
        e.reset(seed=20 + i)
    done = np.zeros(num_envs, dtype=bool)
    keys = ["time", "action_clipped", *DEGREE_KEYS, *FLAG_KEYS, *VALUE_KEYS]
    for k in range(steps):
        _, _, vterm, vtrunc, vinfo = venv.step(actions[k])
        for i, e in enumerate(singles):
            if done[i]:
                e.reset()
                term = trunc = False
                assert vinfo["time"][i] == 0.0 and not vterm[i] and not vtrunc[i]
            else:
                _, _, term, trunc, info = e.step(actions[k, i])
                for key in keys:
                    assert vinfo[key][i] == info[key], (key, i, k)
                np.testing.assert_array_equal(vinfo["effort_abs"][i], info["effort_abs"])
            done[i] = term or trunc
        assert all(vinfo["_" + key] is vinfo["_time"] for key in keys)
