"""Monte Carlo speed benchmark: ``python -m baselines.montecarlo.bench``.

Times the continuous-time closed loop on the paper's campaigns: the nominal 10,000-run
campaign and all five Table 1 campaigns (50,000 runs), with the compiled kernels already
warm (a 16-run warm-up compiles them first). Uses every core numba sees
(``NUMBA_NUM_THREADS`` to change it).

* ``--math simd`` times the opt-in vectorized loop (:mod:`baselines.closed_loop_simd`)
  instead of the exact one.
* ``--compare`` runs both loops on the same campaigns and reports what the SIMD one
  changes. It gives, run by run, the t_f that differ, the largest differences of the
  final figures, and whether the Table 1 rows are identical.
* Every run also prints the libm floor of the exact loop. This is the RK4 stages the
  campaigns took times the measured cost of the law's libm calls (three atan2 and one
  asin per stage), shared out over the cores: no bit-identical loop built on libm goes
  below it.

With ``--out DIR``, the printout is written as ``DIR/bench.md`` and ``DIR/bench.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np

from baselines.montecarlo.campaigns import CASES, run_campaign, statistics
from baselines.montecarlo.closed_loop import MATH_LIBS
from ssap_env.files import atomic_write_text
from ssap_env.jit import kernel
from ssap_env.scenario import DEFAULT_TIME_LIMIT

__all__ = ["main", "libm_costs"]

#: per-run figures compared by ``--compare`` (besides t_f)
_FIGURES = ("final_attitude_error", "final_rate", "max_wheel_momentum", "torque_limited_time")


@kernel
def _atan2_loop(y: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(y.size):
        out[i] = math.atan2(y[i], x[i])


@kernel
def _asin_loop(x: np.ndarray, out: np.ndarray) -> None:
    for i in range(x.size):
        out[i] = math.asin(x[i])


def libm_costs(n: int = 2_000_000, seed: int = 0) -> dict[str, float]:
    """Throughput of libm's atan2 and asin from numba code on independent inputs, ns per call (best of 3)."""
    rng = np.random.default_rng(seed)
    y, x = rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)
    s = rng.uniform(-0.26, 0.26, n)  # the law's sin(eps) stays within sin(15 deg)
    out = np.empty(n)
    costs = {}
    for name in ("atan2", "asin"):
        best = math.inf
        for _ in range(4):  # the first call compiles (or loads from the cache)
            t0 = time.perf_counter()
            if name == "atan2":
                _atan2_loop(y, x, out)
            else:
                _asin_loop(s, out)
            best = min(best, time.perf_counter() - t0)
        costs[name] = best / n * 1e9
    return costs


def _stages(r: dict[str, np.ndarray], dt: float, t_max: float) -> int:
    """RK4 stages the runs took: four per step, up to t_f (t_max where a run did not converge)."""
    t = np.where(np.isfinite(r["t_f"]), r["t_f"], t_max)
    return int(4 * np.rint(t / dt).sum())


def _time_campaigns(runs: int, math_lib: str, lines: list[str]) -> tuple[dict[str, Any], float, int]:
    results, total, stages = {}, 0.0, 0
    for case in CASES.values():
        t0 = time.perf_counter()
        r = run_campaign(case, runs, seed=0, chunk_runs=runs, math_lib=math_lib)
        dt = time.perf_counter() - t0
        total += dt
        stages += _stages(r, case.params().integration_step, DEFAULT_TIME_LIMIT)
        results[case.name] = r
        lines.append(f"{case.label:<12s} {runs} runs in {dt:6.1f} s  ({runs / dt:6.0f} runs/s), "
                     f"converged {100 * np.isfinite(r['t_f']).mean():.2f} %")
        print(lines[-1], flush=True)
    lines.append(f"{'all':<12s} {runs * len(CASES)} runs in {total:6.1f} s  ({runs * len(CASES) / total:6.0f} runs/s)")
    print(lines[-1], flush=True)
    return results, total, stages


