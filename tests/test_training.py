"""Training side: CLI smoke runs (PPO, SAC, residual), resume, loading agents, residual wrappers, config errors."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import ssap_env  # noqa: F401
from baselines.policies.analytic import AnalyticPolicy
from ssap_env.layout import O_ATT
from ssap_env.sb3 import SB3VecEnv
from training.callbacks import TqdmProgress, progress_callback
from training.config import HYPERPARAMS_DIR, ConfigError, load_hyperparams, parse_env_kwargs, prepare, safe_literal
from training.envs import FixedStartsVecEnv
from training.loading import Agent, load_agent
from training.residual import ResidualActionWrapper, ResidualVecEnvWrapper, residual_action, zero_init_actor
from training.train import main

ENV_ID = "UnderactuatedPointing-v0"
ROOT = Path(__file__).resolve().parent.parent
# Short episodes (20 steps) keep evaluations and checkpoints cheap.
FAST = ["--env-kwargs", "time_limit:10", "--eval-episodes", "2", "--no-progress-bar"]

#: tiny hyperparameter files shared by the training tests
TINY = {algo: (ROOT / "tests" / "data" / f"tiny_{algo}.yml").read_text() for algo in ("ppo", "sac")}


def _hp(tmp_path: Path, algo: str, text: str | None = None) -> str:
    path = tmp_path / f"{algo}.yml"
    path.write_text(TINY[algo] if text is None else text)
    return str(path)


def _step_agent(agent: Agent, steps: int = 30) -> None:
    env = agent.make_env()
    obs, _ = env.reset(seed=5)
    for _ in range(steps):
        action, _ = agent.predict(obs)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    batch, _ = agent.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 2)


@pytest.mark.parametrize("algo, first, total", [("ppo", 256, 512), ("sac", 100, 200)])
def test_smoke_train_resume_and_load(tmp_path, algo, first, total):
    out = tmp_path / "run"
    common = ["--algo", algo, "--out", str(out), "--hyperparams", _hp(tmp_path, algo), "--seed", "3",
              "--eval-freq", str(first // 2), "--checkpoint-freq", str(first // 2), *FAST]
    card = main([*common, "--timesteps", str(first)])
    for name in ("model.zip", "vecnormalize.pkl", "card.json", "evaluations.npz", "best/best_model.zip",
                 "best/vecnormalize.pkl", f"checkpoints/ckpt_{first}_steps.zip"):
        assert (out / name).exists(), name
    if algo == "sac":
        assert (out / f"checkpoints/ckpt_replay_buffer_{first}_steps.pkl").exists()
        assert len(list(out.glob("checkpoints/ckpt_replay_buffer_*"))) == 1  # older buffers are pruned
    on_disk = json.loads((out / "card.json").read_text())
    assert on_disk["num_timesteps"] == card["num_timesteps"] == first
    # which env kernel the training ran, and why (the threads="auto" decision is recorded)
    kernel = card["env_kernel"]
    assert kernel["setting"] in ("auto", 1) and kernel["mode"] in ("serial", "parallel") and kernel["why"]
    assert on_disk["seed"] == 3 and on_disk["algo"] == algo and on_disk["env_kwargs"] == {"time_limit": 10}
    assert on_disk["command"].startswith("python -m training.train --algo " + algo)
    assert on_disk["git_commit"] and on_disk["hyperparams"]["policy_kwargs"] == "dict(net_arch=[16])"
    ev = on_disk["evaluation"]
    assert ev["n_episodes"] == 2 and 0 <= ev["success_rate"] <= 1 and ev["mean_episode_length"] <= 20
    assert on_disk["throughput"]["fps"] > 0 and 0 <= on_disk["throughput"]["env_step_fraction"] <= 1

    with pytest.raises(ConfigError, match="--resume"):  # no silent overwrite of a finished run
        main([*common, "--timesteps", str(total)])
    resumed = main([*common, "--timesteps", str(total), "--resume"])
    assert resumed["resumed_from"] == f"ckpt_{first}_steps.zip"
    assert resumed["num_timesteps"] == total  # continued from `first`, not restarted
    assert resumed["wall_time_s"] > card["wall_time_s"]  # includes the first invocation's
    assert (out / f"logs/progress_{first}.csv").exists()
    steps = np.load(out / "evaluations.npz")["timesteps"]
    assert steps[0] <= first < steps[-1]  # the evaluation history spans both invocations

    agent = load_agent(out)
    assert agent.model.num_timesteps == total and agent.vec_normalize is not None and agent.residual_scale is None
    _step_agent(agent)
    load_agent(out / "best")  # the best evaluation's model loads too


def test_residual_training_and_agent(tmp_path):
    out = tmp_path / "res"
    card = main(["--algo", "ppo", "--residual", "--out", str(out), "--hyperparams", _hp(tmp_path, "ppo"),
                 "--timesteps", "128", "--eval-freq", "64", *FAST])
    assert card["residual"] and card["residual_kwargs"] == {}
    agent = load_agent(out)
    assert agent.residual_scale == 0.2
    obs = SB3VecEnv(3, seed=8).reset()
    raw, _ = agent.model.predict(agent.vec_normalize.normalize_obs(obs), deterministic=True)
    analytic, _ = AnalyticPolicy(SB3VecEnv(1)).predict(obs)
    np.testing.assert_array_equal(agent.predict(obs)[0], residual_action(analytic, raw, 0.2))
    _step_agent(agent)


def test_untrained_residual_agent_is_the_analytic_policy():
    venv = SB3VecEnv(4, seed=2)
    from stable_baselines3 import PPO, SAC

    for model in (PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, n_steps=8, batch_size=8),
                  SAC("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, buffer_size=100)):
        zero_init_actor(model)
        agent = Agent(model, {"algo": "ppo", "residual": True, "residual_kwargs": {"residual_scale": 0.5}})
        obs = venv.reset()
        np.testing.assert_array_equal(agent.predict(obs)[0], AnalyticPolicy(venv).predict(obs)[0])


def test_residual_vec_wrapper_adds_the_analytic_action():
    n, steps, scale = 3, 40, 0.3
    wrapped = ResidualVecEnvWrapper(SB3VecEnv(n, seed=11, time_limit=10.0), residual_scale=scale)
    raw = SB3VecEnv(n, seed=11, time_limit=10.0)  # same starts, driven by the analytic policy directly
    policy = AnalyticPolicy(raw)
    obs_w, obs_r = wrapped.reset(), raw.reset()
    for _ in range(steps):  # crosses episode ends (20 steps): autoreset keeps both in step
        analytic, _ = policy.predict(obs_r)
        obs_w, rew_w, done_w, _ = wrapped.step(np.zeros((n, 2), dtype=np.float32))
        np.testing.assert_array_equal(wrapped.last_env_actions, analytic)  # exactly the analytic action
        obs_r, rew_r, done_r, _ = raw.step(analytic)
        np.testing.assert_array_equal(obs_w, obs_r)
        np.testing.assert_array_equal(rew_w, rew_r)
    agent_action = np.array([[1.0, -1.0], [0.5, 0.0], [-3.0, 0.2]], dtype=np.float32)  # -3 is clipped to -1 first
    analytic, _ = wrapped.analytic.predict(obs_w)
    wrapped.step(agent_action)
    expected = np.clip(analytic + scale * np.clip(agent_action, -1, 1), -1, 1)
    np.testing.assert_allclose(wrapped.last_env_actions, expected, atol=1e-7)


def test_residual_gym_wrapper_on_gym_make():
    env = ResidualActionWrapper(gym.make(ENV_ID), residual_scale=0.2)
    raw = gym.make(ENV_ID)
    policy = AnalyticPolicy(raw)
    obs, _ = env.reset(seed=4)
    obs_r, _ = raw.reset(seed=4)
    for _ in range(25):
        analytic, _ = policy.predict(obs_r)
        obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        np.testing.assert_array_equal(info["env_action"], analytic)
        obs_r, *_ = raw.step(analytic)
        np.testing.assert_array_equal(obs, obs_r)
    _, _, _, _, info = env.step(np.array([1.0, 1.0]))
    np.testing.assert_allclose(info["env_action"], np.clip(info["analytic_action"] + 0.2, -1, 1), atol=1e-7)
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualActionWrapper(gym.make(ENV_ID), residual_scale=-1)


def test_evaluation_env_replays_the_same_starts():
    env = FixedStartsVecEnv(4, seed=99)
    first = env.reset()
    env.step(np.zeros((4, 2)))
    np.testing.assert_array_equal(env.reset(), first)
    assert not np.array_equal(FixedStartsVecEnv(4, seed=100).reset(), first)


@pytest.mark.parametrize("argv, match", [
    (["--algo", "dqn"], r"unknown --algo 'dqn': choose one of ppo, sac"),
    (["--algo", "ppo", "--env", "CartPole-v1"], r"unknown --env 'CartPole-v1'"),
    (["--algo", "ppo", "--env-kwargs", "time_limit"], r"key:value"),
    (["--algo", "ppo", "--env-kwargs", "bogus_keyword:1"], r"cannot build env"),
])
def test_bad_command_lines_name_the_problem(tmp_path, argv, match):
    with pytest.raises(ConfigError, match=match):
        main([*argv, "--out", str(tmp_path / "x"), "--hyperparams", _hp(tmp_path, "ppo"), "--timesteps", "64",
              *FAST[2:]])


@pytest.mark.parametrize("text, match", [
    ("UnderactuatedPointing-v0: {n_envs: 2\n  bad", r"malformed YAML in .*ppo\.yml"),
    ("- just\n- a list\n", r"expected a mapping of env ids"),
    ("Pendulum-v1: {n_timesteps: 10}\n", r"no entry for 'UnderactuatedPointing-v0'"),
    ("UnderactuatedPointing-v0: {n_timesteps: 10, policy_kwargs: \"__import__('os').system('true')\"}\n",
     r"not a literal"),
    ("UnderactuatedPointing-v0: {n_timesteps: 10, learning_rate: 3e-4}\n", r"!!float 3e-4"),
    ("UnderactuatedPointing-v0: {n_timesteps: 10, frame_stack: 4}\n", r"unsupported zoo keys.*frame_stack"),
    ("UnderactuatedPointing-v0: {n_timesteps: 10, vec_env_wrapper: os.system}\n", r"vec_env_wrapper: only"),
    ("UnderactuatedPointing-v0: {n_timesteps: 10, not_a_ppo_argument: 1}\n", r"bad hyperparameter for PPO"),
    ("UnderactuatedPointing-v0: {n_envs: 2}\n", r"n_timesteps is required"),
])
def test_bad_hyperparameter_files_name_the_problem(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        main(["--algo", "ppo", "--out", str(tmp_path / "x"), "--hyperparams", _hp(tmp_path, "ppo", text),
              "--timesteps", "64", *FAST])


def test_safe_literal_and_env_kwargs():
    assert safe_literal("dict(net_arch=dict(pi=[64, 64], vf=[64]), activation_fn=nn.ReLU, log_std_init=-1)") == {
        "net_arch": {"pi": [64, 64], "vf": [64]}, "activation_fn": torch.nn.ReLU, "log_std_init": -1}
    for evil in ("__import__('os')", "open('x')", "nn.Module", "dict(**x)", "[1] * 10**9", "lambda: 0"):
        with pytest.raises(ConfigError):
            safe_literal(evil)
    assert parse_env_kwargs(["time_limit:600", "action_mode:torque", "randomize:{'inertia': 0.1}", "flag:True",
                             "sensor_axis:[0, 0.5, 1]"]) == {
        "time_limit": 600, "action_mode": "torque", "randomize": {"inertia": 0.1}, "flag": True,
        "sensor_axis": [0, 0.5, 1]}


@pytest.mark.parametrize("name", ["ppo", "sac", "residual_ppo", "residual_sac", "ppo_finetune", "sac_hold"])
def test_shipped_hyperparameter_files_parse(name):
    prep = prepare(load_hyperparams(HYPERPARAMS_DIR / f"{name}.yml", ENV_ID))
    assert prep.policy == "MlpPolicy" and prep.n_timesteps >= 100_000
    assert (prep.residual is not None) == name.startswith("residual_")
    for env_id in ssap_env.ENV_IDS:  # every registered id has an entry
        load_hyperparams(HYPERPARAMS_DIR / f"{name}.yml", env_id)


def test_progress_bar_falls_back_to_tqdm_without_rich(monkeypatch):
    monkeypatch.setitem(sys.modules, "rich", None)  # makes `import rich` raise ImportError
    assert isinstance(progress_callback(), TqdmProgress)


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 not installed (optional extra)")
@pytest.mark.parametrize("name, algo", [("ppo", "ppo"), ("residual_ppo", "ppo")])
def test_rl_zoo3_trains_from_the_same_files(tmp_path, name, algo):
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", ENV_ID, "--gym-packages", "ssap_env",
           "--conf-file", f"training/hyperparams/{name}.yml", "-n", "128", "--eval-freq", "-1", "-f", str(tmp_path),
           "--seed", "0", "--env-kwargs", "time_limit:10", "--n-eval-envs", "1",
           "-params", "n_envs:2", "n_steps:32", "batch_size:32", "n_epochs:1", "policy_kwargs:dict(net_arch=[16])"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert list(tmp_path.glob(f"{algo}/{ENV_ID}_1/{ENV_ID}.zip"))


def test_resume_refuses_a_changed_setup(tmp_path):
    out = tmp_path / "run"
    common = ["--algo", "ppo", "--out", str(out), "--hyperparams", _hp(tmp_path, "ppo"), "--timesteps", "128",
              "--eval-freq", "0", *FAST]
    main(common)
    with pytest.raises(ConfigError, match=r"seed differ from the run"):
        main([*common[:-len(FAST)], "--seed", "7", "--resume", *FAST])
    with pytest.raises(ConfigError, match=r"no complete checkpoint"):
        main(["--algo", "ppo", "--out", str(tmp_path / "empty"), "--hyperparams", _hp(tmp_path, "ppo"),
              "--resume", *FAST])


def test_gated_residual_fades_near_the_target():
    from training.residual import residual_action

    analytic = np.zeros((3, 2), dtype=np.float32)
    obs = np.zeros((3, 30), dtype=np.float32)
    obs[:, O_ATT] = np.array([20.0, 7.5, 4.0]) / 180.0  # attitude errors 20, 7.5, 4 deg
    out = residual_action(analytic, np.ones((3, 2)), 0.2, obs, gate_deg=5.0)
    np.testing.assert_allclose(out[:, 0], [0.2, 0.1, 0.0], atol=1e-7)
    with pytest.raises(ValueError, match="raw observation"):
        residual_action(analytic, np.ones((3, 2)), 0.2, None, gate_deg=10.0)


def test_gate_latches_for_the_rest_of_the_episode():
    from training.residual import residual_action, update_latch

    obs = np.zeros((2, 30), dtype=np.float32)
    obs[:, O_ATT] = np.array([4.0, 30.0]) / 180.0
    latched = update_latch(np.zeros(2, dtype=bool), obs, 5.0)
    np.testing.assert_array_equal(latched, [True, False])
    obs[0, O_ATT] = 30.0 / 180.0  # back outside the gate: still no authority
    out = residual_action(np.zeros((2, 2), np.float32), np.ones((2, 2)), 0.2, obs, 5.0, latched)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.2], atol=1e-7)


def test_init_from_copies_weights_and_statistics(tmp_path):
    src = tmp_path / "src"
    main(["--algo", "ppo", "--out", str(src), "--hyperparams", _hp(tmp_path, "ppo"), "--timesteps", "128",
          "--eval-freq", "0", *FAST])
    source = load_agent(src)
    frozen = _hp(tmp_path, "ppo", TINY["ppo"] + "  learning_rate: 0.0\n")  # updates leave the weights as copied
    out = tmp_path / "ft"
    run = ["--algo", "ppo", "--out", str(out), "--hyperparams", frozen, "--eval-freq", "0", *FAST[:2],
           "success_angle_deg:0.5", *FAST[2:]]
    card = main([*run, "--timesteps", "1", "--init-from", str(src), "--init-log-std", "-4"])
    assert card["num_timesteps"] == 128  # a new run counted from 0 (one rollout of 4 x 32 steps)
    assert card["init_from"]["source"] == str(src) and card["init_from"]["log_std"] == -4
    assert card["init_from"]["source_num_timesteps"] == 128
    assert card["env_kwargs"] == {"time_limit": 10, "success_angle_deg": 0.5}
    assert json.loads((out / "card.json").read_text())["init_from"] == card["init_from"]
    new = load_agent(out)
    old_params, new_params = source.model.policy.state_dict(), new.model.policy.state_dict()
    assert old_params.keys() == new_params.keys()
    for key in old_params:
        expected = torch.full_like(old_params[key], -4.0) if key == "log_std" else old_params[key]
        torch.testing.assert_close(new_params[key], expected, msg=key)
    # The statistics continue from the source's: its count plus the reset (4 observations) and 128 steps.
    assert new.vec_normalize.obs_rms.count == pytest.approx(source.vec_normalize.obs_rms.count + 4 + 128)

    resumed = main([*run, "--timesteps", "256", "--resume"])  # the checkpoint holds the weights: no --init-from
    assert resumed["num_timesteps"] == 256 and resumed["init_from"] == card["init_from"]
    with pytest.raises(ConfigError, match=r"--resume: init_from differ"):
        main([*run, "--timesteps", "384", "--resume", "--init-from", "ppo"])

    wide = _hp(tmp_path, "ppo", TINY["ppo"].replace("[16]", "[32]"))
    with pytest.raises(ConfigError, match=r"--init-from .*network does not match"):
        main(["--algo", "ppo", "--out", str(tmp_path / "wide"), "--hyperparams", wide, "--timesteps", "64",
              "--init-from", str(src), *FAST])


def test_init_from_into_a_gsde_policy_copies_the_network_and_sets_its_log_std(tmp_path):
    """A use_sde fine-tune of a source without it: the same network and mean action, its own log_std matrix."""
    src = tmp_path / "src"
    main(["--algo", "ppo", "--out", str(src), "--hyperparams", _hp(tmp_path, "ppo"), "--timesteps", "128",
          "--eval-freq", "0", *FAST])
    sde = _hp(tmp_path, "ppo", TINY["ppo"] + "  learning_rate: 0.0\n  use_sde: true\n  sde_sample_freq: -1\n")
    run = ["--algo", "ppo", "--hyperparams", sde, "--eval-freq", "0", "--timesteps", "1", "--init-from", str(src),
           *FAST]
    with pytest.raises(ConfigError, match=r"use_sde differs\): pass --init-log-std"):
        main([*run, "--out", str(tmp_path / "no_std")])
    main([*run, "--out", str(tmp_path / "ft"), "--init-log-std", "-3"])
    source, new = load_agent(src), load_agent(tmp_path / "ft")
    assert new.model.use_sde and new.model.policy.log_std.shape == (16, 2)
    old_params, new_params = source.model.policy.state_dict(), new.model.policy.state_dict()
    for key in old_params:
        expected = torch.full((16, 2), -3.0) if key == "log_std" else old_params[key]
        torch.testing.assert_close(new_params[key], expected, msg=key)
    obs = np.random.default_rng(0).standard_normal((5, source.model.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(new.model.predict(obs, deterministic=True)[0],
                                  source.model.predict(obs, deterministic=True)[0])


def test_init_from_an_agent_without_the_observation_extras_starts_as_it(tmp_path):
    """The new inputs (observation_extras appended) get zero first-layer weights and fresh statistics."""
    src = tmp_path / "src"
    main(["--algo", "ppo", "--out", str(src), "--hyperparams", _hp(tmp_path, "ppo"), "--timesteps", "128",
          "--eval-freq", "0", *FAST])
    source = load_agent(src)
    frozen = _hp(tmp_path, "ppo", TINY["ppo"] + "  learning_rate: 0.0\n")
    out = tmp_path / "wide"
    card = main(["--algo", "ppo", "--out", str(out), "--hyperparams", frozen, "--eval-freq", "0", *FAST[:2],
                 "observation_extras:('rate_estimate','last_command')", *FAST[2:], "--timesteps", "1",
                 "--init-from", str(src)])
    assert card["init_from"]["appended_inputs"] == 5
    new = load_agent(out)
    assert new.model.observation_space.shape == (35,)
    old_w, new_w = source.model.policy.state_dict(), new.model.policy.state_dict()
    for key in old_w:
        if old_w[key].shape == new_w[key].shape:
            torch.testing.assert_close(new_w[key], old_w[key], msg=key)
        else:  # the first layers of the actor and the critic
            torch.testing.assert_close(new_w[key][:, :30], old_w[key], msg=key)
            assert torch.all(new_w[key][:, 30:] == 0), key
    assert new.vec_normalize.obs_rms.mean.shape == (35,)
    # the same actions as the source on the same states while the new weights are zero (statistics as trained)
    env = new.make_env()
    obs, _ = env.reset(seed=4)
    a_new, _ = new.predict(obs)
    new_stats = new.vec_normalize.normalize_obs(obs[None].astype(np.float32))[0, :30]
    with torch.no_grad():
        ref = source.model.policy._predict(torch.as_tensor(new_stats[None]), deterministic=True).numpy()[0]
    np.testing.assert_allclose(a_new, np.clip(ref, -1, 1), atol=1e-6)

    from training.train import _widened_inputs

    critic = {"q.0.weight": torch.arange(12.0).reshape(2, 6)}  # SAC's critic reads (obs 4, action 2)
    got = _widened_inputs(critic, {"q.0.weight": torch.empty(2, 9)}, 4)["q.0.weight"]
    torch.testing.assert_close(got, torch.tensor([[0.0, 1, 2, 3, 0, 0, 0, 4, 5], [6, 7, 8, 9, 0, 0, 0, 10, 11]]))
    bad = tmp_path / "bad"
    with pytest.raises(ConfigError, match=r"observation_space .* other than by entries appended"):
        main(["--algo", "ppo", "--out", str(bad), "--hyperparams", frozen, "--eval-freq", "0", *FAST,
              "--timesteps", "1", "--init-from", str(out)])  # fewer entries than the source's


def test_critic_warmup_keeps_the_actor_frozen_while_the_critics_learn(tmp_path):
    src = tmp_path / "src"
    hp = _hp(tmp_path, "sac")
    main(["--algo", "sac", "--out", str(src), "--hyperparams", hp, "--timesteps", "100", "--eval-freq", "0", *FAST])
    source = load_agent(src).model
    cards = {}
    for warmup in (1000, 60):  # frozen for the whole run; thawed after 60 of its 200 steps
        out = tmp_path / f"w{warmup}"
        cards[warmup] = main(["--algo", "sac", "--out", str(out), "--hyperparams", hp, "--timesteps", "200",
                              "--eval-freq", "0", "--init-from", str(src), "--critic-warmup", str(warmup), *FAST])
        new = load_agent(out).model
        actor_same = all(torch.equal(a, b) for a, b in zip(source.actor.state_dict().values(),
                                                           new.actor.state_dict().values(), strict=True))
        critic_same = all(torch.equal(a, b) for a, b in zip(source.critic.state_dict().values(),
                                                            new.critic.state_dict().values(), strict=True))
        assert actor_same is (warmup == 1000) and not critic_same, warmup
        assert all(p.requires_grad for p in new.actor.parameters())
        assert cards[warmup]["init_from"]["critic_warmup"] == warmup
        assert f"--critic-warmup {warmup}" in cards[warmup]["command"]
    for extra in (["--critic-warmup", "10"], ["--critic-warmup", "-1", "--init-from", str(src)]):
        with pytest.raises(ConfigError, match="--critic-warmup"):
            main(["--algo", "sac", "--out", str(tmp_path / "bad"), "--hyperparams", hp, "--timesteps", "64",
                  *extra, *FAST])


def test_ppo_critic_warmup_trains_only_the_value_net_and_freeze_stats_keeps_the_statistics(tmp_path):
    """PPO from a copied actor (a behaviour clone's): the warm-up moves the value branch and head only, and
    --freeze-stats leaves the copied observation statistics as they were; thawed, the actor learns again."""
    src = tmp_path / "src"
    hp = _hp(tmp_path, "ppo")
    main(["--algo", "ppo", "--out", str(src), "--hyperparams", hp, "--timesteps", "128", "--eval-freq", "0", *FAST])
    source = load_agent(src)
    actor_keys = ("mlp_extractor.policy_net", "action_net", "log_std")
    for warmup, freeze in ((1000, True), (128, False)):  # frozen for the whole run; thawed after 128 of 512 steps
        out = tmp_path / f"w{warmup}"
        card = main(["--algo", "ppo", "--out", str(out), "--hyperparams", hp, "--timesteps", "512", "--eval-freq",
                     "0", "--init-from", str(src), "--critic-warmup", str(warmup), *(["--freeze-stats"] * freeze),
                     *FAST])
        new = load_agent(out)
        before, after = source.model.policy.state_dict(), new.model.policy.state_dict()
        moved = {k for k in before if not torch.equal(before[k], after[k])}
        actor_moved = {k for k in moved if k.startswith(actor_keys)}
        assert moved - actor_moved, "the value net learns"
        assert bool(actor_moved) is (warmup < 512), (warmup, actor_moved)
        assert all(p.requires_grad for p in new.model.policy.parameters())
        same_stats = np.array_equal(source.vec_normalize.obs_rms.mean, new.vec_normalize.obs_rms.mean)
        assert same_stats is freeze and new.vec_normalize.training is not freeze
        assert card["init_from"]["critic_warmup"] == warmup and card["init_from"]["freeze_stats"] is freeze
        assert ("--freeze-stats" in card["command"]) is freeze
    with pytest.raises(ConfigError, match="--freeze-stats needs --init-from"):
        main(["--algo", "ppo", "--out", str(tmp_path / "bad"), "--hyperparams", hp, "--timesteps", "64",
              "--freeze-stats", *FAST])


def test_freeze_stats_at_stops_the_statistics_after_n_steps_and_resumes_frozen(tmp_path):
    """--freeze-stats-at N: the observation statistics count N steps (plus the first reset), then stop, also
    from scratch; a resumed run stays frozen; the card says when they stopped."""
    hp = _hp(tmp_path, "ppo")
    n_envs = int(load_hyperparams(hp, ENV_ID)["n_envs"])
    out = tmp_path / "f"
    card = main(["--algo", "ppo", "--out", str(out), "--hyperparams", hp, "--timesteps", "512", "--eval-freq", "0",
                 "--freeze-stats-at", "256", *FAST])
    frozen_at = card["freeze_stats_at"]["frozen_at_step"]
    assert card["freeze_stats_at"]["steps"] == 256 and 256 <= frozen_at < 256 + n_envs
    assert "--freeze-stats-at 256" in card["command"]
    stats = load_agent(out).vec_normalize
    assert not stats.training
    assert stats.obs_rms.count == pytest.approx(frozen_at + n_envs, abs=1e-3)  # + the first reset's observations
    card = main(["--algo", "ppo", "--out", str(out), "--hyperparams", hp, "--timesteps", "768", "--eval-freq", "0",
                 "--freeze-stats-at", "256", "--resume", *FAST])
    assert load_agent(out).vec_normalize.obs_rms.count == pytest.approx(frozen_at + n_envs, abs=1e-3)
    thawed = main(["--algo", "ppo", "--out", str(tmp_path / "t"), "--hyperparams", hp, "--timesteps", "512",
                   "--eval-freq", "0", *FAST])
    assert "freeze_stats_at" not in thawed
    assert load_agent(tmp_path / "t").vec_normalize.obs_rms.count == pytest.approx(512 + n_envs, abs=n_envs)
    with pytest.raises(ConfigError, match=r"--resume: freeze_stats_at differ"):
        main(["--algo", "ppo", "--out", str(out), "--hyperparams", hp, "--timesteps", "1024", "--eval-freq", "0",
              "--freeze-stats-at", "128", "--resume", *FAST])


@pytest.mark.parametrize("extra, match", [
    (["--freeze-stats-at", "-1"], r"--freeze-stats-at must be an integer >= 0 \(env steps\), got -1"),
    (["--freeze-stats-at", "0", "--freeze-stats", "--init-from", "ppo"], r"--freeze-stats-at and --freeze-stats"),
])
def test_freeze_stats_at_rejects_bad_values(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        main(["--algo", "ppo", "--out", str(tmp_path / "x"), "--hyperparams", _hp(tmp_path, "ppo"),
              "--timesteps", "64", *extra, *FAST])


@pytest.mark.parametrize("extra, match", [
    (["--init-from", "no/such/run"], r"--init-from 'no/such/run': no agent at"),
    (["--init-from", "sac"], r"--init-from 'sac': a SAC model, not PPO"),
    (["--init-from", "residual_ppo"], r"--init-from 'residual_ppo': a residual agent, this run is pure"),
    (["--init-log-std", "-3"], r"--init-log-std needs --init-from"),
])
def test_init_from_rejects_bad_sources(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        main(["--algo", "ppo", "--out", str(tmp_path / "x"), "--hyperparams", _hp(tmp_path, "ppo"),
              "--timesteps", "64", *extra, *FAST])


def test_train_options_are_the_command_line() -> None:
    """training.train.run's typed options and the CLI are one thing: argv() parses back to the same values."""
    import dataclasses

    from training.train import TrainOptions, parse_args

    opts = TrainOptions(algo="sac", out=Path("runs/x"), env="UnderactuatedPointingPrecision-v0", seed=3,
                        timesteps=1000, env_kwargs=("rate_weight:2.0",), hyperparams=Path("h.yml"), resume=True,
                        residual=True, init_from="ppo", init_log_std=-1.0, critic_warmup=500, freeze_stats=True,
                        freeze_stats_at=300, eval_episodes=5, eval_freq=0, eval_seed=7,
                        eval_env_kwargs=("initial_state:paper",), checkpoint_freq=100, torch_threads=2, device="cpu",
                        progress_bar=False, verbose=1)
    ns = vars(parse_args(opts.argv()))
    for f in dataclasses.fields(TrainOptions):
        want = getattr(opts, f.name)
        if f.name == "progress_bar":
            assert ns["no_progress_bar"] is (not want)
        elif f.name in ("env_kwargs", "eval_env_kwargs"):
            assert tuple(ns[f.name]) == want, f.name
        else:
            assert ns[f.name] == want, f.name
    assert vars(parse_args(TrainOptions(algo="ppo", out=Path("o")).argv()))["env_kwargs"] is None


def test_eval_env_kwargs_override_only_the_evaluations(tmp_path):
    """Training may start near the target while the evaluations keep the paper's starts."""
    from training.train import parse_args, plan_run

    args = parse_args(["--algo", "ppo", "--out", str(tmp_path / "r"), "--hyperparams", _hp(tmp_path, "ppo"),
                       "--env-kwargs", "initial_state:{'paper':0.7,'near_target':0.3}", "time_limit:10",
                       "--eval-env-kwargs", "initial_state:paper"])
    plan = plan_run(args)
    assert plan.env_kwargs["initial_state"] == {"paper": 0.7, "near_target": 0.3}
    assert plan.eval_env_kwargs["initial_state"] == "paper" and plan.eval_env_kwargs["time_limit"] == 10
    assert plan.setup["eval_env_kwargs"] == {"initial_state": "paper"}
    plain = plan_run(parse_args(["--algo", "ppo", "--out", str(tmp_path / "p"), "--hyperparams",
                                 _hp(tmp_path, "ppo")]))
    assert plain.eval_env_kwargs == plain.env_kwargs and "eval_env_kwargs" not in plain.setup
