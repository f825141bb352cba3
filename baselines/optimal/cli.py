"""``python -m baselines.optimal``: minimum-time maneuvers from the comparison's starts, replayed in the env.

Starts: ``--sampler compare`` (default) is exactly ``training.compare --seed S``: start i
is ``env.reset(seed=S + i)`` of the default env (the paper's Monte Carlo distribution and
target), so results match ``training.compare --seed S --episodes n`` start by start;
``--sampler campaign`` is ``baselines.montecarlo.campaigns.run_campaign(seed=S)``'s
``paper_states(default_rng(S), n)`` with the paper's target.

Per start (one atomic JSON file ``DIR/starts/start_IIIII.json``, so ``--resume`` skips
finished starts): the state, the target, both rest attitudes' analytic t_f and minimum
times on N and 2 N intervals, every solve's guess / status / iterations / wall time /
final time, the best maneuver replayed in the env's physics (at the NLP's RK4 step and
at <= 0.05 s) with its terminal errors, and the LQR closing time when the replay alone
misses the paper's criterion. ``DIR/results.json`` collects them, ``DIR/report.md`` summarizes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from baselines.optimal.solve import (
    PAPER_ANGLE_DEG,
    PAPER_RATE_DEG_S,
    OptimalOptions,
    close_with_lqr,
    criterion_errors,
    replay,
    solve_min_time,
)
from ssap_env.layout import STATE
from ssap_env.params import SpacecraftParams

__all__ = ["main", "starts", "solve_start"]

FloatArray = NDArray[np.float64]
#: RK4 step of the fine replay, s (the env's default integration step)
FINE_STEP = 0.05


def starts(n: int, seed: int, sampler: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(states (n, 9), targets (n, 3), sensor axis (3,)) of the chosen sampler (module docstring)."""
    from ssap_env.env import UnderactuatedPointingEnv

    env = UnderactuatedPointingEnv()
    sigma = np.asarray(env.scenario.sigma_b, dtype=np.float64)
    if sampler == "compare":
        x, tau = np.empty((n, 9)), np.empty((n, 3))
        for i in range(n):
            _, info = env.reset(seed=seed + i)
            x[i], tau[i] = env.state, info["target"]
        return x, tau, sigma
    if sampler == "campaign":
        from baselines.montecarlo.campaigns import paper_problem
        from ssap_env.initial_states import paper_states

        p = SpacecraftParams()
        x = paper_states(np.random.default_rng(seed), n, p.inertia, p.residual_momentum)
        geo = paper_problem(p.residual_momentum)
        tau_n = geo.c_in[0].T @ np.array([math.cos(geo.alpha[0]), 0.0, math.sin(geo.alpha[0])])
        return x, np.repeat(tau_n[None], n, axis=0), sigma
    raise ValueError(f"sampler must be 'compare' or 'campaign', got {sampler!r}")


def _solve_record(s: Any) -> dict[str, Any]:
    return {"guess": s.guess, "status": s.status, "iterations": s.iterations, "wall_time_s": s.wall_time,
            "t_s": s.t, "intervals": len(s.g), "substeps": s.substeps}


