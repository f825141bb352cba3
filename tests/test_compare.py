"""The comparison command and the shipped agents."""

import shutil
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from training.compare import main
from training.loading import AGENTS_DIR, shipped_folders

ROOT = Path(__file__).resolve().parent.parent

SHIPPED = [p.name for p in shipped_folders(top_level_only=True)]


def _table(capsys) -> str:
    return "\n".join(line for line in capsys.readouterr().out.splitlines() if line.startswith("|"))


def test_compare_runs_writes_report_and_is_deterministic(tmp_path, capsys):
    argv = ["--episodes", "3", "--time-limit", "400", "--quiet", "--agents"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    first = _table(capsys)
    assert "analytic" in first and "success paper" in first
    report = (tmp_path / "a" / "report.md").read_text()
    assert first.splitlines()[2] in report
    for fig in ("cdf_tf.png", "pointing_error_band.png", "trajectory.png"):
        assert (tmp_path / "a" / fig).stat().st_size > 1000
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0
    assert _table(capsys) == first


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_agent_loads_and_acts(name):
    from training.loading import load_agent

    agent = load_agent(name)
    env = agent.make_env()
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        action, _ = agent.predict(obs)
        assert env.action_space.contains(np.asarray(action, dtype=np.float32))
        obs, _, term, trunc, _ = env.step(action)
        assert env.observation_space.contains(obs)
    assert isinstance(env.unwrapped, gym.Env)


def test_compare_rejects_a_missing_agent(tmp_path):
    with pytest.raises((FileNotFoundError, ValueError), match="nope"):
        main(["--episodes", "1", "--quiet", "--agents", str(Path(tmp_path) / "nope"), "--out", str(tmp_path)])


def test_wilson_interval_stays_meaningful_at_0_and_100_percent():
    from scipy.stats import binomtest

    from baselines.reporting import wilson_interval

    assert wilson_interval(0, 50) == (0.0, pytest.approx(0.0713, abs=1e-4))
    assert wilson_interval(50, 50) == (pytest.approx(0.9287, abs=1e-4), 1.0)
    ci = binomtest(43, 50).proportion_ci(method="wilson")
    assert wilson_interval(43, 50) == (pytest.approx(ci.low), pytest.approx(ci.high))
    with pytest.raises(ValueError, match="successes=3, n=2"):
        wilson_interval(3, 2)


def test_paper_column_uses_the_papers_thresholds_not_the_envs(tmp_path, capsys):
    # the env's success keywords end episodes at 5 deg (at first entry: --hold-time 0): the paper's column must not
    # count them
    assert main(["--episodes", "2", "--time-limit", "600", "--quiet", "--agents", "--out", str(tmp_path),
                 "--hold-time", "0", "--env-kwargs", "success_angle_deg:5", "success_rate_deg_s:0.5"]) == 0
    row = next(line for line in _table(capsys).splitlines() if line.startswith("| analytic"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[1].startswith("0.0 % [0.0, ") and cells[3].startswith("100.0 % [")  # paper 0 %, 5 deg 100 %
    assert cells[4] == "nan"  # t_f: the paper's criterion never held


@pytest.mark.skipif("ppo" not in SHIPPED, reason="no shipped ppo agent")
def test_compare_refuses_an_agent_trained_on_other_env_settings(tmp_path, capsys):
    argv = ["--episodes", "1", "--time-limit", "20", "--quiet", "--out", str(tmp_path), "--agents",
            str(AGENTS_DIR / "ppo")]
    with pytest.raises(ValueError) as err:
        main(argv)
    message = str(err.value)
    assert "'ppo'" in message and "time_limit: 1500.0 (card) vs 20.0 (here)" in message
    assert "--allow-env-mismatch" in message
    with pytest.raises(ValueError, match=r"success_angle_deg: 0.1 \(card\) vs 0.2 \(here\)"):
        main([*argv[:-2], "--env-kwargs", "success_angle_deg:0.2", "--agents", str(AGENTS_DIR / "ppo")])
    assert main([*argv, "--allow-env-mismatch"]) == 0
    assert "| ppo |" in capsys.readouterr().out


@pytest.mark.skipif("ppo" not in SHIPPED, reason="no shipped ppo agent")
def test_compare_takes_a_bare_sb3_model_with_algo(tmp_path, capsys):
    import shutil

    bare = tmp_path / "mine"
    bare.mkdir()
    for name in ("model.zip", "vecnormalize.pkl"):
        shutil.copy(AGENTS_DIR / "ppo" / name, bare / name)
    argv = ["--episodes", "1", "--time-limit", "20", "--quiet", "--out", str(tmp_path / "out"),
            "--agents", str(bare / "model.zip")]
    with pytest.raises(FileNotFoundError, match="--algo"):
        main(argv)
    assert main([*argv, "--algo", "ppo"]) == 0
    assert "| mine/model.zip |" in capsys.readouterr().out


def test_shipped_cards_name_the_commit_training_started_from_or_say_it_is_unknown():
    import json
    import re

    cards = [p / "card.json" for p in shipped_folders()]
    assert cards
    for path in cards:
        card = json.loads(path.read_text())
        if card.get("training_commit_known") is False:  # trained before cards read the commit at the start
            assert "unknown" in card["git_commit_note"], path
            continue
        assert re.fullmatch(r"[0-9a-f]{40}", card["git_commit"]), path
        assert card["git_dirty"] is False or "git_dirty_note" in card, path
        if card.get("policy") == "gated":  # training.imitation.gated: two fits, each of its own commit
            assert card["git_commit_read"] == "when the capture fit started", path
            slew = json.loads((path.parent / card["slew"] / "card.json").read_text())
            assert re.fullmatch(r"[0-9a-f]{40}", slew["git_commit"]) and slew["git_dirty"] is False, path
            assert card["slew_from"]["git_commit"] == slew["git_commit"], path
            continue
        if "distillation" in card:  # training.imitation.distill: rounds, not steps
            assert card["git_commit_read"] == "when this invocation of the distillation started", path
            first = (card.get("invocations") or [{"from_round": 0, "git_commit": card["git_commit"]}])[0]
            assert first["from_round"] == 0 and first["git_commit"] == card["git_commit"], path
            continue
        first = card["invocations"][0]
        assert first["from_step"] == 0 and first["git_commit"] == card["git_commit"], path
        assert card["time_to_solve"] is None or card["time_to_solve"]["success_rate"] >= 0.99, path


def _git(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=False)


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_shipped_cards_name_a_commit_that_precedes_the_agent():
    """Provenance: each card's training commit exists and is an ancestor of the commit that shipped the agent (the
    newest commit that changed its card: a retrained agent replaces the card); a dirty tree is explained in the card
    and marked in the shipped-agents table of docs/results.md."""
    import json

    if _git("rev-parse", "--is-inside-work-tree").stdout.strip() != "true":
        pytest.skip("not a git clone")
    table = (ROOT / "docs" / "results.md").read_text()
    for path in [p / "card.json" for p in shipped_folders()]:
        card = json.loads(path.read_text())
        name = str(path.parent.relative_to(AGENTS_DIR))
        commit = card["git_commit"]
        assert _git("cat-file", "-e", f"{commit}^{{commit}}").returncode == 0, f"{name}: {commit} is not a commit"
        changed = _git("log", "--format=%H", "--", str(path.relative_to(ROOT))).stdout.split()
        assert changed, f"{name}: its card is not committed"
        shipped = changed[0]
        assert _git("merge-base", "--is-ancestor", commit, shipped).returncode == 0, \
            f"{name}: training commit {commit[:7]} does not precede {shipped[:7]}, which shipped the agent"
        if card["git_dirty"]:
            assert card.get("git_dirty_note") or card.get("git_commit_note"), f"{name}: dirty tree, no note"
            row = next((line for line in table.splitlines() if line.startswith(f"| `{name}`")), "")
            assert "dirty" in row, f"{name}: trained from a dirty tree, not marked in docs/results.md"


@pytest.mark.skipif("precision_ppo" not in SHIPPED, reason="no shipped precision_ppo agent")
def test_a_precision_agent_runs_through_its_own_interface_on_the_same_starts(tmp_path, capsys):
    # its card says UnderactuatedPointingPrecision-v0: only interface keywords differ from this v0 comparison
    assert main(["--episodes", "2", "--quiet", "--out", str(tmp_path), "--agents",
                 str(AGENTS_DIR / "precision_ppo")]) == 0
    out = capsys.readouterr().out
    assert "| precision_ppo | 100.0 % [" in out
    assert "precision_ppo: action_mode='increment', observation='precision', shaping_weight=1.0" in out
    # a setting that is not interface is still refused
    with pytest.raises(ValueError, match=r"success_angle_deg: 0.1 \(card\) vs 0.2 \(here\)"):
        main(["--episodes", "1", "--quiet", "--out", str(tmp_path), "--env-kwargs", "success_angle_deg:0.2",
              "--agents", str(AGENTS_DIR / "precision_ppo")])


@pytest.mark.skipif("ppo" not in SHIPPED, reason="no shipped ppo agent")
def test_an_agent_at_another_control_period_runs_at_its_own_on_the_same_starts(tmp_path, capsys):
    import json

    # the shipped ppo agent (momentum commands every 0.5 s), its card saying 0.1 s: an interface difference
    fast = tmp_path / "fast"
    shutil.copytree(AGENTS_DIR / "ppo", fast)
    card = json.loads((fast / "card.json").read_text())
    card["env_kwargs"] = {**card["env_kwargs"], "control_period": 0.1}
    (fast / "card.json").write_text(json.dumps(card))
    out = tmp_path / "out"
    assert main(["--episodes", "1", "--quiet", "--hold-time", "0", "--no-optimal", "--out", str(out),
                 "--agents", str(fast)]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("| fast |"))
    assert row.split("|")[3].strip().startswith("100.0 % [")  # it flew the slew at 0.1 s: 1 deg reached
    assert "fast: control_period=0.1" in text
    report = (out / "report.md").read_text()
    assert "each policy's own step ends (its control period: analytic 0.5 s, fast 0.1 s)" in report
    assert json.loads((out / "summary.json").read_text())["interfaces"]["fast"] == {"control_period": 0.1}


@pytest.mark.skipif("residual_ppo" not in SHIPPED or not (AGENTS_DIR / "hmax1" / "residual_ppo").exists(),
                    reason="no shipped residual agents")
def test_agents_of_the_same_folder_name_are_told_apart(tmp_path, capsys):
    assert main(["--episodes", "1", "--time-limit", "20", "--quiet", "--allow-env-mismatch", "--out", str(tmp_path),
                 "--agents", str(AGENTS_DIR / "residual_ppo"), str(AGENTS_DIR / "hmax1" / "residual_ppo")]) == 0
    out = capsys.readouterr().out
    assert "| residual_ppo |" in out and "| hmax1/residual_ppo |" in out


def test_failures_say_where_the_runs_that_did_not_hold_ended():
    """Parked (never inside, at rest outside the criterion), still turning, or inside once and then left."""
    import math

    from training.compare import failures

    deg = math.pi / 180
    nan = np.nan
    out = {  # five runs of three step ends: held, parked at 2 deg, still turning, left, parked at 0.5 deg
        "t_f": np.array([70.0, nan, nan, nan, nan]),
        "t_reached": np.array([[10.0] * 3, [nan] * 3, [nan] * 3, [20.0] * 3, [nan] * 3]),
        "rate": np.array([[1, 1, nan], [1, 1e-4, 1e-4], [1, 1, 0.02], [1, 1, 1], [1, 5e-5, nan]]) * deg,
        "final_attitude_error": np.array([0.01, 2.0, 30.0, 1.0, 0.5]) * deg,
        # run 1 creeps in (2.6 -> 2.0 deg over its run), run 4 has stopped (0.5 deg since the start)
        "attitude_error": np.array([[5, 1, nan], [2.6, 2.3, 2.0], [40, 35, 30], [9, 1, 1], [0.5, 0.5, nan]]) * deg,
        "final_action_abs": np.array([[0.0, 0.0], [0.03, 0.02], [1.0, 1.0], [0.1, 0.1], [0.0, 0.001]]),
    }
    f = failures(out, hold_s=60.0, period=200.0)  # 300 s back is 2 steps (1.5 rounds to 2)
    assert (f["parked"], f["moving"], f["left"]) == ([1, 4], [2], [3])
    np.testing.assert_allclose(f["parked_error_deg"], [0.5, 1.25, 2.0])
    np.testing.assert_allclose(f["parked_creep_deg"], [0.0, 0.3, 0.6], atol=1e-6)  # run 4 back to its start
    np.testing.assert_allclose(f["parked_action_abs"], [0.001, 0.0155, 0.03])
    # without a hold, the runs that reached count as successes
    f = failures(out, hold_s=0.0)
    assert (f["parked"], f["moving"], f["left"]) == ([1, 4], [2], [])



def test_failures_say_how_close_the_runs_that_left_came_to_holding():
    """For the runs that reached the criterion and did not hold: the share of the last CREEP_S s inside, and
    the longest stretch inside."""
    import math

    from training.compare import failures

    deg, nan = math.pi / 180, np.nan
    out = {  # two runs of six step ends, 100 s apart (300 s = 3 steps); both left
        "t_f": np.array([nan, nan]), "t_reached": np.array([[100.0] * 3, [100.0] * 3]),
        "attitude_error": np.array([[9, 0.05, 0.05, 0.5, 0.05, 0.05], [9, 0.05, 1, 1, 1, nan]]) * deg,
        "rate": np.array([[1, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3], [1, 1e-3, 1, 1, 1, nan]]) * deg,
        "final_attitude_error": np.array([0.05, 1.0]) * deg, "final_action_abs": np.zeros((2, 2)),
    }
    f = failures(out, hold_s=60.0, period=100.0)
    assert f["left"] == [0, 1] and f["parked"] == []
    np.testing.assert_allclose(f["left_inside_share"], [0.0, 1 / 3, 2 / 3])  # run 1: its last 3 step ends
    np.testing.assert_allclose(f["left_longest_inside_s"], [100.0, 150.0, 200.0])


def test_rollouts_record_the_mean_action_size_of_each_episodes_last_minute():
    """final_action_abs: |action| per wheel averaged over the last FINAL_ACTION_S of each run, short runs whole."""
    from baselines.policies.evaluation import FINAL_ACTION_S, rollout_from_states
    from ssap_env.initial_states import paper_states

    class Ramp:  # |a| = 0.01 k on step k (both wheels, opposite signs): the last minute's mean is known
        def __init__(self, env):
            self.k = 0

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.k += 1
            return np.tile([0.01 * self.k, -0.01 * self.k], (len(obs), 1)), state

    states = paper_states(np.random.default_rng(0), 2, (10.0, 6.3, 8.5), 0.85)
    period, limit = 0.5, 100.0  # 200 steps; the last 60 s are steps 81-200
    out = rollout_from_states(Ramp, states, env_kwargs={"control_period": period, "success_angle_deg": 1e-9},
                              time_limit=limit)
    window = int(FINAL_ACTION_S / period)
    expected = 0.01 * np.mean(np.arange(200 - window + 1, 201))
    np.testing.assert_allclose(out["final_action_abs"], expected, rtol=1e-12)
    short = rollout_from_states(Ramp, states[:1], env_kwargs={"control_period": period}, time_limit=20.0)
    np.testing.assert_allclose(short["final_action_abs"], 0.01 * np.mean(np.arange(1, 41)), rtol=1e-12)
