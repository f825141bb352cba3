"""Callbacks: evaluation on fixed starts, checkpoints that resume, a progress bar that counts from the resumed step."""

from __future__ import annotations

import json
import os
import time
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

from ssap_env.files import atomic_write, atomic_write_text
from training.checkpoints import CHECKPOINT_PREFIX, save_checkpoint

__all__ = ["FrozenActor", "ResumableCheckpoint", "ResumableEval", "TorchThreads", "TqdmProgress", "actor_parameters",
           "evaluate", "progress_callback"]


def evaluate(model: Any, eval_env: VecEnv, n_episodes: int) -> dict[str, Any]:
    """Success rate, mean/std reward and mean episode length over ``n_episodes`` deterministic episodes.

    The model's training normalization statistics are copied to ``eval_env`` first.
    """
    if model.get_vec_normalize_env() is not None:
        sync_envs_normalization(model.get_env(), eval_env)
    successes: list[bool] = []

    def record(locals_: dict[str, Any], _: dict[str, Any]) -> None:
        if locals_["done"]:
            successes.append(bool(locals_["info"].get("is_success", False)))

    rewards, lengths = evaluate_policy(model, eval_env, n_eval_episodes=n_episodes, deterministic=True,
                                       return_episode_rewards=True, callback=record)
    assert isinstance(rewards, list)  # per-episode lists with return_episode_rewards=True
    return {"n_episodes": len(rewards), "success_rate": float(np.mean(successes)),
            "mean_reward": float(np.mean(rewards)), "std_reward": float(np.std(rewards)),
            "mean_episode_length": float(np.mean(lengths))}


class ResumableEval(EvalCallback):
    """``EvalCallback`` that times itself, saves the best model's normalization, and keeps its history on resume.

    On resume (``history_until`` = the checkpoint's timesteps) the earlier evaluations
    are read back from ``evaluations.npz``, so the file keeps the whole curve and
    "best" still means best over the whole run.
    """

    #: success rate at which an evaluation counts as solving the task (the card's ``time_to_solve``)
    SOLVED = 0.99

    def __init__(self, eval_env: VecEnv, *, best_dir: Path, log_dir: Path, history_until: int | None = None,
                 clock: Any = None, **kwargs: Any) -> None:
        super().__init__(eval_env, best_model_save_path=None, log_path=str(log_dir), **kwargs)
        # SB3 writes both files in place; a kill mid-write would leave them truncated. It writes
        # the history to a temporary name instead (renamed in _on_step) and the best model is
        # saved here through atomic_write.
        self.log_path = str(log_dir / ".evaluations.tmp")  # np.savez appends .npz
        self._npz_tmp = log_dir / ".evaluations.tmp.npz"
        self._npz = log_dir / "evaluations.npz"
        self.best_dir = best_dir
        self.eval_time = 0.0
        # the run's training wall time so far (cumulative over resumes), read when an evaluation first solves
        self.clock = clock
        self._solved_path = log_dir / "time_to_solve.json"
        self.time_to_solve: dict[str, Any] | None = None
        if history_until is not None and self._solved_path.exists():
            try:
                saved = json.loads(self._solved_path.read_text())
            except (OSError, ValueError):
                saved = None
            if saved and int(saved["num_timesteps"]) <= history_until:
                self.time_to_solve = saved
        data: dict[str, Any] = {}
        if history_until is not None and self._npz.exists():
            try:
                with np.load(self._npz) as saved:
                    data = dict(saved)
            except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:  # killed mid-np.savez
                warnings.warn(f"unreadable evaluation history {self._npz} ({e}): starting a new one", RuntimeWarning,
                              stacklevel=2)
        if data and history_until is not None:
            # Evaluations after the checkpoint being resumed belong to a lost future: drop them.
            keep = [k for k, t in enumerate(data["timesteps"]) if t <= history_until]
            self.evaluations_timesteps = [int(data["timesteps"][k]) for k in keep]
            self.evaluations_results = [list(data["results"][k]) for k in keep]
            self.evaluations_length = [list(data["ep_lengths"][k]) for k in keep]
            if "successes" in data:
                self.evaluations_successes = [list(data["successes"][k]) for k in keep]
            if self.evaluations_results:
                self.best_mean_reward = max(float(np.mean(r)) for r in self.evaluations_results)

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        t0 = time.perf_counter()
        best_before = self.best_mean_reward
        result = super()._on_step()
        if self._npz_tmp.exists():
            os.replace(self._npz_tmp, self._npz)
        if self.time_to_solve is None and self.evaluations_successes \
                and float(np.mean(self.evaluations_successes[-1])) >= self.SOLVED:
            self.time_to_solve = {
                "success_rate": float(np.mean(self.evaluations_successes[-1])), "threshold": self.SOLVED,
                "n_episodes": len(self.evaluations_successes[-1]), "num_timesteps": int(self.num_timesteps),
                "wall_time_s": None if self.clock is None else round(float(self.clock()), 2),
                "wall_time_includes": "training and the evaluations before it, over every invocation"}
            atomic_write_text(self._solved_path, json.dumps(self.time_to_solve, indent=1))
        if self.best_mean_reward > best_before:
            atomic_write(self.best_dir / "best_model.zip", self.model.save)
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                atomic_write(self.best_dir / "vecnormalize.pkl", vec_normalize.save)
        self.eval_time += time.perf_counter() - t0
        return result

    def best_figures(self) -> dict[str, Any] | None:
        """Timestep, success rate, mean reward and episode length of the best evaluation so far."""
        if not self.evaluations_results:
            return None
        k = int(np.argmax([np.mean(r) for r in self.evaluations_results]))
        out = {"num_timesteps": self.evaluations_timesteps[k], "n_episodes": len(self.evaluations_results[k]),
               "mean_reward": float(np.mean(self.evaluations_results[k])),
               "mean_episode_length": float(np.mean(self.evaluations_length[k]))}
        if len(self.evaluations_successes) == len(self.evaluations_results):
            out["success_rate"] = float(np.mean(self.evaluations_successes[k]))
        return out