def solve_start(index: int, x0: FloatArray, target: FloatArray, sigma: FloatArray, options: OptimalOptions,
                seed: int, params: SpacecraftParams | None = None) -> dict[str, Any]:
    """Everything recorded for one start (see the module docstring); JSON-ready."""
    import ssap_env.geometry as geometry
    from ssap_env.dynamics import total_momentum_inertial

    params = SpacecraftParams() if params is None else params
    wall = time.perf_counter()
    mans = solve_min_time(x0, target, sigma, params, options, seed=seed + index)
    geo = geometry.rest_attitudes(sigma, total_momentum_inertial(x0, params.as_row()), target)
    rec: dict[str, Any] = {"index": index, "x0": x0.tolist(), "target": target.tolist(), "rests": []}
    for m in mans:
        rec["rests"].append({
            "rest": m.rest, "analytic_t_f_s": m.analytic_t_f, "t_opt_s": m.t_opt,
            "t_coarse_s": m.coarse.t if m.coarse else math.nan, "t_fine_s": m.fine.t if m.fine else math.nan,
            "t_criterion_s": m.t_criterion,
            "solves": [_solve_record(s) for s in m.solves]})
    ok = [m for m in mans if math.isfinite(m.t_opt)]
    rec["t_opt_s"] = min((m.t_opt for m in ok), default=math.nan)
    rec["analytic_t_f_s"] = mans[0].analytic_t_f  # the paper's controller aims at the first rest attitude
    crit = [m for m in mans if math.isfinite(m.t_criterion)]
    rec["t_criterion_s"] = min((m.t_criterion for m in crit), default=math.nan)
    if crit:
        mc = min(crit, key=lambda m: m.t_criterion)
        sc = mc.criterion
        assert sc is not None
        step_c = (sc.t / len(sc.g)) / math.ceil((sc.t / len(sc.g)) / FINE_STEP - 1e-9)
        att_c, rate_c = criterion_errors(replay(x0, sc, params, integration_step=step_c)[-1], geo.quat[0, mc.rest])
        rec.update({"criterion_rest": mc.rest, "criterion_fine_attitude_error_deg": att_c,
                    "criterion_fine_rate_deg_s": rate_c,
                    "criterion_fine_meets": att_c < PAPER_ANGLE_DEG and rate_c < PAPER_RATE_DEG_S})
    if ok:
        best = min(ok, key=lambda m: m.t_opt)
        s = best.best
        assert s is not None
        q_rest = geo.quat[0, best.rest]
        xr = replay(x0, s, params)
        n = len(s.g)
        step = (s.t / n) / math.ceil((s.t / n) / FINE_STEP - 1e-9)
        xf = replay(x0, s, params, integration_step=step)
        att, rate = criterion_errors(xr[-1], q_rest)
        att_f, rate_f = criterion_errors(xf[-1], q_rest)
        met = att < PAPER_ANGLE_DEG and rate < PAPER_RATE_DEG_S
        met_f = att_f < PAPER_ANGLE_DEG and rate_f < PAPER_RATE_DEG_S
        t_close, _, closed = (0.0, xf[-1], True) if met_f else close_with_lqr(xf[-1], target, sigma, params)
        rec.update({"best_rest": best.rest, "replay_attitude_error_deg": att, "replay_rate_deg_s": rate,
                    "replay_meets_criterion": met, "fine_step_s": step, "fine_attitude_error_deg": att_f,
                    "fine_rate_deg_s": rate_f, "fine_meets_criterion": met_f, "closing_time_s": t_close,
                    "closing_success": closed, "t_success_s": s.t + t_close,
                    "saturated_fraction": float(np.mean(np.abs(s.g) > 0.99 * params.max_torque)),
                    "peak_wheel_momentum": float(np.max(np.abs(xf[:, STATE["wheel_momentum"]])))})
    rec["wall_time_s"] = time.perf_counter() - wall
    return rec


def _atomic_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1, allow_nan=True)
    os.replace(tmp, path)


