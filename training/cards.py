"""Model cards of the shipped agents: ``python -m training.cards [--check]``.

Writes ``README.md`` beside each shipped agent's ``card.json`` (training/agents/NAME/), generated
from that card and from the comparison's summary (``docs/results/compare/summary.json``, written
by ``python -m training.compare --episodes 1000 --seed 12345 --out docs/results/compare``): a
Hugging Face Hub metadata header (library, tags, env id, metrics with their criterion and starts),
what the agent is, its interface, how it was trained, how it scores against the analytic law and
the minimum-time bound, its known limits and how to load it (SB3 and ONNX). So a card is never
typed by hand: retrain or rerun the comparison, then this. ``--check`` changes nothing and exits 1
when a card is not current (``tests/test_cards.py``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from training.docs import BLOCKS, RESULTS, ROOT

__all__ = ["COMPARE_COMMAND", "render_card", "main"]

COMPARE = RESULTS / "compare" / "summary.json"
COMPARE_COMMAND = "python -m training.compare --episodes 1000 --seed 12345 --out docs/results/compare"
#: agents trained on the realistic variant are scored by the comparison on that variant (docs/realism.md)
REALISTIC_ENV = "UnderactuatedPointingRealistic-v0"
COMPARE_REALISTIC = RESULTS / "compare_realistic" / "summary.json"
COMPARE_REALISTIC_COMMAND = BLOCKS["compare-realistic"].command
_LIBRARY = "stable-baselines3"


def _pct(v: list[float]) -> str:
    m, lo, hi = v
    return f"{100 * m:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _num(v: float, fmt: str = ".1f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _metrics(name: str, card: dict[str, Any], summary: dict[str, Any]) -> list[dict[str, Any]]:
    """The model-index metrics: the comparison's figures when it ran the agent, else the card's evaluation."""
    pol = summary["policies"].get(name)
    if pol is not None:
        paper = summary["criteria"][0][0]
        starts = f"{summary['episodes']} starts of seed {summary['seed']} (training.compare)"
        out = [{"type": "success_rate", "value": round(100 * pol[paper][0], 1),
                "name": f"success % at the paper's criterion ({paper.split('(')[1].rstrip(')')}), {starts}"}]
        hold = summary.get("hold_s") or 0.0
        if hold and "held" in pol:
            out.append({"type": "held_rate", "value": round(100 * pol["held"][0], 1),
                        "name": f"% of the starts where the criterion, once reached, then held for {hold:g} s, "
                                f"{starts}"})
        p50 = pol["t_f"][2]
        if not math.isnan(p50):
            out.append({"type": "t_f_median", "value": round(p50, 1), "name": f"median t_f (s) of the successes, "
                                                                             f"{starts}"})
        c = ((summary.get("ceiling") or {}).get("policies") or {}).get(name) or {}
        if c.get("starts"):
            out.append({"type": "t_f_over_t_opt_median", "value": round(c["median"], 2),
                        "name": f"median t_f / t_opt (best-known minimum time), {c['starts']} starts of seed "
                                f"{summary['seed']}"})
        return out
    ev = card.get("evaluation") or {}
    return [{"type": "success_rate", "value": round(100 * float(ev.get("success_rate", math.nan)), 1),
             "name": f"success % at the env's criterion, {ev.get('n_episodes')} evaluation episodes of seed "
                     f"{ev.get('seed')} (training.train's last evaluation; not in the comparison)"}]


def _front_matter(name: str, card: dict[str, Any], summary: dict[str, Any]) -> str:
    env_id = card.get("env_id", "UnderactuatedPointing-v0")
    algo = str(card.get("algo", "")).lower()
    tags = ["reinforcement-learning", "deep-reinforcement-learning", _LIBRARY, "gymnasium", "spacecraft",
            "attitude-control", "underactuated", env_id, algo, *(["residual-rl"] if card.get("residual") else []),
            *(["imitation-learning", "dagger"] if card.get("distillation") else []),
            *(["imitation-learning", "behaviour-cloning"] if card.get("policy") == "gated" else [])]
    lines = ["---", f"library_name: {_LIBRARY}", "tags:", *[f"- {t}" for t in tags], "model-index:",
             f"- name: {algo.upper()}-{env_id} ({name})", "  results:", "  - task:",
             "      type: reinforcement-learning", "      name: reinforcement-learning", "    dataset:",
             f"      name: {env_id}", f"      type: {env_id}",
             "    metrics:"]
    for m in _metrics(name, card, summary):
        lines += [f"    - type: {m['type']}", f"      value: {m['value']}", f"      name: {json.dumps(m['name'])}",
                  "      verified: false"]
    return "\n".join([*lines, "---"])


def _interface(card: dict[str, Any], name: str) -> list[str]:
    from training.export import interface_for

    i = interface_for(card, name)
    o, a = i["observation"], i["action"]
    lines = [f"- Env `{i['env_id']}`, keywords `{json.dumps(i['env_kwargs'])}`; one action per control period of "
             f"{i['control_period_s']:g} s, episodes truncated after {i['time_limit_s']:g} s.",
             f"- Observation: {o['size']} float32, the {o['layout']} layout ("
             + ", ".join(f"`{f['name']}`" for f in o["fields"]) + "; units and scaling in `interface.json`).",
             f"- Action: 2 float32 in [-1, 1], {a['mode']} mode: {a['meaning']}."]
    g = i.get("gate")
    if g is not None:
        lines.append(f"- Gate: the env takes `{g['env_action']}`, {g['theta']}, capture_deg = {g['capture_deg']:g}: "
                     "one network call per step, no state, no solver, no law.")
    r = i["residual"]
    if r is not None:
        lines.append(f"- Residual: the env takes `{r['env_action']}`, `a_analytic` the paper's law "
                     f"(`baselines.policies.analytic.AnalyticPolicy`), s = {r['s']} (residual_scale "
                     f"{r['residual_scale']:g}, gate {r['gate_deg']:g} deg). The law is not in the network.")
    return lines


#: training/README.md's section on the gated agent refitted with DAgger labels in the capture band
_SECTION_DAGGER = "A slew network for its gate, DAgger in the capture band"
_SECTION_SLEW_DAGGER = "DAgger for the slew network too"


def _dagger(card: dict[str, Any], part: str = "capture") -> bool:
    """Whether a gated agent's capture (or slew) network learned from a learner-flown (DAgger) collection too."""
    return any(d.get("learner") for d in (card.get("data") or {}).get(part, []))