class ResumableCheckpoint(CheckpointCallback):
    """``CheckpointCallback`` saving in :mod:`training.checkpoints`'s format, with the wall time so far.

    The cumulative training wall time goes into each checkpoint's json, so a resumed
    run's card reports the total.
    """

    def __init__(self, save_freq: int, save_path: Path, wall_time_before: float, t_start: float,
                 **kwargs: Any) -> None:
        super().__init__(save_freq, str(save_path), name_prefix=CHECKPOINT_PREFIX, save_vecnormalize=True, **kwargs)
        self.wall_time_before = wall_time_before
        self.t_start = t_start  # time.perf_counter() at the start of this invocation

    def wall_time(self) -> float:
        return self.wall_time_before + time.perf_counter() - self.t_start

    def _init_callback(self) -> None:
        super()._init_callback()
        for stale in Path(self.save_path).glob(f".{CHECKPOINT_PREFIX}_*.tmp"):  # left by a killed run
            stale.unlink(missing_ok=True)

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self.save_now()
        return True

    def save_now(self) -> None:
        """Save a checkpoint of the model now (see :mod:`training.checkpoints`)."""
        save_checkpoint(self.model, Path(self.save_path), self.wall_time(), self.save_replay_buffer)


def actor_parameters(model: Any) -> list[Any]:
    """The parameters of ``model``'s actor: SAC's ``actor``; for PPO (an ``ActorCriticPolicy``) the policy
    branch of the MLP extractor, its features extractor when not shared with the value, the action head and
    ``log_std`` (when state-independent)."""
    import torch

    if hasattr(model, "actor"):  # SAC
        return list(model.actor.parameters())
    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if not getattr(policy, "share_features_extractor", True):
        params += list(policy.pi_features_extractor.parameters())
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