def _one_thread_per_worker() -> None:
    """In each spawned worker (not in the calling process, whose numba threads may be running already)."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def _worker(args: tuple[int, FloatArray, FloatArray, FloatArray, dict[str, Any], int, str, dict[str, Any]]) -> int:
    index, x0, target, sigma, opts, seed, out, params = args
    rec = solve_start(index, x0, target, sigma, OptimalOptions(**opts), seed, SpacecraftParams.coerce(params))
    _atomic_json(Path(out) / "starts" / f"start_{index:05d}.json", rec)
    return index


def _pct(v: list[float], q: float) -> float:
    a = np.asarray([x for x in v if math.isfinite(x)])
    return float(np.percentile(a, q)) if len(a) else math.nan


def report(records: list[dict[str, Any]], command: str, wall: float, workers: int) -> str:
    """Markdown summary of the per-start records."""
    solves = [s for r in records for rest in r["rests"] for s in rest["solves"]]
    statuses: dict[str, int] = {}
    for s in solves:
        statuses[s["status"]] = statuses.get(s["status"], 0) + 1
    t_opt = [r["t_opt_s"] for r in records]
    t_an = [r["analytic_t_f_s"] for r in records]
    t_crit = [r.get("t_criterion_s", math.nan) for r in records]
    crit_gain = [1 - c / t for c, t in zip(t_crit, t_opt, strict=True) if math.isfinite(c) and math.isfinite(t)]
    ratio = [a / t for a, t in zip(t_an, t_opt, strict=True) if math.isfinite(a) and math.isfinite(t)]
    fine_gain = [(rest["t_coarse_s"] - rest["t_fine_s"]) / rest["t_coarse_s"] for r in records for rest in r["rests"]
                 if math.isfinite(rest["t_fine_s"]) and math.isfinite(rest["t_coarse_s"])]
    per_start_wall = [r["wall_time_s"] for r in records]
    solve_wall = [s["wall_time_s"] for s in solves]
    bound = [r for r in records if math.isfinite(r["t_opt_s"])]
    violations = [(r["index"], rest["rest"]) for r in records for rest in r["rests"]
                  if rest["t_opt_s"] > rest["analytic_t_f_s"]]  # NaN (no bound / analytic failed) compares False
    # what the guesses beyond the analytic warm start bought: relative gain of the best N-interval solve
    gains = []
    for r in records:
        for rest in r["rests"]:
            ok = [s for s in rest["solves"]
                  if s["status"] == "Solve_Succeeded" and s["guess"] not in ("refined", "criterion")]
            ana = [s["t_s"] for s in ok if s["guess"] == "analytic"]
            if ok and ana:
                gains.append((ana[0] - min(s["t_s"] for s in ok)) / ana[0])
    lines = [
        "# Minimum-time maneuvers (the ceiling)", "", f"Command: `{command}`", "",
        f"Starts: {len(records)} finished; with a converged bound: {len(bound)}; wall time {wall:.0f} s on {workers} "
        f"worker(s).", "",
        "| quantity | median | p10 | p90 | worst |", "|---|---|---|---|---|",
        f"| t_opt (s) | {_pct(t_opt, 50):.1f} | {_pct(t_opt, 10):.1f} | {_pct(t_opt, 90):.1f} | "
        f"{max([t for t in t_opt if math.isfinite(t)], default=math.nan):.1f} |",
        f"| t_criterion (s): minimum time into the criterion set | {_pct(t_crit, 50):.1f} | {_pct(t_crit, 10):.1f} | "
        f"{_pct(t_crit, 90):.1f} | {max([t for t in t_crit if math.isfinite(t)], default=math.nan):.1f} |",
        f"| 1 - t_criterion / t_opt | {_pct(crit_gain, 50):.2e} | {_pct(crit_gain, 10):.2e} | "
        f"{_pct(crit_gain, 90):.2e} | {max(crit_gain, default=math.nan):.2e} |",
        f"| analytic t_f (s), first rest attitude | {_pct(t_an, 50):.1f} | {_pct(t_an, 10):.1f} | "
        f"{_pct(t_an, 90):.1f} | {max([t for t in t_an if math.isfinite(t)], default=math.nan):.1f} |",
        f"| analytic t_f / t_opt | {_pct(ratio, 50):.2f} | {_pct(ratio, 10):.2f} | {_pct(ratio, 90):.2f} | "
        f"{min(ratio, default=math.nan):.2f} (min) |",
        f"| t_opt(N) - t_opt(2N), relative | {_pct(fine_gain, 50):.2e} | {_pct(fine_gain, 10):.2e} | "
        f"{_pct(fine_gain, 90):.2e} | {max(fine_gain, default=math.nan):.2e} |",
        f"| wall time per start (s) | {_pct(per_start_wall, 50):.1f} | {_pct(per_start_wall, 10):.1f} | "
        f"{_pct(per_start_wall, 90):.1f} | {max(per_start_wall, default=math.nan):.1f} |",
        f"| wall time per IPOPT solve (s) | {_pct(solve_wall, 50):.2f} | {_pct(solve_wall, 10):.2f} | "
        f"{_pct(solve_wall, 90):.2f} | {max(solve_wall, default=math.nan):.2f} |",
        "", "Solver status of every solve (all guesses and refinements, both rest attitudes):", "",
        "| status | solves |", "|---|---|",
        *[f"| {k} | {v} |" for k, v in sorted(statuses.items(), key=lambda kv: -kv[1])], "",
    ]
    if bound:
        rep_att = [r["replay_attitude_error_deg"] for r in bound]
        rep_rate = [r["replay_rate_deg_s"] for r in bound]
        fine_att = [r["fine_attitude_error_deg"] for r in bound]
        fine_rate = [r["fine_rate_deg_s"] for r in bound]
        closing = [r["closing_time_s"] for r in bound]
        lines += [
            "Replay of the best maneuver in the env's physics (`ssap_env.dynamics.propagate`, torque mode):", "",
            "| replay | attitude error (deg), median / max | rate (deg/s), median / max | meets 0.1 deg, 0.01 deg/s |",
            "|---|---|---|---|",
            f"| NLP's RK4 step | {_pct(rep_att, 50):.2e} / {max(rep_att):.2e} | {_pct(rep_rate, 50):.2e} / "
            f"{max(rep_rate):.2e} | {sum(r['replay_meets_criterion'] for r in bound)} / {len(bound)} |",
            f"| RK4 step <= {FINE_STEP} s | {_pct(fine_att, 50):.2e} / {max(fine_att):.2e} | "
            f"{_pct(fine_rate, 50):.2e} / {max(fine_rate):.2e} | "
            f"{sum(r['fine_meets_criterion'] for r in bound)} / {len(bound)} |", "",
            f"Criterion solves replayed at <= {FINE_STEP} s that end inside the criterion set: "
            f"{sum(bool(r.get('criterion_fine_meets')) for r in records)} / "
            f"{sum(math.isfinite(r.get('t_criterion_s', math.nan)) for r in records)}.",
            f"Starts needing the LQR to close: {sum(c > 0 for c in closing)} (closing time max "
            f"{max(closing):.1f} s); closing failures: {sum(not r['closing_success'] for r in bound)}.",
            f"(start, rest attitude) pairs where t_opt > the analytic law's t_f to the same rest attitude "
            f"(a bug if any): {violations or 'none'}.",
            f"Other guesses than the analytic warm start found a faster local optimum (> 0.1 %) in "
            f"{sum(g > 1e-3 for g in gains)} of {len(gains)} (start, rest attitude) pairs; gain median "
            f"{_pct(gains, 50):.1%}, p90 {_pct(gains, 90):.1%}, max {max(gains, default=math.nan):.1%}.",
            f"Fraction of control intervals at |g_i| > 0.99 g_max: median "
            f"{_pct([r['saturated_fraction'] for r in bound], 50):.2f}; peak |h| median "
            f"{_pct([r['peak_wheel_momentum'] for r in bound], 50):.2f} N m s, max "
            f"{max(r['peak_wheel_momentum'] for r in bound):.2f} N m s.", "",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.optimal", description=__doc__.split("\n")[0])
    parser.add_argument("--starts", type=int, default=200, help="number of starts (default 200)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the starts (default 12345, as compare)")
    parser.add_argument("--sampler", choices=("compare", "campaign"), default="compare")
    parser.add_argument("--out", type=Path, default=Path("results/optimal"))
    parser.add_argument("--resume", action="store_true", help="skip starts whose result file exists")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--report-only", action="store_true", help="solve nothing; report the finished starts")
    parser.add_argument("--intervals", type=int, default=OptimalOptions.intervals)
    parser.add_argument("--substeps", type=int, default=OptimalOptions.substeps)
    parser.add_argument("--multistart", type=int, default=OptimalOptions.multistart)
    parser.add_argument("--no-refine", action="store_true", help="skip the 2 N refinement")
    parser.add_argument("--wheel1-only", action="store_true", help="fix g2 = 0")
    parser.add_argument("--max-wheel-momentum", type=float, default=SpacecraftParams.max_wheel_momentum,
                        metavar="H_MAX", help="wheel momentum limit h_max, N m s (default %(default)g; the starts "
                                              "do not depend on it)")
    args = parser.parse_args(argv)
    if args.starts < 1:
        parser.error(f"--starts must be a positive integer, got {args.starts}")
    if args.workers < 1:
        parser.error(f"--workers must be a positive integer, got {args.workers}")
    options = OptimalOptions(intervals=args.intervals, substeps=args.substeps, multistart=args.multistart,
                             refine=not args.no_refine, wheel2=not args.wheel1_only)
    try:
        params = SpacecraftParams(max_wheel_momentum=args.max_wheel_momentum)
    except ValueError as e:
        parser.error(f"--max-wheel-momentum: {e}")
    params_given = {"max_wheel_momentum": params.max_wheel_momentum}
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    x0, tau, sigma = starts(args.starts, args.seed, args.sampler)
    paths = [out / "starts" / f"start_{i:05d}.json" for i in range(args.starts)]
    todo = [] if args.report_only else [i for i in range(args.starts) if not (args.resume and paths[i].exists())]
    jobs = [(i, x0[i], tau[i], sigma, asdict(options), args.seed, str(out), params_given) for i in todo]
    start = time.perf_counter()
    with tqdm(total=args.starts, initial=args.starts - len(todo), desc="starts", file=sys.stderr) as bar:
        if args.workers == 1:
            for job in jobs:
                _worker(job)
                bar.update()
        else:
            import multiprocessing

            with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"),
                                     initializer=_one_thread_per_worker) as pool:
                for fut in as_completed([pool.submit(_worker, j) for j in jobs]):
                    fut.result()
                    bar.update()
    wall = time.perf_counter() - start
    records = [json.loads(p.read_text()) for p in paths if p.exists()]
    for r in records:
        if not np.allclose(r["x0"], x0[r["index"]]):
            raise ValueError(f"{paths[r['index']]} belongs to other starts (different x0); remove it")
    command = "python -m baselines.optimal " + " ".join(argv if argv is not None else sys.argv[1:])
    meta = {"command": command, "sampler": args.sampler, "seed": args.seed, "options": asdict(options),
            "wall_time_s": wall, "workers": args.workers, "params": params.as_dict()}
    previous = out / "results.json"
    if args.report_only and previous.exists():  # keep the solving run's command and wall time
        meta = json.loads(previous.read_text())["meta"]
        command, wall = meta["command"], meta["wall_time_s"]
    _atomic_json(out / "results.json", {"meta": meta, "starts": records})
    text = report(records, command, wall, int(meta["workers"]))
    (out / "report.md").write_text(text)
    print(text)
    return 0
