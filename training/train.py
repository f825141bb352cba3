"""Train PPO or SAC (pure or residual) on an ssap env and write a run folder.

Usage::

    python -m training.train --algo ppo --env UnderactuatedPointing-v0 --seed 0 --out runs/ppo
    python -m training.train --algo sac --out runs/sac --timesteps 1000000
    python -m training.train --algo ppo --residual --out runs/residual_ppo
    python -m training.train --algo ppo --out runs/ppo --timesteps 20000000 --resume   # continue a run
    python -m training.train --algo ppo --out runs/ppo_ft --init-from ppo --env-kwargs success_angle_deg:0.5

Hyperparameters come from ``training/hyperparams/{algo}.yml`` (``residual_{algo}.yml``
with ``--residual``), or ``--hyperparams PATH``: rl-baselines3-zoo's format, keyed by
env id (``default`` as fallback), read with ``yaml.safe_load``; strings such as
``policy_kwargs: "dict(net_arch=[64, 64])"`` are parsed by a restricted literal
parser, never ``eval``. The same files work with
``python -m rl_zoo3.train --algo ppo --env UnderactuatedPointing-v0 --gym-packages ssap_env
--conf-file training/hyperparams/ppo.yml``. A residual entry names its wrapper as the
zoo does (``vec_env_wrapper: training.residual.ResidualVecEnvWrapper``, optionally with
``{residual_scale: ...}``), which makes the run residual; ``--residual`` picks the residual
file by default (and adds the wrapper with its default scale if the chosen entry lacks it).

Env keywords: the registered id's, then the entry's ``env_kwargs``, then
``--env-kwargs key:value ...`` (literals; e.g. ``time_limit:600 action_mode:torque``).
Episodes are truncated at ``time_limit / control_period`` steps.

Run folder ``--out``: ``model.zip``, ``vecnormalize.pkl`` (when normalizing),
``card.json`` (command, the commit read when training started and whether the tree was
dirty, seed, timesteps, wall time, env, hyperparameters, final evaluation, throughput),
``setup.json`` (what ``--resume`` must not change), ``invocations.json`` (each
invocation's first step and commit), ``best/`` (best evaluation's model, statistics and
card), ``checkpoints/`` (:mod:`training.checkpoints`; ``--resume`` continues from the
newest valid one up to ``--timesteps`` in total, skipping corrupt or incomplete ones with
a warning, and says so when the run is already complete), ``logs/`` (CSV, and TensorBoard
with the ``tb`` extra) and ``evaluations.npz``. Evaluations use a fixed seeded set of
starts (``--eval-seed``, ``--eval-episodes``), the same at every evaluation; SB3's
``EvalCallback`` logs the success rate (``is_success``), mean reward and episode length,
and keeps the best model. By default 20 evaluations of 100 episodes, fewer for short runs
(:func:`_evaluation_plan`).

``main`` runs :func:`plan_run` (checks, before anything heavy), :func:`build` (envs and
model), :func:`learn` and :func:`write_card`.

``--init-from RUN_OR_AGENT`` starts a new run (a fresh ``--out``, step count from 0) from
another model: a run folder, its ``best/`` or a shipped agent name (``training/agents/``).
The policy's weights (network and ``log_std``) and the VecNormalize statistics are copied;
the algorithm's settings (learning rate, clip range, ...) and the optimizer start fresh from
the hyperparameter entry, and the env keywords may differ (e.g. a tighter success
criterion). The source must have the same algorithm, pure/residual kind, network,
normalization and action space, and the same observation space or that one with entries appended
(``observation_extras``: the new inputs' first-layer weights start at zero and their statistics at
mean 0, variance 1, so the widened agent starts as the source). ``--init-log-std X`` then overwrites the
copied ``log_std`` (less exploration noise for fine-tuning); a PPO run with ``use_sde`` (state-dependent
exploration, one log_std per latent feature and action) may start from a source without it, its log_std
then set by ``--init-log-std``. The card records both under
``init_from``. ``--critic-warmup N`` (with ``--init-from``) keeps the copied actor frozen
for the first N steps while the critics (and SAC's entropy coefficient; PPO: the value net) learn:
a fine-tune on a changed reward or episode end (e.g. ``hold_time``), or from a behaviour clone
whose PPO value net was never trained, then starts the actor's updates from critics that value
the new task, not the old one (:class:`training.callbacks.FrozenActor`). ``--freeze-stats``
keeps the copied observation statistics fixed (by default they keep adapting to the states the
new run visits, which moves the actor's inputs under it). ``--freeze-stats-at N`` stops them
adapting after N env steps, with or without ``--init-from`` (a from-scratch run whose statistics should
settle first); the card records when they stopped (:class:`training.callbacks.FreezeStats`).

New residual models start with a zeroed actor output (``training.residual.zero_init_actor``),
i.e. exactly at the analytic policy. The closing throughput line reports training FPS
and the share of wall time spent in env stepping (``SB3VecEnv.step_wait``), also in the card.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ssap_env.files import atomic_write, atomic_write_text
from training.checkpoints import last_checkpoint
from training.config import HYPERPARAMS_DIR, ConfigError, Prepared, load_hyperparams, parse_env_kwargs, prepare

__all__ = ["ALGOS", "Built", "Plan", "TrainOptions", "build", "learn", "main", "parse_args", "plan_run", "run",
           "write_card"]

ALGOS = ("ppo", "sac")
DEFAULT_EVAL_SEED = 1_000_003  # far from the training seeds: evaluation starts are held out
_MAX_EVAL_COPIES = 256
_EVAL_BUDGET = 1 / 3  # default evaluations step at most this fraction of the training's env steps


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m training.train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", required=True, help=f"one of {', '.join(ALGOS)}")
    p.add_argument("--env", default="UnderactuatedPointing-v0", help="registered ssap env id")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the entry's n_timesteps)")
    p.add_argument("--out", required=True, type=Path, help="run folder")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE", help="env keyword overrides")
    p.add_argument("--hyperparams", type=Path, default=None, help="zoo-style YAML file")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--residual", action="store_true", help="residual agent: action added to the analytic policy's")
    p.add_argument("--init-from", default=None, metavar="RUN_OR_AGENT",
                   help="new run starting from this run folder's (or shipped agent's) weights and statistics")
    p.add_argument("--init-log-std", type=float, default=None, metavar="X",
                   help="with --init-from: set the policy's log_std to X after copying the weights (PPO)")
    p.add_argument("--critic-warmup", type=int, default=None, metavar="N",
                   help="with --init-from: keep the actor frozen for the first N steps (the critics, or PPO's "
                        "value net, learn)")
    p.add_argument("--freeze-stats", action="store_true",
                   help="with --init-from: keep the copied VecNormalize statistics fixed (default: they adapt)")
    p.add_argument("--freeze-stats-at", type=int, default=None, metavar="N",
                   help="the VecNormalize statistics stop adapting after N env steps (with or without --init-from; "
                        "--freeze-stats keeps copied statistics fixed from the start)")
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="episodes per evaluation, fixed starts (default 100, fewer for short runs)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="env steps between evaluations (default: 1/20 of --timesteps, fewer evaluations for short "
                        "runs; 0: final evaluation only)")
    p.add_argument("--eval-seed", type=int, default=DEFAULT_EVAL_SEED)
    p.add_argument("--eval-env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="env keyword overrides for the evaluations only, on top of --env-kwargs (e.g. "
                        "initial_state:paper when training also starts near the target)")
    p.add_argument("--checkpoint-freq", type=int, default=None,
                   help="env steps between checkpoints (default: 1/10 of --timesteps; one is always saved at the end)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (1 is fastest for small MLPs on 2 cores)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (1: log tables)")
    return p.parse_args(argv)


@dataclass(frozen=True)
class TrainOptions:
    """The options of ``python -m training.train``, typed: what :func:`run` takes (``training.study`` calls it).

    Each field is the flag of the same name (``env_kwargs``: ``KEY:VALUE`` strings; ``progress_bar=False`` is
    ``--no-progress-bar``); :meth:`argv` is the equivalent command line, which the run's card records.
    """

    algo: str
    out: Path
    env: str = "UnderactuatedPointing-v0"
    seed: int = 0
    timesteps: int | None = None
    env_kwargs: tuple[str, ...] = ()
    hyperparams: Path | None = None
    resume: bool = False
    residual: bool = False
    init_from: str | None = None
    init_log_std: float | None = None
    critic_warmup: int | None = None
    freeze_stats: bool = False
    freeze_stats_at: int | None = None
    eval_episodes: int | None = None
    eval_freq: int | None = None
    eval_seed: int = DEFAULT_EVAL_SEED
    eval_env_kwargs: tuple[str, ...] = ()
    checkpoint_freq: int | None = None
    torch_threads: int = 1
    device: str = "cpu"
    progress_bar: bool = True
    verbose: int = 0

    def argv(self) -> list[str]:
        """The command line of these options (flags left at their defaults are left out)."""
        out = ["--algo", self.algo, "--env", self.env, "--seed", str(self.seed), "--out", str(self.out)]
        for flag, value in (("--timesteps", self.timesteps), ("--hyperparams", self.hyperparams),
                            ("--init-from", self.init_from), ("--init-log-std", self.init_log_std),
                            ("--critic-warmup", self.critic_warmup), ("--freeze-stats-at", self.freeze_stats_at),
                            ("--eval-episodes", self.eval_episodes), ("--eval-freq", self.eval_freq),
                            ("--checkpoint-freq", self.checkpoint_freq)):
            if value is not None:
                out += [flag, str(value)]
        if self.eval_seed != DEFAULT_EVAL_SEED:
            out += ["--eval-seed", str(self.eval_seed)]
        if self.torch_threads != 1:
            out += ["--torch-threads", str(self.torch_threads)]
        if self.device != "cpu":
            out += ["--device", self.device]
        if self.verbose:
            out += ["--verbose", str(self.verbose)]
        out += ["--resume"] * self.resume + ["--residual"] * self.residual + ["--freeze-stats"] * self.freeze_stats
        out += [] if self.progress_bar else ["--no-progress-bar"]
        if self.env_kwargs:
            out += ["--env-kwargs", *self.env_kwargs]
        if self.eval_env_kwargs:
            out += ["--eval-env-kwargs", *self.eval_env_kwargs]
        return out


def run(options: TrainOptions) -> dict[str, Any]:
    """Train as ``python -m training.train`` with ``options`` would; returns the card."""
    return main(options.argv())


def _git_commit() -> tuple[str, bool | None]:
    """HEAD and whether the work tree has changes ("unknown", None outside a git checkout)."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True,
                               check=True, timeout=10).stdout.strip() != ""
        return commit, dirty
    except (OSError, subprocess.SubprocessError):
        return "unknown", None