def _training_gated(card: dict[str, Any]) -> list[str]:
    """How a gated pair was made (training.imitation.gated): the collections, the two fits, their times."""
    data = card["data"]
    inner = card.get("inner_from")
    stages: list[dict[str, Any]] = []
    for d in [*data["slew"], *data["capture"], *(inner["data"] if inner else [])]:
        if d["folder"] not in {e["folder"] for e in stages}:
            stages.append(d)
    slew, fit = card["slew_from"], card["capture_fit"]
    from training.imitation.gated import pipeline

    # every stage from nothing, in an order that runs (a DAgger collection after its learner's own stages)
    steps = pipeline(card)
    lines = ["```", *[str(s["command"]) for s in steps], "```", ""]
    commits = {str(s["git_commit"]) for s in steps if s.get("git_commit")}
    dirty = bool(card.get("git_dirty")) or bool(slew.get("git_dirty"))
    lines.append(f"- Commit {', '.join(f'`{c}`' for c in sorted(commits))}" + (" (dirty)" if dirty else "")
                 + " (the fits; the collections' code is the same expert, `baselines.policies.tracking`).")
    if any(str(s["command"]).startswith("ln -sfn ") for s in steps):
        lines.append("- Each `ln -sfn` line stands for an expert collection that other fits read from another "
                     "folder: the collection it links to differs from it only in `--out` and `--workers` (the "
                     "fastest whole run of them is listed), and each episode is seeded on its own, so they "
                     "wrote the same episodes.")
    def users(d: dict[str, Any]) -> str:
        parts = (("slew", data["slew"]), ("capture", data["capture"]), ("hold", inner["data"] if inner else []))
        who = [name for name, ds in parts if d["folder"] in {e["folder"] for e in ds}]
        return " and ".join(who) + (" networks" if len(who) > 1 else " network")

    for d in stages:
        resumed = (d.get("ran") or 0) < d["episodes"]
        took = (f"its last run {d['ran']} of them in {float(d['wall_time_s']):,.0f} s (resumed; the earlier runs not "
                "timed)" if resumed else f"{float(d['wall_time_s']):,.0f} s")
        if d.get("learner"):
            band = d.get("label_band_deg")
            where = f" inside [{band[0]:g}, {band[1]:g}) deg" if band else ""
            # the learner's folder may have held another agent then (an earlier version shipped in place)
            made = (d.get("learner_pipeline") or [{}])[-1].get("command") or ""
            out = made.split("--out ", 1)[1].split()[0] if "--out " in made else None
            then = (f" (then a copy of `{out}`, the agent of the command listed before this collection)"
                    if out and out != d["learner"] else "")
            lines.append(f"- Data for the {users(d)} (DAgger): `{d['folder']}`, {d['episodes']:,} episodes from seed "
                         f"{d['seed']} flown by `{d['learner']}`{then}, the expert's minimum-time answers from its "
                         f"states{where}: {d['steps']:,} labels, {took} on {d['workers']} worker(s)"
                         + (f"; the learner's capture fit and its evaluations {float(d['learner_wall_time_s']):,.0f} s"
                            if d.get("learner_wall_time_s") is not None else "") + ".")
            continue
        how = f" (the expert's LQR inside {d['capture_deg']:g} deg)" if d.get("capture_deg") else ""
        if d.get("perturb_every"):
            how += (" (pushes in the capture phase)" if "--perturb-phase capture" in str(d.get("command"))
                    else " (pushes in every phase)")
        lines.append(f"- Data for the {users(d)}: `{d['folder']}`, {d['episodes']:,} expert episodes from seed "
                     f"{d['seed']}, {d['steps']:,} labelled 0.1 s steps, {took} on {d['workers']} worker(s){how}.")
    own = (card.get("slew_fit") or {}).get("fit") or {}
    rows = ""
    if own.get("outside_deg"):
        n = int(card["slew_fit"]["train_samples"]) + int(card["slew_fit"]["validation_samples"])
        rows = f" (the {n:,} at least {own['outside_deg']:g} deg from rest)"
    ramp = f", switch-ramp targets (cap {own['switch_ramp']:g})" if own.get("switch_ramp") else ""
    members = slew.get("member_stages") or []
    if members:  # an ensemble: the members' fits, then their merge
        fits = sum(float(m.get("wall_time_s") or 0.0) for m in members)
        lines.append(f"- Slew network: {len(members)} behaviour-cloning fits on {slew['data_steps']:,} steps{rows} of "
                     f"{slew['data_episodes']:,} episodes{ramp} ({fits:,.0f} s in all), averaged into one network "
                     f"(`training.imitation.ensemble`, {float(slew['fit_wall_time_s']):,.0f} s).")
    else:
        lines.append(f"- Slew network: behaviour cloning on {slew['data_steps']:,} steps{rows} of "
                     f"{slew['data_episodes']:,} episodes{ramp}, {float(slew['fit_wall_time_s']):,.0f} s.")
    if inner:
        lines.append(f"- Hold network, inside {card['inner_deg']:g} deg: a copy of `{inner['folder']}` (fitted in "
                     f"{float(inner['fit_wall_time_s']):,.0f} s at `{inner['git_commit']}`; the `--slew` of its "
                     "command only flies that fit's own checks, it is not part of this agent).")
    near = fit.get("rows_fitted", fit["rows"]) != fit["rows"]
    lines.append(f"- Capture network: {fit['rows']:,} rows inside {card['capture_deg']:g} deg "
                 + (f"({fit['rows_fitted']:,} fitted, at least {fit['fit']['outside_deg']:g} deg from rest) "
                    if near else "")
                 + ("(labels: the expert's own flight)" if card.get("capture_labels") == "expert"
                    else "(labels: the expert's LQR)") + ", network "
                 f"{fit['fit']['net_arch']}, {fit['fit']['epochs']} epochs"
                 + (f", {len(fit['members'])} fits (seeds {', '.join(str(m['seed']) for m in fit['members'])}) "
                    "averaged into one network" if len(fit.get("members") or []) > 1 else "")
                 + f", {float(fit['wall_time_s']):,.0f} s; "
                 f"the capture fit and its evaluations {float(card['wall_time_s']):,.0f} s.")
    total = sum(float(s["wall_time_s"] or 0.0) for s in steps)
    partial = any(s["partial"] for s in steps)
    lines.append(f"- The whole pipeline: {'at least ' if partial else ''}{total:,.0f} s ({total / 3600:.2f} h) of wall "
                 "time on this 2-core machine (the collections as run, resumable; no RL stage).")
    h = card.get("held_out")
    if h:
        r = h["t_f_over_t_opt"]
        lines.append(f"- The fit's own check, the comparison's first {h['episodes']} starts (60 s hold): held on "
                     f"{100 * h['held_60s']:.1f} %, t_f / t_opt median {r['median']:.2f}, p90 {r['p90']:.2f}.")
        if h["held_60s"] >= 0.99:
            lines.append(f"- Time to solve (the first evaluation at >= 99 % success): this check, at the pipeline's "
                         f"end, {'at least ' if partial else ''}{total:,.0f} s.")
    return lines


