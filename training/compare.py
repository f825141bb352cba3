"""Compare the analytic policy and the shipped agents on the same starts.

``python -m training.compare --episodes 1000 --seed 12345 --out results/compare``

Every policy runs one episode from each of the same seeded initial conditions (drawn
by ``env.reset(seed=seed + i)`` of the env ``--env`` configured by ``--env-kwargs``: the
paper's Monte Carlo distribution by default), batched through the native vector env.
Prints and writes (``OUT/report.md``) a table of success rates at the paper's criterion
(0.1 deg, 0.01 deg/s, whatever the env's success keywords) and at looser ones with 95 %
Wilson score intervals, t_f statistics, final errors and wheel effort, and PNG plots:
CDF of t_f, median pointing error against time with a 10-90 % band, and one trajectory
per policy from the same start. An agent whose card names other env settings (control
period, time limit, spacecraft, starts, success keywords...) is refused unless
``--allow-env-mismatch``; one that differs only in its interface (:data:`INTERFACE_KEYS`:
action mode, control period, observation, reward weights, e.g. an ``UnderactuatedPointingPrecision-v0``
agent in a v0 comparison, or an imitation agent acting every 0.1 s) runs on the same starts through its
own interface, its t_f taken at its own step ends; a bare SB3
``model.zip`` (no card) needs ``--algo`` and is taken to be a pure agent of this env.
``--workers`` sets the numba and torch threads; the report is the same whatever it is,
apart from its ``Command:`` and ``Wall time:`` lines.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from baselines.optimal.ceiling import SHIPPED, Bound, load_bound, ratios
from baselines.policies import registered, resolve
from baselines.policies.evaluation import FINAL_ACTION_S, rollout_from_states
from baselines.reporting import markdown_table, wilson_interval
from baselines.workers import add_workers_argument, check_workers, parallel_workers
from ssap_env.env import DEFAULT_CONTROL_PERIOD, DEFAULT_TIME_LIMIT, UnderactuatedPointingEnv
from ssap_env.files import atomic_write_text
from ssap_env.params import SpacecraftParams
from training.loading import AGENTS_DIR, HOLD_KEYWORDS, WRAPPER_KEYWORDS, shipped_folders

__all__ = ["main", "initial_conditions", "summarize", "env_settings", "policy_entries", "run_entries", "Entry",
           "CRITERIA"]

FloatArray = NDArray[np.float64]
#: minimum-time maneuvers of the first 200 starts of seed 12345 (python -m baselines.optimal --starts 200
#: --seed 12345; baselines/optimal/data/optimal_s12345_n200.md), used by default for those starts
SHIPPED_BOUND = "s12345_n200"  # baselines.optimal.ceiling.SHIPPED
SHIPPED_SEED, SHIPPED_ENV = 12345, "UnderactuatedPointing-v0"
#: success criteria: (name, attitude error deg, rate deg/s); the first is the paper's (docs/errata.md item 6)
CRITERIA = (("paper (0.1 deg, 0.01 deg/s)", 0.1, 0.01), ("1 deg, 0.1 deg/s", 1.0, 0.1), ("5 deg, 0.5 deg/s", 5.0, 0.5))
# env keywords that do not change the task an agent was trained on
_NOT_SETTINGS = ("render_mode", *WRAPPER_KEYWORDS, *HOLD_KEYWORDS)
#: how long the comparison asks every policy to hold the paper's criterion after reaching it, s (--hold-time)
DEFAULT_HOLD_S = 60.0
#: how far back from its end a parked run's error is compared, s (creeping in, or stopped)
CREEP_S = 300.0
#: keywords that change only how a policy acts, sees and is rewarded, not the spacecraft, the starts or when an
#: episode ends: an agent trained with other values (e.g. on UnderactuatedPointingPrecision-v0) runs on this
#: comparison's starts through its own interface. The control period is one: the physics, the starts and the time
#: limit (s) are the same; each policy's t_f is the first of its own step ends inside the criterion
INTERFACE_KEYS = ("action_mode", "increment_linear", "control_period", "observation", "observation_extras",
                  "shaping_weight", "shaping_gamma", "attitude_weight", "rate_weight", "effort_weight", "success_bonus",
                  "time_penalty")


def initial_conditions(episodes: int, seed: int, env_kwargs: dict[str, Any]) -> tuple[FloatArray, FloatArray]:
    """States (N, 9) and targets (N, 3) of ``env.reset(seed=seed + i)``, i < episodes."""
    env = UnderactuatedPointingEnv(**env_kwargs)
    states, targets = np.empty((episodes, 9)), np.empty((episodes, 3))
    for i in range(episodes):
        _, info = env.reset(seed=seed + i)
        states[i] = env.state
        targets[i] = info["target"]
    return states, targets


def summarize(out: dict[str, FloatArray], hold_s: float = 0.0, period: float = DEFAULT_CONTROL_PERIOD
              ) -> dict[str, Any]:
    """Table figures of one policy: success rates with 95 % Wilson intervals, t_f, errors, effort, and the hold.

    Success and t_f are ``out["t_reached"]`` (rollout with ``criteria`` = :data:`CRITERIA`),
    so the paper's column uses its thresholds, not the env's success keywords. With
    ``hold_s`` > 0 the rollout ran with ``hold_time=hold_s`` (the paper's criterion): ``held``
    is the share of all starts where it held that long, ``t_held`` the first entry of the
    stretch that held (median, p90), ``after_entry`` the worst attitude error (deg) and rate
    (deg/s) at any step end after the first entry, over the runs that reached, and
    ``held_of_reached`` (held, reached, held from the first entry on without leaving).
    """
    s: dict[str, Any] = {}
    n = len(out["t_reached"])
    if hold_s > 0:
        held = np.isfinite(out["t_f"])  # the env terminated: the criterion held for hold_s
        hits = int(held.sum())
        s["held"] = (hits / n, *wilson_interval(hits, n))
        t_held = out["t_f"][held] - hold_s
        s["t_held"] = tuple(float(v) for v in np.percentile(t_held, [50, 90])) if hits else (math.nan, math.nan)
        first = out["t_reached"][:, 0]
        worst_att, worst_rate = 0.0, 0.0
        for i in np.flatnonzero(np.isfinite(first)):
            k = int(round(first[i] / period))
            att, rate = out["attitude_error"][i, k + 1:], out["rate"][i, k + 1:]  # the step ends after the entry
            if np.isfinite(att).any():
                worst_att = max(worst_att, float(np.degrees(np.nanmax(att))))
                worst_rate = max(worst_rate, float(np.degrees(np.nanmax(rate))))
        s["after_entry"] = (worst_att, worst_rate)
        reached = int(np.isfinite(first).sum())
        # held from the first entry on: the stretch that held is the first one
        from_first = int(np.sum(held & (np.abs(out["t_f"] - hold_s - first) < 0.5 * period)))
        s["held_of_reached"] = int(held[np.isfinite(first)].sum()), reached, from_first
    for k, (name, _, _) in enumerate(CRITERIA):
        hits = int(np.isfinite(out["t_reached"][:, k]).sum())
        s[name] = (hits / n, *wilson_interval(hits, n))
    t_paper = out["t_reached"][:, 0]
    t = t_paper[np.isfinite(t_paper)]
    if len(t):
        p10, p50, p90 = np.percentile(t, [10, 50, 90])
        s["t_f"] = (float(t.mean()), float(p10), float(p50), float(p90), float(t.max()))
    else:
        s["t_f"] = (math.nan,) * 5
    s["final_pointing_deg"] = (float(np.degrees(np.median(out["final_pointing_error"]))),
                               float(np.degrees(out["final_pointing_error"].max())))
    s["final_attitude_deg"] = (float(np.degrees(np.median(out["final_attitude_error"]))),
                               float(np.degrees(out["final_attitude_error"].max())))
    s["effort_abs"] = float(out["effort_abs"].mean())
    s["effort_sq"] = float(out["effort_sq"].mean())
    s["peak_h"] = float(out["peak_wheel_momentum"].max())
    s["torque_limited"] = float(out["torque_limited_fraction"].mean())
    s["failures"] = failures(out, hold_s, period)
    return s


def failures(out: dict[str, FloatArray], hold_s: float = 0.0, period: float = DEFAULT_CONTROL_PERIOD
             ) -> dict[str, Any]:
    """How the runs that did not succeed (held, with ``hold_s`` > 0; else reached) ended, by start index.

    ``parked``: never inside the paper's criterion and at rest outside it at the end (rate below the criterion's
    rate), with their final attitude errors (deg: min, median, max), how far that error fell over the last
    :data:`CREEP_S` s (deg: min, median, max; > 0 is a run creeping in, not stopped) and their largest wheel's
    mean |action| over the last ``FINAL_ACTION_S`` s (min, median, max; :mod:`baselines.policies.evaluation`);
    ``moving``: never inside and still turning faster than that at the end; ``left``: inside at least once, and
    not held, with the share of their last :data:`CREEP_S` s spent inside the criterion and their longest stretch
    inside (s; min, median, max): near the target but out of it too often to hold, or gone.
    """
    _, _, rate_deg = CRITERIA[0]
    first = out["t_reached"][:, 0]
    ok = np.isfinite(out["t_f"]) if hold_s > 0 else np.isfinite(first)
    rate = out["rate"]  # NaN after each run's end: take its last step end
    last = np.where(np.isfinite(rate), np.arange(rate.shape[1]), 0).max(axis=1)
    runs = np.arange(len(rate))
    rates = rate[runs, last]
    never = ~ok & ~np.isfinite(first)
    parked = never & (np.degrees(rates) < rate_deg)
    groups = {"parked": parked, "moving": never & ~parked, "left": ~ok & np.isfinite(first)}
    att = np.degrees(out["final_attitude_error"][parked])
    back = np.maximum(last - int(round(CREEP_S / period)), 0)
    trace = out["attitude_error"]
    creep = np.degrees(trace[runs, back].astype(np.float64) - trace[runs, last])[parked]
    action = out["final_action_abs"].max(axis=1)[parked]
    _, angle_deg, _ = CRITERIA[0]
    left = np.flatnonzero(groups["left"])
    inside = ((np.degrees(trace[left].astype(np.float64)) < angle_deg)
              & (np.degrees(rate[left].astype(np.float64)) < rate_deg))  # NaN after the end: outside
    window = int(round(CREEP_S / period))
    tail = np.array([inside[j, max(last[i] - window + 1, 0):last[i] + 1].mean() for j, i in enumerate(left)])
    longest = np.array([_longest_run(row) * period for row in inside])

    def spread(v: FloatArray) -> list[float] | None:
        return [float(x) for x in np.percentile(v, [0, 50, 100])] if len(v) else None

    return {**{k: [int(i) for i in np.flatnonzero(v)] for k, v in groups.items()},
            "parked_error_deg": spread(att), "parked_creep_deg": spread(creep), "parked_action_abs": spread(action),
            "left_inside_share": spread(tail), "left_longest_inside_s": spread(longest)}


def _longest_run(flags: NDArray[np.bool_]) -> int:
    """The length of the longest run of True in ``flags``."""
    best = run = 0
    for f in flags:
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def _failure_table(summaries: dict[str, dict[str, Any]]) -> str:
    """Where the runs that did not succeed ended (:func:`failures`), one row per policy."""
    rows = []
    for name, s in summaries.items():
        f = s["failures"]
        cells = ["-" if f.get(k) is None else "{:.3g} / {:.3g} / {:.3g}".format(*f[k])
                 for k in ("parked_error_deg", "parked_creep_deg", "parked_action_abs", "left_inside_share",
                           "left_longest_inside_s")]
        rows.append([name, len(f["parked"]), *cells[:3], len(f["moving"]), len(f["left"]), *cells[3:]])
    return markdown_table(["policy", "parked (at rest outside the criterion)", "parked: final attitude error (deg, "
                           "min / median / max)", f"parked: error fallen in the last {CREEP_S:g} s (deg)",
                           f"parked: mean abs(action) of the larger wheel, last {FINAL_ACTION_S:g} s",
                           "still turning at the end",
                           "reached, then left", f"left: share of the last {CREEP_S:g} s inside",
                           "left: longest stretch inside (s)"], rows)


def _table(summaries: dict[str, dict[str, Any]]) -> str:
    header = ["policy", *[f"success {c[0]}" for c in CRITERIA], "t_f mean", "t_f p10", "t_f p50", "t_f p90",
              "t_f worst", "final pointing err (deg, median / max)", "final attitude err (deg, median / max)",
              "int abs(g) dt (N m s)", "int g^2 dt (N^2 m^2 s)", "peak abs(h) (N m s)", "time at torque limit"]
    held = any("held" in s for s in summaries.values())
    if held:
        header[2:2] = ["held (share of starts)", "held / reached (from the first entry on)", "t_held p50 (s)",
                       "after entry: worst err (deg) / rate (deg/s)"]
    rows = []
    for name, s in summaries.items():
        row: list[Any] = [name]
        for c in CRITERIA:
            m, lo, hi = s[c[0]]
            row.append(f"{100 * m:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]")
        if held:
            m, lo, hi = s["held"]
            h, r, f = s["held_of_reached"]
            row[2:2] = [f"{100 * m:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]", f"{h} / {r} ({f})",
                        f"{s['t_held'][0]:.1f}",
                        f"{s['after_entry'][0]:.3g} / {s['after_entry'][1]:.3g}"]
        row += [f"{v:.1f}" for v in s["t_f"]]
        row += [f"{s['final_pointing_deg'][0]:.3g} / {s['final_pointing_deg'][1]:.3g}",
                f"{s['final_attitude_deg'][0]:.3g} / {s['final_attitude_deg'][1]:.3g}",
                f"{s['effort_abs']:.3g}", f"{s['effort_sq']:.3g}", f"{s['peak_h']:.3g}",
                f"{100 * s['torque_limited']:.1f} %"]
        rows.append(row)
    return markdown_table(header, rows)


def _cdf(t: FloatArray, total: int) -> tuple[FloatArray, FloatArray]:
    t = np.sort(t)
    return np.concatenate([[0.0], t]), np.arange(len(t) + 1) / max(total, 1)


def _filled(trace: FloatArray) -> FloatArray:
    """Carry each run's last value forward past the end of its episode (for bands)."""
    t = np.array(trace, dtype=np.float64)
    for j in range(1, t.shape[1]):
        nan = np.isnan(t[:, j])
        t[nan, j] = t[nan, j - 1]
    return t


