"""Callbacks: evaluation on fixed starts, checkpoints that resume, a progress bar without rich."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

__all__ = ["CHECKPOINT_PREFIX", "ResumableCheckpoint", "ResumableEval", "TorchThreads", "TqdmProgress",
           "checkpoint_file", "evaluate", "last_checkpoint", "progress_callback"]

CHECKPOINT_PREFIX = "ckpt"
_CKPT = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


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
    return {"n_episodes": len(rewards), "success_rate": float(np.mean(successes)),
            "mean_reward": float(np.mean(rewards)), "std_reward": float(np.std(rewards)),
            "mean_episode_length": float(np.mean(lengths))}


class ResumableEval(EvalCallback):
    """``EvalCallback`` that times itself, saves the best model's normalization, and keeps its history on resume.

    On resume (``history_until`` = the checkpoint's timesteps) the earlier evaluations
    are read back from ``evaluations.npz``, so the file keeps the whole curve and
    "best" still means best over the whole run.
    """

    def __init__(self, eval_env: VecEnv, *, best_dir: Path, log_dir: Path, history_until: int | None = None,
                 **kwargs: Any) -> None:
        super().__init__(eval_env, best_model_save_path=str(best_dir), log_path=str(log_dir), **kwargs)
        self.best_dir = best_dir
        self.eval_time = 0.0
        self.best_timestep: int | None = None
        npz = log_dir / "evaluations.npz"
        if history_until is not None and npz.exists():
            data = np.load(npz)
            # Evaluations after the checkpoint being resumed belong to a lost future: drop them.
            keep = [k for k, t in enumerate(data["timesteps"]) if t <= history_until]
            self.evaluations_timesteps = [int(data["timesteps"][k]) for k in keep]
            self.evaluations_results = [list(data["results"][k]) for k in keep]
            self.evaluations_length = [list(data["ep_lengths"][k]) for k in keep]
            if "successes" in data:
                self.evaluations_successes = [list(data["successes"][k]) for k in keep]
            if self.evaluations_results:
                means = [float(np.mean(r)) for r in self.evaluations_results]
                self.best_mean_reward = max(means)
                self.best_timestep = self.evaluations_timesteps[int(np.argmax(means))]

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        t0 = time.perf_counter()
        best_before = self.best_mean_reward
        result = super()._on_step()
        if self.best_mean_reward > best_before:
            self.best_timestep = self.num_timesteps
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(str(self.best_dir / "vecnormalize.pkl"))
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
    """``CheckpointCallback`` (model, VecNormalize stats, SAC replay buffer) that also records the wall time so far.

    Each ``ckpt_<n>_steps.zip`` gets a ``ckpt_<n>_steps.json`` with the timestep count
    and the cumulative training wall time, so a resumed run's card reports the total.
    """

    def __init__(self, save_freq: int, save_path: Path, wall_time_before: float, t_start: float,
                 **kwargs: Any) -> None:
        super().__init__(save_freq, str(save_path), name_prefix=CHECKPOINT_PREFIX, save_vecnormalize=True, **kwargs)
        self.wall_time_before = wall_time_before
        self.t_start = t_start  # time.perf_counter() at the start of this invocation

    def wall_time(self) -> float:
        return self.wall_time_before + time.perf_counter() - self.t_start

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self.save_now()
        return True

    def save_now(self) -> None:
        # Model, stats and buffer first: the json marks a complete checkpoint.
        self.num_timesteps = self.model.num_timesteps
        self.model.save(self._checkpoint_path(extension="zip"))
        if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
            path = Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
            self.model.save_replay_buffer(str(path))  # type: ignore[attr-defined]
            # A full buffer is ~250 MB: keep only the newest, the one --resume needs.
            for old in path.parent.glob(f"{CHECKPOINT_PREFIX}_replay_buffer_*_steps.pkl"):
                if old != path:
                    old.unlink()
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(self._checkpoint_path("vecnormalize_", extension="pkl"))
        meta = {"num_timesteps": self.num_timesteps, "wall_time_s": self.wall_time()}
        Path(self._checkpoint_path(extension="json")).write_text(json.dumps(meta))


def checkpoint_file(model_zip: Path, kind: str) -> Path:
    """The ``"vecnormalize"`` or ``"replay_buffer"`` file saved with checkpoint ``model_zip``."""
    match = _CKPT.search(model_zip.name)
    if match is None:
        raise ValueError(f"not a checkpoint name: {model_zip.name}")
    return model_zip.parent / f"{CHECKPOINT_PREFIX}_{kind}_{match.group(1)}_steps.pkl"


def last_checkpoint(folder: Path) -> tuple[Path, dict[str, Any]] | None:
    """The complete checkpoint with the most timesteps (its .zip and its json metadata), or None."""
    found = []
    for path in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        match = _CKPT.search(path.name)
        if match and path.with_suffix(".json").exists():
            found.append((int(match.group(1)), path))
    if not found:
        return None
    _, path = max(found)
    return path, json.loads(path.with_suffix(".json").read_text())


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
    """Plain-tqdm progress bar, for when SB3's own (which needs rich) is unavailable."""

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.pbar = tqdm(total=self.locals["total_timesteps"] - self.model.num_timesteps, unit="step",
                         dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.pbar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.pbar.close()


def progress_callback() -> BaseCallback:
    """SB3's rich progress bar when rich is installed, else :class:`TqdmProgress`."""
    try:
        import rich  # noqa: F401
        from stable_baselines3.common.callbacks import ProgressBarCallback

        return ProgressBarCallback()
    except ImportError:
        return TqdmProgress()
