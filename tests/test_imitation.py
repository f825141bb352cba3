"""training.imitation: labelled episodes (expert and DAgger), resumable; behaviour cloning into a PPO agent."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from training.imitation.bc import FitOptions, fit, write_agent
from training.imitation.collect import DEFAULT_ENV_KWARGS, CollectOptions, collect, load_episodes, main


class FakeExpert:
    """A cheap stand-in for the tracking expert: a fixed smooth function of the standard entries."""

    def __init__(self, env):
        self.calls = 0

    def reset(self):
        pass

    def predict(self, obs):
        assert obs.shape == (30,)  # the standard entries only
        self.calls += 1
        return np.tanh(3.0 * obs[9:11] - obs[0:2]).astype(np.float32), None


def _expert(obs):
    return np.tanh(3.0 * obs[..., 9:11] - obs[..., 0:2])


OPTIONS = CollectOptions(episodes=3, seed=777, time_limit_s=5.0)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect")
    summary = collect(OPTIONS, out, make_expert=FakeExpert)
    return out, summary


def test_collection_labels_every_step_and_resumes(data):
    out, summary = data
    assert summary["episodes"] == 3 and summary["ran"] == 3 and summary["steps"] == 3 * 50
    d = load_episodes([out])
    assert d["obs"].shape == (150, 38) and d["obs"].dtype == np.float32  # the precision layout
    np.testing.assert_allclose(d["label"], _expert(d["obs"]), atol=1e-6)
    again = collect(OPTIONS, out, make_expert=FakeExpert)
    assert again["ran"] == 0 and again["steps"] == 150
    more = collect(CollectOptions(episodes=4, seed=777, time_limit_s=5.0), out, make_expert=FakeExpert)
    assert more["ran"] == 1 and more["episodes"] == 4
    with pytest.raises(ValueError, match="other settings"):
        collect(CollectOptions(episodes=3, seed=778, time_limit_s=5.0), out, make_expert=FakeExpert)
    assert json.loads((out / "collect.json").read_text())["env_kwargs"] == DEFAULT_ENV_KWARGS


@pytest.fixture(scope="module")
def agent(data, tmp_path_factory):
    out, _ = data
    d = load_episodes([out])
    episode_of = np.concatenate([np.full(e["steps"], k) for k, e in enumerate(d["episodes"])])
    options = FitOptions(net_arch=(32, 32), epochs=300, batch_size=32, learning_rate=3e-3, validation=0.0)
    fitted = fit(d["obs"], d["label"], episode_of, options)
    folder = write_agent(tmp_path_factory.mktemp("agent") / "bc", fitted, DEFAULT_ENV_KWARGS, options,
                         {"command": "test"})
    return folder, fitted, d


def test_the_agent_is_the_fitted_network(agent):
    """The PPO agent's deterministic action is the fitted actor on the normalized observation, clipped."""
    import torch

    from training.imitation.bc import CLIP_OBS, EPSILON, _actor
    from training.loading import load_agent

    folder, fitted, d = agent
    loaded = load_agent(folder)
    assert loaded.env_kwargs == DEFAULT_ENV_KWARGS and loaded.residual_scale is None
    actor = _actor(d["obs"].shape[1], (32, 32))
    actor.load_state_dict(fitted["state"])
    x = np.clip((d["obs"] - fitted["obs_mean"]) / np.sqrt(fitted["obs_var"] + EPSILON), -CLIP_OBS, CLIP_OBS)
    with torch.no_grad():
        want = actor["action_net"](actor["policy_net"](torch.from_numpy(x.astype(np.float32)))).numpy()
    got, _ = loaded.predict(d["obs"])
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-5)
    # it learned the expert (a smooth function), better than the zero action
    assert np.mean((got - d["label"]) ** 2) < 0.1 * np.mean(d["label"] ** 2)
    card = json.loads((folder / "card.json").read_text())
    assert card["algo"] == "ppo" and card["normalize"] and card["imitation"]["best_epoch"] >= 1


def test_dagger_flies_the_learner_and_labels_with_the_expert(agent, tmp_path):
    folder, _, _ = agent
    options = CollectOptions(episodes=2, seed=900, time_limit_s=5.0, learner=str(folder), beta=0.5)
    collect(options, tmp_path, make_expert=FakeExpert)
    with np.load(tmp_path / "episodes" / "episode_0000000.npz") as z:
        np.testing.assert_allclose(z["label"], _expert(z["obs"]), atol=1e-6)
        from_expert = np.all(z["flown"] == z["label"], axis=1)
        assert 0 < from_expert.sum() < len(from_expert)  # both fly, by the per-step draws


def test_dagger_labels_every_kth_learner_step_and_moves_the_experts_clock(agent, tmp_path):
    folder, _, _ = agent

    class ClockedExpert(FakeExpert):
        def __init__(self, env):
            super().__init__(env)
            self.ticks = 0

        def predict(self, obs):
            self.ticks += 1
            return super().predict(obs)

        def skip_step(self):
            self.ticks += 1

    experts = []

    def make(env):
        experts.append(ClockedExpert(env))
        return experts[-1]

    options = CollectOptions(episodes=1, seed=900, time_limit_s=5.0, learner=str(folder), label_every=3)
    collect(options, tmp_path, make_expert=make)
    with np.load(tmp_path / "episodes" / "episode_0000000.npz") as z:
        assert len(z["obs"]) == 17  # steps 0, 3, ..., 48 of 50
        np.testing.assert_allclose(z["label"], _expert(z["obs"]), atol=1e-6)
    assert experts[0].calls == 17 and experts[0].ticks == 50
    with pytest.raises(ValueError, match="label_every"):
        CollectOptions(episodes=1, seed=900, label_every=0)


