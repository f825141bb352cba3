"""The wide multistart's guess kinds and its study (``python -m baselines.optimal.multistart``, issue 22)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from baselines.optimal.solve import (
    WIDE_KINDS,
    OptimalOptions,
    analytic_guess,
    compressed_guess,
    guess_kind,
    interpolated_guess,
    long_way_guess,
    min_wide,
    perturbed_guess,
    time_scaled_guess,
    waypoint_guess,
    wheel_sign_guess,
    wide_plan,
)
from ssap_env.attitude import quat_error_angle
from ssap_env.params import SpacecraftParams

N = 12
P = SpacecraftParams()
X0 = np.array([0.1398124474762126, 0.8028123292719309, -0.3579893036136793, -0.455838241043773,
               -0.08366649791802211, 0.07259355498133556, -0.05794109522572644, 0.29963294027665677,
               -0.1851137639767547])  # start 0 of the comparison
X0[:4] /= np.linalg.norm(X0[:4])
Q_F = np.array([0.5, 0.5, -0.5, 0.5])
H_F = np.array([0.3, -0.2])


def _history() -> dict[str, np.ndarray]:
    """A made-up closed-loop history from X0 to rest at Q_F (what analytic_guess samples)."""
    t = np.linspace(0.0, 200.0, 401)
    s = (t / t[-1])[:, None]
    x = np.repeat(X0[None], len(t), axis=0)
    x[:, :4] = (1 - s) * X0[:4] + s * Q_F
    x[:, :4] /= np.linalg.norm(x[:, :4], axis=1, keepdims=True)
    x[:, 4:7] *= (1 - s)
    x[:, 7:9] = (1 - s) * X0[7:9] + s * H_F
    return {"t": t, "x": x, "torque": np.full((len(t), 2), 0.01)}


def _guesses() -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    args = (X0, Q_F, H_F, N, P.inertia, P.max_torque)
    base = interpolated_guess(*args)
    return {"time_scaled": time_scaled_guess(*args, 0.6), "long_way": long_way_guess(*args, 1.0),
            "waypoint": waypoint_guess(rng, *args, math.pi),
            "compressed": compressed_guess(_history(), N, P.max_torque, 40.0),
            "wheel_sign": wheel_sign_guess(*args, P.max_wheel_momentum, (1.0, -1.0)),
            "perturbed": perturbed_guess(rng, base, P.max_torque, 1.0)}


@pytest.mark.parametrize("kind", ["time_scaled", "long_way", "waypoint", "compressed", "wheel_sign", "perturbed"])
def test_guess_shapes_norms_and_boundary_conditions(kind: str) -> None:
    t, x, g = _guesses()[kind]
    assert math.isfinite(t) and t > 0
    assert x.shape == (N + 1, 9) and g.shape == (N, 2) and np.all(np.isfinite(x)) and np.all(np.isfinite(g))
    np.testing.assert_allclose(np.linalg.norm(x[:, :4], axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(x[0], X0)
    assert np.all(np.abs(g) <= P.max_torque)
    assert np.all(np.abs(x[:, 7:9]) <= P.max_wheel_momentum)
    if kind != "perturbed":  # perturbations keep the base's end node; the others end at rest at Q_F (either sign)
        assert float(quat_error_angle(x[-1, :4], Q_F)) < 1e-9
        np.testing.assert_array_equal(x[-1, 4:7], 0.0)


def test_long_way_goes_round_the_other_side_and_time_scaling_scales_t() -> None:
    theta = float(quat_error_angle(X0[:4], Q_F))
    _, x, _ = long_way_guess(X0, Q_F, H_F, N, P.inertia, P.max_torque)
    mid = float(quat_error_angle(X0[:4], x[N // 2, :4]))
    assert mid == pytest.approx(math.pi - theta / 2, abs=1e-9)  # half of 2 pi - theta
    t1 = time_scaled_guess(X0, Q_F, H_F, N, P.inertia, P.max_torque, 1.0)
    t2 = time_scaled_guess(X0, Q_F, H_F, N, P.inertia, P.max_torque, 2.0)
    assert t1[0] == interpolated_guess(X0, Q_F, H_F, N, P.inertia, P.max_torque)[0] and t2[0] == 2 * t1[0]
    np.testing.assert_allclose(t2[1][1:-1, 4:7], t1[1][1:-1, 4:7] / 2)
    h = analytic_guess(_history(), N, P.max_torque)
    c = compressed_guess(_history(), N, P.max_torque, 50.0)
    np.testing.assert_allclose(c[1][1:-1, 4:7], h[1][1:-1, 4:7] * 200.0 / 50.0)


def test_wide_plan_counts_and_kinds() -> None:
    assert min_wide(2) == 4 + len(WIDE_KINDS) == 11
    assert wide_plan(11, 2) == dict.fromkeys(WIDE_KINDS, 1)
    plan = wide_plan(24, 2)
    assert sum(plan.values()) == 20 and plan["other_rest"] == 1 and plan["wheel_sign"] == 4
    assert all(plan[k] == 3 for k in WIDE_KINDS if k not in ("other_rest", "wheel_sign"))
    assert guess_kind("random1") == "random" and guess_kind("time_scaled12") == "time_scaled"
    with pytest.raises(ValueError, match=r"wide must be 0 or an integer >= 11 .*got 10"):
        OptimalOptions(wide=10)


def _run(tmp, *extra: str) -> int:
    from baselines.optimal.multistart import main

    return main(["--starts", "1", "--guesses", "11", "--intervals", "6", "--substeps", "2", "--out", str(tmp),
                 *extra])


@pytest.mark.slow
def test_study_solves_one_start_with_every_kind(tmp_path, capsys) -> None:
    out = tmp_path / "ms"
    assert _run(out) == 0
    assert "start 0:" in capsys.readouterr().err
    lines = (out / "starts.jsonl").read_text().splitlines()
    assert len(lines) == 1
    rec = json.loads(lines[0])
    for rest in rec["rests"]:
        solves = [s["guess"] for s in rest["solves"]]
        assert solves[:4] == ["analytic", "interpolated", "random0", "random1"]
        assert solves[-2:] == ["refined", "criterion"] and len(solves) == 11 + 2
        assert {guess_kind(s) for s in solves} >= set(WIDE_KINDS)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["starts"] == 1 and set(summary["improvement"]) == {"t_opt_s", "t_criterion_s"}
    assert _run(out) == 0  # resumed: nothing to solve
    assert "start 0:" not in capsys.readouterr().err


def test_study_resumes_from_its_records_and_summarizes(tmp_path, capsys) -> None:
    """A finished start (here the bound file's own record 0) is not solved again; the summary is made from it."""
    from baselines.optimal.ceiling import shipped_bound

    out = tmp_path / "ms"
    out.mkdir()
    rec = json.loads(shipped_bound().read_text())["starts"][0]
    rec.update(bound_t_opt_s=rec["t_opt_s"], bound_t_criterion_s=rec["t_criterion_s"])
    # the second line was cut by an interrupted run: that start would be solved again
    (out / "starts.jsonl").write_text(json.dumps(rec) + "\n{\"index\": 1, \"trunc")
    assert _run(out) == 0
    assert "start 0:" not in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["starts"] == 1 and summary["indices"] == [0]
    imp = summary["improvement"]["t_opt_s"]
    assert imp["improved_at_all"] == 0 and imp["slower_beyond_noise"] == 0 and imp["ratio_factor"]["max"] == 1.0
    assert summary["default_guesses_reproduced"] == {"compared": 8, "bit_identical": 8, "within_1e-9": 8}
    assert summary["margin"]["bound_all"]["n"] == 200 and summary["margin"]["bound_all"]["above_0.1%"] == 99
    assert summary["margin"]["wide"]["median"] == pytest.approx(1 - rec["t_criterion_s"] / rec["t_opt_s"])
    assert summary["wins"] == {} and summary["rest_pairs_won"] == 0 and summary["rest_pairs"] == 2
    assert sum(summary["statuses"]["random"].values()) == 4 and summary["criterion_slower_than_rest"]["wide"] == []
    assert "criterion-set margin" in (out / "report.md").read_text()
    # its times as an optimal-results file, which the comparison's bound loader reads (the study's starts only)
    from baselines.optimal.ceiling import load_bound
    from training.compare import initial_conditions

    states, _ = initial_conditions(2, 12345, {})
    wide = load_bound(out, states)
    assert wide.key == "t_criterion_s" and wide.t[0] == rec["t_criterion_s"] and np.isnan(wide.t[1])
    # chosen starts instead of the first N (where a policy flew faster than the bound): start 1 alone
    one = tmp_path / "one"
    one.mkdir()
    rec1 = json.loads(shipped_bound().read_text())["starts"][1]
    rec1.update(bound_t_opt_s=rec1["t_opt_s"], bound_t_criterion_s=rec1["t_criterion_s"])
    (one / "starts.jsonl").write_text(json.dumps(rec1) + "\n")
    assert _run(one, "--indices", "1") == 0
    assert "start 1:" not in capsys.readouterr().err
    assert json.loads((one / "summary.json").read_text())["indices"] == [1]
    assert "start(s) [1] of" in (one / "report.md").read_text()
    assert np.isnan(load_bound(one, states).t[0]) and load_bound(one, states).t[1] == rec1["t_criterion_s"]
    with pytest.raises(SystemExit):  # another setting in the same folder is refused
        _run(out, "--bound", "s12345_n200_hmax1")
    assert "other spacecraft parameters" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _run(out, "--guesses", "12")
    assert "holds a study with other settings" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "names"), [
    (["--starts", "0"], ("--starts", "[1, 200]", "got 0")),
    (["--starts", "201"], ("--starts", "[1, 200]", "got 201")),
    (["--guesses", "10"], ("--guesses", ">= 11", "got 10")),
    (["--workers", "0"], ("--workers", "positive", "got 0")),
    (["--seed", "1"], ("--seed", "12345", "got 1")),
    (["--bound", "nope.json"], ("--bound", "nope.json",)),
    (["--indices", "3", "200"], ("--indices", "[0, 199]", "got [3, 200]")),
])
def test_bad_inputs_exit_2_naming_the_parameter(tmp_path, capsys, args: list[str], names: tuple[str, ...]) -> None:
    from baselines.optimal.multistart import main

    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path / "x"), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and all(n in err for n in names), err


