"""training.imitation.distill: DAgger from the analytic law, with its privileged labels."""

import json

import numpy as np
import pytest

import ssap_env
from baselines.policies.analytic import AnalyticPolicy
from ssap_env.layout import OBS_SIZE
from ssap_env.realism.knobs import REALISTIC
from ssap_env.vector_env import UnderactuatedPointingVectorEnv
from training.imitation.bc import FitOptions
from training.imitation.distill import DistillOptions, distill, fly, main, privileged_observations

REALISTIC_KWARGS = ssap_env.ENV_IDS["UnderactuatedPointingRealistic-v0"]
TINY_FIT = FitOptions(net_arch=(8,), epochs=1, batch_size=256, keep="last", validation=0.0)


def _tiny(**changes):
    base = {"env_id": "UnderactuatedPointing-v0", "env_kwargs": {"action_mode": "increment", "time_limit": 60.0},
            "rounds": 2, "episodes": 2, "n_envs": 2, "seed": 500, "fit": TINY_FIT}
    return DistillOptions(**{**base, **changes})


def test_privileged_observations_show_what_drawn_knowledge_shows():
    seeds = list(range(12))
    shown = UnderactuatedPointingVectorEnv(12, threads=1, **REALISTIC_KWARGS)  # nominal knowledge
    drawn = UnderactuatedPointingVectorEnv(
        12, threads=1, **{**REALISTIC_KWARGS, "realism": REALISTIC.replace(parameter_knowledge="drawn")})
    obs, _ = shown.reset(seed=seeds)
    want, _ = drawn.reset(seed=seeds)
    assert np.any(obs[:, :OBS_SIZE] != want[:, :OBS_SIZE])  # the variant draws what nominal knowledge hides
    got = privileged_observations(obs, shown.parameter_rows, shown.scenario.params)
    np.testing.assert_array_equal(got[:, :OBS_SIZE], want[:, :OBS_SIZE])
    np.testing.assert_array_equal(got[:, OBS_SIZE:], obs[:, OBS_SIZE:])  # the rest is left as it was


def test_the_law_flies_and_labels_every_step_with_its_own_action():
    options = _tiny(env_kwargs={"action_mode": "increment"}, n_envs=2)
    out = fly(options, [7, 8, 9])  # three starts on two copies: the third waits for a copy to end
    assert out["obs"].shape[0] == out["label"].shape[0] == out["episode"].shape[0] == out["steps"].sum()
    assert out["success"].all() and np.all(out["law_flown_share"] == 1.0)
    np.testing.assert_array_equal(np.unique(out["episode"]), [0, 1, 2])
    venv = UnderactuatedPointingVectorEnv(1, threads=1, action_mode="increment")
    first = out["obs"][out["episode"] == 2][0]
    obs, _ = venv.reset(seed=9)
    np.testing.assert_array_equal(first, obs[0])  # start i is env.reset(seed=seeds[i])
    law = AnalyticPolicy(venv)
    np.testing.assert_array_equal(out["label"][out["episode"] == 2][0], law.predict(obs)[0][0])


@pytest.mark.parametrize("bad, match", [
    ({"rounds": 0}, "rounds must be an integer >= 1"),
    ({"episodes": 1.5}, "episodes must be an integer >= 1"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"beta": 1.5}, r"beta must be in \[0, 1\]"),
    ({"privileged": "yes"}, "privileged must be True or False"),
    ({"env_id": "CartPole-v1"}, "env_id must be one of"),
    ({"seed": 12000, "episodes": 200}, "overlap the comparison's held-out starts 12345..13344"),
])
def test_bad_options_name_the_parameter(bad, match):
    with pytest.raises(ValueError, match=match):
        _tiny(**bad)


def test_rounds_resume_extend_and_refuse_other_settings(tmp_path):
    out = tmp_path / "d"
    summary = distill(_tiny(rounds=1), out, log=lambda _: None)
    assert [r["flown_by"] for r in summary["rounds"]] == ["law"]
    card = json.loads((out / "agent" / "card.json").read_text())
    assert card["env_id"] == "UnderactuatedPointing-v0" and card["distillation"]["round"] == 0
    assert card["git_commit_read"] == "when this invocation of the distillation started"
    assert [v["from_round"] for v in card["invocations"]] == [0]
    stamp = (out / "round_00.npz").stat().st_mtime_ns
    summary = distill(_tiny(rounds=2), out, log=lambda _: None)  # round 0 kept, round 1 flown by agent_00
    assert (out / "round_00.npz").stat().st_mtime_ns == stamp
    assert [r["flown_by"] for r in summary["rounds"]] == ["law", "agent_00"]
    assert summary["rounds"][1]["data_steps"] == summary["rounds"][0]["steps"] + summary["rounds"][1]["steps"]
    assert (out / "check_01.json").exists() and summary["check"]["agent"] == "agent_01"
    runs = json.loads((out / "invocations.json").read_text())
    assert [v["from_round"] for v in runs] == [0, 1]  # the second invocation began at round 1
    assert [v["from_round"] for v in json.loads((out / "agent_01" / "card.json").read_text())["invocations"]] == [0, 1]
    distill(_tiny(rounds=2), out, log=lambda _: None)  # nothing left to fit: no new invocation recorded
    assert len(json.loads((out / "invocations.json").read_text())) == 2
    shares = summary["held_share_by_agent"]
    assert set(shares) == {"agent_00", "agent_01"}
    best = max(shares.values())
    assert summary["chosen"] == max(a for a, v in shares.items() if v == best)  # the later one on a tie
    assert (json.loads((out / "agent" / "card.json").read_text())["distillation"]["round"]
            == int(summary["chosen"][-2:]))
    with pytest.raises(ValueError, match="other settings"):
        distill(_tiny(rounds=2, beta=0.5), out, log=lambda _: None)
    assert json.loads((out / "summary.json").read_text())["rounds"][1]["episodes"] == 2
    assert "| 1 | agent_00 |" in (out / "report.md").read_text()


def test_the_command_line_refuses_bad_input(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--out", "unused", "--rounds", "0"])
    assert e.value.code == 2
    assert "rounds must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize("unit", [False, True])
def test_a_constant_input_keeps_unit_scale_when_asked(unit):
    from training.imitation.bc import fit

    rng = np.random.default_rng(0)
    obs = np.column_stack([rng.normal(size=300), np.full(300, 0.37)]).astype(np.float32)
    label = np.tanh(obs[:, :1]).repeat(2, axis=1)
    fitted = fit(obs, label, np.arange(300) // 30,
                 FitOptions(net_arch=(4,), epochs=1, unit_constant=unit, keep="last"))
    assert fitted["constant_inputs"] == [1]
    assert fitted["obs_var"][0] == pytest.approx(obs[:, 0].astype(np.float64).var())
    assert (fitted["obs_var"][1] == 1.0) if unit else (fitted["obs_var"][1] < 1e-12)