def _training(card: dict[str, Any]) -> list[str]:
    if card.get("policy") == "gated":
        return _training_gated(card)
    invocations = card.get("invocations") or [{"command": card.get("command"), "git_commit": card.get("git_commit"),
                                               "git_dirty": card.get("git_dirty")}]
    lines = ["```", *[str(v["command"]) for v in invocations], "```", ""]
    commits = ", ".join(f"`{v.get('git_commit')}`" + (" (dirty)" if v.get("git_dirty") else "") for v in invocations)
    steps = card.get("num_timesteps") or card.get("timesteps")
    lines.append(f"- Commit {commits}" + (f" ({card['git_commit_note']})" if card.get("git_commit_note") else "")
                 + ".")
    wall = float(card.get("wall_time_s") or 0)
    d = card.get("distillation")
    if d is not None:  # training.imitation.distill: DAgger rounds, no RL
        fit = d["fit"]
        labels = "privileged labels: the drawn parameters" if d["privileged"] else "labels from the observation"
        lines.append(f"- DAgger from the analytic law ({labels}): "
                     f"round {d['round']} of the distillation, fitted on the {card['data_steps']:,} labelled steps of "
                     f"rounds 0..{d['round']} ({d['episodes']} starts each, seeds from {d['seed']}); network "
                     f"{fit['net_arch']}, {fit['epochs']} epochs, {fit['loss']} loss, {fit['lr_schedule']} step "
                     f"size from {fit['learning_rate']:g}; this round's flight and fit took {wall:,.0f} s.")
        return lines
    lines.append(f"- Seed {card.get('seed')}, {steps:,} environment steps, wall time {wall:,.0f} s "
                 f"({wall / 60:.0f} min), hyperparameters `{card.get('hyperparams_file')}`"
                 f" (`{card.get('hyperparams', {}).get('policy_kwargs')}`).")
    tts = card.get("time_to_solve")
    if tts:
        lines.append(f"- First evaluation at >= {100 * tts['threshold']:.0f} % success: after "
                     f"{tts['num_timesteps']:,} steps, {tts['wall_time_s']:,.0f} s ({tts['n_episodes']} episodes).")
    if card.get("shipped_from"):
        lines.append(f"- Shipped model: {card['shipped_from']}.")
    return lines


