"""The integrations people use: time limits through every maker, torchrl, SB3's make_vec_env, render, video.

torchrl and moviepy are optional (the ``torchrl`` and ``video`` extras): their tests are
skipped without them.
"""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ssap_env
from ssap_env import UnderactuatedPointingVectorEnv

ENV_ID = "UnderactuatedPointing-v0"
ZERO = np.zeros(2, dtype=np.float32)


def episode_length(env: gym.Env, limit: int = 100_000) -> tuple[int, dict]:
    """Steps until the episode ends under zero actions (which never succeed), and the last info."""
    env.reset(seed=0)
    for n in range(1, limit + 1):
        _, _, terminated, truncated, info = env.step(ZERO)
        assert not terminated
        if truncated:
            return n, info
    return limit + 1, info


def vector_episode_length(venv: gym.vector.VectorEnv, limit: int = 10_000) -> int:
    venv.reset(seed=0)
    actions = np.zeros((venv.num_envs, 2), dtype=np.float32)
    for n in range(1, limit + 1):
        _, _, terminated, truncated, _ = venv.step(actions)
        assert not terminated.any()
        if truncated.any():
            assert truncated.all()
            return n
    return limit + 1


# --------------------------------------------------------------------------- time limit

def test_default_id_truncates_at_3000_steps_as_before():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == 3000
    n, info = episode_length(env)
    assert n == 3000 and info["time"] == pytest.approx(1500.0)


@pytest.mark.parametrize("period, time_limit", [(0.1, None), (0.1, 50.0), (1.0, 7.0), (0.3, 50.0)])
def test_gym_make_truncates_at_time_limit_whatever_the_period(period, time_limit):
    kwargs = {"control_period": period} | ({} if time_limit is None else {"time_limit": time_limit})
    env = gym.make(ENV_ID, **kwargs)
    expected = math.ceil((time_limit or 1500.0) / period - 1e-9)
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == expected
    n, info = episode_length(env)
    assert n == expected
    assert info["time"] == pytest.approx(expected * period)
    assert info["time"] >= (time_limit or 1500.0) - 1e-6
    # the spec re-makes the same env, with the same limit (not doubled, not the registry's)
    again = gym.make(env.spec)
    assert again.spec.max_episode_steps == expected and episode_length(again)[0] == expected


@pytest.mark.parametrize("mode", ["sync", "async", "vector_entry_point"])
def test_make_vec_truncates_at_time_limit_in_every_mode(mode):
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, control_period=0.1, time_limit=5.0)
    try:
        assert vector_episode_length(venv) == 50
    finally:
        venv.close()


def test_make_vec_default_keywords_truncate_at_3000_steps():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    assert isinstance(venv, UnderactuatedPointingVectorEnv) and venv.max_episode_steps == 3000


def test_explicit_max_episode_steps_takes_precedence():
    # shorter or longer than time_limit / control_period = 5 steps
    for steps in (3, 8):
        env = gym.make(ENV_ID, control_period=1.0, time_limit=5.0, max_episode_steps=steps)
        assert env.spec.max_episode_steps == steps and episode_length(env)[0] == steps
        assert gym.make(env.spec).spec.max_episode_steps == steps
        venv = gym.make_vec(ENV_ID, num_envs=2, control_period=1.0, time_limit=5.0, max_episode_steps=steps)
        assert vector_episode_length(venv) == steps
        venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", control_period=1.0, time_limit=5.0,
                            max_episode_steps=steps)
        assert vector_episode_length(venv) == steps
    # -1: Gymnasium's "no TimeLimit"
    unlimited = gym.make(ENV_ID, control_period=1.0, time_limit=5.0, max_episode_steps=-1)
    assert unlimited.spec.max_episode_steps is None
    assert episode_length(unlimited, limit=20)[0] == 21


def test_entry_point_called_directly_is_time_limited():
    env = ssap_env.env.make_env(control_period=1.0, time_limit=4.0)
    assert isinstance(env, gym.wrappers.TimeLimit) and episode_length(env)[0] == 4


def test_bad_time_limit_is_named():
    for maker in (lambda **kw: gym.make(ENV_ID, **kw), lambda **kw: UnderactuatedPointingVectorEnv(2, **kw)):
        for bad in (0.1, float("nan"), float("inf"), "10"):
            with pytest.raises(ValueError, match=r"time_limit must be a finite time in s >= control_period = 0.5"):
                maker(time_limit=bad)


def test_sb3_make_vec_env_truncates_at_time_limit():
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(ENV_ID, n_envs=2, seed=0, env_kwargs={"control_period": 0.1, "time_limit": 50})
    venv.reset()
    lengths = []
    for n in range(1, 1000):
        _, _, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
        if dones.any():
            lengths.append(n)
            break
    assert lengths == [500] and dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] and info["episode"]["l"] == 500 and not info["is_success"]
        assert info["time"] == pytest.approx(50.0)
    venv.close()


def test_sb3_contrib_time_feature_reads_the_limit():
    time_feature = pytest.importorskip("sb3_contrib.common.wrappers.time_feature")
    wrapped = time_feature.TimeFeatureWrapper(gym.make(ENV_ID, control_period=0.1, time_limit=50))
    assert wrapped._max_steps == 500


