"""Who survives the imperfections: every policy on the same starts under each realism knob (issue 11, part 3).

    python -m training.robustness --episodes 40 --out results/robustness

Runs the analytic policy and every shipped agent (``training/agents/*``) on the same
held-out starts of a base env (default ``UnderactuatedPointing-v0``, the agents' training
env) with one knob of :mod:`ssap_env.realism` at a time, at the levels of :data:`LEVELS`
(the realistic value first, then harsher), and on the realistic variant. Writes
``report.md`` (success at 0.1 deg and 1 deg, t_f median/p90, final error, effort, per
policy and level), ``summary.json`` and ``success.png`` (success vs level per policy, one
panel per knob). The starts are the base env's draws for ``--seed``; the realism draws come
after them, so every level sees the same starts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import ssap_env
from baselines.workers import add_workers_argument, check_workers, parallel_workers
from ssap_env.env import DEFAULT_CONTROL_PERIOD
from ssap_env.files import atomic_write, atomic_write_text
from ssap_env.realism import PRESETS
from training.compare import (
    CRITERIA,
    env_settings,
    initial_conditions,
    policy_entries,
    run_entries,
    summarize,
)
from training.loading import AGENTS_DIR, shipped_folders

__all__ = ["LEVELS", "LEVELS_DOUBLE", "main"]

REALISTIC = PRESETS["realistic"]
TAU_BODY = REALISTIC.external_torque_body_nm
#: knob -> levels, each a dict of realism knobs; the first level is the realistic set's value
LEVELS: dict[str, list[dict[str, Any]]] = {
    "star tracker (arcsec)": [{"star_tracker_noise_arcsec": v} for v in (6.0, 60.0, 600.0)],
    "gyro ARW (rad/s/sqrt(Hz))": [{"gyro_noise_rad_s_sqrt_hz": v} for v in (4.4e-5, 4.4e-4, 4.4e-3)],
    "gyro bias (rad/s)": [{"gyro_bias_rad_s": v, "gyro_bias_walk_rad_s_sqrt_s": v / 48} for v in (4.8e-6, 4.8e-5,
                                                                                                  4.8e-4)],
    "sensor delay (s)": [{"sensor_delay_s": v} for v in (0.1, 0.5, 1.0)],
    "command delay (s)": [{"command_delay_s": v} for v in (0.05, 0.25, 0.5)],
    "friction Coulomb (N m)": [{"friction_coulomb_nm": v, "friction_viscous_nms_rad": v * 1.2e-3}
                               for v in (2.5e-4, 2.5e-3, 1e-2)],
    "max wheel speed (rpm)": [{"max_wheel_speed_rpm": v} for v in (24_000.0, 12_000.0, 9_000.0)],
    "torque noise (N m)": [{"torque_noise_nm": v} for v in (1e-4, 1e-3, 5e-3)],
    "external torque (x realistic)": [{"external_torque_body_nm": tuple(k * t for t in TAU_BODY),
                                       "gravity_gradient_altitude_km": 500.0} for k in (1.0, 10.0, 100.0)],
    "torque drop (fraction left)": [{"fault": "torque_drop", "fault_window_s": (0.0, 300.0),
                                     "fault_torque_fraction": v} for v in (0.5, 0.2, 0.0)],
    "stuck wheel (s)": [{"fault": "stuck", "fault_window_s": (0.0, 300.0), "fault_duration_s": v}
                        for v in (30.0, 120.0, 600.0)],
}


def _doubled(level: dict[str, Any]) -> dict[str, Any]:
    """A realistic level made twice as harsh: noise, bias, delays, friction, torque noise, external torque and the
    stuck time doubled; the wheel speed limit halved; the torque a drop leaves halved (0.5 -> 0.25 of g_max)."""
    out: dict[str, Any] = {}
    for k, v in level.items():
        if k == "max_wheel_speed_rpm" or k == "fault_torque_fraction":
            out[k] = v / 2.0
        elif k in ("fault", "fault_window_s", "gravity_gradient_altitude_km"):
            out[k] = v
        elif isinstance(v, tuple):
            out[k] = tuple(2.0 * t for t in v)
        else:
            out[k] = 2.0 * v
    return out


#: ``--levels double``: one level per knob, twice the realistic one (:func:`_doubled`; issue 24's test of margin)
LEVELS_DOUBLE: dict[str, list[dict[str, Any]]] = {knob: [_doubled(levels[0])] for knob, levels in LEVELS.items()}
LEVEL_SETS = {"default": LEVELS, "double": LEVELS_DOUBLE}


def _level_label(knobs: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in knobs.items())


def _summary(out: dict[str, Any], hold_s: float = 0.0, period: float = DEFAULT_CONTROL_PERIOD) -> dict[str, Any]:
    """Success at 0.1 deg and 1 deg (the compare table's criteria), t_f median/p90 of the 0.1 deg successes, and
    with ``hold_s`` > 0 the share of starts where the paper's criterion then held that long."""
    s = summarize(out, hold_s, period)
    t = np.asarray(out["t_reached"])[:, 0]
    ok = t[np.isfinite(t)]
    held = {"held_rate": s["held"][0], "held_wilson_low": s["held"][1]} if hold_s > 0 else {}
    return {**held,
        "success_rate": s[CRITERIA[0][0]][0],
        "success_1deg_rate": s[CRITERIA[1][0]][0],
        "t_f_median": float(np.median(ok)) if len(ok) else math.nan,
        "t_f_p90": float(np.percentile(ok, 90)) if len(ok) else math.nan,
        "final_attitude_err_deg_median": s["final_attitude_deg"][0],
        "effort_abs_mean": s["effort_abs"],
    }


def _row(policy: str, s: dict[str, Any]) -> str:
    held = f" {s['held_rate'] * 100:.0f} % |" if "held_rate" in s else ""
    return (f"| {policy} | {s['success_rate'] * 100:.0f} % |{held} {s['success_1deg_rate'] * 100:.0f} % | "
            f"{s['t_f_median']:.0f} | {s['t_f_p90']:.0f} | {s['final_attitude_err_deg_median']:.3g} | "
            f"{s['effort_abs_mean']:.3g} |")


def _plot(results: dict[str, Any], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    knobs = [k for k in results if k in LEVELS]
    metric = "held_rate" if "held_rate" in next(iter(results["ideal"][0]["policies"].values())) else "success_rate"
    cols = 4
    rows = math.ceil(len(knobs) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, knob in zip(axes.flat, knobs, strict=False):
        levels = [results["ideal"][0], *results[knob]]
        for policy in levels[0]["policies"]:
            y = [100 * lv["policies"][policy][metric] for lv in levels]
            ax.plot(range(len(y)), y, marker="o", label=policy)
        ax.set_title(knob, fontsize=9)
        ax.set_xticks(range(len(levels)))
        ax.set_xlabel("level (0 = ideal, 1 = realistic)")
        ax.set_ylim(-5, 105)
        ax.set_ylabel("held at 0.1 deg (%)" if metric == "held_rate" else "success at 0.1 deg (%)")
    for ax in list(axes.flat)[len(knobs):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    path = out / "success.png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.robustness", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=40, help="starts per policy and level (default 40)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the starts (default 12345)")
    parser.add_argument("--env", default="UnderactuatedPointing-v0", choices=list(ssap_env.ENV_IDS),
                        help="base env of the knob levels (default UnderactuatedPointing-v0)")
    parser.add_argument("--policies", nargs="*", default=["analytic"], metavar="NAME",
                        help="registered policies besides the agents (baselines.policies; default analytic; "
                             "MODULE:NAME imports MODULE first)")
    parser.add_argument("--agents", type=Path, nargs="*", default=None,
                        help="agent folders (default: every folder in training/agents/); agents of another "
                             "interface (e.g. UnderactuatedPointingPrecision-v0) run through their own")
    parser.add_argument("--knobs", nargs="*", default=None, choices=list(LEVELS), metavar="KNOB",
                        help="a subset of the knobs (default all)")
    parser.add_argument("--levels", default="default", choices=list(LEVEL_SETS),
                        help="default: the realistic level of each knob, then harsher ones; double: one level per "
                             "knob, twice as harsh as the realistic one")
    parser.add_argument("--hold-time", type=float, default=0.0, metavar="S",
                        help="also report whether the paper's criterion then held for S s (each run flies on up to "
                             "S s past the time limit; default 0: the first entry only)")
    parser.add_argument("--time-limit", type=float, default=1500.0, help="simulated time per episode, s")
    parser.add_argument("--out", type=Path, default=Path("results/robustness"), help="report folder")
    add_workers_argument(parser)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    if not (math.isfinite(args.hold_time) and 0.0 <= args.hold_time < args.time_limit):
        parser.error(f"--hold-time must be in [0, --time-limit = {args.time_limit:g}) s, got {args.hold_time:g}")
    level_set = LEVEL_SETS[args.levels]
    check_workers(parser, args)
    t0 = time.perf_counter()
    agents = list(args.agents) if args.agents is not None else (
        shipped_folders(top_level_only=True) if AGENTS_DIR.exists() else [])
    # agents of other interfaces (Precision-v0) run through their own: the same starts, physics and realism
    from baselines.policies import resolve

    try:
        args.policies = [resolve(n) for n in args.policies]
    except KeyError as e:
        parser.error(f"--policies: {e.args[0]}")
    here = env_settings(args.env, {"time_limit": args.time_limit})
    policies = policy_entries(args.policies, agents, None, None, here)
    criteria = [(angle, rate) for _, angle, rate in CRITERIA]
    base_kwargs = dict(ssap_env.ENV_IDS[args.env])
    cases: list[tuple[str, str, dict[str, Any]]] = [("ideal", "none", base_kwargs)]
    for knob in args.knobs or list(LEVELS):
        for level in level_set[knob]:
            cases.append((knob, _level_label(level), {**base_kwargs, "realism": level}))
    cases.append(("realistic set", "realism='realistic'", {**base_kwargs, "realism": "realistic"}))
    real_kwargs = dict(ssap_env.ENV_IDS["UnderactuatedPointingRealistic-v0"])
    cases.append(("UnderactuatedPointingRealistic-v0", "registered variant", real_kwargs))
    results: dict[str, Any] = {}
    hold = args.hold_time > 0
    lines = [f"# Who survives: policies under each realism knob\n\nCommand: `python -m training.robustness "
             f"{' '.join(argv if argv is not None else sys.argv[1:])}`\n\n{args.episodes} starts per policy and "
             f"level (seed {args.seed}, base env {args.env}; the registered variant draws its own starts). Success "
             f"at 0.1 deg is the paper's criterion (0.1 deg, 0.01 deg/s), at 1 deg (1 deg, 0.1 deg/s); t_f of the "
             f"0.1 deg successes; final attitude error median; mean int |g| dt (N m s)."
             + (f" Held: the paper's criterion, once reached, held for {args.hold_time:g} s (share of all starts)."
                if args.hold_time > 0 else "") + f" Levels: {args.levels}.\n"]
    with parallel_workers(args.workers, torch_threads=bool(agents)):
        starts: dict[str, tuple[Any, Any]] = {}
        for knob, label, kwargs in cases:
            key = json.dumps({k: v for k, v in kwargs.items() if k != "realism"}, sort_keys=True, default=str)
            if key not in starts:
                starts[key] = initial_conditions(args.episodes, args.seed, {k: v for k, v in kwargs.items()
                                                                              if k != "realism"})
            states, targets = starts[key]
            per_policy: dict[str, dict[str, Any]] = {}
            entry = {"level": label, "policies": per_policy}
            held_col = f" held {args.hold_time:g} s |" if hold else ""
            lines += [f"\n## {knob}: {label}\n", f"| policy | success 0.1 deg |{held_col} success 1 deg | t_f median "
                      "(s) | t_f p90 (s) | final att. err median (deg) | effort (N m s) |",
                      "|---|---|---|---|---|---|---|" + ("---|" if hold else "")]
            outs = run_entries(policies, states, targets, kwargs, args.time_limit, args.seed, criteria,
                               hold_s=args.hold_time)
            for name, out in outs.items():
                s = _summary(out, args.hold_time, policies[name].period(kwargs))
                per_policy[name] = s
                lines.append(_row(name, s))
            results.setdefault(knob, []).append(entry)
            print(f"{knob}: {label}: " + ", ".join(f"{n} {v['success_rate'] * 100:.0f}%"
                                                   for n, v in per_policy.items()), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    figure = _plot(results, args.out)
    lines.append(f"\n![success vs level]({figure.name})\n\nWall time: {time.perf_counter() - t0:.0f} s.\n")
    atomic_write_text(args.out / "report.md", "\n".join(lines))
    atomic_write_text(args.out / "summary.json", json.dumps(results, indent=1, default=str) + "\n")
    print(f"report: {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