def _compare(exact: dict[str, Any], simd: dict[str, Any]) -> tuple[list[str], dict[str, Any]]:
    """What the SIMD loop changes, campaign by campaign."""
    lines, summary = [], {}
    for case in CASES.values():
        a, b = exact[case.name], simd[case.name]
        same_conv = bool(np.array_equal(np.isfinite(a["t_f"]), np.isfinite(b["t_f"])))
        both = np.isfinite(a["t_f"]) & np.isfinite(b["t_f"])
        dtf = np.abs(a["t_f"][both] - b["t_f"][both])
        row = {"runs": int(len(a["t_f"])), "t_f_differs": int(np.sum(dtf > 0) + np.sum(~both & np.isfinite(a["t_f"]))),
               "max_abs_t_f_difference_s": float(dtf.max()) if dtf.size else 0.0,
               "same_convergence": same_conv,
               "table1_row_identical": statistics(a["t_f"]) == statistics(b["t_f"])}
        for name in _FIGURES:
            d = np.abs(a[name] - b[name])
            row[f"max_abs_{name}_difference"] = float(np.nanmax(d)) if d.size else 0.0
        summary[case.name] = row
        lines.append(f"{case.label:<12s} t_f differs in {row['t_f_differs']} of {row['runs']} runs "
                     f"(at most {row['max_abs_t_f_difference_s']:.2f} s), same convergence: {same_conv}, "
                     f"Table 1 row identical: {row['table1_row_identical']}; largest differences: final "
                     f"attitude error {row['max_abs_final_attitude_error_difference']:.1e} rad, "
                     f"torque-limited time {row['max_abs_torque_limited_time_difference']:.2f} s")
        print(lines[-1], flush=True)
    return lines, summary


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m baselines.montecarlo.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000, help="runs per campaign (default 10000)")
    parser.add_argument("--math", choices=MATH_LIBS, default="libm",
                        help="closed loop to time: libm (exact, default) or simd (opt-in, not bit-identical)")
    parser.add_argument("--compare", action="store_true",
                        help="time both loops and report, run by run, what the SIMD one changes")
    parser.add_argument("--out", type=Path, default=None, help="folder for bench.md and bench.json")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be a positive integer, got {args.runs}")
    libs = list(MATH_LIBS) if args.compare else [args.math]
    for lib in libs:  # compile
        run_campaign(CASES["nominal"], 16, seed=99, math_lib=lib)
    lines = [f"numba threads: {numba.get_num_threads()}"]
    print(lines[0])
    summary: dict[str, Any] = {"threads": numba.get_num_threads(), "runs_per_campaign": args.runs, "loops": {}}
    results: dict[str, Any] = {}
    stages = {}
    for lib in libs:
        lines.append(f"closed loop: {lib}")
        print(lines[-1])
        results[lib], total, stages[lib] = _time_campaigns(args.runs, lib, lines)
        summary["loops"][lib] = {"seconds": total, "rk4_stages": stages[lib],
                                 "per_campaign": {k: statistics(v["t_f"]) for k, v in results[lib].items()}}
    costs = libm_costs()
    per_stage = 3 * costs["atan2"] + costs["asin"]
    n_stages = stages.get("libm", stages[libs[0]])
    floor = n_stages * per_stage * 1e-9 / numba.get_num_threads()
    lines.append(f"libm floor of the exact loop: {n_stages / 1e9:.2f} G RK4 stages x (3 atan2 at "
                 f"{costs['atan2']:.1f} ns + asin at {costs['asin']:.1f} ns) / {numba.get_num_threads()} cores "
                 f"= {floor:.1f} s")
    print(lines[-1])
    summary["libm_floor"] = {"ns_per_call": costs, "ns_per_stage": per_stage, "seconds": floor}
    if args.compare:
        cmp_lines, summary["comparison"] = _compare(results["libm"], results["simd"])
        lines += ["simd against libm, run by run:"] + cmp_lines
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        cmd = "python -m baselines.montecarlo.bench" + (f" --runs {args.runs}" if args.runs != 10_000 else "") + (
            " --compare" if args.compare else f" --math {args.math}" if args.math != "libm" else "")
        atomic_write_text(args.out / "bench.md", f"`{cmd} --out {args.out}`\n\n```\n" + "\n".join(lines) + "\n```\n")
        atomic_write_text(args.out / "bench.json", json.dumps(summary, indent=2) + "\n")
        print(f"wrote {args.out / 'bench.md'} and bench.json")


if __name__ == "__main__":
    main()
