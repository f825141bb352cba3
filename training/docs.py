"""The generated parts of the docs: ``python -m training.docs [--check]``.

The README and the pages under ``docs/`` hold results as blocks between two markers,

    <!-- generated: NAME -->
    ...
    <!-- end generated: NAME -->

and each block is rendered here from the JSON summary that a command of the repo wrote
under ``docs/results/`` (:data:`BLOCKS` names the command and the file). So a figure in the
docs is never typed by hand: rerun the command, then this one. ``--check`` changes nothing
and exits 1 when a page is not current (``tests/test_docs.py`` runs it).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BLOCKS", "ROOT", "render_page", "main"]

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
PAGES = ("README.md", "docs/speed.md", "docs/results.md", "docs/reliability.md", "docs/export.md",
         "docs/optimal.md", "docs/realism.md", "training/README.md")
_BLOCK = re.compile(r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated: (?P=name) -->)", re.S)


@dataclass(frozen=True)
class Block:
    """A generated block: the summary it is rendered from and the command that writes it."""

    source: str  # relative to docs/results/
    command: str
    render: Callable[[dict[str, Any]], str]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    from baselines.reporting import markdown_table

    return markdown_table(header, rows)


def _cold_start(s: dict[str, Any]) -> str:
    from training.cold_start import table

    return table(s)


def _bench(s: dict[str, Any]) -> str:
    single = s["single"]
    pend = single["Pendulum-v1"]
    lines = [f"FP64 peak of numba code (multiply + add, no FMA): {s['peak_gflops_per_core']:.1f} GFLOP/s on one core, "
             f"{s['peak_gflops_all_cores']:.1f} on all {s['cores']} at once. "
             f"{'Another process kept one core busy. ' if s['load'] else ''}"
             f"Single env through `gym.make`: Pendulum-v1 {pend:,.0f} steps/s, "
             + ", ".join(f"{k.replace(' period ', ' at ')} s {v:,.0f} ({v / pend:.2f}x)"
                         for k, v in single.items() if k != "Pendulum-v1") + ".", ""]
    rows = [[f"{r['period']:g}", f"{r['num_envs']:,}", "bare step" if r["bare_kernel"] else "vector env",
             "1" if r["threads"] == 1 else f"{s['cores']} (auto)", f"{r['env_steps_per_s']:,.0f}",
             f"{r['ns_per_substep']:.1f}", f"{r['percent_of_peak']:.1f} %", r["ran"]] for r in s["vector"]]
    return "\n".join(lines) + "\n" + _md_table(
        ["period (s)", "envs", "what", "threads", "env-steps/s", "ns / substep / core", "of peak", "kernel ran"], rows)


_CAMPAIGNS = {"nominal": "nominal", "h0_minus": "H0 -50%", "h0_plus": "H0 +50%", "gmax_minus": "g_max -50%",
              "gmax_plus": "g_max +50%"}


def _bench_mc(s: dict[str, Any]) -> str:
    runs = s["runs_per_campaign"]
    rows = []
    for build, loop in s["loops"].items():
        total = runs * len(loop["per_campaign"])
        rows.append([build, f"{total:,}", f"{loop['seconds']:.1f}", f"{total / loop['seconds']:,.0f}",
                     f"{loop['rk4_stages'] / 1e9:.2f} G"])
    header = ["build", "runs", "wall time (s)", "runs/s", "RK4 stages"]
    text = f"{s['threads']} numba threads.\n\n" + _md_table(header, rows)
    if "libm" in s["loops"] and "simd" in s["loops"]:
        same = all(s["loops"]["libm"]["per_campaign"][c] == s["loops"]["simd"]["per_campaign"][c]
                   for c in s["loops"]["libm"]["per_campaign"])
        text += f"\n\nTable 1 rows of the two builds identical: {same}."
    return text


def _table1(s: dict[str, Any]) -> str:
    from baselines.montecarlo.paper import STAT_KEYS, table1_rows

    loop = s["loops"]["libm"]
    header = ["case", *[f"{k} (ours / paper)" for k in STAT_KEYS], "worst", "converged", "runs"]
    return (f"t_f in s: the first 50 ms integration step end of the continuous-time engine (the law inside the "
            f"integrator) inside the paper's criterion, as the paper's; {s['runs_per_campaign']:,} runs per case, seed "
            "0, the exact (libm) build; ours / paper with the relative difference.\n\n"
            + _md_table(header, table1_rows(loop["per_campaign"])))


def _load_rounds(s: dict[str, Any]) -> str:
    from ssap_env.threads import format_switches

    rows = []
    for where, label in (("one_process", "one process"), ("fresh_processes", "fresh processes")):
        for k, r in enumerate(s[where], 1):
            rows.append([label, str(k), f"{r['auto']:,.0f}", f"{r['threads_1']:,.0f}", f"{r['ratio']:.2f}",
                         r["choice"]["mode"], format_switches(r["choice"])])
    met = "met" if s["worst_ratio"] >= s["goal"] else "NOT met"
    return (f"{s['num_envs']:,} envs at {s['period']:g} s, another process busy on one core; each setting warmed up "
            f"20 steps, then the best of 3 x 100 steps. Worst round {s['worst_ratio']:.2f} (goal >= {s['goal']:g} in "
            f"every round: {met}).\n\n" + _md_table(["where", "round", "auto (env-steps/s)", "threads=1 (env-steps/s)",
                                                 "ratio", "auto ran", "its switches"], rows))


def _fps_load(s: dict[str, Any]) -> str:
    from ssap_env.threads import format_switches

    rows = [[str(k), f"{r['fps_default']:,.0f}", f"{r['fps_threads_1']:,.0f}", f"{r['ratio']:.2f}",
             (r["env_kernel"] or {}).get("mode", "?"), format_switches(r["env_kernel"] or {})]
            for k, r in enumerate(s["rounds"], 1)]
    met = "met" if s["worst_ratio"] >= s["goal"] else "NOT met"
    return (f"PPO, committed hyperparameters (64 envs), {s['timesteps']:,} steps per run, each in a fresh process, "
            f"another process busy on one core. Worst round {s['worst_ratio']:.2f} (goal >= {s['goal']:g}: "
            f"{met}).\n\n"
            + _md_table(["round", "default (FPS)", "SSAP_THREADS=1 (FPS)", "ratio", "env kernel at the end",
                         "its switches"], rows))


def _pct(v: list[float]) -> str:
    m, lo, hi = v
    return f"{100 * m:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _compare(s: dict[str, Any]) -> str:
    from ssap_env.env import DEFAULT_CONTROL_PERIOD

    paper = s["criteria"][0][0]
    ceiling = (s.get("ceiling") or {}).get("policies") or {}
    hold = s.get("hold_s", 0.0)
    header = ["policy", f"success {paper}", *([f"held {hold:g} s after"] if hold else []), "t_f p50 (s)",
              "t_f p90 (s)"]
    if ceiling:
        header += ["starts with t_opt", "t_f / t_opt p50", "t_f / t_opt p90"]
    rows = []
    for name, p in s["policies"].items():
        _, _, p50, p90, _ = p["t_f"]
        row = [name, _pct(p[paper]), *([_pct(p["held"])] if hold else []), "-" if math.isnan(p50) else f"{p50:.1f}",
               "-" if math.isnan(p90) else f"{p90:.1f}"]
        if ceiling:
            c = ceiling.get(name, {})
            row += [f"{c['starts']}", f"{c['median']:.2f}", f"{c['p90']:.2f}"] if c.get("starts") else ["0", "-", "-"]
        rows.append(row)
    period = s["env_kwargs"].get("control_period", DEFAULT_CONTROL_PERIOD)
    head = (f"{s['episodes']:,} starts (seed {s['seed']}, {s['env']}), every policy on the same starts; success (the "
            "first step end inside the criterion) with 95 % Wilson intervals; t_f: the time of that step end (the "
            f"env's control period, {period:g} s), over the successful runs")
    if hold:
        head += f"; held: the share of starts where the criterion then held for {hold:g} s"
    if ceiling:
        key = s["ceiling"].get("key", "t_opt_s")
        head += ("; t_opt: the minimum time " + ("into the criterion set (`t_criterion_s`)" if key == "t_criterion_s"
                                                 else "to rest") +
                 " of the best local optimum IPOPT found for the start from the default multistart (`python -m "
                 "baselines.optimal`: the analytic law's trajectory and three other guesses per rest attitude, both "
                 "rest attitudes), an upper bound on the true minimum time, not a proof of it (how far from global it "
                 "may be: docs/optimal.md, Multistart)")
    return head + ".\n\n" + _md_table(header, rows)


def _capture(s: dict[str, Any]) -> str:
    """A comparison's held share and, for the runs that did not hold, how they ended (parked and creeping)."""
    from baselines.policies.evaluation import FINAL_ACTION_S
    from training.compare import CREEP_S

    hold = s.get("hold_s", 0.0)
    rows = []
    for name, p in s["policies"].items():
        f = p["failures"]
        med = ["-" if f.get(k) is None else f"{f[k][1]:.3g}"
               for k in ("parked_error_deg", "parked_creep_deg", "parked_action_abs")]
        rows.append([name, _pct(p["held"] if hold else p[s["criteria"][0][0]]), f"{len(f['parked'])}", *med,
                     f"{len(f['moving'])}", f"{len(f['left'])}"])
    starts = ", ".join(f"{k}={v!r}" for k, v in s["env_kwargs"].items()) or "the env's own"
    head = (f"{s['episodes']:,} starts (seed {s['seed']}, {s['env']}, {starts}), every policy on the same starts; "
            + (f"held: the criterion held for {hold:g} s" if hold else "success: the first entry")
            + ", with 95 % Wilson intervals. The others: *parked* (never inside, at rest outside the criterion at "
            f"the end; medians of their final attitude error, of how far it fell over their last {CREEP_S:g} s, and "
            f"of the larger wheel's mean |action| over their last {FINAL_ACTION_S:g} s), still turning, or inside "
            "once and then left")
    return head + ".\n\n" + _md_table(
        ["policy", "held" if hold else "success", "parked", "parked: final error (deg)",
         f"parked: fallen in the last {CREEP_S:g} s (deg)", "parked: final abs(action)", "still turning", "left"],
        rows)


