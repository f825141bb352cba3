"""Optuna studies of the project's training on Ray: ``python -m training.study STUDY.yml --out DIR``.

A study spec (YAML) names the training (``algo``, ``env``, a zoo-style ``hyperparams``
file, ``residual``), the ``seeds`` every trial trains, the ``budgets`` (total env steps)
at which a trial is evaluated, the ``metric`` (``success_rate`` or ``mean_reward`` of the
final evaluation) and a ``search`` space over top-level hyperparameters::

    algo: ppo
    hyperparams: training/hyperparams/ppo.yml
    seeds: [0, 1]
    budgets: [1000000, 2000000, 4000000]
    eval_episodes: 50
    n_trials: 20
    search:
      learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
      n_epochs: {choices: [5, 10, 20]}

Without ``search`` it is a multi-seed run: one trial per seed (enqueued, so no two workers
train the same seed).

Each trial trains through the public command, ``training.train.main(argv)``, in budget
segments: to the first budget, then ``--resume`` to the next, and so on. After each
segment the mean metric over the seeds is reported to Optuna, whose median pruner may stop
the trial there (so pruning needs no hook inside training). Sampler: TPE (seeded).

Trials run as Ray tasks (one CPU each) that load the study from its storage and run one
trial (``study.optimize(n_trials=1)``): Optuna's storage stays the single record of the
study, so it can be resumed, inspected (optuna-dashboard) and shared by workers on several
nodes; Ray Tune would keep its own trial state beside Optuna's. Storage: a journal file
``DIR/study.journal`` (default; nodes must share the file system) or ``--storage URL``
(any RDB URL, e.g. ``postgresql://...``, or ``sqlite:///study.db`` on one machine).

Study folder: ``study.json`` (spec), ``trials/trial_NNNN/`` (``trial.json`` card: params,
state, metric per budget and seed; a run folder per seed), ``best/`` (the best trial's best
seed: model, normalization statistics, card), ``summary.md`` / ``summary.json`` and
``study_<name>_budget.png`` (metric against budget, one line per trial).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import yaml

__all__ = ["StudyError", "StudySpec", "load_study_spec", "parse_study_spec", "run_study", "main"]

_KEYS = ("name", "algo", "env", "hyperparams", "residual", "seeds", "budgets", "metric", "direction", "n_trials",
         "eval_episodes", "eval_freq", "env_kwargs", "search", "sampler_seed", "pruner")
METRICS = ("success_rate", "mean_reward")


class StudyError(ValueError):
    """A study spec or option that cannot run; the message names the key and what is allowed."""


def _suggest(name: str, allowed: tuple[str, ...]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(allowed), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


class StudySpec:
    """A validated study spec (plain attributes; ``raw`` is what the file said)."""

    def __init__(self, raw: dict[str, Any], source: str) -> None:
        for k in raw:
            if k not in _KEYS:
                raise StudyError(f"{source}: unknown key {k!r}{_suggest(str(k), _KEYS)} (allowed: {', '.join(_KEYS)})")
        self.raw = raw
        self.name = str(raw.get("name", Path(source).stem))
        self.algo = str(raw.get("algo", "ppo"))
        self.env = str(raw.get("env", "UnderactuatedPointing-v0"))
        self.residual = bool(raw.get("residual", False))
        import ssap_env

        if self.algo not in ("ppo", "sac"):
            raise StudyError(f"algo must be ppo or sac, got {self.algo!r}")
        if self.env not in ssap_env.ENV_IDS:
            raise StudyError(f"env must be one of {', '.join(ssap_env.ENV_IDS)}, got {self.env!r}")
        hp = raw.get("hyperparams")
        if hp is None:
            from training.config import HYPERPARAMS_DIR

            hp = HYPERPARAMS_DIR / f"{'residual_' if self.residual else ''}{self.algo}.yml"
        self.hyperparams = Path(hp)
        if not self.hyperparams.is_file():
            raise StudyError(f"hyperparams: no such file {self.hyperparams}")
        self.seeds = _int_list(raw.get("seeds", [0]), "seeds", 0)
        self.budgets = _int_list(raw.get("budgets"), "budgets", 1)
        if self.budgets != sorted(set(self.budgets)):
            raise StudyError(f"budgets must be increasing total env steps, got {self.budgets}")
        self.metric = raw.get("metric", "success_rate")
        if self.metric not in METRICS:
            raise StudyError(f"metric must be one of {METRICS}, got {self.metric!r}")
        self.direction = raw.get("direction", "maximize")
        if self.direction not in ("maximize", "minimize"):
            raise StudyError(f"direction must be maximize or minimize, got {self.direction!r}")
        self.search = raw.get("search") or {}
        if not isinstance(self.search, dict):
            raise StudyError(f"search must be a mapping of hyperparameter: range, got {self.search!r}")
        for name, dist in self.search.items():
            _distribution(name, dist)  # validates
        default_trials = len(self.seeds) if not self.search else None
        n_trials = raw.get("n_trials", default_trials)
        if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
            raise StudyError(f"n_trials must be an integer >= 1, got {n_trials!r}")
        self.n_trials: int = n_trials
        self.eval_episodes = _int_list([raw.get("eval_episodes", 50)], "eval_episodes", 1)[0]
        self.eval_freq = _int_list([raw.get("eval_freq", 0)], "eval_freq", 0)[0]
        env_kwargs = raw.get("env_kwargs") or {}
        if not isinstance(env_kwargs, dict):
            raise StudyError(f"env_kwargs must be a mapping, got {env_kwargs!r}")
        self.env_kwargs = [f"{k}:{v!r}" if isinstance(v, str) else f"{k}:{v}" for k, v in env_kwargs.items()]
        self.sampler_seed = _int_list([raw.get("sampler_seed", 0)], "sampler_seed", 0)[0]
        self.pruner = raw.get("pruner") or {}
        if not isinstance(self.pruner, dict) or set(self.pruner) - {"n_startup_trials", "n_warmup_steps"}:
            raise StudyError(f"pruner takes n_startup_trials and n_warmup_steps (median pruner), got {self.pruner!r}")


def _int_list(value: Any, name: str, low: int) -> list[int]:
    values = value if isinstance(value, list) else [value]
    out = []
    for v in values:
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise StudyError(f"{name} must be integers >= {low}, got {value!r}")
        out.append(v)
    if not out:
        raise StudyError(f"{name} must not be empty")
    return out


def _distribution(name: str, dist: Any) -> Any:
    """An Optuna distribution from {low, high[, log][, step]} or {choices: [...]}."""
    import optuna

    if not isinstance(dist, dict):
        raise StudyError(f"search.{name}: {{low: a, high: b[, log: true]}} or {{choices: [...]}}, got {dist!r}")
    if "choices" in dist:
        if set(dist) != {"choices"} or not isinstance(dist["choices"], list) or not dist["choices"]:
            raise StudyError(f"search.{name}: choices must be a non-empty list (alone), got {dist!r}")
        return optuna.distributions.CategoricalDistribution(dist["choices"])
    extra = set(dist) - {"low", "high", "log", "step"}
    if extra or "low" not in dist or "high" not in dist:
        raise StudyError(f"search.{name}: give low and high (and optionally log, step), got {dist!r}")
    low, high = dist["low"], dist["high"]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)) or not low < high:
        raise StudyError(f"search.{name}: low < high numbers, got low={low!r}, high={high!r}")
    log = bool(dist.get("log", False))
    if log and low <= 0:
        raise StudyError(f"search.{name}: log scale needs low > 0, got {low!r}")
    if isinstance(low, int) and isinstance(high, int) and not log and "step" not in dist:
        return optuna.distributions.IntDistribution(low, high)
    return optuna.distributions.FloatDistribution(float(low), float(high), log=log, step=dist.get("step"))


def parse_study_spec(raw: Any, source: str = "study") -> StudySpec:
    if not isinstance(raw, dict):
        raise StudyError(f"{source}: a study spec is a mapping of {', '.join(_KEYS)}")
    return StudySpec(raw, source)


def load_study_spec(path: Path | str) -> StudySpec:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise StudyError(f"cannot read study spec {path}: {e}") from e
    return parse_study_spec(raw, str(path))


def make_storage(storage: str) -> Any:
    """A journal file (a path) or an RDB (a URL with ://)."""
    import optuna

    if "://" in storage:
        return optuna.storages.RDBStorage(storage)
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(storage))