def test_a_label_band_labels_only_the_learners_states_inside_it(agent, tmp_path):
    from training.imitation.bc import capture_angle_rad
    from training.imitation.gated import capture_rows

    folder, _, _ = agent
    plain = CollectOptions(episodes=1, seed=910, time_limit_s=5.0, learner=str(folder))
    collect(plain, tmp_path / "all", make_expert=FakeExpert)
    with np.load(tmp_path / "all" / "episodes" / "episode_0000000.npz") as z:
        every = np.degrees(capture_angle_rad(z["obs"]))
    lo, hi = np.percentile(every, [25, 75])  # the learner's own angles: half its steps inside
    banded = CollectOptions(episodes=1, seed=910, time_limit_s=5.0, learner=str(folder), label_band_deg=(lo, hi))
    collect(banded, tmp_path / "band", make_expert=FakeExpert)
    with np.load(tmp_path / "band" / "episodes" / "episode_0000000.npz") as z:
        got = np.degrees(capture_angle_rad(z["obs"]))
        np.testing.assert_allclose(z["label"], _expert(z["obs"]), atol=1e-6)
    # the same flight (the learner flies, deterministic), only the steps in [lo, hi) recorded
    inside = (every >= lo - 1e-9) & (every < hi)
    assert len(got) == inside.sum() and 0 < len(got) < len(every)
    assert np.all((got >= lo - 1e-4) & (got < hi + 1e-4))
    assert json.loads((tmp_path / "band" / "collect.json").read_text())["label_band_deg"] == [lo, hi]
    flew = json.loads((tmp_path / "band" / "learner.json").read_text())  # who flew it, frozen now
    assert flew["learner"] == str(folder) and flew["learner_pipeline"][-1]["command"] == flew["learner_command"]
    collect(banded, tmp_path / "band", make_expert=FakeExpert)  # resumes: the settings read back equal
    # a capture network may learn the band's labels as the expert's, not as the LQR's
    assert len(capture_rows([tmp_path / "band"], 180.0, labels="expert")["obs"]) == len(got)
    # approach_deg: only the rows up to the learner's first state inside it (its approach, not its hold)
    cut = float(np.median(got))
    first = int(np.flatnonzero(got < cut)[0])
    approach = capture_rows([tmp_path / "band"], 180.0, labels="expert", approach_deg=cut)
    with np.load(tmp_path / "band" / "episodes" / "episode_0000000.npz") as z:
        np.testing.assert_array_equal(approach["obs"], z["obs"][:first + 1])
    assert 0 < first + 1 < len(got)
    for bad in (-1.0, 180.0, math.nan):
        with pytest.raises(ValueError, match=r"approach_deg must be 0 \(every row\) or an angle in \(0, capture_deg"):
            capture_rows([tmp_path / "band"], 180.0, labels="expert", approach_deg=bad)
    with pytest.raises(ValueError, match="not the LQR's"):
        capture_rows([tmp_path / "band"], 180.0)
    with pytest.raises(ValueError, match="without --label-band"):
        capture_rows([tmp_path / "all"], 180.0, labels="expert")
    for kwargs, match in (({"label_band_deg": (3.0, 1.0)}, r"0 <= LO < HI <= 180"),
                          ({"label_band_deg": (0.0, 200.0)}, r"0 <= LO < HI <= 180"),
                          ({"label_band_deg": (0.0, math.nan)}, r"0 <= LO < HI <= 180"),
                          ({"label_band_deg": (0.1, 3.0), "learner": None}, "needs a learner"),
                          ({"label_band_deg": (0.1, 3.0), "capture_deg": 3.0}, "cannot be combined with")):
        with pytest.raises(ValueError, match=match):
            CollectOptions(**{"episodes": 1, "seed": 910, "learner": str(folder), **kwargs})


def test_the_replan_expert_answers_with_a_fresh_plan_where_the_tracking_expert_would_hold():
    import gymnasium as gym

    import ssap_env  # noqa: F401
    from training.imitation.collect import ReplanExpert

    env = gym.make("UnderactuatedPointing-v0", **DEFAULT_ENV_KWARGS)
    obs, _ = env.reset(seed=920)
    expert = ReplanExpert(env)
    first, _ = expert.predict(obs[:30])
    assert expert.tracking._plan is not None and np.max(np.abs(first)) > 0.999  # minimum time: at a bound
    for _ in range(int(expert.tracking._plan.solve.t / 0.1) + 5):  # its clock past the plan's end
        expert.skip_step()
    again, _ = expert.predict(obs[:30])
    # the tracking expert would now fly its LQR; this one planned again from the same state
    assert expert.stats["fresh_plans"] == 1 and expert.tracking._gain is None
    np.testing.assert_allclose(again, first, atol=1e-3)


def test_the_route_expert_warm_starts_from_the_learners_own_flight():
    """RouteExpert: the learner's flight from the env's state (a copy: the episode's env untouched) enters the
    criterion, and its warm start converges to a minimum-time answer (no fallback)."""
    import gymnasium as gym

    import ssap_env  # noqa: F401
    from training.imitation.collect import RouteExpert
    from training.loading import load_agent

    learner = load_agent("imitation/gated3")
    env = gym.make("UnderactuatedPointing-v0", **learner.env_kwargs)
    obs, _ = env.reset(seed=920)
    for _ in range(50):
        obs, *_ = env.step(learner.predict(obs)[0])
    expert = RouteExpert(env, learner)
    xs, gs, entered = expert.route(obs)
    g_max = env.unwrapped.scenario.params.max_torque
    assert entered and xs.shape == (len(gs) + 1, 9) and np.all(np.abs(gs) <= g_max + 1e-12)
    assert np.all(np.sum(xs[1:, :4] * xs[:-1, :4], axis=1) > 0)  # one quaternion sign along the flight
    label, _ = expert.predict(obs)
    assert expert.stats == {"replans": 1, "route_fallbacks": 0}
    assert label.shape == (2,) and np.all(np.abs(label) <= 1) and np.max(np.abs(label)) > 0.999  # at a bound
    info = env.step(learner.predict(obs)[0])[4]
    assert info["time"] == pytest.approx(5.1)  # the copies flew on; the episode's own env did not
    for kwargs, match in (({"label_warm_start": "learner"}, "needs label_band_deg"),
                          ({"label_warm_start": "plan", "label_band_deg": (3.0, 60.0)}, "must be one of")):
        with pytest.raises(ValueError, match=match):
            CollectOptions(**{"episodes": 1, "seed": 910, "learner": "imitation/gated3", **kwargs})


def test_pushes_fly_a_noisy_action_every_kth_step_and_label_the_experts(tmp_path):
    options = CollectOptions(episodes=2, seed=910, time_limit_s=5.0, perturb_every=7, perturb_std=0.3)
    collect(options, tmp_path, make_expert=FakeExpert)
    for path in sorted((tmp_path / "episodes").glob("*.npz")):
        with np.load(path) as z:
            np.testing.assert_allclose(z["label"], _expert(z["obs"]), atol=1e-6)  # the expert's, pushed or not
            pushed = np.flatnonzero(np.any(z["flown"] != z["label"], axis=1))
            np.testing.assert_array_equal(pushed, np.arange(7, 50, 7))  # every 7th step but the first
            assert np.all(np.abs(z["flown"]) <= 1) and 0.05 < np.std(z["flown"][pushed] - z["label"][pushed]) < 1
    assert "pushed every 7 steps (std 0.3 g_max, all phase)" in (tmp_path / "report.md").read_text()
    # a collection from before the option resumes under it: its key at the default matches
    old = json.loads((tmp_path / "collect.json").read_text())
    unpushed = tmp_path / "old"
    collect(CollectOptions(episodes=1, seed=910, time_limit_s=5.0), unpushed, make_expert=FakeExpert)
    manifest = json.loads((unpushed / "collect.json").read_text())
    del manifest["perturb_every"], manifest["perturb_std"]
    (unpushed / "collect.json").write_text(json.dumps(manifest))
    assert collect(CollectOptions(episodes=2, seed=910, time_limit_s=5.0), unpushed, make_expert=FakeExpert)["ran"] == 1
    with pytest.raises(ValueError, match="other settings"):
        collect(CollectOptions(episodes=2, seed=910, time_limit_s=5.0, perturb_every=3), tmp_path / "old",
                make_expert=FakeExpert)
    assert old["perturb_every"] == 7


