"""The whole imitation pipeline, resumable: ``python -m training.imitation.pipeline --out DIR``.

Stages, each skipped when its output is complete (rerun the same command to resume):

1. ``data/expert``: ``--expert-episodes`` starts flown by the tracking expert (:mod:`.collect`);
2. ``agents/bc0``: behaviour cloning on it (:mod:`.bc`);
3. for k = 1 .. ``--dagger-rounds``: ``data/dagger{k}``, ``--dagger-episodes`` new starts flown by
   ``agents/bc{k-1}`` with the expert labelling every state and flying a share ``beta = beta0 decay^(k-1)``
   of the steps, then ``agents/bc{k}`` cloned on all the data so far (DAgger's aggregation);
4. every agent flown on ``--validation-episodes`` starts of its own (not the comparison's held-out ones):
   success at the paper's criterion and t_f; ``agents/best`` is a copy of the best (success, then median t_f).

Starts never repeat: the expert's are ``seed, seed + 1, ...``, each round's follow. ``pipeline.json`` records
every stage's command, wall time and size, and the validation figures; ``report.md`` the same as a table.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ssap_env.files import atomic_write_text
from training.imitation.bc import LOSSES, FitOptions, fit, write_agent
from training.imitation.collect import DEFAULT_ENV_KWARGS, HELD_OUT, CollectOptions, Expert, collect, load_episodes

__all__ = ["PipelineOptions", "run_pipeline", "validate", "main"]


@dataclass(frozen=True)
class PipelineOptions:
    """Sizes and seeds of one pipeline run (see the module docstring)."""

    seed: int = 100_000
    expert_episodes: int = 400
    dagger_rounds: int = 3
    dagger_episodes: int = 100
    beta0: float = 0.5
    beta_decay: float = 0.5
    validation_episodes: int = 50
    validation_seed: int = 50_000
    time_limit_s: float = 300.0
    fit: FitOptions = FitOptions()

    def __post_init__(self) -> None:
        for name in ("expert_episodes", "validation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("dagger_rounds", "dagger_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not (0.0 <= self.beta0 <= 1.0 and 0.0 <= self.beta_decay <= 1.0):
            raise ValueError(f"beta0 and beta_decay must be in [0, 1], got {self.beta0!r}, {self.beta_decay!r}")
        first, count = HELD_OUT
        last = self.seed + self.expert_episodes + self.dagger_rounds * self.dagger_episodes
        for lo, hi, what in ((self.seed, last, "--seed"),
                             (self.validation_seed, self.validation_seed + self.validation_episodes,
                              "--validation-seed")):
            if lo < first + count and first < hi:
                raise ValueError(f"{what}: starts {lo} to {hi - 1} overlap the comparison's held-out starts "
                                 f"({first} to {first + count - 1})")
        if self.validation_seed < last and self.seed < self.validation_seed + self.validation_episodes:
            raise ValueError(f"--validation-seed: starts {self.validation_seed} to "
                             f"{self.validation_seed + self.validation_episodes - 1} overlap the training starts "
                             f"({self.seed} to {last - 1})")


#: looser sets whose first entry :func:`validate` times: (name, attitude error deg, rate deg/s)
MILESTONES = (("t_5deg_s", 5.0, 0.5), ("t_1deg_s", 1.0, 0.1), ("t_entry_s", 0.1, 0.01))


def validate(agent: Path, options: PipelineOptions) -> dict[str, Any]:
    """Fly ``agent`` in its own env on the validation starts: success at the criterion (hold included) and t_f.

    Also the median first entry into looser sets (:data:`MILESTONES`, over the runs that entered; the last is
    the paper's criterion before its hold) and the share of runs that entered each (``entered_5deg``...),
    which tell where a slow policy loses its time.
    """
    from training.loading import load_agent

    a = load_agent(agent)
    period = float(a.env_kwargs.get("control_period", 0.5))
    env = a.make_env(max_episode_steps=int(math.ceil(options.time_limit_s / period - 1e-9)))
    return _fly(env, lambda obs: a.predict(obs)[0], None, options)


def validate_expert(options: PipelineOptions, episodes: int | None = None) -> dict[str, Any]:
    """:func:`validate`'s figures for the tracking expert in the learners' env (the first ``episodes`` starts)."""
    import gymnasium as gym

    import ssap_env  # noqa: F401  (registers the ids)
    from baselines.policies.tracking import TrackingPolicy
    from ssap_env.layout import OBS_SIZE
    from training.imitation.collect import ENV_ID

    period = float(DEFAULT_ENV_KWARGS["control_period"])
    env = gym.make(ENV_ID, max_episode_steps=int(math.ceil(options.time_limit_s / period - 1e-9)),
                   **DEFAULT_ENV_KWARGS)
    expert = TrackingPolicy(env)
    if episodes is not None:
        options = replace(options, validation_episodes=episodes)
    return _fly(env, lambda obs: expert.predict(obs[:OBS_SIZE])[0], expert.reset, options)


def _fly(env: Any, act: Any, reset: Any, options: PipelineOptions) -> dict[str, Any]:
    t_f = []
    firsts: dict[str, list[float]] = {name: [] for name, _, _ in MILESTONES}
    t0 = time.perf_counter()
    for i in range(options.validation_episodes):
        obs, info = env.reset(seed=options.validation_seed + i)
        if reset is not None:
            reset()
        done = False
        first = dict.fromkeys(firsts, math.nan)
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs))
            done = bool(terminated or truncated)
            rate = math.degrees(info["rate_norm"])
            for name, angle, rate_max in MILESTONES:
                if math.isnan(first[name]) and info["attitude_error_deg"] < angle and rate < rate_max:
                    first[name] = float(info["time"])
        t_f.append(float(info["time"]) if info["is_success"] else math.nan)
        for name in firsts:
            firsts[name].append(first[name])
    env.close()
    t = np.array(t_f)
    ok = np.isfinite(t)

    def median(v: Any) -> float:
        v = np.asarray(v, dtype=float)
        return float(np.median(v[np.isfinite(v)])) if np.isfinite(v).any() else math.nan

    return {"episodes": len(t), "success": float(ok.mean()), "t_f_s_median": median(t),
            **{name: median(v) for name, v in firsts.items()},
            **{name.replace("t_", "entered_", 1).removesuffix("_s"): float(np.isfinite(v).mean())
               for name, v in firsts.items()}, "wall_s": time.perf_counter() - t0}


def _stage_done(path: Path) -> bool:
    return (path / "card.json").exists() if path.name.startswith("bc") else (path / "summary.json").exists()


def run_pipeline(out: Path, options: PipelineOptions, *, workers: int = 1, make_expert: Expert | None = None,
                 log: Any = print) -> dict[str, Any]:
    """Run (or resume) every stage into ``out``; the record (also ``pipeline.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    record_path = out / "pipeline.json"
    record: dict[str, Any] = json.loads(record_path.read_text()) if record_path.exists() else {}
    saved = record.get("options")
    if saved is not None:  # a record from before a fit option existed: it ran with that option's default
        saved = {**saved, "fit": {**_options_dict(PipelineOptions())["fit"], **saved.get("fit", {})}}
    mine = json.loads(json.dumps(_options_dict(options)))
    if saved is not None and saved != mine:
        raise ValueError(f"{out} holds a pipeline run with other options ({record_path}); use another --out")
    record["options"] = mine
    stages: dict[str, Any] = record.setdefault("stages", {})

    def save() -> None:
        atomic_write_text(record_path, json.dumps(record, indent=1) + "\n")
        atomic_write_text(out / "report.md", report(record))

    data_folders: list[Path] = []
    start = options.seed
    plan: list[tuple[str, CollectOptions]] = [("expert", CollectOptions(
        episodes=options.expert_episodes, seed=start, env_kwargs=dict(DEFAULT_ENV_KWARGS),
        time_limit_s=options.time_limit_s))]
    start += options.expert_episodes
    for k in range(1, options.dagger_rounds + 1):
        plan.append((f"dagger{k}", CollectOptions(
            episodes=options.dagger_episodes, seed=start, env_kwargs=dict(DEFAULT_ENV_KWARGS),
            time_limit_s=options.time_limit_s, learner=str(out / "agents" / f"bc{k - 1}"),
            beta=options.beta0 * options.beta_decay ** (k - 1))))
        start += options.dagger_episodes
    for k, (name, collect_options) in enumerate(plan):
        folder = out / "data" / name
        if not _stage_done(folder) or stages.get(name, {}).get("episodes") != collect_options.episodes:
            log(f"{name}: {collect_options.episodes} episodes from seed {collect_options.seed}"
                + (f", learner bc{k - 1}, beta {collect_options.beta:g}" if collect_options.learner else ""))
            t0 = time.perf_counter()
            summary = collect(collect_options, folder, workers=workers, make_expert=make_expert)
            stages[name] = {"kind": "collect", "episodes": summary["episodes"], "steps": summary["steps"],
                            "success": summary["success"], "t_f_s_median": summary["t_f_s_median"],
                            "seed": collect_options.seed, "beta": collect_options.beta,
                            "wall_time_s": stages.get(name, {}).get("wall_time_s", 0.0) + time.perf_counter() - t0}
            save()
        data_folders.append(folder)
        agent = out / "agents" / f"bc{k}"
        if not _stage_done(agent):
            log(f"bc{k}: fit on {', '.join(f.name for f in data_folders)}")
            from training.train import _git_commit

            commit = _git_commit()  # read before the fit (the card's "when the fit started")
            t0 = time.perf_counter()
            data = load_episodes(data_folders)
            episode_of = np.concatenate([np.full(e["steps"], j) for j, e in enumerate(data["episodes"])])
            fitted = fit(data["obs"], data["label"], episode_of, options.fit)
            write_agent(agent, fitted, dict(DEFAULT_ENV_KWARGS), options.fit,
                        {"command": "python -m training.imitation.pipeline " + " ".join(sys.argv[1:]),
                         "data": [str(f.relative_to(out)) for f in data_folders],
                         "data_steps": int(len(data["obs"])), "data_episodes": len(data["episodes"])},
                        commit=commit)
            stages[f"bc{k}"] = {"kind": "fit", "samples": int(len(data["obs"])), "best_epoch": fitted["best_epoch"],
                                "validation_mse": fitted["history"][fitted["best_epoch"] - 1]["validation_mse"],
                                "wall_time_s": time.perf_counter() - t0}
            save()
        if "validation" not in stages[f"bc{k}"]:
            stages[f"bc{k}"]["validation"] = validate(agent, options)
            log(f"bc{k}: validation {stages[f'bc{k}']['validation']}")
            save()
    agents = [f"bc{k}" for k in range(len(plan))]

    def score(name: str) -> tuple[float, float]:
        v = stages[name]["validation"]
        return (-v["success"], v["t_f_s_median"] if math.isfinite(v["t_f_s_median"]) else math.inf)

    best = min(agents, key=score)
    target = out / "agents" / "best"
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(out / "agents" / best, target)
    record["best"] = best
    record["total_wall_time_s"] = sum(s.get("wall_time_s", 0.0) + s.get("validation", {}).get("wall_s", 0.0)
                                      for s in stages.values())
    save()
    return record


def _options_dict(options: PipelineOptions) -> dict[str, Any]:
    d = {k: getattr(options, k) for k in options.__dataclass_fields__ if k != "fit"}
    d["fit"] = {k: getattr(options.fit, k) for k in options.fit.__dataclass_fields__}
    return d


def report(record: dict[str, Any]) -> str:
    rows = ["| stage | what | size | result | wall time (s) |", "|---|---|---|---|---|"]
    for name, s in record.get("stages", {}).items():
        if s["kind"] == "collect":
            rows.append(f"| {name} | {s['episodes']} episodes from seed {s['seed']}, beta {s['beta']:g} | "
                        f"{s['steps']:,} steps | flown: {100 * s['success']:.1f} % success, t_f median "
                        f"{s['t_f_s_median']:.1f} s | {s['wall_time_s']:.0f} |")
        else:
            v = s.get("validation")
            res = (f"validation MSE {s['validation_mse']:.3g}" + (
                f"; flown on {v['episodes']} validation starts: {100 * v['success']:.1f} % success, t_f median "
                f"{v['t_f_s_median']:.1f} s" if v else ""))
            rows.append(f"| {name} | fit (epoch {s['best_epoch']}) | {s['samples']:,} samples | {res} | "
                        f"{s['wall_time_s']:.0f} |")
    best = f"\n\nBest: `{record['best']}` (copied to `agents/best`)." if "best" in record else ""
    return "# Imitation pipeline\n\n" + "\n".join(rows) + best + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.imitation.pipeline", description=__doc__.splitlines()[0])
    d = PipelineOptions()
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--expert-episodes", type=int, default=d.expert_episodes)
    parser.add_argument("--dagger-rounds", type=int, default=d.dagger_rounds)
    parser.add_argument("--dagger-episodes", type=int, default=d.dagger_episodes)
    parser.add_argument("--beta0", type=float, default=d.beta0)
    parser.add_argument("--beta-decay", type=float, default=d.beta_decay)
    parser.add_argument("--validation-episodes", type=int, default=d.validation_episodes)
    parser.add_argument("--validation-seed", type=int, default=d.validation_seed)
    parser.add_argument("--epochs", type=int, default=d.fit.epochs)
    parser.add_argument("--net-arch", type=int, nargs="+", default=list(d.fit.net_arch))
    parser.add_argument("--loss", choices=LOSSES, default=d.fit.loss)
    parser.add_argument("--weight-decay", type=float, default=d.fit.weight_decay)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    try:
        options = PipelineOptions(seed=args.seed, expert_episodes=args.expert_episodes,
                                  dagger_rounds=args.dagger_rounds, dagger_episodes=args.dagger_episodes,
                                  beta0=args.beta0, beta_decay=args.beta_decay,
                                  validation_episodes=args.validation_episodes, validation_seed=args.validation_seed,
                                  fit=replace(FitOptions(), epochs=args.epochs, net_arch=tuple(args.net_arch),
                                              loss=args.loss, weight_decay=args.weight_decay))
    except ValueError as e:
        parser.error(str(e))
    record = run_pipeline(args.out, options, workers=args.workers)
    print(report(record), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
