"""baselines.optimal.ceiling and training.compare --optimal: the minimum-time bound beside every policy."""

import json
import math

import numpy as np
import pytest

from baselines.optimal.ceiling import load_bound, ratios
from training.compare import initial_conditions


def _write(path, states, t, key="t_opt_s", params=None):
    records = [{"index": i, "x0": states[i].tolist(), key: t[i]} for i in range(len(t))]
    meta = {"command": "test", **({} if params is None else {"params": params.as_dict()})}
    path.write_text(json.dumps({"meta": meta, "starts": records}))


def test_a_bound_for_other_spacecraft_parameters_is_refused(tmp_path):
    from ssap_env.params import SpacecraftParams

    states, _ = initial_conditions(2, 12345, {})
    low = SpacecraftParams(max_wheel_momentum=1.0)
    _write(tmp_path / "results.json", states, [50.0, 60.0], params=low)
    with pytest.raises(ValueError, match=r"max_wheel_momentum': \(1.0, 2.0\)"):
        load_bound(tmp_path, states)
    assert load_bound(tmp_path, states, low).t[1] == 60.0
    # the starts do not depend on h_max, so a comparison at h_max = 1 takes it
    states_low, _ = initial_conditions(2, 12345, {"params": {"max_wheel_momentum": 1.0}})
    np.testing.assert_array_equal(states_low, states)


def test_bound_matches_the_starts_and_flags_violations(tmp_path):
    states, _ = initial_conditions(4, 12345, {})
    _write(tmp_path / "results.json", states, [50.0, math.nan, 40.0, 60.0])
    b = load_bound(tmp_path, states)
    assert b.key == "t_opt_s" and np.isnan(b.t[1]) and b.t[0] == 50.0
    r = ratios(np.array([100.0, 90.0, 39.5, math.nan]), b.t)
    assert r["starts"] == 2 and r["violations"] == [2]
    assert r["median"] == pytest.approx((2.0 + 39.5 / 40.0) / 2)
    # the t_f and the bound over the same starts as the ratios: (median, p10, p90, max)
    assert r["t_f_s"][0] == pytest.approx((100.0 + 39.5) / 2) and r["t_f_s"][3] == 100.0
    assert r["bound_s"][0] == pytest.approx(45.0) and r["bound_s"][3] == 50.0


def test_a_faster_known_optimum_moves_the_violation_not_the_ratio(tmp_path):
    states, _ = initial_conditions(3, 12345, {})
    bound, wide = np.array([50.0, 60.0, 70.0]), np.array([50.0, 48.0, math.nan])
    r = ratios(np.array([49.0, 55.0, 80.0]), bound, wide)
    # start 0 beats every known time: an error; start 1 only the bound's, which a wider multistart beat
    assert r["violations"] == [0] and r["below_bound"] == [1]
    assert r["best_known_ratio"] == [pytest.approx(55.0 / 48.0)]
    assert r["median"] == pytest.approx(49.0 / 50.0) and r["worst"] == pytest.approx(80.0 / 70.0)  # vs the bound


def test_the_shipped_bound_knows_the_wide_multistarts_faster_optima():
    from baselines.optimal.ceiling import WIDE

    states, _ = initial_conditions(140, 12345, {})
    b = load_bound("s12345_n200", states)
    assert "s12345_n200" in WIDE and b.best_known is not None and "multistart" in b.best_known_source
    faster = np.flatnonzero(b.best_known < b.t * (1 - 1e-6))
    # docs/optimal.md: the wide multistart found faster optima (by more than 1e-6) on starts 13, 18 and 24 of the
    # first 50, and on starts 97 and 136 (studied alone: policies flew them faster than the bound)
    assert faster.tolist() == [13, 18, 24, 97, 136] and b.best_known[24] == pytest.approx(43.80, abs=0.01)
    others = np.setdiff1d(np.arange(50, 140), [97, 136])
    np.testing.assert_array_equal(b.best_known[others], b.t[others])  # starts no study covers
    from ssap_env.params import SpacecraftParams

    assert load_bound("s12345_n200_hmax1", states, SpacecraftParams(max_wheel_momentum=1.0)).best_known is None


def test_criterion_time_is_preferred_and_other_seeds_are_refused(tmp_path):
    states, _ = initial_conditions(3, 12345, {})
    _write(tmp_path / "results.json", states, [30.0, 31.0, 32.0], key="t_criterion_s")
    assert load_bound(tmp_path / "results.json", states).key == "t_criterion_s"
    other, _ = initial_conditions(3, 7, {})
    with pytest.raises(ValueError, match="not this comparison's start 0"):
        load_bound(tmp_path, other)
    with pytest.raises(FileNotFoundError, match="baselines.optimal"):
        load_bound(tmp_path / "missing", states)


def test_compare_reports_the_ratio_and_fails_on_a_violation(tmp_path):
    from training import compare

    states, _ = initial_conditions(3, 12345, {})
    _write(tmp_path / "ok.json", states, [40.0, 45.0, 50.0])
    argv = ["--episodes", "3", "--agents", "--quiet", "--time-limit", "600", "--out", str(tmp_path / "a"),
            "--optimal", str(tmp_path / "ok.json")]
    assert compare.main(argv) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    r = summary["ceiling"]["policies"]["analytic"]
    assert r["starts"] == 3 and r["median"] > 1.0 and r["violations"] == []
    assert (tmp_path / "a" / "tf_vs_topt.png").exists()
    _write(tmp_path / "bad.json", states, [1e4, 1e4, 1e4])  # a "bound" slower than the policy: a bug somewhere
    argv[-1] = str(tmp_path / "bad.json")
    argv[argv.index("--out") + 1] = str(tmp_path / "b")
    assert compare.main(argv) == 1
    report = (tmp_path / "b" / "report.md").read_text()
    assert "ERROR: faster than the best-known bound on starts [" in report and "]: investigate" in report