def _write_json(path: Path, doc: Any) -> None:
    from ssap_env.files import atomic_write

    text = json.dumps(doc, indent=1, default=str) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def _entry(spec: StudySpec) -> dict[str, Any]:
    raw = yaml.safe_load(spec.hyperparams.read_text())
    entry = raw.get(spec.env) or raw.get("default")
    if not isinstance(entry, dict):
        raise StudyError(f"{spec.hyperparams}: no entry for {spec.env} (nor default)")
    return dict(entry)


def _suggest_value(trial: Any, name: str, dist: Any) -> Any:
    import optuna.distributions as d

    if isinstance(dist, d.CategoricalDistribution):
        return trial.suggest_categorical(name, dist.choices)
    if isinstance(dist, d.IntDistribution):
        return trial.suggest_int(name, dist.low, dist.high, log=dist.log, step=dist.step)
    return trial.suggest_float(name, dist.low, dist.high, log=dist.log, step=dist.step)


def _objective(spec: StudySpec, out: Path, trial: Any) -> float:
    """Train every seed budget by budget (``--resume`` between budgets), report the mean metric after each."""
    from training.train import TrainOptions
    from training.train import run as train_run

    t0 = time.perf_counter()
    folder = out / "trials" / f"trial_{trial.number:04d}"
    params = {n: _suggest_value(trial, n, _distribution(n, d)) for n, d in spec.search.items()}
    seeds = [trial.suggest_categorical("seed", spec.seeds)] if not spec.search else spec.seeds
    entry = {**_entry(spec), **params}
    folder.mkdir(parents=True, exist_ok=True)
    hp = folder / "hyperparams.yml"
    text = yaml.safe_dump({spec.env: entry}, sort_keys=False)
    from ssap_env.files import atomic_write

    atomic_write(hp, lambda tmp: Path(tmp).write_text(text))
    card: dict[str, Any] = {"number": trial.number, "params": params, "seeds": seeds, "state": "RUNNING",
                            "metric": spec.metric, "budgets": {}, "runs": {}}
    value = math.nan
    for i, budget in enumerate(spec.budgets):
        per_seed = {}
        for seed in seeds:
            run = folder / f"seed_{seed}"
            options = TrainOptions(algo=spec.algo, env=spec.env, seed=seed, timesteps=budget, out=run, hyperparams=hp,
                                   eval_episodes=spec.eval_episodes, eval_freq=spec.eval_freq, progress_bar=False,
                                   residual=spec.residual, resume=bool(i), env_kwargs=tuple(spec.env_kwargs or ()))
            try:
                result = train_run(options)
            except Exception as e:
                import traceback

                card.update(state="FAIL", error=f"{type(e).__name__}: {e}", failed_argv=options.argv(),
                            traceback=traceback.format_exc().splitlines()[-12:])
                _write_json(folder / "trial.json", card)
                raise
            per_seed[seed] = float(result["evaluation"][spec.metric])
            card["runs"][str(seed)] = str(run.relative_to(out))
        value = sum(per_seed.values()) / len(per_seed)
        card["budgets"][str(budget)] = {"mean": value, "per_seed": per_seed}
        card["wall_time_s"] = round(time.perf_counter() - t0, 1)
        _write_json(folder / "trial.json", card)
        trial.report(value, budget)
        if trial.should_prune():
            import optuna

            card["state"] = "PRUNED"
            _write_json(folder / "trial.json", card)
            raise optuna.TrialPruned(f"pruned at {budget} steps ({spec.metric} {value:.4g})")
    card["state"] = "COMPLETE"
    card["value"] = value
    _write_json(folder / "trial.json", card)
    return value