class HandingOverExpert(FakeExpert):
    """The fake expert, with the tracking expert's hand-over to its LQR after its 20th call."""

    def __init__(self, env):
        super().__init__(env)
        self.stats = {"handover_time": math.nan}

    def predict(self, obs):
        if self.calls == 20:
            self.stats["handover_time"] = 2.0
        return super().predict(obs)


def test_capture_pushes_start_at_the_experts_handover(tmp_path):
    options = CollectOptions(episodes=1, seed=920, time_limit_s=5.0, perturb_every=4, perturb_phase="capture")
    collect(options, tmp_path, make_expert=HandingOverExpert)
    with np.load(tmp_path / "episodes" / "episode_0000000.npz") as z:
        pushed = np.flatnonzero(np.any(z["flown"] != z["label"], axis=1))
    np.testing.assert_array_equal(pushed, np.arange(24, 50, 4))  # seen handed over from step 21 on
    collect(options, tmp_path / "never", make_expert=FakeExpert)  # an expert that never hands over: no push
    with np.load(tmp_path / "never" / "episodes" / "episode_0000000.npz") as z:
        np.testing.assert_array_equal(z["flown"], z["label"])
    with pytest.raises(ValueError, match="perturb_phase must be one of"):
        CollectOptions(episodes=1, seed=920, perturb_every=4, perturb_phase="slew")


@pytest.mark.parametrize("args, match", [
    (["--beta", "2"], "beta must be in"),
    (["--seed", "13000"], "overlaps the comparison's held-out starts"),
    (["--env-kwargs", "action_mode:momentum"], "action_mode='torque'"),
    (["--workers", "0"], "--workers must be between"),
    (["--perturb-every", "1"], "perturb_every must be 0 (off) or an integer >= 2"),
    (["--perturb-every", "5", "--perturb-std", "0"], "perturb_std must be a finite standard deviation > 0"),
    (["--perturb-every", "5", "--learner", "x"], "perturb_every needs the expert to fly"),
])
def test_bad_collections_name_the_parameter(tmp_path, capsys, args, match):
    base = {"--episodes": "2", "--seed": "500", "--out": str(tmp_path)}
    for k, v in zip(args[::2], args[1::2], strict=True):
        base[k] = v
    with pytest.raises(SystemExit) as done:
        main([x for kv in base.items() for x in kv])
    assert done.value.code == 2 and match in capsys.readouterr().err


def test_pipeline_runs_every_stage_once_and_resumes(tmp_path):
    from training.imitation.pipeline import PipelineOptions, run_pipeline

    options = PipelineOptions(seed=200, expert_episodes=2, dagger_rounds=1, dagger_episodes=1,
                              validation_episodes=1, validation_seed=300, time_limit_s=5.0,
                              fit=FitOptions(net_arch=(16,), epochs=3, batch_size=32, validation=0.0))
    said: list[str] = []
    record = run_pipeline(tmp_path, options, make_expert=FakeExpert, log=said.append)
    assert list(record["stages"]) == ["expert", "bc0", "dagger1", "bc1"]
    assert record["stages"]["dagger1"]["seed"] == 202 and record["stages"]["dagger1"]["beta"] == 0.5
    assert record["stages"]["bc1"]["samples"] == 150  # aggregated: both collections
    assert (tmp_path / "agents" / "best" / "card.json").exists() and record["best"] in ("bc0", "bc1")
    assert json.loads((tmp_path / "data" / "dagger1" / "collect.json").read_text())["learner"].endswith("bc0")
    said.clear()
    again = run_pipeline(tmp_path, options, make_expert=FakeExpert, log=said.append)
    assert said == [] and json.dumps(again["stages"]) == json.dumps(record["stages"])  # nothing ran again
    with pytest.raises(ValueError, match="other options"):
        run_pipeline(tmp_path, PipelineOptions(seed=201, expert_episodes=2, dagger_rounds=1, dagger_episodes=1,
                                               validation_episodes=1, validation_seed=300), make_expert=FakeExpert)
    with pytest.raises(ValueError, match="held-out"):
        PipelineOptions(seed=12000)


def test_saturation_loss_penalizes_only_the_short_side_of_a_saturated_label():
    import torch

    from training.imitation.bc import action_loss

    label = torch.tensor([1.0, 1.0, 1.0, -1.0, -1.0, 0.5, 0.5, 0.9995])
    pred = torch.tensor([1.7, 0.5, -1.0, -3.0, 0.0, 1.5, 0.5, 2.0])
    got = action_loss(pred, label, "saturation")
    np.testing.assert_allclose(got.numpy(), [0.0, 0.25, 4.0, 0.0, 1.0, 1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(action_loss(pred, label, "mse").numpy(), ((pred - label) ** 2).numpy())
    with pytest.raises(ValueError, match="loss must be one of"):
        FitOptions(loss="huber")
    with pytest.raises(ValueError, match="weight_decay"):
        FitOptions(weight_decay=-1.0)
    # asinh: relative above the scale, so a 1e-3 error on a 1e-5 label costs more than being 0.5 short of a 1
    small = action_loss(torch.tensor([1e-3, 0.5]), torch.tensor([1e-5, 1.0]), "asinh", 1e-4).numpy()
    np.testing.assert_allclose(small, (np.arcsinh([10.0, 5e3]) - np.arcsinh([0.1, 1e4])) ** 2, rtol=1e-5)
    assert 1.0 < small[0] / small[1] < 20.0
    with pytest.raises(ValueError, match="asinh_scale"):
        FitOptions(asinh_scale=0.0)
    mixed = action_loss(pred, label, "mse+asinh", 1e-2, 0.1)
    np.testing.assert_allclose(mixed.numpy(), (action_loss(pred, label, "mse")
                                               + 0.1 * action_loss(pred, label, "asinh", 1e-2)).numpy(), rtol=1e-6)


def test_a_saturation_fit_learns_bang_bang_labels_after_the_clip():
    # labels at the bounds (sign of a linear function) and a few in between: the clipped output matches them
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2000, 4)).astype(np.float32)
    s = obs[:, :2] - 0.5 * obs[:, 2:]
    label = np.where(np.abs(s) > 0.2, np.sign(s), s / 0.2).astype(np.float32)
    episode_of = np.repeat(np.arange(20), 100)
    options = FitOptions(net_arch=(32, 32), epochs=40, batch_size=64, learning_rate=3e-3, validation=0.2,
                         loss="saturation", weight_decay=1e-6)
    fitted = fit(obs, label, episode_of, options)
    last = fitted["history"][fitted["best_epoch"] - 1]
    # the clip only helps: the saturation loss bounds the error of the clipped action from above
    assert last["validation_clipped_mse"] < 0.05 and last["validation_clipped_mse"] <= last["validation_loss"] + 1e-6
    assert {"train_loss", "validation_mse", "validation_loss", "validation_clipped_mse"} <= set(last)