def _ceiling(s: dict[str, Any]) -> str:
    """The minimum-time bound beside the analytic law, the law's t_f by both definitions on the same starts."""
    ceil = s["ceiling"]
    bound_file = ROOT / ceil["source"].split(" (", 1)[0]
    starts = json.loads(bound_file.read_text())["starts"][:s["episodes"]]
    law = ceil["policies"]["analytic"]

    def stats(values: list[float]) -> list[float]:
        x = np.asarray(values)
        x = x[np.isfinite(x)]
        return [float(np.percentile(x, 50)), float(np.percentile(x, 10)), float(np.percentile(x, 90)), float(x.max())]

    t_opt = [float(r["t_opt_s"]) for r in starts]
    t_crit = [float(r["t_criterion_s"]) for r in starts]
    engine = [float(r["analytic_t_f_s"]) for r in starts]
    rows = [("t_opt (s): minimum time to rest", stats(t_opt), "{:.1f}"),
            ("t_criterion (s): minimum time into the criterion set, the comparison's bound", stats(t_crit), "{:.1f}"),
            ("1 - t_criterion / t_opt", stats([1 - c / o for c, o in zip(t_crit, t_opt, strict=True)]), "{:.2e}"),
            ("analytic t_f (s), engine: the law inside the integrator, criterion checked every 50 ms",
             stats(engine), "{:.1f}"),
            ("analytic t_f / t_opt, engine", stats([e / o for e, o in zip(engine, t_opt, strict=True)]), "{:.2f}"),
            ("analytic t_f (s), env: the law as a policy, criterion checked at the 0.5 s step ends", law["t_f_s"],
             "{:.1f}"),
            ("analytic t_f / t_criterion, env",
             [law["median"], law["p10"], law["p90"], law["worst"]], "{:.2f}")]
    head = (f"The comparison's first {law['starts']} starts (seed {s['seed']}), every row on the same starts; "
            f"bound from `{bound_file.relative_to(ROOT)}`.")
    return head + "\n\n" + _md_table(["quantity", "median", "p10", "p90", "max"],
                                      [[name, *(fmt.format(v) for v in values)] for name, values, fmt in rows])