def _logger(folder: Path, start: int, verbose: int) -> Any:
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format

    folder.mkdir(parents=True, exist_ok=True)
    # One CSV per invocation so a resumed run does not overwrite the earlier curve.
    formats: list[Any] = [CSVOutputFormat(str(folder / f"progress_{start}.csv"))]
    try:
        import torch.utils.tensorboard  # noqa: F401  (needs the tensorboard package)

        formats.append(make_output_format("tensorboard", str(folder)))
    except ImportError:
        print("TensorBoard logs skipped: tensorboard is not installed (pip install 'ssap[tb]'); CSV logs in "
              f"{folder}", file=sys.stderr)
    if verbose:
        formats.append(make_output_format("stdout", str(folder)))
    return Logger(str(folder), formats)


def _versions() -> dict[str, str]:
    import numpy
    import stable_baselines3
    import torch

    import ssap_env

    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "numpy": numpy.__version__, "ssap_env": ssap_env.__version__}


@dataclass
class Plan:
    """What a run will do, checked before anything heavy is imported or built."""

    algo: str
    hp_path: Path
    entry: dict[str, Any]
    prep: Prepared
    env_kwargs: dict[str, Any]
    #: the evaluation env's keywords: env_kwargs with the --eval-env-kwargs overrides
    eval_env_kwargs: dict[str, Any]
    total: int
    eval_episodes: int
    eval_freq: int
    checkpoint_freq: int
    setup: dict[str, Any]
    resume_from: tuple[Path, dict[str, Any]] | None
    init: dict[str, Any] | None
    scaled_evaluations: bool

    @property
    def start(self) -> int:
        """The step this invocation starts from (the resumed checkpoint's, else 0)."""
        return 0 if self.resume_from is None else int(self.resume_from[1]["num_timesteps"])


