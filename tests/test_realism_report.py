"""The robustness report (issue 11, part 3): one command, every policy, each knob's levels, a table and a plot."""

import json

import pytest

from training.robustness import LEVELS, LEVELS_DOUBLE, main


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

    for levels in (*LEVELS.values(), *LEVELS_DOUBLE.values()):
        for knobs in levels:
            UnderactuatedPointingEnv(realism=knobs)


def test_double_levels_are_twice_the_realistic_ones():
    assert list(LEVELS_DOUBLE) == list(LEVELS) and all(len(v) == 1 for v in LEVELS_DOUBLE.values())
    assert LEVELS_DOUBLE["gyro ARW (rad/s/sqrt(Hz))"] == [{"gyro_noise_rad_s_sqrt_hz": 8.8e-5}]
    assert LEVELS_DOUBLE["max wheel speed (rpm)"] == [{"max_wheel_speed_rpm": 12_000.0}]
    assert LEVELS_DOUBLE["torque drop (fraction left)"][0]["fault_torque_fraction"] == 0.25
    assert LEVELS_DOUBLE["stuck wheel (s)"][0]["fault_duration_s"] == 60.0
    tau = LEVELS["external torque (x realistic)"][0]["external_torque_body_nm"]
    assert LEVELS_DOUBLE["external torque (x realistic)"][0]["external_torque_body_nm"] == tuple(2 * t for t in tau)


def test_robustness_report_with_hold_and_doubled_levels(tmp_path):
    assert main(["--episodes", "2", "--knobs", "sensor delay (s)", "--levels", "double", "--hold-time", "5",
                 "--time-limit", "40", "--out", str(tmp_path), "--workers", "1"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    (level,) = summary["sensor delay (s)"]
    assert level["level"] == "sensor_delay_s=0.2"
    for s in level["policies"].values():
        assert 0.0 <= s["held_rate"] <= s["success_rate"] <= 1.0
    assert "held 5 s" in (tmp_path / "report.md").read_text()
    with pytest.raises(SystemExit):
        main(["--hold-time", "50", "--time-limit", "40", "--out", str(tmp_path)])