def test_rl_zoo3_patched_time_limit_marks_truncation():
    pytest.importorskip("rl_zoo3")
    code = ("import rl_zoo3.gym_patches, gymnasium as gym, numpy as np, ssap_env\n"
            "env = gym.make('UnderactuatedPointing-v0', control_period=1.0, time_limit=3)\n"
            "env.reset(seed=0)\n"
            "out = [env.step(np.zeros(2, dtype=np.float32)) for _ in range(3)]\n"
            "print([o[3] for o in out], out[-1][4]['TimeLimit.truncated'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[-2] == "[False, False, True] True"


# --------------------------------------------------------------------------- keywords and vector env attributes

def test_unknown_keyword_uses_pythons_phrase_and_suggests():
    with pytest.raises(TypeError) as err:
        gym.make(ENV_ID, frameskip=4)
    assert "unexpected keyword argument 'frameskip'" in str(err.value)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'contol_period' \(contol_period=1.0, "
                                        r"did you mean 'control_period'\?\).*allowed: action_mode"):
        ssap_env.env.make_env(contol_period=1.0)
    with pytest.raises(TypeError, match=r"UnderactuatedPointingVectorEnv got an unexpected keyword argument 'foo'"):
        UnderactuatedPointingVectorEnv(2, foo=1)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, "SameStep"])
def test_vector_env_has_autoreset_mode_attribute(mode):
    venv = UnderactuatedPointingVectorEnv(2, autoreset_mode=mode)
    assert venv.autoreset_mode is AutoresetMode(mode) is venv.metadata["autoreset_mode"]


# --------------------------------------------------------------------------- torchrl

@pytest.fixture
def torchrl():
    torchrl = pytest.importorskip("torchrl")
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield torchrl
    torch.set_num_threads(threads)


def test_torchrl_gym_env(torchrl):
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(ENV_ID)
    check_env_specs(env)
    assert env.rollout(5)["next", "observation"].shape == (5, 30)
    # truncated after time_limit seconds: 10 steps of 0.1 s, twice
    env = GymEnv(ENV_ID, control_period=0.1, time_limit=1.0)
    td = env.rollout(20, break_when_any_done=False)
    truncated = td["next", "truncated"].squeeze(-1).tolist()
    assert truncated == ([False] * 9 + [True]) * 2
    assert not td["next", "terminated"].any()


def test_torchrl_gym_wrapper_single_env(torchrl):
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    env = GymWrapper(gym.make(ENV_ID, control_period=0.1, time_limit=1.0))
    check_env_specs(env)
    td = env.rollout(12, break_when_any_done=False)
    assert td["next", "truncated"].squeeze(-1).tolist() == [False] * 9 + [True] + [False] * 2


def test_torchrl_gym_wrapper_native_vector_env(torchrl):
    import torch
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    venv = gym.make_vec(ENV_ID, num_envs=3, autoreset_mode=AutoresetMode.SAME_STEP)
    assert isinstance(venv, UnderactuatedPointingVectorEnv)
    env = GymWrapper(venv)
    assert env.batch_size == (3,)
    check_env_specs(env)
    td = env.rollout(5)
    assert td["next", "observation"].shape == (3, 5, 30) and not td["next", "done"].any()
    # the info arrays are read too (torchrl registers an info reader for batched envs)
    assert td["next", "is_success"].dtype == torch.bool and td["next", "is_success"].shape == (3, 5)
    assert not td["next", "is_success"].any()


def test_torchrl_gym_wrapper_native_vector_env_across_episode_end(torchrl):
    from torchrl.envs import GymWrapper

    venv = gym.make_vec(ENV_ID, num_envs=3, autoreset_mode=AutoresetMode.SAME_STEP, control_period=0.1,
                        time_limit=1.0)
    td = GymWrapper(venv).rollout(15, break_when_any_done=False)
    truncated = td["next", "truncated"].squeeze(-1)
    assert truncated[:, 9].all() and truncated.sum() == 3


def test_torchrl_gym_wrapper_sync_vector_env(torchrl):
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", control_period=0.1, time_limit=1.0,
                        vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED})
    env = GymWrapper(venv)
    check_env_specs(env)
    td = env.rollout(15, break_when_any_done=False)
    truncated = td["next", "truncated"].squeeze(-1)
    assert truncated[:, 9].all() and truncated.sum() == 2


# --------------------------------------------------------------------------- render and video

def test_render_command_writes_the_readme_picture(tmp_path, capsys):
    from matplotlib.image import imread

    from ssap_env.render import main

    out = tmp_path / "sub" / "render.png"
    main(["--out", str(out), "--time", "2"])
    assert imread(out).shape[:2] == (400, 400)
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--out", str(out), "--time", "-1"])
    assert "--time must be in [0, 1500)" in capsys.readouterr().err


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make(ENV_ID, render_mode="rgb_array", time_limit=3.0)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True)
    n, _ = episode_length(env)
    env.close()
    assert n == 6
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