def _evaluation_plan(total: int, episode_steps: int, episodes: int | None, freq: int | None) -> tuple[int, int]:
    """``--eval-episodes`` and ``--eval-freq``, defaults filled in.

    By default 20 evaluations of 100 episodes, scaled down (to 10 episodes, then fewer
    evaluations) so that they step at most ``_EVAL_BUDGET`` times the training's env
    steps, counting each episode at its full length: a short run is not mostly evaluation.
    """
    budget = total * _EVAL_BUDGET
    if episodes is None:
        episodes = int(min(100, max(10, budget // (20 * episode_steps))))
    if freq is None:
        n_evals = int(min(20, budget // (episodes * episode_steps)))
        freq = max(total // n_evals, 1) if n_evals else 0
    return episodes, freq


def plan_run(args: argparse.Namespace) -> Plan:
    """Check the arguments, the hyperparameters and a resumed run's folder; ConfigError says what is wrong."""
    algo = args.algo.lower()
    if algo not in ALGOS:
        raise ConfigError(f"unknown --algo {args.algo!r}: choose one of {', '.join(ALGOS)}")

    import ssap_env
    from ssap_env.env import DEFAULT_CONTROL_PERIOD, DEFAULT_TIME_LIMIT

    if args.env not in ssap_env.ENV_IDS:
        raise ConfigError(f"unknown --env {args.env!r}: choose one of {', '.join(ssap_env.ENV_IDS)}")
    hp_path = args.hyperparams or HYPERPARAMS_DIR / f"{'residual_' if args.residual else ''}{algo}.yml"
    entry = load_hyperparams(hp_path, args.env)
    prep = prepare(entry)
    if args.residual and prep.residual is None:
        prep.residual = {}
    env_kwargs = {**ssap_env.ENV_IDS[args.env], **prep.env_kwargs, **parse_env_kwargs(args.env_kwargs)}
    eval_overrides = parse_env_kwargs(args.eval_env_kwargs)
    eval_env_kwargs = {**env_kwargs, **eval_overrides}
    total = prep.n_timesteps if args.timesteps is None else args.timesteps
    checkpoint_freq = max(total // 10, 1) if args.checkpoint_freq is None else args.checkpoint_freq
    for name, value, least in (("--timesteps", total, 1), ("--eval-episodes", args.eval_episodes, 1),
                               ("--checkpoint-freq", checkpoint_freq, 1), ("--eval-freq", args.eval_freq, 0)):
        if value is not None and value < least:
            raise ConfigError(f"{name} must be an integer >= {least}, got {value}")
    try:  # the longest episode, for the evaluation plan (bad values are named when the envs are built)
        episode_steps = max(1, math.ceil(float(env_kwargs.get("time_limit", DEFAULT_TIME_LIMIT))
                                         / float(env_kwargs.get("control_period", DEFAULT_CONTROL_PERIOD)) - 1e-9))
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        episode_steps = math.ceil(DEFAULT_TIME_LIMIT / DEFAULT_CONTROL_PERIOD)

    out: Path = args.out
    ckpt_dir = out / "checkpoints"
    if not args.resume and ((out / "model.zip").exists() or ckpt_dir.exists()):
        raise ConfigError(f"{out} already holds a run: pass --resume to continue it or choose another --out")
    saved = json.loads((out / "setup.json").read_text()) if args.resume and (out / "setup.json").exists() else None
    eval_episodes = args.eval_episodes
    if eval_episodes is None and saved is not None:  # the default scales with --timesteps: keep the first run's
        eval_episodes = saved.get("eval_episodes")
    eval_episodes, eval_freq = _evaluation_plan(total, episode_steps, eval_episodes, args.eval_freq)
    # What a resumed invocation must share with the first one (SB3 restores the model's own settings anyway).
    setup = {"algo": algo, "env_id": args.env, "env_kwargs": env_kwargs, "residual_kwargs": prep.residual,
             "hyperparams": entry, "seed": args.seed, "eval_seed": args.eval_seed, "eval_episodes": eval_episodes}
    if eval_overrides:  # absent otherwise: older runs' setup.json stays comparable
        setup["eval_env_kwargs"] = eval_overrides
    if args.init_from is not None:  # absent otherwise: older runs' setup.json stays comparable
        setup["init_from"] = {"source": str(args.init_from), "log_std": args.init_log_std}
        if args.critic_warmup is not None:  # absent otherwise, as above
            setup["init_from"]["critic_warmup"] = args.critic_warmup
        if args.freeze_stats:  # absent otherwise, as above
            setup["init_from"]["freeze_stats"] = True
    if args.freeze_stats_at is not None:  # absent otherwise, as above
        setup["freeze_stats_at"] = args.freeze_stats_at
    setup = json.loads(json.dumps(setup, default=str))  # as it reads back from disk
    resume_from = None
    if args.resume:
        resume_from = last_checkpoint(ckpt_dir)
        if resume_from is None:
            skipped = len(list(ckpt_dir.glob("ckpt_*_steps.zip"))) if ckpt_dir.exists() else 0
            raise ConfigError(f"--resume: no complete checkpoint in {ckpt_dir}"
                              + (f" ({skipped} corrupt or incomplete, skipped: see the warnings)" if skipped else ""))
        saved = setup if saved is None else saved
        if args.init_from is None and "init_from" in saved:  # the checkpoint holds the weights: no need to repeat it
            setup["init_from"] = saved["init_from"]
        changed = sorted(k for k in setup if setup[k] != saved.get(k))
        if changed:
            raise ConfigError(f"--resume: {', '.join(changed)} differ from the run in {out} "
                              f"({'; '.join(f'{k}: {saved.get(k)!r}' for k in changed)})")
    init = None
    if args.init_from is not None and resume_from is None:  # resuming: the checkpoint holds the weights
        init = _init_source(args.init_from, algo, prep)
    elif args.init_log_std is not None and args.init_from is None:
        raise ConfigError("--init-log-std needs --init-from")
    if args.freeze_stats and args.init_from is None:
        raise ConfigError("--freeze-stats needs --init-from (statistics to keep)")
    if args.freeze_stats and prep.normalize is None:
        raise ConfigError("--freeze-stats: the hyperparameters do not normalize (no statistics to keep)")
    if args.freeze_stats_at is not None:
        if args.freeze_stats:
            raise ConfigError("--freeze-stats-at and --freeze-stats: give one (--freeze-stats keeps copied statistics "
                              "fixed from the start)")
        if args.freeze_stats_at < 0:
            raise ConfigError(f"--freeze-stats-at must be an integer >= 0 (env steps), got {args.freeze_stats_at}")
        if prep.normalize is None:
            raise ConfigError("--freeze-stats-at: the hyperparameters do not normalize (no statistics to freeze)")
    if args.critic_warmup is not None:
        if args.init_from is None:
            raise ConfigError("--critic-warmup needs --init-from (a trained actor to keep frozen)")
        if args.critic_warmup < 0:
            raise ConfigError(f"--critic-warmup must be an integer >= 0, got {args.critic_warmup}")
    return Plan(algo=algo, hp_path=hp_path, entry=entry, prep=prep, env_kwargs=env_kwargs,
                eval_env_kwargs=eval_env_kwargs, total=total, eval_episodes=eval_episodes, eval_freq=eval_freq,
                checkpoint_freq=checkpoint_freq, setup=setup,
                resume_from=resume_from, init=init,
                scaled_evaluations=(args.eval_episodes, args.eval_freq) == (None, None)
                and (eval_episodes, eval_freq) != (100, max(total // 20, 1)))


@dataclass
class Built:
    """The model and its envs, ready to learn."""

    model: Any
    env: Any
    base: Any  # the innermost timed env (env stepping time)
    eval_env: Any
    wall_before: float  # training wall time of the earlier invocations (resumed run)
    init_from: dict[str, Any] | None


def build(plan: Plan, args: argparse.Namespace) -> Built:
    """Seed, build the training and evaluation envs, and make, resume or initialize the model."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.utils import set_random_seed

    from training.envs import make_vec_env

    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    algos: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
    algo_cls = algos[plan.algo]
    prep, resume_from, init = plan.prep, plan.resume_from, plan.init
    stats = None
    if resume_from is not None and prep.normalize is not None:
        if "vecnormalize" not in resume_from[1]["files"]:
            raise ConfigError(f"--resume: checkpoint {resume_from[0]} has no VecNormalize statistics")
        stats = resume_from[0].parent / resume_from[1]["files"]["vecnormalize"]
    if init is not None and prep.normalize is not None:
        stats = init["stats"]
    try:
        env, base = make_vec_env(prep.n_envs, args.seed, plan.env_kwargs, prep.residual, prep.normalize, stats=stats)
        eval_env, _ = make_vec_env(min(plan.eval_episodes, _MAX_EVAL_COPIES), args.eval_seed, plan.eval_env_kwargs,
                                   prep.residual, prep.normalize, evaluation=True)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"cannot build env {args.env} with env kwargs {plan.env_kwargs} (evaluation: "
                          f"{plan.eval_env_kwargs}): {e}") from e
    if init is not None and stats is not None:
        # the copied statistics keep adapting, unless --freeze-stats (a resumed run keeps its checkpoint's setting)
        env.training = not args.freeze_stats  # type: ignore[attr-defined]

    wall_before = 0.0
    out: Path = args.out
    init_from = plan.setup.get("init_from")  # resumed: the first invocation's (its card has the details, when written)
    if resume_from is not None and (out / "card.json").exists():
        init_from = json.loads((out / "card.json").read_text()).get("init_from") or init_from
    if resume_from is None:
        try:
            model = algo_cls(prep.policy, env, seed=args.seed, device=args.device, verbose=args.verbose,
                             **prep.model_kwargs)
        except TypeError as e:
            raise ConfigError(f"{plan.hp_path}: bad hyperparameter for {plan.algo.upper()}: {e}") from e
        if prep.residual is not None and init is None:
            from training.residual import zero_init_actor

            zero_init_actor(model)  # start exactly at the analytic policy
        if init is not None:
            init_from = _copy_weights(init, model, args.init_from, args.init_log_std, args.critic_warmup,
                                      args.freeze_stats)
    else:
        ckpt, meta = resume_from
        model = algo_cls.load(str(ckpt), env=env, device=args.device, verbose=args.verbose)
        model.set_random_seed(args.seed + int(meta["num_timesteps"]))  # fresh randomness, not a replay of the start
        if plan.algo == "sac" and "replay_buffer" in meta["files"]:
            model.load_replay_buffer(str(ckpt.parent / meta["files"]["replay_buffer"]))  # type: ignore[attr-defined]
        elif plan.algo == "sac":  # an older checkpoint (the newest was unusable): its buffer was pruned
            warnings.warn(f"resuming SAC from {ckpt} without a replay buffer (only the newest checkpoint keeps "
                          "one): it refills from empty", RuntimeWarning, stacklevel=2)
        wall_before = float(meta["wall_time_s"])
    return Built(model=model, env=env, base=base, eval_env=eval_env, wall_before=wall_before, init_from=init_from)


def learn(plan: Plan, built: Built, args: argparse.Namespace, t_start: float) -> dict[str, Any]:
    """Train up to ``plan.total`` steps with evaluations and checkpoints, save the model, evaluate it.

    Returns the figures the card needs (final and best evaluation, throughput).
    """
    from training.callbacks import (
        FreezeStats,
        FrozenActor,
        ResumableCheckpoint,
        ResumableEval,
        TorchThreads,
        evaluate,
        progress_callback,
    )

    model, out, start = built.model, Path(args.out), plan.start
    n_envs = plan.prep.n_envs
    model.set_logger(_logger(out / "logs", start, args.verbose))
    eval_cb = ResumableEval(built.eval_env, best_dir=out / "best", log_dir=out,
                            history_until=None if plan.resume_from is None else start,
                            clock=lambda: built.wall_before + time.perf_counter() - t_start,
                            n_eval_episodes=plan.eval_episodes,
                            eval_freq=max(plan.eval_freq // n_envs, 1) if plan.eval_freq else 0,
                            deterministic=True, verbose=args.verbose, warn=False)
    ckpt_cb = ResumableCheckpoint(max(plan.checkpoint_freq // n_envs, 1), out / "checkpoints", built.wall_before,
                                  t_start, save_replay_buffer=plan.algo == "sac", verbose=args.verbose)
    callbacks = [TorchThreads(args.torch_threads), eval_cb, ckpt_cb]
    if args.critic_warmup:
        callbacks.insert(0, FrozenActor(args.critic_warmup))
    freeze_cb = None if args.freeze_stats_at is None else FreezeStats(args.freeze_stats_at)
    callbacks += [] if freeze_cb is None else [freeze_cb]
    callbacks += [] if args.no_progress_bar else [progress_callback()]

    t_learn = time.perf_counter()
    try:
        if plan.total > start:
            model.learn(plan.total - start, callback=callbacks, reset_num_timesteps=plan.resume_from is None,
                        tb_log_name=plan.algo)
    finally:
        model.logger.close()  # the CSV (and TensorBoard) files: closed even if learn() raises
    learn_time = time.perf_counter() - t_learn
    trained = model.num_timesteps - start

    atomic_write(out / "model.zip", model.save)  # a kill mid-save must not leave a truncated model
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        atomic_write(out / "vecnormalize.pkl", vec_normalize.save)
    if trained > 0:  # learn() ran, so the callback is initialized
        ckpt_cb.save_now()  # the last checkpoint is the final state: --resume with more --timesteps continues it
    return {"evaluation": evaluate(model, built.eval_env, plan.eval_episodes),
            "best_evaluation": eval_cb.best_figures(),
            "time_to_solve": eval_cb.time_to_solve,
            # the step the statistics stopped adapting in this invocation (None: not reached; a run resumed past
            # --freeze-stats-at: the step it resumed from)
            "stats_frozen_at": None if freeze_cb is None else freeze_cb.frozen_at,
            "throughput": _throughput(trained, learn_time, built.base.step_time, eval_cb.eval_time, built.env,
                                      plan.prep.residual is not None)}


def write_card(plan: Plan, built: Built, figures: dict[str, Any], args: argparse.Namespace, argv: list[str],
               invocations: list[dict[str, Any]], t_start: float) -> dict[str, Any]:
    """Write ``card.json`` (and ``best/card.json``); returns the card.

    ``git_commit`` and ``git_dirty`` are the code that started the run (its first
    invocation, read before training); ``invocations`` lists every invocation's.
    """
    out: Path = args.out
    first = invocations[0] if invocations and invocations[0]["from_step"] == 0 else None
    card: dict[str, Any] = {
        "command": "python -m training.train " + shlex.join(argv),
        "git_commit": "unknown" if first is None else first["git_commit"],
        "git_dirty": None if first is None else first["git_dirty"],
        "git_commit_read": "when training started (the first invocation, before learning)",
        "invocations": invocations,
        "algo": plan.algo,
        "residual": plan.prep.residual is not None,
        "residual_kwargs": plan.prep.residual,
        "env_id": args.env,
        "env_kwargs": plan.env_kwargs,
        "seed": args.seed,
        "timesteps": plan.total,
        "num_timesteps": int(built.model.num_timesteps),
        "wall_time_s": round(built.wall_before + time.perf_counter() - t_start, 2),
        "resumed_from": None if plan.resume_from is None else plan.resume_from[0].name,
        "init_from": built.init_from,
        **({} if args.freeze_stats_at is None else {"freeze_stats_at": {
            "steps": args.freeze_stats_at, "frozen_at_step": figures["stats_frozen_at"]}}),
        "hyperparams_file": _relative(plan.hp_path),
        "hyperparams": plan.entry,
        "normalize": plan.prep.normalize is not None,
        "torch_threads": args.torch_threads,
        # the env kernel's cores: "auto" measures serial against parallel as it runs (ssap_env.threads), and
        # which kernel the training env ran at the end and why (its measured costs, its switches)
        "env_threads": os.environ.get("SSAP_THREADS", "auto"),
        "env_kernel": _kernel_choice(built.base),
        "evaluation": {"seed": args.eval_seed, **figures["evaluation"]},
        "best_evaluation": figures["best_evaluation"],
        # the first evaluation at >= 99 % success (the env's own criterion, --eval-episodes fixed starts); None: never
        "time_to_solve": figures["time_to_solve"],
        "throughput": figures["throughput"],
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    _write_json(out / "card.json", card)
    if (out / "best" / "best_model.zip").exists():
        best = figures["best_evaluation"] or {}
        _write_json(out / "best" / "card.json", {**card, "selected": "best evaluation",
                                                 "num_timesteps": best.get("num_timesteps"),
                                                 "evaluation": {"seed": args.eval_seed, **best}})
    return card


def _record_invocation(out: Path, start: int, argv: list[str], commit: tuple[str, bool | None]
                       ) -> list[dict[str, Any]]:
    """Append this invocation (its first step, the commit read at its start) to ``invocations.json``."""
    path = out / "invocations.json"
    try:
        earlier = json.loads(path.read_text()) if path.exists() else []
    except (OSError, ValueError):
        earlier = []
    # a resumed run drops the invocations whose steps it retrains
    kept = [i for i in earlier if isinstance(i, dict) and int(i.get("from_step", -1)) < start]
    entry = {"from_step": start, "git_commit": commit[0], "git_dirty": commit[1],
             "command": "python -m training.train " + shlex.join(argv)}
    invocations = [*kept, entry]
    _write_json(path, invocations)
    return invocations


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the command; returns the card (also written to ``--out/card.json``). Bad input raises ConfigError."""
    t_start = time.perf_counter()
    commit = _git_commit()  # the code that trains: read before training, not after
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    plan = plan_run(args)
    out: Path = args.out
    if plan.start >= plan.total and (out / "card.json").exists():
        print(f"{out}: already complete ({plan.start} steps >= --timesteps {plan.total}); nothing to do. "
              "Pass a larger --timesteps with --resume to train on.")
        card: dict[str, Any] = json.loads((out / "card.json").read_text())
        return card
    if plan.scaled_evaluations:
        print(f"evaluations scaled down for a short run: {plan.eval_episodes} episodes "
              + (f"every {plan.eval_freq} steps" if plan.eval_freq else "at the end only")
              + " (--eval-episodes, --eval-freq to choose)")
    if plan.resume_from is not None:
        print(f"resuming {out} from {plan.resume_from[0].name} ({plan.start} of {plan.total} steps)")
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / "setup.json", plan.setup)
    invocations = _record_invocation(out, plan.start, argv, commit)
    built = build(plan, args)
    figures = learn(plan, built, args, t_start)
    card = write_card(plan, built, figures, args, argv, invocations, t_start)
    built.env.close()
    built.eval_env.close()
    _print_report(out, card)
    return card


def _init_source(source: str, algo: str, prep: Any) -> dict[str, Any]:
    """Load and check the model ``--init-from`` names (before any env is built)."""
    from training.loading import load_agent

    try:
        agent = load_agent(source)
    except (FileNotFoundError, ValueError) as e:
        raise ConfigError(f"--init-from {source!r}: {e}") from e
    card = agent.card
    if str(card.get("algo", "")).lower() != algo:
        raise ConfigError(f"--init-from {source!r}: a {str(card.get('algo')).upper()} model, not {algo.upper()}")
    if bool(card.get("residual")) != (prep.residual is not None):
        kind = {True: "residual", False: "pure"}
        raise ConfigError(f"--init-from {source!r}: a {kind[bool(card.get('residual'))]} agent, this run is "
                          f"{kind[prep.residual is not None]}")
    if (agent.vec_normalize is not None) != (prep.normalize is not None):
        raise ConfigError(f"--init-from {source!r}: normalization differs (source "
                          f"{'has' if agent.vec_normalize is not None else 'has no'} VecNormalize statistics, "
                          f"the hyperparameters {'do' if prep.normalize is not None else 'do not'} normalize)")
    assert agent.folder is not None
    return {"agent": agent, "stats": agent.folder / "vecnormalize.pkl" if agent.vec_normalize is not None else None}


def _copy_weights(init: dict[str, Any], model: Any, source: str, log_std: float | None,
                  critic_warmup: int | None = None, freeze_stats: bool = False) -> dict[str, Any]:
    """Copy the source policy into ``model`` (checking spaces and network); the card's ``init_from``."""
    import torch

    from training.envs import appended_entries

    src = init["agent"].model
    if src.action_space != model.action_space:
        raise ConfigError(f"--init-from {source!r}: action_space {src.action_space} differs from the env's "
                          f"{model.action_space}")
    added = appended_entries(src.observation_space, model.observation_space)
    if added < 0:
        raise ConfigError(f"--init-from {source!r}: observation_space (shape {src.observation_space.shape}) differs "
                          f"from the env's (shape {model.observation_space.shape}) other than by entries appended at "
                          "its end")
    weights = src.policy.state_dict()
    own = model.policy.state_dict()
    if "log_std" in weights and "log_std" in own and weights["log_std"].shape != own["log_std"].shape:
        # state-dependent exploration (use_sde): log_std is one per latent feature and action, not per action
        if log_std is None:
            raise ConfigError(f"--init-from {source!r}: its log_std has shape {tuple(weights['log_std'].shape)}, "
                              f"this policy's {tuple(own['log_std'].shape)} (use_sde differs): pass --init-log-std")
        weights = {**weights, "log_std": own["log_std"]}
    if added:  # the source's observation plus appended entries (observation_extras): the same policy at the start
        weights = _widened_inputs(weights, own, src.observation_space.shape[0])
    try:
        model.policy.load_state_dict(weights)
    except RuntimeError as e:
        raise ConfigError(f"--init-from {source!r}: its network does not match the hyperparameters' "
                          f"policy_kwargs ({str(e).splitlines()[0]} ...)") from e
    if log_std is not None:
        if not hasattr(model.policy, "log_std"):
            raise ConfigError(f"--init-log-std: the {type(model).__name__} policy has no state-independent log_std")
        with torch.no_grad():
            model.policy.log_std.fill_(log_std)
    folder = init["agent"].folder
    return {"source": source, "folder": _relative(folder), "source_command": init["agent"].card.get("command"),
            "source_num_timesteps": int(src.num_timesteps), "source_env_kwargs": init["agent"].card.get("env_kwargs"),
            "log_std": log_std, "critic_warmup": critic_warmup, "freeze_stats": freeze_stats,
            "appended_inputs": added}


def _widened_inputs(weights: dict[str, Any], target: dict[str, Any], n_obs: int) -> dict[str, Any]:
    """``weights`` for a network whose observation has entries appended after the first ``n_obs``: every first
    layer that reads the observation (and, for SAC's critics, the action after it) gets zero weights for the new
    entries, so the widened network computes what the source did until training moves them."""
    import torch

    out = {}
    for key, w in weights.items():
        want = target.get(key)
        if want is not None and w.ndim == 2 and want.ndim == 2 and w.shape[0] == want.shape[0] \
                and want.shape[1] > w.shape[1] >= n_obs:
            wide = torch.zeros_like(want)
            k = want.shape[1] - w.shape[1]
            wide[:, :n_obs] = w[:, :n_obs]
            wide[:, n_obs + k:] = w[:, n_obs:]
            w = wide
        out[key] = w
    return out


def _relative(path: Path) -> str:
    """``path`` relative to the repository when inside it (cards stay valid on other machines)."""
    root = Path(__file__).resolve().parent.parent
    try:
        return str(path.resolve().relative_to(root))
    except ValueError:
        return str(path)


def _write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, default=str) + "\n")


def _throughput(trained: int, learn_time: float, step_time: float, eval_time: float, env: Any,
                residual: bool) -> dict[str, Any]:
    from training.residual import ResidualVecEnvWrapper

    analytic_time = 0.0
    inner = env
    while hasattr(inner, "venv"):  # find the residual wrapper under VecNormalize/VecMonitor
        if isinstance(inner, ResidualVecEnvWrapper):
            analytic_time = inner.analytic_time
        inner = inner.venv
    safe = max(learn_time, 1e-9)
    return {
        "trained_timesteps": trained,
        "learn_wall_time_s": round(learn_time, 3),
        "fps": round(trained / safe, 1),
        "fps_without_eval": round(trained / max(learn_time - eval_time, 1e-9), 1),
        "env_step_time_s": round(step_time, 3),
        "env_step_fraction": round(step_time / safe, 4),
        "eval_time_s": round(eval_time, 3),
        "analytic_time_s": round(analytic_time, 3) if residual else None,
    }


def _kernel_choice(base: Any) -> dict[str, Any] | None:
    """The training env's serial/parallel decision (``UnderactuatedPointingVectorEnv.kernel_choice``)."""
    venv = getattr(base, "venv", None)
    choice = getattr(venv, "kernel_choice", None)
    return dict(choice) if isinstance(choice, dict) else None


def _print_report(out: Path, card: dict[str, Any]) -> None:
    t, e = card["throughput"], card["evaluation"]
    print(f"run: {out}  ({card['algo']}{' residual' if card['residual'] else ''}, {card['num_timesteps']} steps, "
          f"{card['wall_time_s']:.1f} s wall)")
    print(f"throughput: {t['fps']:.0f} FPS over {t['trained_timesteps']} steps in {t['learn_wall_time_s']:.1f} s; "
          f"env stepping {100 * t['env_step_fraction']:.1f} % of it ({t['env_step_time_s']:.2f} s), "
          f"evaluations {t['eval_time_s']:.1f} s, {t['fps_without_eval']:.0f} FPS without them"
          + (f", analytic policy {t['analytic_time_s']:.2f} s" if t["analytic_time_s"] is not None else ""))
    print(f"evaluation ({e['n_episodes']} fixed starts, seed {e['seed']}): success {100 * e['success_rate']:.1f} %, "
          f"mean reward {e['mean_reward']:.2f}, mean episode length {e['mean_episode_length']:.1f}")


if __name__ == "__main__":
    try:
        main()
    except ConfigError as err:
        sys.exit(f"error: {err}")