def _flight(s: dict[str, Any]) -> str:
    from training.flight import report

    # report()'s table and its paragraph, without its title and command lines (the block's header names the command)
    return "\n".join(report(s).splitlines()[4:]).strip()


_FLOWN = ("exported/ppo exported/sac exported/precision_ppo exported/precision_sac exported/residual_ppo "
          "exported/hmax1/residual_ppo exported/realistic/dr_precision_ppo exported/realistic/dr_hold_ppo "
          "exported/realistic/dr_wide_ppo exported/imitation_gated --episodes 20")
_FLIGHT = (f"python -m training.export all --out exported && python -m training.flight {_FLOWN} "
           "--out docs/results/flight")
_FLIGHT_NUMPY = f"python -m training.flight {_FLOWN} --runtime numpy --out docs/results/flight_numpy"
_FLIGHT_NUMBA = f"python -m training.flight {_FLOWN} --runtime numba --out docs/results/flight_numba"
_MC_BENCH = "python -m baselines.montecarlo.bench --compare --out docs/results/bench_mc"
def _headline(s: dict[str, Any]) -> str:
    """The README's sentences about the table, their figures from the same summary."""
    paper = s["criteria"][0][0]
    pol, ceil = s["policies"], ((s.get("ceiling") or {}).get("policies") or {})
    precision = [n for n in pol if n.startswith("precision_")]
    rates = [100 * pol[n][paper][0] for n in precision]
    ratios = sorted(ceil[n]["median"] for n in precision if n in ceil)
    law, res = pol["analytic"]["t_f"][2], pol["residual_ppo"]["t_f"][2]
    text = (f"The pure agents on `UnderactuatedPointingPrecision-v0` meet the paper's criterion (0.1 deg, 0.01 deg/s) "
            f"on {min(rates):.1f}-{max(rates):.1f} % of the starts, {ratios[0]:.2f}-{ratios[-1]:.2f}x the best-known "
            f"minimum time at the median; the residual agent (PPO on top of the analytic law) keeps "
            f"{100 * pol['residual_ppo'][paper][0]:.1f} % and is {law / res:.2f}x faster than the law at the median "
            f"({res:.1f} s against {law:.1f} s), which is slowed by its own saturation management; the pure agents on "
            "v0's own interface learn the slew but not the final precision")
    if "imitation_gated" in pol:  # issue 23: no solver, no law: two cloned networks behind a gate
        g, gc = pol["imitation_gated"], ceil.get("imitation_gated") or {}
        text += (f"; the imitation pair `imitation_gated` (two networks cloned from the minimum-time tracking expert, "
                 f"no solver or law inside) meets it on {100 * g[paper][0]:.1f} %"
                 + (f" at {gc['median']:.2f}x the bound (median; the target is 1.15x)" if gc.get("starts") else ""))
    text += ". Success is the first step end inside the criterion"
    if s.get("hold_s"):
        held = {n: 100 * p["held"][0] for n, p in pol.items() if p[paper][0] > 0.5}
        worst = min(held, key=held.__getitem__)
        text += (f"; \"held\" is the share of starts where the criterion then held for {s['hold_s']:g} s (every "
                 f"policy flies on after reaching it): {', '.join(f'`{n}` {v:.1f} %' for n, v in held.items())}")
        if held[worst] < 99:
            text += f" — `{worst}` leaves it again on {100 - held[worst]:.1f} % of the starts"
    return text + "."