def _ceiling_table(outs: dict[str, dict[str, FloatArray]], bound: Bound) -> tuple[str, dict[str, Any]]:
    """t_f / t_opt per policy (Markdown) and the figures (JSON-ready); violations are errors."""
    rows, figures, notes = [], {}, []
    for name, out in outs.items():
        r = ratios(out["t_reached"][:, 0], bound.t, bound.best_known)
        figures[name] = r
        bad = r["violations"]
        rows.append([name, r["starts"], f"{r['median']:.2f}", f"{r['p90']:.2f}", f"{r['worst']:.2f}",
                     f"ERROR: faster than the best-known bound on starts {bad[:10]}: investigate" if bad else "none"])
        if r["below_bound"]:
            pairs = ", ".join(f"{i} ({q:.3f})" for i, q in zip(r["below_bound"], r["best_known_ratio"], strict=True))
            notes.append(f"{name}: t_f below the bound but not below the wide multistart's faster optimum on "
                         f"start(s) {pairs} (t_f / that optimum)")
    t = bound.t[np.isfinite(bound.t)]
    header = ["policy", "starts with both", "t_f / t_opt median", "p90", "worst",
              "faster than the best-known bound"]
    text = (f"Minimum-time bound: {len(t)} of {len(bound.t)} starts solved ({bound.key}), median "
            f"{np.median(t) if len(t) else math.nan:.1f} s; from {bound.source}.\n\n" + markdown_table(header, rows))
    if bound.best_known is not None:
        faster = np.flatnonzero(bound.best_known < bound.t * (1 - 1e-9))
        text += (f"\n\nBest-known time per start: the bound's, or where faster the wide multistart's "
                 f"({bound.best_known_source}; faster on start(s) {faster.tolist()}); t_f / t_opt stays against "
                 "the bound. A t_f below the best-known time is the error.")
        text += "".join(f"\n- {n}" for n in notes)
    return text, figures


