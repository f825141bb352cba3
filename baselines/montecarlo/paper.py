"""Reproduce the paper's results: ``python -m baselines.montecarlo.paper --all --out results/``.

Sections (each a flag; ``--all`` runs every one):

* ``--table1``: the five Monte Carlo campaigns of Table 1 (``--runs`` each, default
  10,000) with the continuous-time law, beside the paper's numbers; Figs. 7-10 and
  the worst nominal run (Fig. 11). Per-run results: ``OUT/runs/*.npz``.
* ``--rest-to-rest``: the t_f map over (alpha0, beta0) (Fig. 4) and cases A and B
  (Figs. 5-6) under both readings of the initial-state recipe (docs/errata.md item 9).
* ``--boundary``: targets on the feasibility boundary alpha = pi/2 - lambda (Section
  4.3, Fig. 12) and the admissible regions of Fig. 2.
* ``--env-periods``: the analytic policy through the env (zero-order hold) at control
  periods 0.05-1 s beside the continuous-time law, on the same starts.
* ``--lqr``: region of attraction of the local LQR of Section 3.1.

Writes ``OUT/report.md`` (tables and PNG plots) and prints the tables. ``--workers``
sets the number of threads; the results do not depend on it (per-run work only, each
run's arithmetic fixed), and the report keeps the run-dependent lines (``Command:``,
``Wall time:``) apart from the results.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from baselines.montecarlo.campaigns import (
    CASES,
    PAPER_TABLE1,
    PAPER_WORST_NOMINAL,
    paper_problem,
    run_campaign,
    run_states,
)
from baselines.montecarlo.campaigns import statistics as tf_statistics
from baselines.montecarlo.closed_loop import MATH_LIBS, simulate_history
from baselines.montecarlo.law import ControllerParams
from baselines.montecarlo.rest_to_rest import CASE_A, CASE_B, READINGS, rest_state, rest_states_grid
from baselines.policies.analytic import AnalyticPolicy
from baselines.policies.evaluation import rollout_from_states
from baselines.policies.lqr import LQRPolicy
from baselines.reporting import Report, markdown_table
from baselines.workers import add_workers_argument, check_workers, parallel_workers
from ssap_env.initial_states import paper_states, rates_for_momentum
from ssap_env.layout import STATE
from ssap_env.params import SpacecraftParams
from ssap_env.scenario import DEFAULT_TIME_LIMIT, PAPER_SENSOR_ELEVATION, PAPER_TARGET_ELEVATION

__all__ = ["main", "table1_rows"]

STAT_KEYS = ("mean", "std", "p10", "p50", "p90")


def table1_rows(stats: dict[str, dict[str, float]]) -> list[list[Any]]:
    """Rows 'ours / paper (diff %)' for every case and statistic."""
    rows = []
    for name, s in stats.items():
        paper = PAPER_TABLE1[name]
        row: list[Any] = [CASES[name].label]
        for k in STAT_KEYS:
            row.append(f"{s[k]:.1f} / {paper[k]:g} ({100 * (s[k] / paper[k] - 1):+.1f} %)")
        row += [f"{s['worst']:.1f}", f"{100 * s['converged']:.2f} %", int(s["runs"])]
        rows.append(row)
    return rows


def section_table1(args: argparse.Namespace, rep: Report) -> None:
    from baselines.montecarlo.plots import history_figure, pdf_figure, scatter_figure

    ctrl = ControllerParams()
    results: dict[str, dict[str, np.ndarray]] = {}
    total = args.runs * len(CASES)
    with tqdm(total=total, desc="Table 1 campaigns", unit="run", disable=args.quiet) as bar:
        for name, case in CASES.items():
            bar.set_postfix_str(case.label)
            results[name] = run_campaign(case, args.runs, seed=args.seed, controller=ctrl, t_max=args.t_max,
                                         work_dir=args.out / "runs", resume=args.resume, progress=bar.update,
                                         math_lib=args.math)
    stats = {name: tf_statistics(r["t_f"]) for name, r in results.items()}
    header = ["case", *[f"{k} (ours / paper)" for k in STAT_KEYS], "worst", "converged", "runs"]
    rep.add("## Table 1: Monte Carlo campaigns (continuous-time law)\n\n"
            f"t_f in s; {args.runs} runs per case, seed {args.seed}"
            + ("" if args.math == "libm" else f", opt-in `--math {args.math}` build of the closed loop")
            + f". Paper worst nominal run: "
            f"{PAPER_WORST_NOMINAL:g} s.\n\n"
            + markdown_table(header, table1_rows(stats)))
    peaks = [[CASES[n].label, f"{float(r['max_wheel_momentum'].max()):.3f}"] for n, r in results.items()]
    rep.add("Peak wheel momentum over each campaign (N m s; the default h_max is "
            f"{SpacecraftParams().max_wheel_momentum:g}):\n\n" + markdown_table(["case", "max abs(h_i)"], peaks))
    labels = {n: CASES[n].label for n in CASES}
    out = args.out
    pdf_figure({n: results[n]["t_f"] for n in ("h0_minus", "nominal", "h0_plus")}, labels, out / "fig7_pdf_h0.png",
               "PDF of t_f for H0 variations (paper Fig. 7)")
    pdf_figure({n: results[n]["t_f"] for n in ("gmax_minus", "nominal", "gmax_plus")}, labels,
               out / "fig8_pdf_gmax.png", "PDF of t_f for g_max variations (paper Fig. 8)")
    scatter_figure({n: (results[n]["initial_attitude_error"], results[n]["t_f"]) for n in
                    ("h0_plus", "nominal", "h0_minus")}, labels, out / "fig9_tf_vs_error_h0.png",
                   "t_f against initial error, H0 variations (paper Fig. 9)")
    scatter_figure({n: (results[n]["initial_attitude_error"], results[n]["t_f"]) for n in
                    ("gmax_plus", "nominal", "gmax_minus")}, labels, out / "fig10_tf_vs_error_gmax.png",
                   "t_f against initial error, g_max variations (paper Fig. 10)")
    nominal = results["nominal"]
    worst = int(np.nanargmax(nominal["t_f"]))
    geo = paper_problem(0.85)
    hist = simulate_history(nominal["x0"][worst], CASES["nominal"].params().as_row(), geo.c_in[0],
                            geo.euler[0, 0, [0, 2]], ctrl, duration=float(nominal["t_f"][worst]) + 20, every=4)
    history_figure(hist, geo.c_in[0], out / "fig11_worst_nominal.png",
                   f"Worst nominal run: t_f = {nominal['t_f'][worst]:.1f} s (paper Fig. 11: 467 s)")
    rep.image("fig7_pdf_h0.png", "Fig. 7: PDF of t_f, H0 -50 % / nominal / +50 %")
    rep.image("fig8_pdf_gmax.png", "Fig. 8: PDF of t_f, g_max -50 % / nominal / +50 %")
    rep.image("fig9_tf_vs_error_h0.png", "Fig. 9: t_f against initial error, with 10/50/90 % lines")
    rep.image("fig10_tf_vs_error_gmax.png", "Fig. 10: t_f against initial error, with 10/50/90 % lines")
    rep.image("fig11_worst_nominal.png", "Fig. 11: time histories of the worst nominal run")


def section_rest_to_rest(args: argparse.Namespace, rep: Report) -> None:
    from baselines.montecarlo.plots import history_figure, tf_map_figure

    p = SpacecraftParams()
    geo = paper_problem(p.residual_momentum)
    ctrl = ControllerParams()
    a_max = 90.0 - math.degrees(PAPER_SENSOR_ELEVATION)
    alpha = np.linspace(-a_max, a_max, args.map_points // 2 + 1)
    beta = np.linspace(-180.0, 180.0, args.map_points + 1)
    rows = []
    for reading in READINGS:
        x0 = rest_states_grid(alpha, beta, reading, p.residual_momentum)
        r = run_states(x0, p, geo, ctrl, t_max=args.t_max)
        grid = r.t_f.reshape(len(alpha), len(beta))
        marks = [("T", math.degrees(PAPER_TARGET_ELEVATION), 0.0), ("A", *CASE_A), ("B", *CASE_B)]
        tf_map_figure(alpha, beta, grid, args.out / f"fig4_tf_map_{reading}.png",
                      f"Rest-to-rest t_f, reading '{reading}' (paper Fig. 4)", marks)
        rep.image(f"fig4_tf_map_{reading}.png", f"Fig. 4, reading '{reading}': t_f over the initial direction")
        for case_name, (a0, b0) in (("A", CASE_A), ("B", CASE_B)):
            xc = rest_state(np.radians([a0]), np.radians([b0]), reading, p.residual_momentum)
            rc = run_states(xc, p, geo, ctrl, t_max=args.t_max)
            paper_tf = 438.0 if case_name == "A" else 67.0
            spin_change = math.degrees(abs(((geo.euler[0, 0, 2] - _spin_of(xc[0], geo)) + math.pi) % (2 * math.pi)
                                           - math.pi))
            rows.append([reading, case_name, f"{a0:g}", f"{b0:g}", float(rc.t_f[0]), paper_tf, spin_change])
            hist = simulate_history(xc[0], p.as_row(), geo.c_in[0], geo.euler[0, 0, [0, 2]], ctrl,
                                    duration=float(np.nan_to_num(rc.t_f[0], nan=args.t_max)) + 20, every=4)
            fig = f"fig{5 if case_name == 'A' else 6}_case_{case_name}_{reading}.png"
            history_figure(hist, geo.c_in[0], args.out / fig,
                           f"Case {case_name}, reading '{reading}': t_f = {rc.t_f[0]:.1f} s (paper {paper_tf:g} s)")
            rep.image(fig, f"Fig. {5 if case_name == 'A' else 6}: case {case_name}, reading '{reading}'")
        finite = grid[np.isfinite(grid)]
        converged = f"{np.isfinite(grid).mean():.0%} converged"
        rows.append([reading, "map (median)", "all", "all", float(np.median(finite)), "250-500", converged])
    rep.add("## Rest-to-rest maneuvers (Section 4.1)\n\n"
            "Reading 'precession' is the text as printed (Psi0 = Psi* + beta0, Phi0 = Phi*); reading 'spin' adds beta0 "
            "to the spin angle instead (docs/errata.md item 9). Neither reproduces the paper's A = 438 s and "
            "B = 67 s with the Table 1 controller settings; the table shows what each gives. 'spin change' is "
            "abs(Phi_f - Phi0) (deg).\n\n"
            + markdown_table(["reading", "case", "alpha0", "beta0", "t_f (s)", "paper t_f (s)", "spin change"], rows))


def _spin_of(x: np.ndarray, geo: Any) -> float:
    from ssap_env.attitude import dcm_from_quat, euler313_from_dcm

    t_bi = (geo.c_in[0] @ dcm_from_quat(x[STATE["attitude"]])).T
    return float(euler313_from_dcm(t_bi)[2])


def section_boundary(args: argparse.Namespace, rep: Report) -> None:
    from baselines.montecarlo.plots import admissible_region_figure, history_figure

    p = SpacecraftParams()
    alpha = math.pi / 2 - PAPER_SENSOR_ELEVATION
    geo = paper_problem(p.residual_momentum, target_elevation=alpha)
    ctrl = ControllerParams()
    n = args.boundary_runs
    x0 = paper_states(np.random.default_rng(args.seed + 7), n, p.inertia, p.residual_momentum)
    r = run_states(x0, p, geo, ctrl, t_max=args.t_max)
    s = tf_statistics(r.t_f)
    nominal = run_states(x0, p, paper_problem(p.residual_momentum), ctrl, t_max=args.t_max)
    sn = tf_statistics(nominal.t_f)
    rows = [[f"boundary, alpha = {math.degrees(alpha):g} deg", *[s[k] for k in STAT_KEYS], s["worst"],
             f"{100 * s['converged']:.1f} %"],
            [f"paper target, alpha = {math.degrees(PAPER_TARGET_ELEVATION):g} deg",
             *[sn[k] for k in STAT_KEYS], sn["worst"], f"{100 * sn['converged']:.1f} %"]]
    rep.add("## Targets on the feasibility boundary (Section 4.3)\n\n"
            f"Same {n} random starts for both targets; all target Euler angles are +-90 deg "
            f"(here {np.degrees(geo.euler[0, 0]).round(4).tolist()} deg).\n\n"
            + markdown_table(["target", *STAT_KEYS, "worst", "converged"], rows))
    hist = simulate_history(x0[0], p.as_row(), geo.c_in[0], geo.euler[0, 0, [0, 2]], ctrl,
                            duration=float(np.nan_to_num(r.t_f[0], nan=args.t_max)) + 20, every=4)
    history_figure(hist, geo.c_in[0], args.out / "fig12_boundary.png",
                   f"Boundary target, random start: t_f = {r.t_f[0]:.1f} s (paper Fig. 12)")
    rep.image("fig12_boundary.png", "Fig. 12: convergence to a target on the boundary of the admissible region")
    admissible_region_figure([0.0, 20.0, 45.0, 70.0], args.out / "fig2_admissible.png")
    rep.image("fig2_admissible.png", "Fig. 2: admissible (dark) and forbidden (light) targets, H vertical")


def section_env_periods(args: argparse.Namespace, rep: Report) -> None:
    p = SpacecraftParams()
    n = args.env_runs
    x0 = paper_states(np.random.default_rng(args.seed), n, p.inertia, p.residual_momentum)
    ctrl = ControllerParams()
    cont = run_states(x0, p, paper_problem(p.residual_momentum), ctrl, t_max=args.t_max)
    rows = [["continuous-time law (in the integrator)", "-", *_stat_row(cont.t_f)]]
    configs = [("momentum", 0.05), ("momentum", 0.1), ("momentum", 0.2), ("momentum", 0.5), ("momentum", 1.0),
               ("torque", 0.05), ("torque", 0.1), ("torque", 0.2), ("torque", 0.5)]
    with tqdm(total=n * len(configs), desc="analytic policy through the env", unit="run",
              disable=args.quiet) as bar:
        for mode, period in configs:
            out = rollout_from_states(lambda env: AnalyticPolicy(env, ctrl), x0, progress=bar.update,
                                      env_kwargs={"action_mode": mode, "control_period": period},
                                      time_limit=args.t_max)
            rows.append([f"env, action_mode={mode!r}" + (" (default)" if (mode, period) == ("momentum", 0.5)
                                                         else ""), f"{period:g}", *_stat_row(out["t_f"])])
    rep.add("## The analytic policy through the env (zero-order hold)\n\n"
            f"Same {n} starts (paper distribution, seed {args.seed}) for every row; t_f in s. The env's success "
            "test uses the nearer of the two rest attitudes, the continuous-time runs the controller's target.\n\n"
            + markdown_table(["controller", "control period (s)", *STAT_KEYS, "worst", "converged"], rows))


def _stat_row(t_f: np.ndarray) -> list[Any]:
    s = tf_statistics(t_f)
    return [*[s[k] for k in STAT_KEYS], s["worst"], f"{100 * s['converged']:.1f} %"]


def section_lqr(args: argparse.Namespace, rep: Report) -> None:
    from scipy.spatial.transform import Rotation

    from ssap_env.attitude import quat_multiply

    p = SpacecraftParams()
    geo = paper_problem(p.residual_momentum)
    q_rest, h_f = geo.quat[0, 0], geo.wheel_momentum[0, 0]
    n = args.lqr_runs
    rows = []
    for angle in (5, 10, 20, 45, 90, 135, 180):
        rng = np.random.default_rng(args.seed + angle)
        # attitude perturbed by `angle` about a random axis; wheels at h_f; rates keep H along N3
        axes = rng.normal(size=(n, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        dq = Rotation.from_rotvec(math.radians(angle) * axes).as_quat(scalar_first=True)
        q = quat_multiply(q_rest, dq)
        h = np.broadcast_to(h_f, (n, 2))
        w = rates_for_momentum(q, h, np.array([0.0, 0.0, p.residual_momentum]), np.array(p.inertia))
        x0 = np.concatenate([q, w, h], axis=1)
        lqr = rollout_from_states(lambda env: LQRPolicy(env), x0, time_limit=600.0,
                                  env_kwargs={"action_mode": "torque", "control_period": 0.1})
        ana = run_states(x0, p, geo, ControllerParams(), t_max=600.0)
        rows.append([angle, f"{100 * np.isfinite(lqr['t_f']).mean():.0f} %", _median(lqr["t_f"]),
                     f"{100 * ana.converged.mean():.0f} %", _median(ana.t_f)])
    # the paper's Monte Carlo starts: random wheel momenta and tumbling rates
    x0 = paper_states(np.random.default_rng(args.seed), n, p.inertia, p.residual_momentum)
    lqr = rollout_from_states(lambda env: LQRPolicy(env), x0, time_limit=600.0,
                              env_kwargs={"action_mode": "torque", "control_period": 0.1})
    ana = run_states(x0, p, geo, ControllerParams(), t_max=600.0)
    rows.append(["paper Monte Carlo starts", f"{100 * np.isfinite(lqr['t_f']).mean():.0f} %", _median(lqr["t_f"]),
                 f"{100 * ana.converged.mean():.0f} %", _median(ana.t_f)])
    rep.add("## Local LQR (Section 3.1): region of attraction\n\n"
            f"{n} starts per row: the first rest attitude of the paper's problem rotated by the given angle about a "
            "random axis, wheels at their rest momenta, rates set so that H stays along N3 (so the spacecraft "
            "tumbles). LQR in torque mode at 0.1 s (Bryson weights: 5 deg, 0.2 deg/s, 0.05 N m s, g_max); converged = "
            "paper's criterion within 600 s.\n\n"
            + markdown_table(["start error (deg)", "LQR converged", "LQR median t_f (s)",
                              "analytic converged", "analytic median t_f (s)"], rows))


def _median(t_f: np.ndarray) -> float:
    ok = np.isfinite(t_f)
    return float(np.median(t_f[ok])) if ok.any() else math.nan


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.montecarlo.paper", description=__doc__.splitlines()[0])
    for flag in ("table1", "rest-to-rest", "boundary", "env-periods", "lqr"):
        parser.add_argument(f"--{flag}", action="store_true", help=f"run the {flag} section")
    parser.add_argument("--all", action="store_true", help="run every section")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default results/)")
    parser.add_argument("--runs", type=int, default=10_000, help="runs per Table 1 campaign (default 10000)")
    parser.add_argument("--env-runs", type=int, default=1000, help="starts for the through-env study")
    parser.add_argument("--boundary-runs", type=int, default=1000, help="starts for the boundary study")
    parser.add_argument("--lqr-runs", type=int, default=200, help="starts per LQR row")
    parser.add_argument("--map-points", type=int, default=72, help="beta0 grid points of the t_f map")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--t-max", type=float, default=DEFAULT_TIME_LIMIT, help="simulated time limit per run, s")
    parser.add_argument("--resume", action="store_true", help="reuse finished campaign chunks in OUT/runs")
    parser.add_argument("--math", choices=MATH_LIBS, default="libm",
                        help="Table 1 closed loop: libm (exact, default) or simd (opt-in, faster, not bit-identical; "
                             "python -m baselines.montecarlo.bench --compare shows what it changes)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    add_workers_argument(parser)
    args = parser.parse_args(argv)
    for name in ("runs", "env_runs", "boundary_runs", "lqr_runs", "map_points"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {getattr(args, name)}")
    if not (args.t_max > 0 and math.isfinite(args.t_max)):
        parser.error(f"--t-max must be a positive time in s, got {args.t_max}")
    check_workers(parser, args)
    sections = {"table1": section_table1, "rest_to_rest": section_rest_to_rest, "boundary": section_boundary,
                "env_periods": section_env_periods, "lqr": section_lqr}
    chosen = [k for k in sections if args.all or getattr(args, k)]
    if not chosen:
        parser.error("choose a section (--table1, --rest-to-rest, --boundary, --env-periods, --lqr) or --all")
    args.out.mkdir(parents=True, exist_ok=True)
    rep = Report(args.out)
    t0 = time.perf_counter()
    times = []
    with parallel_workers(args.workers):
        for k in chosen:
            t1 = time.perf_counter()
            sections[k](args, rep)
            times.append(f"{k.replace('_', '-')} {time.perf_counter() - t1:.0f} s")
    # Command and timings on lines of their own: everything else is a result, the same for
    # the same arguments whatever --workers or the machine (tests/test_determinism.py).
    wall = (f"Wall time: {time.perf_counter() - t0:.0f} s ({', '.join(times)}; workers: {args.workers}"
            + ("; reused chunks not rerun" if args.resume else "") + ").")
    path = rep.write(f"# Reproduction of Avanzini et al. (2022)\n\nCommand: `python -m baselines.montecarlo.paper "
                     f"{' '.join(argv if argv is not None else sys.argv[1:])}`\n\n{wall}")
    print(wall)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