def _bound_multistart(s: dict[str, Any]) -> str:
    from baselines.optimal.multistart import table

    return table(s)


#: block name -> how it is made
def _robustness(s: dict[str, Any]) -> str:
    """Each knob's level, every policy's success (and held) rate; where the analytic law keeps >= 95 % (held, when
    measured), whether each agent is within 5 points of it (issue 24's margin test)."""
    names = list(s["ideal"][0]["policies"])
    agents = [n for n in names if n != "analytic"]
    held = "held_rate" in s["ideal"][0]["policies"][names[0]]
    key = "held_rate" if held else "success_rate"
    header = ["knob", "level", *[f"{n} {'success / held' if held else 'success'}" for n in names],
              *([f"{a} within 5 points of the law" for a in agents] if "analytic" in names else [])]
    rows = []
    for knob, levels in s.items():
        for lv in levels:
            p = lv["policies"]
            row = [knob, f"`{lv['level']}`", *[(f"{100 * p[n]['success_rate']:.0f} / " if held else "")
                                                 + f"{100 * p[n][key]:.0f} %" for n in names]]
            if "analytic" in names:
                law = p["analytic"][key]
                row += [("yes" if p[a][key] >= law - 0.05 - 1e-12 else "**no**") if law >= 0.95 else "(law < 95 %)"
                        for a in agents]
            rows.append(row)
    return _md_table(header, rows)


_ROBUSTNESS_DOUBLE = ("python -m training.robustness --episodes 24 --workers 1 --levels double --hold-time 60 --agents "
                      "training/agents/realistic/dr_hold_ppo training/agents/realistic/dr_wide_ppo "
                      "training/agents/realistic/dagger_law --out docs/results/robustness_double")
_ROBUSTNESS = ("python -m training.robustness --episodes 24 --workers 1 --hold-time 60 --agents "
               "training/agents/precision_ppo training/agents/residual_ppo training/agents/realistic/dr_precision_ppo "
               "training/agents/realistic/dr_hold_ppo training/agents/realistic/dagger_law --out "
               "docs/results/robustness")