def test_switch_ramp_labels_are_lines_through_zero_at_each_switch():
    from training.imitation.bc import switch_ramp_labels

    # wheel 1: +1 x5, -1 x3, a small hold torque; wheel 2: -1 x2, 0.3 (a switch inside a step), +1 x6
    label = np.array([[1, -1], [1, -1], [1, 0.3], [1, 1], [1, 1], [-1, 1], [-1, 1], [-1, 1], [1e-5, 1],
                      [1, 1], [1, -1], [-1, -1]], dtype=np.float32)
    episode_of = np.array([0] * 9 + [1] * 3)
    got = switch_ramp_labels(label, episode_of, cap=4.0)
    # an episode's first and last steps are no switch: a run that touches them ramps only at its inner end
    np.testing.assert_array_equal(got[:, 0], np.float32([4, 4, 4, 3, 1, -1, -3, -1, 1e-5, 3, 1, -1]))
    np.testing.assert_array_equal(got[:, 1], np.float32([-3, -1, 0.3, 1, 3, 4, 4, 4, 4, 1, -1, -3]))
    np.testing.assert_array_equal(np.clip(got, -1, 1), label)  # what the env flies is the label
    np.testing.assert_array_equal(switch_ramp_labels(label[:1], episode_of[:1], 4.0), [[4, -4]])  # spans it
    for bad in (0.5, -1.0, math.inf, True):
        with pytest.raises(ValueError, match="switch_ramp must be 0"):
            FitOptions(switch_ramp=bad)


def test_a_pipeline_record_from_before_the_loss_option_resumes(tmp_path):
    from training.imitation.pipeline import PipelineOptions, _options_dict, run_pipeline

    options = PipelineOptions(seed=200, expert_episodes=1, dagger_rounds=0, validation_episodes=1,
                              validation_seed=300, time_limit_s=2.0,
                              fit=FitOptions(net_arch=(8,), epochs=1, batch_size=32, validation=0.0))
    run_pipeline(tmp_path, options, make_expert=FakeExpert, log=lambda _: None)
    record = json.loads((tmp_path / "pipeline.json").read_text())
    old = _options_dict(options)
    del old["fit"]["loss"], old["fit"]["weight_decay"]
    record["options"] = old
    (tmp_path / "pipeline.json").write_text(json.dumps(record))
    said: list[str] = []
    run_pipeline(tmp_path, options, make_expert=FakeExpert, log=said.append)
    assert said == []
    with pytest.raises(ValueError, match="other options"):
        run_pipeline(tmp_path, PipelineOptions(seed=200, expert_episodes=1, dagger_rounds=0, validation_episodes=1,
                                               validation_seed=300, time_limit_s=2.0,
                                               fit=FitOptions(net_arch=(8,), epochs=1, batch_size=32,
                                                              validation=0.0, loss="saturation")),
                     make_expert=FakeExpert)


def test_capture_deg_must_be_a_positive_angle():
    with pytest.raises(ValueError, match="capture_deg"):
        CollectOptions(episodes=1, seed=900, capture_deg=0.0)
    assert CollectOptions(episodes=1, seed=900, capture_deg=1.0).capture_deg == 1.0


@pytest.mark.slow
def test_the_capture_expert_flies_a_start_into_the_criterion_with_its_lqr():
    import gymnasium as gym

    import ssap_env  # noqa: F401
    from ssap_env.layout import OBS_SIZE
    from training.imitation.collect import CaptureExpert

    env = gym.make("UnderactuatedPointing-v0", max_episode_steps=3000, **DEFAULT_ENV_KWARGS)
    expert = CaptureExpert(env, 1.0)
    obs, info = env.reset(seed=50000)
    expert.reset()
    done, cheap = False, 0
    while not done:
        cheap += expert.cheap(obs[:OBS_SIZE])
        action, _ = expert.predict(obs[:OBS_SIZE])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    assert info["is_success"] and cheap > 300  # the LQR labelled (and flew) the capture and the hold


def test_bc_takes_collections_that_differ_only_in_their_hold(tmp_path, capsys):
    from training.imitation.bc import main as bc_main

    for name, extra in (("a", {}), ("b", {"hold_time": 60.0}), ("c", {"observation": "standard"})):
        collect(CollectOptions(episodes=1, seed=777, time_limit_s=2.0, env_kwargs={**DEFAULT_ENV_KWARGS, **extra}),
                tmp_path / name, make_expert=FakeExpert)
    fit_args = ["--epochs", "1", "--net-arch", "8", "--validation", "0"]
    assert bc_main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "agent"), *fit_args]) == 0
    card = json.loads((tmp_path / "agent" / "card.json").read_text())
    assert card["env_kwargs"] == DEFAULT_ENV_KWARGS and card["data_steps"] == 40
    with pytest.raises(SystemExit):
        bc_main([str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(tmp_path / "agent2"), *fit_args])
    assert "different env keywords" in capsys.readouterr().err


def test_an_ensemble_is_one_network_that_averages_its_members(agent, tmp_path):
    """Merged fits (hidden layers side by side, the output averaged) act as the mean of the members' outputs."""
    import torch

    from training.imitation.bc import _actor
    from training.imitation.ensemble import main as ensemble_main
    from training.imitation.ensemble import merge_actors
    from training.loading import load_agent

    torch.manual_seed(3)
    members = [_actor(38, (8, 5, 4)) for _ in range(3)]
    merged = _actor(38, (24, 15, 12))
    merged.load_state_dict(merge_actors([m.state_dict() for m in members]))
    x = torch.randn(64, 38)
    with torch.no_grad():
        want = torch.stack([m["action_net"](m["policy_net"](x)) for m in members]).mean(dim=0)
        torch.testing.assert_close(merged["action_net"](merged["policy_net"](x)), want, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="at least 2 members"):
        merge_actors([members[0].state_dict()])
    with pytest.raises(ValueError, match="differ in their layers"):
        merge_actors([members[0].state_dict(), _actor(38, (8,)).state_dict()])
    # the CLI: two agent folders of the same fit -> one agent that acts as each of them (obs clipped alike)
    folder, _, d = agent
    assert ensemble_main([str(folder), str(folder), "--out", str(tmp_path / "ens")]) == 0
    one, both = load_agent(folder), load_agent(tmp_path / "ens")
    np.testing.assert_allclose(both.predict(d["obs"][:20])[0], one.predict(d["obs"][:20])[0], atol=1e-5)
    card = json.loads((tmp_path / "ens" / "card.json").read_text())
    assert card["ensemble"]["members"] == [str(folder)] * 2 and card["policy_kwargs"]["net_arch"]["pi"] == [64, 64]
    member = json.loads((folder / "card.json").read_text())
    stage = {k: member.get(k) for k in ("command", "wall_time_s", "git_commit")}
    assert card["ensemble"]["member_stages"] == [stage] * 2
    with pytest.raises(SystemExit):
        ensemble_main([str(folder), "--out", str(tmp_path / "e1")])


