"""Where a policy loses its time against the bound: ``python -m training.imitation.phases AGENT --out DIR``.

Flies ``AGENT`` (an agent folder or shipped name) on the comparison's first ``--episodes`` held-out starts
(``env.reset(seed=12345 + i)``, the starts the shipped bound ``baselines/optimal/data/optimal_s12345_n200.json``
was solved for) in its own interface and records, per start, the first time the attitude error is below 5 deg,
below the gate (``--gate-deg``, 3 deg: a gated agent's hand-over to its capture network), below the inner gate
(``--inner-deg``, 0.15 deg) and the first entry into the paper's criterion, each against the start's t_opt, and how
many times the state crossed into the gate. Medians and p90 of each phase go to ``DIR/summary.json`` and
``DIR/report.md``. The phases are milestones of the attitude error alone (no rate condition), so that the split
says which network of a gated agent spends the time.

``--handover-deg G [G ...]``: also fly each start with the agent until the attitude error is first below G deg and
the tracking expert (``baselines.policies.tracking``, as the comparison flies it: its minimum-time plan from that
state, re-planned when the state leaves it, its LQR at the end) from there to the entry. Its entry time over t_opt
is what the agent's flight up to G deg leaves a perfect capture: above 1 by what the flight to G has already lost.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ssap_env.files import atomic_write_text
from training.imitation.collect import HELD_OUT

__all__ = ["fly_phases", "fly_handover", "summarize", "main"]

#: the comparison's held-out starts' first seed
SEED = HELD_OUT[0]


def _env(agent: Any, time_limit_s: float) -> Any:
    """The agent's own env, truncated at ``time_limit_s``."""
    period = float(agent.env_kwargs.get("control_period", 0.5))
    return agent.make_env(max_episode_steps=int(math.ceil(time_limit_s / period - 1e-9)))


def fly_phases(agent: Any, bound: list[dict[str, Any]], episodes: int, gate_deg: float = 3.0,
               inner_deg: float = 0.15, time_limit_s: float = 1500.0) -> list[dict[str, Any]]:
    """Per start ``i < episodes``: t_opt and the first times below 5 deg, ``gate_deg``, ``inner_deg`` and the entry
    (s, NaN if never), and the number of entries into ``gate_deg``."""
    env = _env(agent, time_limit_s)
    rows = []
    for i in range(episodes):
        obs, info = env.reset(seed=SEED + i)
        first = {"5deg": math.nan, "gate": math.nan, "inner": math.nan, "entry": math.nan}
        crossings, inside, done = 0, False, False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
            done = bool(terminated or truncated)
            err, t = float(info["attitude_error_deg"]), float(info["time"])
            for name, angle in (("5deg", 5.0), ("gate", gate_deg), ("inner", inner_deg)):
                if err < angle and math.isnan(first[name]):
                    first[name] = t
            crossings += int(err < gate_deg and not inside)
            inside = err < gate_deg
            if info["in_criterion"]:
                first["entry"] = t
                break
        rows.append({"start": i, "t_opt_s": float(bound[i]["t_criterion_s"]),
                     **{f"t_{k}_s": v for k, v in first.items()}, "gate_entries": crossings})
    env.close()
    return rows


def fly_handover(agent: Any, bound: list[dict[str, Any]], episodes: int, handover_deg: float,
                 time_limit_s: float = 1500.0) -> list[dict[str, Any]]:
    """Per start ``i < episodes``: t_opt, the first time below ``handover_deg`` under the agent and the entry under
    the tracking expert from there (s, NaN if never)."""
    from baselines.policies.tracking import TrackingOptions, TrackingPolicy
    from ssap_env.layout import OBS_SIZE

    env = _env(agent, time_limit_s)
    expert = TrackingPolicy(env, TrackingOptions())
    rows = []
    for i in range(episodes):
        obs, info = env.reset(seed=SEED + i)
        handed, t_hand, t_entry, done = False, math.nan, math.nan, False
        while not done:
            if not handed and float(info.get("attitude_error_deg", math.inf)) < handover_deg:
                handed, t_hand = True, float(info["time"])
                expert.reset()  # it plans from the state it is handed
            # every observation layout starts with the standard entries the expert reads
            action = expert.predict(obs[:OBS_SIZE])[0] if handed else agent.predict(obs)[0]
            obs, _, terminated, truncated, info = env.step(action)
            done = bool(terminated or truncated)
            if info["in_criterion"]:
                t_entry = float(info["time"])
                break
        rows.append({"start": i, "t_opt_s": float(bound[i]["t_criterion_s"]), "t_handover_s": t_hand,
                     "t_entry_s": t_entry})
    env.close()
    return rows