def _trial_task(spec: StudySpec, out: str, storage: str, task: int) -> int:
    """A Ray task: one trial of the study, sampled from the shared storage."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    seed = spec.sampler_seed * 100_003 + task  # distinct per task: equal seeds would sample equal startup trials
    # multi-seed runs take their seed from an enqueued trial (popped atomically from the storage)
    sampler = optuna.samplers.TPESampler(seed=seed) if spec.search else optuna.samplers.RandomSampler(seed=seed)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=spec.pruner.get("n_startup_trials", 5),
                                         n_warmup_steps=spec.pruner.get("n_warmup_steps", 0))
    study = optuna.load_study(study_name=spec.name, storage=make_storage(storage), sampler=sampler, pruner=pruner)
    # a failing trial is recorded (FAIL, its error in trial.json) and the study goes on
    study.optimize(lambda t: _objective(spec, Path(out), t), n_trials=1, catch=(Exception,))
    return task


def run_study(spec: StudySpec, out: Path, *, storage: str | None = None, address: str | None = None,
              workers: int | None = None) -> dict[str, Any]:
    """Create or continue the study and run trials on Ray until ``n_trials`` have finished."""
    from baselines.sweep.run import connect, disconnect

    started = connect(address, workers)  # an unreachable --address fails here, before anything is written
    try:
        return _run_study(spec, out, storage)
    finally:
        if started:
            disconnect()


def _run_study(spec: StudySpec, out: Path, storage: str | None) -> dict[str, Any]:
    import optuna
    import ray

    out.mkdir(parents=True, exist_ok=True)
    storage = storage or str(out / "study.journal")
    study = optuna.create_study(study_name=spec.name, storage=make_storage(storage), direction=spec.direction,
                                load_if_exists=True)
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        # one driver per study: a trial still RUNNING was left by an interrupted invocation
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    todo = spec.n_trials - len(study.get_trials(deepcopy=False, states=finished))
    if not spec.search:  # one trial per seed not yet trained (a grid sampler could hand a seed to two workers)
        states = (*finished, optuna.trial.TrialState.WAITING)
        have = {t.params.get("seed", t.system_attrs.get("fixed_params", {}).get("seed"))
                for t in study.get_trials(deepcopy=False, states=states)}
        for s in spec.seeds:
            if s not in have:
                study.enqueue_trial({"seed": s})
        todo = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,)))
    _write_json(out / "study.json", {"name": spec.name, "storage": storage, "spec": spec.raw})
    runtime_env = {"env_vars": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}}
    remote = ray.remote(num_cpus=1, max_retries=2)(_trial_task).options(runtime_env=runtime_env)
    first = len(study.trials)
    pending = [remote.remote(spec, str(out), storage, first + k) for k in range(max(0, todo))]
    from tqdm import tqdm

    with tqdm(total=len(pending), unit="trial", desc=spec.name) as bar:  # trials finished anywhere in the cluster
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            ray.get(ready)
            bar.update(len(ready))
    return summarize(spec, out, storage)


def summarize(spec: StudySpec, out: Path, storage: str) -> dict[str, Any]:
    """summary.md / summary.json, the budget plot and best/ (the best trial's best seed)."""
    import optuna

    study = optuna.load_study(study_name=spec.name, storage=make_storage(storage))
    rows = []
    for t in study.trials:
        rows.append({"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
                     "intermediate": {str(k): v for k, v in sorted(t.intermediate_values.items())},
                     "duration_s": t.duration.total_seconds() if t.duration else None})
    best = None
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if complete:
        bt = study.best_trial
        card = json.loads((out / "trials" / f"trial_{bt.number:04d}" / "trial.json").read_text())
        last = card["budgets"][str(spec.budgets[-1])]["per_seed"]
        pick = max if spec.direction == "maximize" else min
        seed = pick(last, key=lambda s: last[s])
        src = out / card["runs"][str(seed)]
        dst = out / "best"
        tmp = out / ".best.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for name in ("model.zip", "vecnormalize.pkl", "card.json"):
            if (src / name).exists():
                shutil.copy2(src / name, tmp / name)
        _write_json(tmp / "trial.json", card)
        shutil.rmtree(dst, ignore_errors=True)
        os.replace(tmp, dst)
        best = {"trial": bt.number, "value": bt.value, "params": bt.params, "seed": seed, "from": str(src)}
    doc = {"name": spec.name, "storage": storage, "metric": spec.metric, "direction": spec.direction,
           "budgets": spec.budgets, "best": best, "trials": rows}
    _write_json(out / "summary.json", doc)
    head = ["trial", "state", spec.metric, *[f"@{b}" for b in spec.budgets], "params", "duration (s)"]
    lines = [f"# Study {spec.name}", "", f"{spec.algo.upper()} on {spec.env}; {spec.metric} of the final evaluation "
             f"({spec.eval_episodes} episodes), mean over seeds {spec.seeds} at each budget (env steps).",
             f"Best: trial {best['trial']}, seed {best['seed']} ({spec.metric} {best['value']:.4g}) -> best/"
             if best else "No completed trial.", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        inter = [r["intermediate"].get(str(b)) for b in spec.budgets]  # type: ignore[attr-defined]
        cells = [r["number"], r["state"], r["value"], *inter, json.dumps(r["params"]), r["duration_s"]]
        lines.append("| " + " | ".join("-" if c is None else f"{c:.4g}" if isinstance(c, float) else str(c)
                                       for c in cells) + " |")
    md = "\n".join(lines) + "\n"
    from ssap_env.files import atomic_write

    atomic_write(out / "summary.md", lambda tmp: Path(tmp).write_text(md))
    _plot(spec, rows, out)
    return doc


def _plot(spec: StudySpec, rows: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssap_env.files import atomic_write

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rows:
        pts = sorted((int(k), v) for k, v in r["intermediate"].items())
        if pts:
            ax.plot(*zip(*pts, strict=True), "o-" if r["state"] == "COMPLETE" else "x--", label=f"trial {r['number']}"
                    f" ({r['state'].lower()})")
    ax.set_xlabel("budget (env steps)")
    ax.set_ylabel(f"{spec.metric} (mean over seeds)")
    ax.set_title(f"study {spec.name}")
    ax.grid(alpha=0.3)
    if len(rows) <= 12:
        ax.legend(fontsize=7)
    path = out / f"study_{spec.name}_budget.png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=80, bbox_inches="tight"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="python -m training.study", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", type=Path, help="study spec (YAML)")
    p.add_argument("--out", type=Path, required=True, help="study folder")
    p.add_argument("--storage", default=None,
                   help="Optuna storage: an RDB URL (default: the journal file OUT/study.journal)")
    p.add_argument("--address", default=None, help="join this Ray cluster (default: an in-process local one)")
    p.add_argument("--workers", type=int, default=None, help="CPUs of the local cluster (trials in parallel)")
    args = p.parse_args(argv)
    spec = load_study_spec(args.spec)
    doc = run_study(spec, args.out, storage=args.storage, address=args.address, workers=args.workers)
    print((args.out / "summary.md").read_text())
    return doc


if __name__ == "__main__":
    try:
        main()
    except (StudyError, RuntimeError) as e:  # RuntimeError: baselines.sweep.SweepError (e.g. --address)
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