def test_a_teacher_labels_the_states_with_its_own_clipped_actions(agent, tmp_path):
    from training.imitation.bc import teacher_labels
    from training.loading import load_agent

    folder, _, d = agent
    got = teacher_labels(folder, d["obs"], {**DEFAULT_ENV_KWARGS, "hold_time": 60.0}, batch=7)  # the hold may differ
    np.testing.assert_allclose(got, np.clip(load_agent(folder).predict(d["obs"])[0], -1, 1), atol=1e-6)  # batches
    with pytest.raises(ValueError, match="acts in"):
        teacher_labels(folder, d["obs"], {**DEFAULT_ENV_KWARGS, "control_period": 0.5})
    with pytest.raises(FileNotFoundError, match="no card.json"):
        teacher_labels(tmp_path, d["obs"], DEFAULT_ENV_KWARGS)


def test_capture_weights_read_the_angle_from_the_precision_observation():
    import gymnasium as gym

    import ssap_env  # noqa: F401
    from training.imitation.bc import capture_angle_rad

    env = gym.make("UnderactuatedPointing-v0", **DEFAULT_ENV_KWARGS)
    obs, info = env.reset(seed=5)
    rows, want = [obs], [info.get("attitude_error")]
    for _ in range(3):
        obs, _, _, _, info = env.step(np.array([1.0, -0.5], dtype=np.float32))
        rows.append(obs)
        want.append(info["attitude_error"])
    got = capture_angle_rad(np.stack(rows).astype(np.float32))
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-5)  # the env's angle to the nearer rest attitude, rad
    with pytest.raises(ValueError, match="precision observation"):
        capture_angle_rad(np.zeros((2, 30), np.float32))
    for kwargs, match in (({"capture_weight": 0.0}, "capture_weight must be"),
                          ({"capture_deg": 0.05}, r"capture_deg must be an angle in \(0.1, 180\]")):
        with pytest.raises(ValueError, match=match):
            FitOptions(**kwargs)


def test_a_slew_fit_outside_an_angle_sees_only_those_rows_with_their_statistics(data):
    out, _ = data
    d = load_episodes([out])
    d["episode_of"] = np.concatenate([np.full(e["steps"], k) for k, e in enumerate(d["episodes"])])
    from training.imitation.bc import capture_angle_rad

    angles = np.degrees(capture_angle_rad(d["obs"]))
    cut = float(np.median(angles))  # half the rows on each side
    opts = FitOptions(epochs=1, net_arch=(8,), validation=0.0, outside_deg=cut)
    fitted = fit(d["obs"], d["label"], d["episode_of"], opts)
    far = d["obs"][angles >= cut]
    assert fitted["train_samples"] == len(far) < len(d["obs"])
    np.testing.assert_allclose(fitted["obs_mean"], far.astype(np.float64).mean(axis=0))
    with pytest.raises(ValueError, match="no row of the data is that far"):
        fit(d["obs"], d["label"], d["episode_of"], FitOptions(epochs=1, net_arch=(8,),
                                                             outside_deg=float(angles.max()) + 1e-3))
    for bad in (-1.0, 180.0, math.nan, True):
        with pytest.raises(ValueError, match=r"outside_deg must be 0 \(every row\) or an angle in \(0, 180\)"):
            FitOptions(outside_deg=bad)