_ROBUSTNESS_EXTRAS = ("python -m training.robustness --episodes 24 --workers 1 --levels double --hold-time 60 --knobs "
                      "'gyro ARW (rad/s/sqrt(Hz))' 'friction Coulomb (N m)' --agents runs/dr_hold60_ls3 "
                      "runs/dr_hold60_ls3_rate_estimate runs/dr_hold60_ls3_both --out docs/results/robustness_extras")


def _gated_reports(agent: str, out: str, workers: str = "") -> tuple[str, str, str]:
    """The commands of a gated agent's reports (no target): the realistic variant, h_max = 1 N m s against its
    bound, each knob alone; ``workers``: the comparisons' ``--workers`` option as run, or none."""
    w = f" --workers {workers}" if workers else ""
    return ("python -m training.compare --env UnderactuatedPointingRealistic-v0 --episodes 1000 --seed 12345 "
            f"--allow-env-mismatch --policies analytic --agents {agent} --quiet{w} "
            f"--out docs/results/compare_realistic_{out}",
            "python -m training.compare --episodes 1000 --seed 12345 --env-kwargs "
            "'params:dict(max_wheel_momentum=1.0)' --optimal s12345_n200_hmax1 --allow-env-mismatch "
            f"--agents {agent} --quiet{w} --out docs/results/compare_hmax1_{out}",
            f"python -m training.robustness --episodes 24 --workers 1 --hold-time 60 --agents {agent} "
            f"--out docs/results/robustness_{out}")


_COMPARE_REALISTIC_GATED, _COMPARE_HMAX1_GATED, _ROBUSTNESS_GATED = _gated_reports(
    "training/agents/imitation_gated", "gated")
_G3 = "training/agents/imitation/gated3"
_COMPARE_GATED3 = (f"python -m training.compare --episodes 1000 --seed 12345 --agents {_G3} --quiet "
                   "--out docs/results/compare_gated3")
_COMPARE_REALISTIC_GATED3, _COMPARE_HMAX1_GATED3, _ROBUSTNESS_GATED3 = _gated_reports(_G3, "gated3", workers="1")
_FLIGHT_GATED3 = ("python -m training.export imitation/gated3 --out exported/imitation/gated3 && python -m "
                  "training.flight exported/imitation/gated3 --episodes 20 --runtime numba --out "
                  "docs/results/flight_gated3")


def _headline_gated3(s: dict[str, Any]) -> str:
    """The README's sentence on the three-network imitation agent, from its comparison on the same starts."""
    paper = s["criteria"][0][0]
    name = next(n for n in s["policies"] if n != "analytic")
    p, c = s["policies"][name], ((s.get("ceiling") or {}).get("policies") or {}).get(name) or {}
    return (f"Three networks cloned from the minimum-time expert behind two gates (`imitation/{name}`: no solver, "
            f"no law, no LQR inside; issue 23's target is 1.15x), on the same {s['episodes']:,} starts: "
            f"{100 * p[paper][0]:.1f} % success, {100 * p['held'][0]:.1f} % held {s['hold_s']:g} s, t_f median "
            f"{p['t_f'][2]:.1f} s, {c['median']:.2f}x the bound at the median ({c['p90']:.2f}x p90, "
            f"{c['starts']} starts).")


_COMPARE_REALISTIC = ("python -m training.compare --env UnderactuatedPointingRealistic-v0 --episodes 1000 --seed 12345 "
                      "--allow-env-mismatch --policies analytic --agents training/agents/realistic/dr_precision_ppo "
                      "training/agents/realistic/dr_hold_ppo training/agents/realistic/dr_wide_ppo "
                      "training/agents/realistic/dagger_law --out docs/results/compare_realistic")

_CAPTURE = ("python -m training.compare{env} --episodes 200 --seed 12345 --env-kwargs initial_state:near_target "
            "--allow-env-mismatch --policies analytic --agents training/agents/realistic/dr_hold_ppo "
            "training/agents/realistic/dr_wide_ppo --out docs/results/{out}")