def _results(name: str, card: dict[str, Any], summary: dict[str, Any],
             source: str = "docs/results/compare/summary.json", command: str = COMPARE_COMMAND) -> list[str]:
    from baselines.reporting import markdown_table

    pol = summary["policies"]
    if name not in pol:
        ev = card.get("evaluation") or {}
        kw = card.get("env_kwargs") or {}
        page = "docs/realism.md" if kw.get("realism") else "docs/results.md"
        return [f"Not in the comparison ({COMPARE_COMMAND}), which flies v0's nominal spacecraft and starts: the "
                f"agent was trained on other env settings (`{json.dumps(kw)}`). {page} compares it with the "
                "analytic law on its own settings. The training run's last "
                f"evaluation: {100 * float(ev.get('success_rate', math.nan)):.1f} % success at the env's criterion on "
                f"{ev.get('n_episodes')} episodes of seed {ev.get('seed')}, mean episode length "
                f"{float(ev.get('mean_episode_length', math.nan)):.1f} steps."]
    paper = summary["criteria"][0][0]
    ceiling = (summary.get("ceiling") or {}).get("policies") or {}
    hold = summary.get("hold_s", 0.0)
    rows = []
    for n in ("analytic", name):
        p, c = pol[n], ceiling.get(n) or {}
        rows.append([f"`{n}`" + (" (this agent)" if n == name else " (the paper's law)"), _pct(p[paper]),
                     _pct(p["held"]) if hold else "-", _num(p["t_f"][2]), _num(p["t_f"][3]),
                     f"{c['starts']}" if c.get("starts") else "0",
                     _num(c.get("median", math.nan), ".2f") if c.get("starts") else "-",
                     _num(c.get("p90", math.nan), ".2f") if c.get("starts") else "-"])
    bound = (summary.get("ceiling") or {}).get("source", "no bound")
    starts = ("the paper's Monte Carlo distribution of " if summary["env"] != REALISTIC_ENV else "the draws of ")
    return [f"{summary['episodes']:,} starts (seed {summary['seed']}, {starts}"
            f"`{summary['env']}`), the same starts for every policy; success is the first step end inside the "
            f"paper's criterion {paper.split('(')[1].rstrip(')')} with a 95 % Wilson interval"
            + (f", held: the criterion then held for {hold:g} s" if hold else "")
            + f"; t_opt: the best minimum-time maneuver found for the start ({bound}; an upper bound on the true "
              "minimum time).", "",
            markdown_table(["policy", "success", f"held {hold:g} s", "t_f p50 (s)", "t_f p90 (s)", "starts with t_opt",
                            "t_f / t_opt p50", "t_f / t_opt p90"], rows), "",
            f"From `{source}`, written by `{command}`."]