def test_the_capture_network_learns_only_the_lqr_rows_and_the_gate_picks_it_inside(tmp_path, agent, capsys):
    from training.imitation.gated import GatedAgent, capture_rows
    from training.imitation.gated import main as gated_main

    flown = CollectOptions(episodes=2, seed=930, time_limit_s=5.0, capture_deg=180.0)
    collect(flown, tmp_path / "flown", make_expert=FakeExpert)
    pushed = CollectOptions(episodes=1, seed=940, time_limit_s=5.0, perturb_every=4, perturb_phase="capture")
    collect(pushed, tmp_path / "pushed", make_expert=HandingOverExpert)
    collect(CollectOptions(episodes=1, seed=950, time_limit_s=5.0), tmp_path / "plain", make_expert=FakeExpert)
    rows = capture_rows([tmp_path / "flown", tmp_path / "pushed"], 180.0)
    # every row of the LQR-flown collection, the pushed one's from its first push (step 24) on
    assert len(rows["obs"]) == 2 * 50 + (50 - 24) and sorted(set(rows["episode_of"].tolist())) == [0, 1, 2]
    with np.load(tmp_path / "pushed" / "episodes" / "episode_0000000.npz") as z:
        np.testing.assert_array_equal(rows["obs"][100:], z["obs"][24:])
    with pytest.raises(ValueError, match="not the LQR's"):
        capture_rows([tmp_path / "plain"], 1.0)
    with pytest.raises(ValueError, match="not the LQR's"):
        capture_rows([tmp_path / "flown"], 200.0)  # flown with a smaller angle than asked for

    class Const:
        def __init__(self, value):
            self.value = value

        def predict(self, obs, deterministic=True):
            return np.full((len(obs), 2), self.value, np.float32), None

    gate = GatedAgent(Const(1.0), Const(-1.0), capture_deg=130.0)
    d = load_episodes([tmp_path / "flown"])
    from training.imitation.bc import capture_angle_rad

    angles = np.degrees(capture_angle_rad(d["obs"]))
    assert (angles < 130.0).any() and (angles >= 130.0).any()  # both sides of the gate
    for o, a in zip(d["obs"], angles, strict=True):
        assert gate.predict(o)[0][0] == (-1.0 if a < 130.0 else 1.0)
    batch, _ = gate.predict(d["obs"])  # a batch splits row by row
    np.testing.assert_array_equal(batch[:, 1], np.where(angles < 130.0, -1.0, 1.0))
    for bad in (0.0, -1.0, 181.0, math.nan):
        with pytest.raises(ValueError, match=r"capture_deg must be an angle in \(0, 180\]"):
            GatedAgent(Const(1.0), Const(-1.0), capture_deg=bad)
    folder, _, _ = agent
    out = tmp_path / "gated"
    assert gated_main([str(tmp_path / "flown"), "--slew", str(folder), "--capture-deg", "180", "--out", str(out),
                       "--epochs", "1", "--net-arch", "8"]) == 0
    record = json.loads((out / "card.json").read_text())
    assert record["policy"] == "gated" and record["capture_fit"]["rows"] == 100
    assert (out / "capture" / "model.zip").is_file() and (out / "slew" / "model.zip").is_file()
    assert record["data"]["capture"][0]["episodes"] == 2 and record["git_commit"]
    from training.loading import load_agent

    pair = load_agent(out)  # self-contained: the slew network was copied in
    assert isinstance(pair, GatedAgent) and pair.capture_deg == 180.0 and pair.env_kwargs == record["env_kwargs"]
    slew = load_agent(folder)
    np.testing.assert_array_equal(pair.predict(d["obs"][:5])[0], pair.capture.predict(d["obs"][:5])[0])
    far = d["obs"][:1].copy()
    from ssap_env.layout import O_EVEC

    far[0, O_EVEC:O_EVEC + 3] = 1.0  # pi rad on each axis: outside any gate
    np.testing.assert_array_equal(pair.predict(far)[0], slew.predict(far)[0])
    with pytest.raises(SystemExit):  # --out must not hold --slew (it is copied into --out)
        gated_main([str(tmp_path / "flown"), "--slew", str(folder), "--capture-deg", "1", "--out", str(folder.parent)])
    # the expert's own labels: a plain collection qualifies, every row inside D as flown
    assert len(capture_rows([tmp_path / "plain"], 180.0, labels="expert")["obs"]) == 50
    # a third network inside --inner-deg: the capture part is itself a gated pair, its inside a copy of --inner
    nested = tmp_path / "nested"
    assert gated_main([str(tmp_path / "plain"), "--capture-labels", "expert", "--slew", str(folder), "--capture-deg",
                       "180", "--inner", str(out / "capture"), "--inner-deg", "130", "--out", str(nested),
                       "--epochs", "1", "--net-arch", "8"]) == 0
    three = load_agent(nested)
    assert isinstance(three.capture, GatedAgent) and three.capture.capture_deg == 130.0
    np.testing.assert_array_equal(three.predict(d["obs"])[0], three.capture.predict(d["obs"])[0])  # all inside 180
    inner = np.degrees(capture_angle_rad(d["obs"])) < 130.0
    np.testing.assert_array_equal(three.predict(d["obs"][inner])[0], pair.capture.predict(d["obs"][inner])[0])
    # --outside-deg: the network outside the inner gate fits only the rows it can fly (at least DEG from rest)
    plain_deg = np.degrees(capture_angle_rad(capture_rows([tmp_path / "plain"], 180.0, "expert")["obs"]))
    cut = float(np.median(plain_deg))
    assert gated_main([str(tmp_path / "plain"), "--capture-labels", "expert", "--slew", str(folder), "--capture-deg",
                       "180", "--inner", str(out / "capture"), "--inner-deg", "130", "--outside-deg", str(cut),
                       "--out", str(tmp_path / "outside"), "--epochs", "1", "--net-arch", "8"]) == 0
    fitted = json.loads((tmp_path / "outside" / "card.json").read_text())["capture_fit"]
    assert fitted["rows"] == 50 and fitted["rows_fitted"] == int(np.sum(plain_deg >= cut)) < 50
    assert fitted["fit"]["outside_deg"] == cut
    # --members 2: the capture network is the average of the fits with seeds 0 and 1, exactly
    from training.imitation.ensemble import _actor_state, merge_actors

    for name, extra in (("m2", ["--members", "2"]), ("s1", ["--seed", "1"]),
                        ("m2w", ["--members", "2", "--workers", "2"])):
        assert gated_main([str(tmp_path / "flown"), "--slew", str(folder), "--capture-deg", "180", "--out",
                           str(tmp_path / name), "--epochs", "1", "--net-arch", "8", *extra]) == 0
    m2 = json.loads((tmp_path / "m2" / "card.json").read_text())["capture_fit"]
    assert [m["seed"] for m in m2["members"]] == [0, 1] and not list((tmp_path / "m2").glob("capture_member*"))
    want = merge_actors([_actor_state(load_agent(f)) for f in (out / "capture", tmp_path / "s1" / "capture")])
    got = _actor_state(load_agent(tmp_path / "m2" / "capture"))
    assert list(got) == list(want) and all(bool((got[k] == want[k]).all()) for k in want)
    parallel = _actor_state(load_agent(tmp_path / "m2w" / "capture"))  # --workers 2: the same fits, at once
    assert all(bool((parallel[k] == want[k]).all()) for k in want)
    assert json.loads((tmp_path / "m2" / "capture" / "card.json").read_text())["command"].endswith("--members 2")
    inner_args = ["--inner", str(out / "capture"), "--inner-deg", "130"]
    for bad, match in (([*inner_args[:2]], "--inner and --inner-deg go together"),
                       ([*inner_args[:3], "180"], "--inner-deg must be an angle in"),
                       (["--outside-deg", "10"], "--outside-deg goes with --inner"),
                       ([*inner_args, "--outside-deg", "130"], r"--outside-deg must be an angle in \[0, --inner-deg"),
                       ([*inner_args, "--outside-deg", "nan"], r"--outside-deg must be an angle in \[0, --inner-deg"),
                       ([*inner_args, "--outside-deg", str(min(129.99, plain_deg.max() + 1e-3))],
                        "no row of the data"), (["--members", "0"], r"--members must be an integer in \[1, 8\]"),
                       (["--workers", "0"], r"--workers must be an integer in \[1, \d+\]")):
        with pytest.raises(SystemExit):
            gated_main([str(tmp_path / "plain"), "--capture-labels", "expert", "--slew", str(folder), "--capture-deg",
                        "180", *bad, "--out", str(tmp_path / "bad")])
        assert re.search(match, capsys.readouterr().err), bad
    with pytest.raises(SystemExit):
        gated_main([str(tmp_path / "plain"), "--slew", str(folder), "--capture-deg", "1", "--out", str(out)])


def test_the_shipped_data_sample_is_the_env_flown_with_its_actions():
    """training/imitation/sample: replaying each episode's flown actions from its seed gives back its observations,
    and the capture-expert sample's rows inside 3 deg are the ones a capture network learns from."""
    from pathlib import Path

    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the ids)
    from training.imitation.collect import ENV_ID
    from training.imitation.gated import capture_rows

    sample = Path(__file__).resolve().parents[1] / "training" / "imitation" / "sample"
    for name in ("expert", "expert_c3"):
        settings = json.loads((sample / name / "collect.json").read_text())
        data = load_episodes([sample / name])
        assert len(data["episodes"]) == settings["episodes"] == 3
        env = gym.make(ENV_ID, **settings["env_kwargs"])
        for path in sorted((sample / name / "episodes").glob("episode_*.npz")):
            with np.load(path) as z:
                obs, flown, index, success = z["obs"], z["flown"], int(z["index"]), bool(z["success"])
            first, _ = env.reset(seed=settings["seed"] + index)
            np.testing.assert_array_equal(first, obs[0])
            for k in range(len(obs) - 1):
                o, _, terminated, truncated, info = env.step(flown[k])
                np.testing.assert_allclose(o, obs[k + 1], rtol=0, atol=1e-5)
                assert not (terminated or truncated)
            assert success and bool(env.step(flown[-1])[4]["is_success"])  # the last action ends the episode
    rows = capture_rows([sample / "expert_c3"], 3.0)
    assert 0 < len(rows["obs"]) < len(load_episodes([sample / "expert_c3"])["obs"])
    with pytest.raises(ValueError, match="not the LQR's"):
        capture_rows([sample / "expert"], 3.0)