BLOCKS: dict[str, Block] = {
    "compare-realistic": Block("compare_realistic/summary.json", _COMPARE_REALISTIC, _compare),
    "capture-v0": Block("capture_v0/summary.json", _CAPTURE.format(env="", out="capture_v0"), _capture),
    "capture-realistic": Block("capture_realistic/summary.json",
                               _CAPTURE.format(env=" --env UnderactuatedPointingRealistic-v0", out="capture_realistic"),
                               _capture),
    "robustness": Block("robustness/summary.json", _ROBUSTNESS, _robustness),
    "robustness-double": Block("robustness_double/summary.json", _ROBUSTNESS_DOUBLE, _robustness),
    "robustness-extras": Block("robustness_extras/summary.json", _ROBUSTNESS_EXTRAS, _robustness),
    "cold-start": Block("cold_start/cold_start.json", "python -m training.cold_start --out docs/results/cold_start",
                        _cold_start),
    "bench": Block("bench/bench.json", "python -m ssap_env.tools.bench --out docs/results/bench", _bench),
    "bench-load": Block("bench_load/bench.json",
                        "python -m ssap_env.tools.bench --sizes 4096 --load --steps 2000 --out docs/results/bench_load",
                        _bench),
    "load-rounds": Block("load_rounds/load_rounds.json",
                         "python -m ssap_env.tools.bench --load-rounds 5 --out docs/results/load_rounds", _load_rounds),
    "fps-load": Block("fps_load/fps_load.json", "python -m training.fps_load --rounds 3 --out docs/results/fps_load",
                      _fps_load),
    "bench-mc": Block("bench_mc/bench.json", _MC_BENCH, _bench_mc),
    "table1": Block("bench_mc/bench.json", _MC_BENCH, _table1),
    "headline": Block("compare/summary.json",
                      "python -m training.compare --episodes 1000 --seed 12345 --out docs/results/compare", _headline),
    "bound-multistart": Block("bound_multistart/summary.json",
                              "python -m baselines.optimal.multistart --starts 50 --seed 12345 --workers 1 "
                              "--out docs/results/bound_multistart", _bound_multistart),
    "ceiling": Block("compare/summary.json",
                     "python -m training.compare --episodes 1000 --seed 12345 --out docs/results/compare", _ceiling),
    "flight": Block("flight/summary.json", _FLIGHT, _flight),
    "flight-numpy": Block("flight_numpy/summary.json", _FLIGHT_NUMPY, _flight),
    "flight-numba": Block("flight_numba/summary.json", _FLIGHT_NUMBA, _flight),
    # issue 23's shipped imitation pair under realism and at another wheel capacity (reports, no target)
    "compare-realistic-gated": Block("compare_realistic_gated/summary.json", _COMPARE_REALISTIC_GATED, _compare),
    "compare-hmax1-gated": Block("compare_hmax1_gated/summary.json", _COMPARE_HMAX1_GATED, _compare),
    "robustness-gated": Block("robustness_gated/summary.json", _ROBUSTNESS_GATED, _robustness),
    "headline-gated3": Block("compare_gated3/summary.json", _COMPARE_GATED3, _headline_gated3),
    "compare-gated3": Block("compare_gated3/summary.json", _COMPARE_GATED3, _compare),
    "compare-realistic-gated3": Block("compare_realistic_gated3/summary.json", _COMPARE_REALISTIC_GATED3, _compare),
    "compare-hmax1-gated3": Block("compare_hmax1_gated3/summary.json", _COMPARE_HMAX1_GATED3, _compare),
    "robustness-gated3": Block("robustness_gated3/summary.json", _ROBUSTNESS_GATED3, _robustness),
    "flight-gated3": Block("flight_gated3/summary.json", _FLIGHT_GATED3, _flight),
    "compare": Block("compare/summary.json",
                     "python -m training.compare --episodes 1000 --seed 12345 --out docs/results/compare", _compare),
}


def _render(name: str) -> str:
    block = BLOCKS.get(name)
    if block is None:
        raise KeyError(f"unknown generated block {name!r}; known: {', '.join(BLOCKS)}")
    path = RESULTS / block.source
    summary = json.loads(path.read_text())
    return (f"<!-- from docs/results/{block.source}, written by `{block.command}`; "
            f"refresh with `python -m training.docs` -->\n{block.render(summary)}\n")


def render_page(text: str) -> str:
    """``text`` with every generated block rendered anew."""
    return _BLOCK.sub(lambda m: m.group(1) + _render(m.group("name")) + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.docs", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a page is not current")
    args = parser.parse_args(argv)
    stale = []
    for page in PAGES:
        path = ROOT / page
        old = path.read_text()
        new = render_page(old)
        if new != old:
            stale.append(page)
            if not args.check:
                path.write_text(new)
    verb = "not current" if args.check else "rewritten"
    print(f"{verb}: {', '.join(stale)}" if stale else "every generated block is current")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