def test_summary_credits_the_kind_that_found_a_faster_optimum() -> None:
    """A wide kind beating every default guess is a win for it; a perturbation that only re-finds it is not."""
    from baselines.optimal.ceiling import shipped_bound
    from baselines.optimal.multistart import summarize

    bound = json.loads(shipped_bound().read_text())["starts"]
    rec = json.loads(json.dumps(bound[0]))
    rest = rec["rests"][rec["best_rest"]]
    t = min(s["t_s"] for s in rest["solves"] if s["guess"] == "analytic") * 0.9
    ok = {"status": "Solve_Succeeded", "iterations": 9, "wall_time_s": 1.0, "intervals": 40, "substeps": 4}
    rest["solves"][4:4] = [{**ok, "guess": "long_way0", "t_s": t}, {**ok, "guess": "perturbed0", "t_s": t}]
    rec.update(t_opt_s=0.9 * rec["t_opt_s"], bound_t_opt_s=rec["t_opt_s"], bound_t_criterion_s=rec["t_criterion_s"])
    s = summarize([rec], bound, {})
    assert s["wins"] == {"long_way": 1} and s["rest_pairs_won"] == 1
    assert s["reached_best"]["long_way"] == s["reached_best"]["perturbed"] == 1 and "analytic" not in s["reached_best"]
    imp = s["improvement"]["t_opt_s"]
    assert imp["improved_by_more_than_0.1%"] == 1 and imp["all"]["max"] == pytest.approx(0.1)
    assert imp["ratio_factor"]["max"] == pytest.approx(1 / 0.9) and list(imp["per_start"]) == ["0"]