def test_phases_split_a_flight_at_its_milestones(tmp_path, capsys):
    from training.imitation.phases import fly_phases, main, summarize

    class Straight:
        """A stand-in agent whose env reports a falling attitude error: 10 deg - 1 deg per step, then inside."""
        env_kwargs = {"control_period": 0.5}

        def make_env(self, max_episode_steps):
            class Env:
                def reset(self, seed):
                    self.k = 0
                    return None, {}

                def step(self, action):
                    self.k += 1
                    err = max(10.0 - self.k, 0.05)
                    return None, 0.0, False, False, {"attitude_error_deg": err, "time": 0.5 * self.k,
                                                     "in_criterion": err < 0.1}

                def close(self):
                    pass
            return Env()

        def predict(self, obs):
            return np.zeros(2), None

    rows = fly_phases(Straight(), [{"t_criterion_s": 4.0}], 1, gate_deg=3.0, inner_deg=0.15)
    # errors 9, 8, ..., 1, 0.05 at t = 0.5, 1.0, ...: below 5 deg at step 6, below 3 at step 8, below 0.15 at 10
    assert rows == [{"start": 0, "t_opt_s": 4.0, "t_5deg_s": 3.0, "t_gate_s": 4.0, "t_inner_s": 5.0,
                     "t_entry_s": 5.0, "gate_entries": 1}]
    s = summarize(rows)
    assert s["over_t_opt"]["gate"]["median"] == 1.0 and s["phase_s"]["gate->inner"]["median"] == 1.0
    for bad, match in ((["--episodes", "0"], "--episodes must be in"), (["--gate-deg", "0"], "--gate-deg must be"),
                       (["--inner-deg", "nan"], "--inner-deg must be"),
                       (["--handover-deg", "3", "180"], "--handover-deg must be")):
        with pytest.raises(SystemExit):
            main(["imitation/gated3", "--out", str(tmp_path), *bad])
        assert match in capsys.readouterr().err


@pytest.mark.slow
def test_a_handover_at_the_start_is_the_tracking_experts_own_flight():
    """fly_handover: handed over before the first step, the expert flies the whole start, within 5 % of its bound."""
    from training.imitation.gated import BOUND
    from training.imitation.phases import fly_handover, summarize_handover
    from training.loading import load_agent

    bound = json.loads(BOUND.read_text())["starts"]
    rows = fly_handover(load_agent("imitation/gated3"), bound, 1, handover_deg=179.9)
    assert rows[0]["t_handover_s"] == 0.0 and rows[0]["t_opt_s"] == bound[0]["t_criterion_s"]
    assert 1.0 <= rows[0]["t_entry_s"] / rows[0]["t_opt_s"] < 1.05
    s = summarize_handover(rows)
    assert s["handover_to_entry_s"]["median"] == rows[0]["t_entry_s"]


def _coll(name, wall, learner=None, ran=None, **kw):
    d = {"folder": f"runs/{name}", "command": f"collect {name}", "wall_time_s": wall, "episodes": 10,
         "ran": 10 if ran is None else ran, "workers": 1}
    if learner:
        d.update(learner=learner, **kw)
    return d


def test_a_gated_pipeline_builds_each_dagger_learner_before_its_collection(tmp_path):
    """training.imitation.gated.pipeline: the stages in an order that runs, each once, with their times."""
    from training.imitation.gated import pipeline

    expert = _coll("expert", 100.0, ran=4)
    # the learner that flew the slew's DAgger round: its own pipeline, frozen when the data were read
    old = [{"command": "collect expert", "wall_time_s": 100.0, "git_commit": None, "partial": True},
           {"command": "bc old", "wall_time_s": 5.0, "git_commit": "a", "partial": False},
           {"command": "gated old", "wall_time_s": 7.0, "git_commit": "a", "partial": False}]
    slew_dagger = {**_coll("slew_d", 30.0, learner="runs/old", learner_pipeline=old), "workers": 2}
    # a capture DAgger round read by older code: only the learner's command is known
    cap_dagger = _coll("cap_d", 40.0, learner="runs/mid", learner_command="gated mid", learner_wall_time_s=9.0,
                       learner_git_commit="b")
    card = {"policy": "gated", "command": "gated new", "wall_time_s": 11.0, "git_commit": "c",
            "slew_from": {"command": "bc new", "fit_wall_time_s": 6.0, "git_commit": "c"},
            "inner_from": {"command": "gated hold", "fit_wall_time_s": 8.0, "git_commit": "a",
                           "data": [_coll("c3", 20.0)]},
            "data": {"slew": [expert, slew_dagger], "capture": [expert, cap_dagger]}}
    stages = pipeline(card)
    assert [s["command"] for s in stages] == [
        "collect expert", "collect c3", "bc old", "gated old", "collect slew_d --workers 2", "bc new", "gated hold",
        "gated mid", "collect cap_d", "gated new"]
    assert sum(s["wall_time_s"] for s in stages) == 100 + 20 + 5 + 7 + 30 + 6 + 8 + 9 + 40 + 11
    assert [s["partial"] for s in stages].count(True) == 1  # the resumed expert collection, once
    # an ensemble slew: each member's fit, then the merge, after the slew's data
    members = [{"command": f"bc m{k}", "wall_time_s": 4.0, "git_commit": "c"} for k in range(2)]
    merged = pipeline({**card, "slew_from": {**card["slew_from"], "command": "ensemble m0 m1",
                                             "member_stages": members}})
    names = [s["command"] for s in merged]
    assert names.index("collect slew_d --workers 2") < names.index("bc m0") < names.index("bc m1") \
        < names.index("ensemble m0 m1") < names.index("gated new")
    # at fit time a learner's card is read from its folder where no pipeline was frozen
    (tmp_path / "mid").mkdir()
    (tmp_path / "mid" / "card.json").write_text(json.dumps({**card, "command": "gated mid", "data": {
        "slew": [expert], "capture": [_coll("pushed", 3.0)]}, "inner_from": None}))
    card["data"]["capture"][1] = {**cap_dagger, "learner": str(tmp_path / "mid")}
    read = [s["command"] for s in pipeline(card, read_learners=True)]
    assert read.index("collect pushed") < read.index("gated mid") < read.index("collect cap_d")