def _plots(outs: dict[str, dict[str, FloatArray]], periods: dict[str, float], out_dir: Path,
           bound: Bound | None = None) -> list[tuple[str, str]]:
    """The figures in ``out_dir`` (with the bound: its CDF and t_f against t_opt); (file name, caption) of each."""
    from baselines.montecarlo.plots import plt, save_figure

    figs = []
    fig, ax = plt.subplots(figsize=(6, 4))
    curves = dict(outs)
    if bound is not None:
        ax.step(*_cdf(bound.t[np.isfinite(bound.t)], np.isfinite(bound.t).sum()), where="post", color="k",
                lw=2, label="t_opt (minimum time)")
    for name, out in curves.items():
        t_paper = out["t_reached"][:, 0]
        ax.step(*_cdf(t_paper[np.isfinite(t_paper)], len(t_paper)), where="post", label=name)
    ax.set_xlabel("t_f (s)")
    ax.set_ylabel("fraction of starts converged")
    ax.set_title("CDF of t_f (paper's criterion)")
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, out_dir / "cdf_tf.png")
    figs.append(("cdf_tf.png", "CDF of t_f per policy" + (" and of the minimum time" if bound is not None else "")))
    if bound is not None:
        fig, ax = plt.subplots(figsize=(6, 5))
        top = 0.0
        for name, out in outs.items():
            t_f = out["t_reached"][:, 0]
            ok = np.isfinite(t_f) & np.isfinite(bound.t)
            ax.plot(bound.t[ok], t_f[ok], ".", ms=3, label=name)
            top = max(top, float(t_f[ok].max()) if ok.any() else 0.0)
        ax.plot([0, top], [0, top], "k-", lw=1, label="t_f = t_opt")
        ax.set_xlabel("t_opt (s)")
        ax.set_ylabel("t_f (s)")
        ax.set_title("each policy against the minimum time, start by start")
        ax.grid(alpha=0.3)
        ax.legend()
        save_figure(fig, out_dir / "tf_vs_topt.png")
        figs.append(("tf_vs_topt.png", "t_f against the minimum time t_opt, start by start"))
    fig, ax = plt.subplots(figsize=(6, 4))
    # up to the end of the longest episode of any policy (in time: each has its control period)
    end = max(int(np.isfinite(out["pointing_error"]).sum(axis=1).max()) * periods[name] for name, out in outs.items())
    for name, out in outs.items():
        period = periods[name]
        err = np.degrees(_filled(out["pointing_error"][:, :int(round(end / period))]))
        tt = np.arange(err.shape[1]) * period
        # no NaN left after _filled (every trace starts finite), so the plain percentile, which is
        # much faster than nanpercentile's column-by-column loop
        p10, p50, p90 = np.percentile(err, [10, 50, 90], axis=0)
        (line,) = ax.semilogy(tt, np.maximum(p50, 1e-4), label=name)
        ax.fill_between(tt, np.maximum(p10, 1e-4), np.maximum(p90, 1e-4), color=line.get_color(), alpha=0.2)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("pointing error (deg)")
    ax.set_title("median pointing error, 10-90 % band")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    save_figure(fig, out_dir / "pointing_error_band.png")
    figs.append(("pointing_error_band.png", "Median pointing error against time with the 10-90 % band"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, out in outs.items():
        k = int(np.isfinite(out["pointing_error"][0]).sum())
        tt = np.arange(k) * periods[name]
        axes[0].semilogy(tt, np.maximum(np.degrees(out["pointing_error"][0, :k]), 1e-5), label=name)
        axes[1].semilogy(tt, np.maximum(np.degrees(out["rate"][0, :k]), 1e-6), label=name)
    axes[0].set_ylabel("pointing error (deg)")
    axes[1].set_ylabel("body rate (deg/s)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    fig.suptitle("one trajectory per policy from the same start (episode 0)")
    save_figure(fig, out_dir / "trajectory.png")
    figs.append(("trajectory.png", "One trajectory per policy from the same start"))
    return figs


def env_settings(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Every setting of env ``env_id`` made with ``env_kwargs``: the id, then each keyword, defaults filled in.

    Values go through JSON (as cards store them), so ``(1, 2)`` and ``[1, 2]`` compare equal.
    """
    import ssap_env

    given = {**ssap_env.ENV_IDS.get(env_id, {}), **env_kwargs}
    defaults = {p.name: p.default for p in inspect.signature(UnderactuatedPointingEnv.__init__).parameters.values()
                if p.default is not inspect.Parameter.empty}
    settings = {k: v for k, v in {**defaults, **given}.items() if k not in _NOT_SETTINGS}
    return {"env_id": env_id, **json.loads(json.dumps(settings, default=str))}


def interface_of(agent: Any, here: dict[str, Any]) -> dict[str, Any]:
    """The agent's own interface keywords where they differ from the comparison's settings ``here``."""
    if "bare_model" in agent.card:
        return {}
    trained = env_settings(agent.env_id, agent.env_kwargs)
    return {k: trained[k] for k in INTERFACE_KEYS if k in trained and trained[k] != here.get(k)}


def _env_mismatch(name: str, agent: Any, here: dict[str, Any]) -> str | None:
    """Why agent ``name`` was trained on other env settings than ``here`` (None if the same but for the interface)."""
    if "bare_model" in agent.card:  # no card: nothing to check against
        return None
    trained = env_settings(agent.env_id, agent.env_kwargs)
    diff = sorted(k for k in {**trained, **here} if trained.get(k) != here.get(k)
                  and k not in INTERFACE_KEYS and k != "env_id")
    if not diff:
        return None
    return (f"agent {name!r} was trained on other env settings than this comparison runs: "
            + "; ".join(f"{k}: {trained.get(k)!r} (card) vs {here.get(k)!r} (here)" for k in diff)
            + ". Pass the card's settings (--env, --env-kwargs, --time-limit) or --allow-env-mismatch")


def _agent_name(path: Path) -> str:
    return f"{path.parent.name}/{path.name}" if path.is_file() else path.name


@dataclass(frozen=True)
class Entry:
    """One row of a comparison: how to build the policy, the interface keywords it runs with
    (:data:`INTERFACE_KEYS`, or a registered policy's own ``env_kwargs``), and how many env
    copies one policy object drives (None: a whole batch)."""

    make: Callable[[Any], Any]
    interface: dict[str, Any]
    max_envs: int | None = None

    def period(self, env_kwargs: dict[str, Any]) -> float:
        """The control period (s) the policy flies at under the comparison's ``env_kwargs`` and its interface."""
        return float({**env_kwargs, **self.interface}.get("control_period", DEFAULT_CONTROL_PERIOD))


def policy_entries(names: list[str], agent_paths: list[Path], algo: str | None, settings: dict[str, Any] | None,
                   here: dict[str, Any]) -> dict[str, Entry]:
    """The rows of a comparison by name: the registered policies ``names`` (:mod:`baselines.policies`),
    then each agent, checked against ``settings`` unless None; ``here`` is the comparison's settings."""
    import importlib.util

    from baselines import policies as registry
    from training.loading import Agent, load_agent

    def shipped(agent: Agent) -> Callable[[Any], Agent]:
        return lambda _env: agent

    entries: dict[str, Entry] = {}
    for name in names:
        spec = registry.get(name)
        missing = [m for m in spec.requires if importlib.util.find_spec(m) is None]
        if missing:
            raise ModuleNotFoundError(f"policy {name!r} needs {', '.join(missing)} (pip install -e '.[dev]' installs "
                                      "every extra)")
        entries[name] = Entry(spec.make, dict(spec.env_kwargs), spec.max_envs)
    for path in agent_paths:
        name = _agent_name(path)
        if name in entries:  # two folders of the same name (e.g. a run's best/): tell them apart
            name = f"{path.parent.name}/{path.name}"
        if name in entries:
            raise ValueError(f"two policies named {name!r}: {path} and another; give distinct folders")
        agent = load_agent(path, algo=algo if path.is_file() or not (path / "card.json").exists() else None)
        why = None if settings is None else _env_mismatch(name, agent, settings)
        if why is not None:
            raise ValueError(why)
        entries[name] = Entry(shipped(agent), interface_of(agent, here))
    return entries


def run_entries(entries: dict[str, Entry], states: FloatArray, targets: FloatArray, env_kwargs: dict[str, Any],
                time_limit: float, seed: int, criteria: list[tuple[float, float]],
                progress: Callable[[int], None] | None = None, hold_s: float = 0.0
                ) -> dict[str, dict[str, FloatArray]]:
    """Every entry on the same starts (:func:`rollout_from_states`), each through its own interface.

    With ``hold_s`` > 0 the runs fly with ``hold_time=hold_s``: a run that reaches the criterion near the time limit
    still gets its hold, so the limit is extended by the hold, and only entries before ``time_limit`` count as
    reached (``t_reached`` NaN after it)."""
    if hold_s > 0:
        env_kwargs = {**env_kwargs, "hold_time": hold_s}
    outs: dict[str, dict[str, FloatArray]] = {}
    for name, entry in entries.items():
        out = rollout_from_states(entry.make, states, targets=targets, env_kwargs={**env_kwargs, **entry.interface},
                                  time_limit=time_limit + hold_s, seed=seed, progress=progress, criteria=criteria,
                                  **({} if entry.max_envs is None else {"batch": entry.max_envs}))
        out["t_reached"][out["t_reached"] > time_limit] = np.nan
        outs[name] = out
    return outs


def main(argv: list[str] | None = None) -> int:
    import ssap_env
    from training.config import parse_env_kwargs

    parser = argparse.ArgumentParser(prog="python -m training.compare", description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="starts per policy (default 1000)")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the starts (default 12345)")
    parser.add_argument("--policies", nargs="*", default=["analytic"], metavar="NAME",
                        help="registered policies to run besides the agents (baselines.policies; default analytic; "
                             "registered: " + ", ".join(registered()) + "; MODULE:NAME imports MODULE first)")
    parser.add_argument("--agents", type=Path, nargs="*", default=None,
                        help="agent folders or bare SB3 model.zip files (default: every folder in training/agents/)")
    parser.add_argument("--algo", choices=("ppo", "sac"), default=None,
                        help="algorithm of the bare models (no card.json) among --agents")
    parser.add_argument("--env", default="UnderactuatedPointing-v0", choices=list(ssap_env.ENV_IDS),
                        help="registered env id whose keywords --env-kwargs extends (default %(default)s)")
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY:VALUE",
                        help="env keywords, e.g. target:'random' (must match the agents' cards)")
    parser.add_argument("--hold-time", type=float, default=DEFAULT_HOLD_S, metavar="S",
                        help="after reaching the env's success criterion (the paper's, unless --env-kwargs change "
                             "it), each policy flies on until it has held for S seconds (reported: held, when, worst "
                             "excursion); 0: episodes end at the first entry (default %(default)g)")
    parser.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT,
                        help="simulated time per episode, s (default %(default)g)")
    parser.add_argument("--allow-env-mismatch", action="store_true",
                        help="run agents whose card names other env settings than this comparison's")
    parser.add_argument("--out", type=Path, default=Path("results/compare"), help="report folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--optimal", default=None, metavar="PATH",
                        help="minimum-time results for these starts (python -m baselines.optimal --out DIR, same "
                             "--seed; DIR or DIR/results.json): adds t_f / t_opt per policy. Default: the shipped "
                             f"bound {SHIPPED_BOUND!r} with the default seed and env; shipped: {', '.join(SHIPPED)}")
    parser.add_argument("--no-optimal", action="store_true", help="no minimum-time column, even the shipped one")
    add_workers_argument(parser)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be a positive integer, got {args.episodes}")
    if not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        parser.error(f"--time-limit must be a positive time in s, got {args.time_limit}")
    if not (0 <= args.hold_time and math.isfinite(args.hold_time)):
        parser.error(f"--hold-time must be a finite time in s >= 0, got {args.hold_time}")
    check_workers(parser, args)
    env_kwargs = {**ssap_env.ENV_IDS[args.env], **parse_env_kwargs(args.env_kwargs)}
    if "time_limit" in env_kwargs and env_kwargs["time_limit"] != args.time_limit:
        parser.error(f"--env-kwargs time_limit:{env_kwargs['time_limit']} differs from --time-limit "
                     f"{args.time_limit:g}: give the time limit with --time-limit only")
    env_kwargs.pop("time_limit", None)  # rollout_from_states sets the episode length from --time-limit
    agent_paths = shipped_folders(top_level_only=True) \
        if args.agents is None and AGENTS_DIR.exists() else list(args.agents or [])
    here = env_settings(args.env, {**env_kwargs, "time_limit": args.time_limit})
    try:
        args.policies = [resolve(n) for n in args.policies]
    except KeyError as e:
        parser.error(f"--policies: {e.args[0]}")
    policies = policy_entries(args.policies, agent_paths, args.algo, None if args.allow_env_mismatch else here, here)
    t0 = time.perf_counter()
    states, targets = initial_conditions(args.episodes, args.seed, env_kwargs)
    optimal = args.optimal
    if optimal is None and not args.no_optimal and args.seed == SHIPPED_SEED and args.env == SHIPPED_ENV \
            and not args.env_kwargs:
        optimal = SHIPPED_BOUND
    bound = None if optimal is None else load_bound(optimal, states, SpacecraftParams.coerce(env_kwargs.get("params")))
    criteria = [(angle, rate) for _, angle, rate in CRITERIA]
    with tqdm(total=args.episodes * len(policies), desc="episodes", unit="ep", disable=args.quiet) as bar, \
            parallel_workers(args.workers, torch_threads=bool(agent_paths)):
        outs = run_entries(policies, states, targets, env_kwargs, args.time_limit, args.seed, criteria, bar.update,
                           hold_s=args.hold_time)
    periods = {name: e.period(env_kwargs) for name, e in policies.items()}
    summaries = {name: summarize(out, args.hold_time, periods[name]) for name, out in outs.items()}
    interfaces = {name: e.interface for name, e in policies.items() if e.interface}
    table = _table(summaries)
    if interfaces:
        table += "\n\nThrough their own interface (same starts, physics and criterion): " + "; ".join(
            f"{name}: " + ", ".join(f"{k}={v!r}" for k, v in kw.items()) for name, kw in interfaces.items()) + "."
    table += ("\n\nWhere the others ended (never inside the paper's criterion: at rest outside it, or still turning "
              "faster than its rate at the end; or inside it, then left; start indices in summary.json):\n\n"
              + _failure_table(summaries))
    ceiling_text, ceiling = ("", None) if bound is None else _ceiling_table(outs, bound)
    if ceiling_text:
        table += "\n\n" + ceiling_text
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    figs = _plots(outs, periods, args.out, bound)
    # Command and timing on lines of their own: the rest depends only on the arguments that
    # choose the runs, not on --workers or the machine (tests/test_determinism.py).
    wall = f"Wall time: {time.perf_counter() - t0:.0f} s (workers: {args.workers})."
    text = (f"# Analytic policy and agents on the same starts\n\nCommand: `python -m training.compare "
            f"{' '.join(argv if argv is not None else sys.argv[1:])}`\n\n{wall}\n\n"
            f"{args.episodes} episodes per policy, seed {args.seed}, env {args.env}, env kwargs "
            f"{env_kwargs or 'default'}, time limit {args.time_limit:g} s. Success rates with 95 % Wilson score "
            "intervals; t_f: the first step end inside the paper's criterion, over the runs that met it (s), "
            "each policy's own step ends (its control period"
            + (": " + ", ".join(f"{n} {p:g} s" for n, p in periods.items()) if len(set(periods.values())) > 1
               else f" {next(iter(periods.values())):g} s") + ")"
            + (f"; held: the criterion then held for {args.hold_time:g} s (each run flew on until it did, up to "
               f"{args.hold_time:g} s past the time limit), t_held: the first entry of the stretch that held, "
               "after entry: the worst attitude error (deg) and rate (deg/s) at any step end after the first entry; "
               "final errors and effort: at the episode's end" if args.hold_time > 0 else "") + ".\n\n"
            + table + "\n\n"
            + "\n\n".join(f"![{c}]({f})\n\n*{c}*" for f, c in figs) + "\n")
    atomic_write_text(args.out / "report.md", text)
    summary = {"episodes": args.episodes, "seed": args.seed, "env": args.env, "env_kwargs": env_kwargs,
               "time_limit_s": args.time_limit, "hold_s": args.hold_time, "criteria": CRITERIA, "policies": summaries,
               "interfaces": interfaces,
               "ceiling": None if bound is None else {"key": bound.key, "source": bound.source,
                                                      "best_known_source": bound.best_known_source,
                                                      "policies": ceiling}}
    atomic_write_text(args.out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    print(f"report: {args.out / 'report.md'} (and summary.json)")
    if ceiling and any(r["violations"] for r in ceiling.values()):
        print("error: a policy was faster than the best-known bound (see the table): investigate (a bug in its "
              "evaluation, or a better optimum than the bound's multistart found)",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