def summarize_handover(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and p90 of the entry over t_opt and of the expert's time from the handover to the entry."""
    t_opt, t_hand, t_entry = (np.array([r[k] for r in rows], dtype=float)
                              for k in ("t_opt_s", "t_handover_s", "t_entry_s"))
    return {"entry_over_t_opt": _stat(t_entry / t_opt), "handover_to_entry_s": _stat(t_entry - t_hand),
            "starts": rows}


def _stat(x: Any) -> dict[str, float]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return ({"median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "n": int(len(x))} if len(x)
            else {"median": math.nan, "p90": math.nan, "n": 0})


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians and p90 of each milestone over t_opt and of each phase's duration (s), over the starts that got there."""
    col = {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0] if k != "start"}
    t_opt = col["t_opt_s"]
    return {"episodes": len(rows),
            "over_t_opt": {k: _stat(col[f"t_{k}_s"] / t_opt) for k in ("5deg", "gate", "inner", "entry")},
            "phase_s": {"start->gate": _stat(col["t_gate_s"]),
                        "gate->inner": _stat(col["t_inner_s"] - col["t_gate_s"]),
                        "inner->entry": _stat(col["t_entry_s"] - col["t_inner_s"]),
                        "t_opt": _stat(t_opt)},
            "starts_entering_the_gate_more_than_once": int(np.sum(col["gate_entries"] > 1)),
            "starts": rows}


def report(s: dict[str, Any], agent: str) -> str:
    o, p = s["over_t_opt"], s["phase_s"]
    lines = [f"# Phases of `{agent}`", "",
             f"The comparison's first {s['episodes']} held-out starts (seed {SEED}); milestones of the attitude error "
             f"(gate {s['gate_deg']:g} deg, inner gate {s['inner_deg']:g} deg), first times, medians (p90) over the "
             "starts that got there.", "",
             "| milestone | t / t_opt median | p90 |", "|---|---|---|",
             *[f"| {k} | {o[k]['median']:.2f} | {o[k]['p90']:.2f} |" for k in ("5deg", "gate", "inner", "entry")], "",
             "| phase | median (s) | p90 (s) |", "|---|---|---|",
             *[f"| {k} | {v['median']:.1f} | {v['p90']:.1f} |" for k, v in p.items()], "",
             f"Starts entering the gate more than once: {s['starts_entering_the_gate_more_than_once']} of "
             f"{s['episodes']}.", ""]
    if s.get("handover"):
        lines += ["The agent to G deg, then the tracking expert to the entry (what the flight to G leaves a perfect "
                  "capture):", "",
                  "| handover at G (deg) | entry / t_opt median | p90 | G -> entry median (s) | p90 (s) |",
                  "|---|---|---|---|---|",
                  *[f"| {g} | {h['entry_over_t_opt']['median']:.3f} | {h['entry_over_t_opt']['p90']:.3f} | "
                    f"{h['handover_to_entry_s']['median']:.1f} | {h['handover_to_entry_s']['p90']:.1f} |"
                    for g, h in s["handover"].items()], ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.phases", description=__doc__.splitlines()[0])
    parser.add_argument("agent", help="agent folder or shipped name")
    parser.add_argument("--episodes", type=int, default=50, help="held-out starts, 1 to the bound's 200 (default 50)")
    parser.add_argument("--gate-deg", type=float, default=3.0, help="the gate's angle, deg (default 3)")
    parser.add_argument("--inner-deg", type=float, default=0.15, help="the inner gate's angle, deg (default 0.15)")
    parser.add_argument("--handover-deg", type=float, nargs="+", default=[], metavar="G",
                        help="also hand each start over to the tracking expert below G deg (each G in (0, 180))")
    parser.add_argument("--out", type=Path, required=True, help="report folder")
    args = parser.parse_args(argv)
    from training.imitation.gated import BOUND
    from training.loading import load_agent

    bound = json.loads(BOUND.read_text())["starts"]
    if not 1 <= args.episodes <= len(bound):
        parser.error(f"--episodes must be in [1, {len(bound)}] (the starts the shipped bound holds), got "
                     f"{args.episodes}")
    for name in ("gate_deg", "inner_deg"):
        v = getattr(args, name)
        if not (math.isfinite(v) and 0 < v < 180):
            parser.error(f"--{name.replace('_', '-')} must be an angle in (0, 180) deg, got {v}")
    for v in args.handover_deg:
        if not (math.isfinite(v) and 0 < v < 180):
            parser.error(f"--handover-deg must be angles in (0, 180) deg, got {v}")
    try:
        agent = load_agent(args.agent)
    except (FileNotFoundError, ValueError) as e:
        parser.error(str(e))
    s = summarize(fly_phases(agent, bound, args.episodes, args.gate_deg, args.inner_deg))
    s["handover"] = {f"{g:g}": summarize_handover(fly_handover(agent, bound, args.episodes, g))
                     for g in args.handover_deg}
    s.update(agent=args.agent, gate_deg=args.gate_deg, inner_deg=args.inner_deg,
             command="python -m training.imitation.phases " + " ".join(sys.argv[1:] if argv is None else argv))
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "summary.json", json.dumps(s, indent=1) + "\n")
    text = report(s, args.agent)
    atomic_write_text(args.out / "report.md", text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