def test_a_rerun_of_an_expert_collection_on_more_workers_stands_for_the_first():
    """Collections that differ only in --out and --workers run once, the fastest whole run, where the first
    stood, and are linked to the other folders; a DAgger collection (its learner's folder may have changed) or
    another seed still runs."""
    from training.imitation.gated import pipeline

    def coll(out, wall, seed=0, workers=1, **kw):
        return {**_coll(out, wall, **kw), "folder": f"runs/{out}", "workers": workers,
                "command": f"python -m training.imitation.collect --episodes 10 --seed {seed} --out runs/{out}"
                           + (f" --learner {kw['learner']}" if kw.get("learner") else "")}
    slow = coll("a", 100.0)
    old = [{"command": slow["command"], "wall_time_s": 90.0, "git_commit": None, "partial": True},
           {"command": "bc old runs/a", "wall_time_s": 5.0, "git_commit": "a", "partial": False}]
    card = {"policy": "gated", "command": "gated new", "wall_time_s": 11.0, "git_commit": "c",
            "slew_from": {"command": "bc new", "fit_wall_time_s": 6.0, "git_commit": "c"}, "inner_from": None,
            "data": {"slew": [slow, coll("b", 70.0, seed=1), coll("d", 30.0, learner="runs/old", learner_pipeline=old)],
                     "capture": [coll("a2", 60.0, workers=2)]}}
    stages = pipeline(card)
    assert [s["command"].split("--out ")[-1] if "collect" in s["command"] else s["command"] for s in stages] == [
        "runs/a2 --workers 2", "ln -sfn a2 runs/a", "runs/b", "bc old runs/a", "runs/d --learner runs/old",
        "bc new", "gated new"]
    assert sum(s["wall_time_s"] for s in stages) == 60 + 0 + 70 + 5 + 30 + 6 + 11
    # a resumed run (partial time) never stands for the group, however short its recorded time
    card["data"]["capture"] = [coll("a2", 120.0, workers=2)]
    card["data"]["slew"][0] = {**slow, "wall_time_s": 50.0, "ran": 4}
    assert pipeline(card)[0]["wall_time_s"] == 120.0 and not pipeline(card)[0]["partial"]


def test_agreement_counts_firmly_opposite_entries_per_band(tmp_path, capsys):
    """training.imitation.agreement: per band, rows, mean |a - label| (a clipped) and the firmly opposite share;
    the command on the shipped data sample, and its bad band edges."""
    from pathlib import Path

    from training.imitation.agreement import agreement, main

    actions = np.array([[2.0, 0.9], [-0.6, 0.1], [0.2, -0.2]])  # the first clipped to (1, 0.9)
    labels = np.array([[1.0, -1.0], [1.0, 0.1], [0.2, -0.2]])
    bands = agreement(actions, labels, np.array([0.1, 5.0, 50.0]), (0.0, 3.0, 10.0, 40.0, 180.0))
    assert [b["rows"] for b in bands] == [1, 1, 0, 1]
    assert bands[0]["mean_abs_diff"] == pytest.approx(0.95) and bands[0]["opposite"] == 0.5  # 0.9 vs -1
    assert bands[1]["opposite"] == 0.5 and bands[1]["mean_abs_diff"] == pytest.approx(0.8)
    assert math.isnan(bands[2]["mean_abs_diff"]) and bands[3]["mean_abs_diff"] == 0.0 and bands[3]["opposite"] == 0
    with pytest.raises(ValueError, match=r"must be \(N, 2\)"):
        agreement(actions[:, :1], labels[:, :1], np.zeros(3))
    sample = Path(__file__).resolve().parents[1] / "training" / "imitation" / "sample" / "expert"
    assert main(["imitation/gated3", str(sample), "--bands-deg", "0", "3", "180", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    rows = sum(b["rows"] for b in s["collections"][0]["bands"])
    assert s["collections"][0]["flown_by"] == "the expert" and rows > 0
    assert "firmly opposite" in (tmp_path / "report.md").read_text()
    for bad in (["--bands-deg", "3"], ["--bands-deg", "3", "3"], ["--bands-deg", "0", "190"]):
        with pytest.raises(SystemExit):
            main(["imitation/gated3", str(sample), "--out", str(tmp_path), *bad])
        assert "--bands-deg must be" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["imitation/gated3", str(tmp_path), "--out", str(tmp_path)])
    assert "no collect.json" in capsys.readouterr().err


def test_a_dagger_collection_keeps_the_record_of_the_agent_that_flew_it(tmp_path):
    """data_stage: a learner folder that now holds an agent built from the collection itself is refused, unless
    the collection's learner.json (frozen when it flew) says who flew it; collect writes that record."""
    from training.imitation.gated import LEARNER_RECORD, collect_command, data_stage

    folder, learner = tmp_path / "dagger", tmp_path / "agent"
    folder.mkdir()
    learner.mkdir()
    settings = {"env_id": "UnderactuatedPointing-v0", "episodes": 2, "seed": 7, "learner": str(learner),
                "label_band_deg": [3.0, 60.0], "label_every": 2, "env_kwargs": dict(DEFAULT_ENV_KWARGS)}
    (folder / "summary.json").write_text(json.dumps({"settings": settings, "episodes": 2, "steps": 10,
                                                     "wall_time_s": 5.0, "workers": 1, "ran": 2}))
    own = collect_command(settings, folder)
    (learner / "card.json").write_text(json.dumps({"command": "bc later", "wall_time_s": 1.0, "git_commit": "b",
                                                   "data": [{"folder": str(folder), "command": own}]}))
    assert data_stage(folder)["learner_command"] == "bc later"  # a plain learner card: its one stage
    circular = {"policy": "gated", "command": "gated later", "slew_from": {"command": "bc later"},
                "data": {"slew": [{"folder": str(folder), "command": own}], "capture": []}}
    (learner / "card.json").write_text(json.dumps(circular))
    with pytest.raises(ValueError, match="built from this very collection"):
        data_stage(folder)
    record = {"learner_command": "gated earlier", "learner_wall_time_s": 3.0, "learner_git_commit": "a",
              "learner_pipeline": [{"command": "gated earlier", "wall_time_s": 3.0, "git_commit": "a",
                                    "partial": False}]}
    (folder / LEARNER_RECORD).write_text(json.dumps(record))
    got = data_stage(folder)
    assert got["learner_command"] == "gated earlier" and got["learner_pipeline"] == record["learner_pipeline"]


def test_a_mirrored_fit_sees_each_row_and_its_mirror_in_one_episode(data):
    from ssap_env.symmetry import mirror_actions, mirror_observations

    out, _ = data
    d = load_episodes([out])
    episode_of = np.concatenate([np.full(e["steps"], k) for k, e in enumerate(d["episodes"])])
    plain = fit(d["obs"], d["label"], episode_of, FitOptions(epochs=1, net_arch=(8,), validation=0.34))
    both = fit(d["obs"], d["label"], episode_of, FitOptions(epochs=1, net_arch=(8,), validation=0.34, mirror=True))
    # the same episode held out, with its mirror: twice the rows on each side of the split
    assert (both["train_samples"], both["validation_samples"]) == (2 * plain["train_samples"],
                                                                   2 * plain["validation_samples"])
    stacked = np.concatenate([d["obs"], mirror_observations(d["obs"])]).astype(np.float64)
    np.testing.assert_allclose(both["obs_mean"], stacked.mean(axis=0), atol=1e-7)
    flipped = mirror_actions(d["label"])
    assert np.array_equal(flipped[:, 0], -d["label"][:, 0]) and np.array_equal(flipped[:, 1], d["label"][:, 1])
    with pytest.raises(ValueError, match="mirror must be True or False"):
        FitOptions(mirror=1)
