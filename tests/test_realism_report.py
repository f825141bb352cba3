"""The robustness report (issue 11, part 3): one command, every policy, each knob's levels, a table and a plot."""

import json

from training.robustness import LEVELS, main


def test_robustness_report_runs_on_a_subset(tmp_path):
    assert main(["--episodes", "2", "--knobs", "command delay (s)", "--time-limit", "30", "--out", str(tmp_path),
                 "--workers", "1"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary) == ["ideal", "command delay (s)", "realistic set", "UnderactuatedPointingRealistic-v0"]
    assert len(summary["command delay (s)"]) == len(LEVELS["command delay (s)"])
    policies = summary["ideal"][0]["policies"]
    assert "analytic" in policies and 0.0 <= policies["analytic"]["success_1deg_rate"] <= 1.0
    assert (tmp_path / "success.png").stat().st_size > 0
    assert "| analytic |" in (tmp_path / "report.md").read_text()


def test_every_level_is_a_valid_realism():
    from ssap_env import UnderactuatedPointingEnv

    for levels in LEVELS.values():
        for knobs in levels:
            UnderactuatedPointingEnv(realism=knobs)