def _limits(name: str, card: dict[str, Any], summary: dict[str, Any]) -> list[str]:
    kw = card.get("env_kwargs") or {}
    out = []
    pol = summary["policies"].get(name)
    if pol is not None:
        paper = summary["criteria"][0][0]
        rate = pol[paper][0]
        if rate < 0.5:
            loose = summary["criteria"][-1][0]
            out.append(f"Meets the paper's criterion on {100 * rate:.1f} % of the starts (at {loose}: "
                       f"{100 * pol[loose][0]:.1f} %): it learned the slew, not the final precision. A baseline, not "
                       "a controller to fly.")
        if summary.get("hold_s") and rate >= 0.5 and pol["held"][0] < rate - 1e-9:
            out.append(f"Leaves the criterion again after reaching it: it held for {summary['hold_s']:g} s on "
                       f"{100 * pol['held'][0]:.1f} % of the starts against {100 * rate:.1f} % reached.")
    if not kw.get("randomize") and not kw.get("realism"):
        out.append("Trained and evaluated on one spacecraft with ideal sensors and actuators (no parameter "
                   "randomization, no noise, delay or friction); docs/realism.md measures what imperfections cost.")
    elif kw.get("realism"):
        out.append(f"Trained with imperfections (`realism={json.dumps(kw['realism'])}`) and randomized parameters "
                   f"(`{json.dumps(kw.get('randomize'))}`); outside those ranges it is untested.")
    if "params" in kw:
        out.append(f"Trained for the spacecraft `{json.dumps(kw['params'])}` only.")
    if card.get("residual"):
        out.append("Needs the analytic law at run time (the network only corrects it), and its state: the gate's "
                   "latch per episode.")
    if card.get("policy") == "gated" and card.get("capture_labels") == "expert":
        section = (_SECTION_SLEW_DAGGER if _dagger(card, "slew") else _SECTION_DAGGER if _dagger(card)
                   else "Three networks")
        out.append("Imitation, no reward: behaviour cloning of the tracking expert's own flights (pushed ones "
                   "included" + (", and its re-plans from the agent's own states, DAgger" if _dagger(card) else "")
                   + ") outside the inner gate and of its LQR inside; the fast capture is close to bang-bang "
                   "and breaks under sensor or command delays the LQR-taught `imitation_gated` survives "
                   f"(training/README.md, \"{section}\"). Under realism and at another wheel capacity: the same "
                   "section.")
    elif card.get("policy") == "gated":
        out.append("Imitation, no reward: behaviour cloning of the tracking expert (IPOPT re-planning) outside the "
                   "gate and of its LQR inside; the capture is as slow as that LQR (training/README.md, \"A capture "
                   "network behind a gate\"): the pair is reliable, not fast (t_f / t_opt in the table above). "
                   "Under realism and at another wheel capacity: training/README.md, \"Shipped: imitation_gated\".")
    elif card.get("distillation") and kw.get("hold_time"):
        out.append(f"Imitation, no reward: the rounds' episodes ended once the criterion had held for "
                   f"{kw['hold_time']:g} s, so the data holds the capture and the stay; the comparison's hold column "
                   "measures it.")
    elif kw.get("hold_time"):
        out.append(f"Trained with success declared only once the criterion had held for {kw['hold_time']:g} s "
                   f"(`hold_bonus={kw.get('hold_bonus', 'every')!r}`); the comparison's hold column measures it.")
    else:
        out.append("The success criterion is the first step end inside it; the env then terminates, so the agent's "
                   "behaviour after success is only measured by the comparison's hold column.")
    return [f"- {line}" for line in out]


