"""The comparison command and the shipped agents."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from training.compare import AGENTS_DIR, main

SHIPPED = sorted(p.name for p in AGENTS_DIR.iterdir() if (p / "card.json").exists()) if AGENTS_DIR.exists() else []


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