class FrozenActor(BaseCallback):
    """The actor's weights stay as they are until the model has taken ``steps`` env steps; the critic(s) learn.

    ``requires_grad`` is off for the actor's parameters, so its optimizer has nothing to move. SAC: the
    actor loss still runs; the critics' gradients from it are zeroed before each critic update, as in SB3;
    the entropy coefficient keeps adapting. PPO: the actor is the policy branch of the MLP extractor, the
    action head and ``log_std`` (:func:`actor_parameters`); the PPO loss still runs (its policy term moves
    nothing), so only the value branch and head learn, and the rollouts keep coming from the copied policy.
    Checked at every env step, so the actor thaws within one vector step of ``steps``; a run resumed past
    ``steps`` is not frozen.
    """

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = int(steps)
        self.frozen = False

    def _set(self, frozen: bool) -> None:
        for param in actor_parameters(self.model):
            param.requires_grad_(not frozen)
        self.frozen = frozen

    def _on_training_start(self) -> None:
        if self.model.num_timesteps < self.steps:
            self._set(True)

    def _on_step(self) -> bool:
        if self.frozen and self.model.num_timesteps >= self.steps:
            self._set(False)
        return True

    def _on_training_end(self) -> None:
        if self.frozen:
            self._set(False)


class FreezeStats(BaseCallback):
    """The ``VecNormalize`` observation and reward statistics stop adapting once the model has taken ``steps``
    env steps (``--freeze-stats-at``).

    Why: the statistics rescale the policy's inputs as the visited states change; freezing them late keeps the
    inputs the policy was fitted to, and tells whether their shift is what moves a run (docs/realism.md: for
    the realistic variant's fine-tunes and from-scratch runs it was not). Checked at every env step; a run
    resumed past ``steps`` starts frozen (its checkpoint's statistics).
    """

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = int(steps)
        self.frozen_at: int | None = None

    def _freeze_if_due(self) -> None:
        vec_normalize = self.model.get_vec_normalize_env()
        if self.frozen_at is None and vec_normalize is not None and self.model.num_timesteps >= self.steps:
            vec_normalize.training = False
            self.frozen_at = int(self.model.num_timesteps)

    def _on_training_start(self) -> None:
        self._freeze_if_due()

    def _on_step(self) -> bool:
        self._freeze_if_due()
        return True


class TorchThreads(BaseCallback):
    """Keep torch at ``n_threads`` CPU threads during training.

    numba's OpenMP pool shares torch's libgomp and, when it starts (the env's first
    parallel kernel, which may come with the first env step or evaluation), sets the
    OpenMP thread count to the number of cores, silently undoing an earlier
    ``torch.set_num_threads``. Checking costs ~1 us per step.
    """

    def __init__(self, n_threads: int) -> None:
        super().__init__()
        self.n_threads = n_threads

    def _enforce(self) -> None:
        import torch

        if torch.get_num_threads() != self.n_threads:
            torch.set_num_threads(self.n_threads)

    def _on_training_start(self) -> None:
        self._enforce()

    def _on_step(self) -> bool:
        self._enforce()
        return True


class TqdmProgress(BaseCallback):
    """Progress bar over the run's total steps, starting at the step a resumed run continues from.

    SB3's own bar counts only this invocation's steps from 0; this one shows e.g.
    ``384/512`` when a 512-step run resumes at 384. ``rich``: draw it with ``tqdm.rich``
    (as SB3's bar does).
    """

    def __init__(self, rich: bool = False) -> None:
        super().__init__()
        self.rich = rich

    def _on_training_start(self) -> None:
        from tqdm import TqdmExperimentalWarning, tqdm

        if self.rich:
            from tqdm.rich import tqdm_rich as tqdm
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TqdmExperimentalWarning)  # "rich is experimental": SB3's bar uses it too
            # SB3 has already added the resumed steps to total_timesteps (reset_num_timesteps=False)
            self.pbar = tqdm(total=self.locals["total_timesteps"], initial=self.model.num_timesteps, unit="step",
                             dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.pbar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.pbar.refresh()
        self.pbar.close()


def progress_callback() -> TqdmProgress:
    """A :class:`TqdmProgress`, drawn with rich when rich is installed."""
    try:
        import rich  # noqa: F401
    except ImportError:
        return TqdmProgress()
    return TqdmProgress(rich=True)