def _loading(name: str, residual: bool, gated: bool = False) -> list[str]:
    return ["SB3 (unpickles `model.zip` and `vecnormalize.pkl`: only from a source you trust):", "", "```python",
            "from training.loading import load_agent", "", f'agent = load_agent("{name}")',
            "env = agent.make_env()", "obs, _ = env.reset(seed=0)", "action, state = agent.predict(obs)", "```", "",
            "ONNX (no pickle; needs `pip install -e '.[export]'`):", "", "```bash",
            f"python -m training.export {name} --out exported/{name}",
            f"python -m training.flight exported/{name} --episodes 10   # fixed-rate loop, latency and t_f", "```",
            "", "```python", "import numpy as np, onnxruntime as ort", "",
            f'session = ort.InferenceSession("exported/{name}/policy.onnx")',
            'action = session.run(["action"], {"obs": obs[None].astype(np.float32)})[0][0]',
            *(["# a residual agent: this is the correction; add the analytic part as interface.json says "
               "(training.flight.OnnxController does)"] if residual else []),
            *(["# gated networks: this is the slew network; inside the gates (interface.json's gate) run "
               "capture.onnx (and hold.onnx) instead (training.flight.OnnxController does)"] if gated else []),
            "```", "",
            "`exported/" + name + "/interface.json` says what the file expects (observation fields, units, scaling),"
            " what it returns and, for a residual agent, how to add the analytic part; docs/export.md explains it."]


def _as_named(summary: dict[str, Any], short: str, name: str) -> dict[str, Any]:
    """``summary`` with the comparison's row ``short`` (the folder name it ran under) also filed as ``name``,
    its bound's row too when it has one."""
    view = {**summary, "policies": {**summary["policies"], name: summary["policies"][short]}}
    ceiling = (summary.get("ceiling") or {}).get("policies") or {}
    if short in ceiling:
        view["ceiling"] = {**summary["ceiling"], "policies": {**ceiling, name: ceiling[short]}}
    return view


def summary_for(name: str, card: dict[str, Any], summary: dict[str, Any]) -> tuple[dict[str, Any], str, str]:
    """The comparison that scores agent ``name``: v0's (``summary``), or for an agent outside it its own
    (``docs/results/compare_<folder>/``), or for an agent trained on the realistic variant the comparison on
    that variant when it ran the agent; with the summary's file and command."""
    short = name.rsplit("/", 1)[-1]
    own = RESULTS / f"compare_{short}" / "summary.json"
    if short not in summary["policies"] and own.exists():
        mine = json.loads(own.read_text())
        if short in mine["policies"]:
            from training.docs import BLOCKS

            command = next((b.command for b in BLOCKS.values() if b.source == f"compare_{short}/summary.json"),
                           "python -m training.compare")
            return _as_named(mine, short, name), str(own.relative_to(ROOT)), command
    if card.get("env_id") == REALISTIC_ENV and COMPARE_REALISTIC.exists():
        real = json.loads(COMPARE_REALISTIC.read_text())
        if short in real["policies"]:
            return _as_named(real, short, name), str(COMPARE_REALISTIC.relative_to(ROOT)), COMPARE_REALISTIC_COMMAND
    return summary, str(COMPARE.relative_to(ROOT)), COMPARE_COMMAND


def render_card(name: str, card: dict[str, Any], summary: dict[str, Any]) -> str:
    """README.md of the shipped agent ``name``."""
    summary, source, command = summary_for(name, card, summary)
    env_id = card.get("env_id", "UnderactuatedPointing-v0")
    algo = str(card.get("algo", "")).upper()
    kind = ("a residual agent: a bounded correction added to the paper's analytic law" if card.get("residual")
            else "a pure agent: the network alone commands the wheels")
    learned = (f"a network distilled from the paper's analytic law by DAgger (`training.imitation.distill`), in "
               f"{_LIBRARY}'s {algo} format," if card.get("distillation") else f"{algo} ({_LIBRARY})")
    what = (f"{learned} trained on `{env_id}`, single-axis pointing of a spacecraft with two reaction "
            f"wheels (ssap); {kind}. Files: `model.zip` (the SB3 model), "
            + ("`vecnormalize.pkl` (observation normalization), " if card.get("normalize") else "")
            + "`card.json` (the training run's record, from which this page is generated).")
    gated = card.get("policy") == "gated"
    if gated and card.get("inner_deg") is not None:
        what = (f"Three networks cloned from the minimum-time tracking expert (`training.imitation.gated`), each in "
                f"{_LIBRARY}'s PPO format, on `{env_id}` with the precision observation, single-axis pointing of a "
                "spacecraft with two reaction wheels (ssap): `slew/` flies the maneuver"
                + (" (fitted on the expert's own flights, and on its minimum-time answers from the states an earlier "
                   "version of the agent flew to: DAgger)" if _dagger(card, "slew") else "")
                + ", `inner/fast/` (fitted on the "
                f"expert's own flights inside {card['capture_deg']:g} deg"
                + (", and on its minimum-time answers from the states an earlier version of the agent flew to: DAgger"
                   if _dagger(card) else "") + ") the capture, `inner/hold/` (fitted on its "
                f"LQR) the hold inside {card['inner_deg']:g} deg, and two gates on the attitude error pick one per "
                "step. A pure policy: no solver, no analytic law, no LQR inside it. Files: the three network folders "
                "(each `model.zip`, `vecnormalize.pkl`, `card.json`), `card.json` (the agent's record, from which "
                "this page is generated).")
    elif gated:
        what = (f"Two networks cloned from the minimum-time tracking expert (`training.imitation.gated`), each in "
                f"{_LIBRARY}'s PPO format, on `{env_id}` with the precision observation, single-axis pointing of a "
                "spacecraft with two reaction wheels (ssap): `slew/` flies the maneuver, `capture/` (fitted on the "
                f"expert's LQR inside {card['capture_deg']:g} deg) the final capture and the hold, and a gate on the "
                "attitude error picks one per step. A pure policy: no solver, no analytic law, no LQR inside it. "
                "Files: `slew/` and `capture/` (each `model.zip`, `vecnormalize.pkl`, `card.json`), `card.json` (the "
                "pair's record, from which this page is generated).")
    title = ("behaviour cloning of the minimum-time expert, gated" if gated
             else "DAgger from the law" if card.get("distillation") else algo)
    parts = [_front_matter(name, card, summary), "",
             f"<!-- generated by `python -m training.cards` from card.json and {source}; do not edit -->", "",
             f"# `{name}`: {title} on `{env_id}`", "", what, "",
             "## Interface", "", *_interface(card, name), "",
             "## Training", "", *_training(card), "",
             "## Results against the analytic law and the bound", "", *_results(name, card, summary, source, command),
             "",
             "## Known limits", "", *_limits(name, card, summary), "",
             "## How to load it", "", *_loading(name, bool(card.get("residual")), gated), ""]
    return "\n".join(parts)


def cards() -> dict[Path, str]:
    """README.md path -> its current text, for every shipped agent."""
    from training.export import shipped_agents
    from training.loading import AGENTS_DIR

    summary = json.loads(COMPARE.read_text())
    out = {}
    for name in shipped_agents():
        card = json.loads((AGENTS_DIR / name / "card.json").read_text())
        if card.get("policy") == "gated":  # the slew network's own fit record: which rows it learned
            slew_card = AGENTS_DIR / name / str(card["slew"]) / "card.json"
            card["slew_fit"] = json.loads(slew_card.read_text()).get("imitation") if slew_card.is_file() else None
        out[AGENTS_DIR / name / "README.md"] = render_card(name, card, summary)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.cards", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a card is not current")
    args = parser.parse_args(argv)
    stale = []
    for path, text in cards().items():
        if not path.exists() or path.read_text() != text:
            stale.append(str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path))
            if not args.check:
                path.write_text(text)
    verb = "not current" if args.check else "rewritten"
    print(f"{verb}: {', '.join(stale)}" if stale else "every model card is current")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
