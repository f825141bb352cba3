"""Callbacks: evaluation on fixed starts, checkpoints that resume, a progress bar without rich."""

from __future__ import annotations

import json
import os
import pickle
import re
import time
import warnings
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

__all__ = ["CHECKPOINT_PREFIX", "ResumableCheckpoint", "ResumableEval", "TorchThreads", "TqdmProgress",
           "atomic_write", "check_checkpoint", "checkpoint_file", "evaluate", "last_checkpoint", "progress_callback"]

CHECKPOINT_PREFIX = "ckpt"
_CKPT = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")
_BUFFER = re.compile(rf"{CHECKPOINT_PREFIX}_replay_buffer_(\d+)_steps\.pkl$")
_COMPANIONS = ("vecnormalize", "replay_buffer")


def atomic_write(path: Path, write: Callable[[str], Any]) -> None:
    """Write ``path`` by calling ``write`` on a temporary name in the same folder, then ``os.replace``.

    A process killed mid-write leaves the previous file (or none) and a stale
    ``.<name>.tmp``, never a truncated ``path``.
    """
    tmp = path.with_name(f".{path.name}.tmp")  # a suffix, so SB3's savers do not append .zip/.pkl
    try:
        write(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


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
        super().__init__(eval_env, best_model_save_path=None, log_path=str(log_dir), **kwargs)
        # SB3 writes both files in place; a kill mid-write would leave them truncated. It writes
        # the history to a temporary name instead (renamed in _on_step) and the best model is
        # saved here through atomic_write.
        self.log_path = str(log_dir / ".evaluations.tmp")  # np.savez appends .npz
        self._npz_tmp = log_dir / ".evaluations.tmp.npz"
        self._npz = log_dir / "evaluations.npz"
        self.best_dir = best_dir
        self.eval_time = 0.0
        self.best_timestep: int | None = None
        npz = log_dir / "evaluations.npz"
        data: dict[str, Any] = {}
        if history_until is not None and npz.exists():
            try:
                with np.load(npz) as saved:
                    data = dict(saved)
            except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:  # killed mid-np.savez
                warnings.warn(f"unreadable evaluation history {npz} ({e}): starting a new one", RuntimeWarning,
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
                means = [float(np.mean(r)) for r in self.evaluations_results]
                self.best_mean_reward = max(means)
                self.best_timestep = self.evaluations_timesteps[int(np.argmax(means))]

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        t0 = time.perf_counter()
        best_before = self.best_mean_reward
        result = super()._on_step()
        if self._npz_tmp.exists():
            os.replace(self._npz_tmp, self._npz)
        if self.best_mean_reward > best_before:
            self.best_timestep = self.num_timesteps
            self.best_dir.mkdir(parents=True, exist_ok=True)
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
    """``CheckpointCallback`` (model, VecNormalize stats, SAC replay buffer) that also records the wall time so far.

    Each ``ckpt_<n>_steps.zip`` gets a ``ckpt_<n>_steps.json`` with the timestep count,
    the cumulative training wall time (so a resumed run's card reports the total) and
    the companion files saved with it. Every file goes through :func:`atomic_write`
    and the json comes last, so a json means a complete checkpoint even after SIGKILL.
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
        self.num_timesteps = self.model.num_timesteps
        model_zip = Path(self._checkpoint_path(extension="zip"))
        meta_path = model_zip.with_suffix(".json")
        # Same step saved again (the final save, a resumed run): incomplete until its new json.
        meta_path.unlink(missing_ok=True)
        atomic_write(model_zip, self.model.save)
        files: dict[str, str] = {}
        buffer = None
        if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
            buffer = checkpoint_file(model_zip, "replay_buffer")
            atomic_write(buffer, self.model.save_replay_buffer)  # type: ignore[attr-defined]
            files["replay_buffer"] = buffer.name
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            stats = checkpoint_file(model_zip, "vecnormalize")
            atomic_write(stats, vec_normalize.save)
            files["vecnormalize"] = stats.name
        _write_json(meta_path, {"num_timesteps": self.num_timesteps, "wall_time_s": self.wall_time(), "files": files})
        if buffer is not None:
            _prune_buffers(buffer)


def _write_json(path: Path, obj: Any) -> None:
    text = json.dumps(obj)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def _prune_buffers(keep: Path) -> None:
    """Delete the replay buffers other than ``keep``, first dropping them from their checkpoint's json.

    A full buffer is ~250 MB: only the newest complete checkpoint keeps one, the one
    ``--resume`` normally needs. Pruning after that checkpoint's json is written means
    a kill never leaves the newest complete checkpoint without its buffer.
    """
    for old in keep.parent.glob(f"{CHECKPOINT_PREFIX}_replay_buffer_*_steps.pkl"):
        match = _BUFFER.search(old.name)
        if old == keep or match is None:
            continue
        meta_path = keep.parent / f"{CHECKPOINT_PREFIX}_{match.group(1)}_steps.json"
        try:
            meta = json.loads(meta_path.read_text())
            meta["files"].pop("replay_buffer", None)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            meta = None  # no json or an old-style one: nothing names the buffer
        if meta is not None:
            _write_json(meta_path, meta)
        old.unlink(missing_ok=True)


def checkpoint_file(model_zip: Path, kind: str) -> Path:
    """The ``"vecnormalize"`` or ``"replay_buffer"`` file saved with checkpoint ``model_zip``."""
    match = _CKPT.search(model_zip.name)
    if match is None:
        raise ValueError(f"not a checkpoint name: {model_zip.name}")
    return model_zip.parent / f"{CHECKPOINT_PREFIX}_{kind}_{match.group(1)}_steps.pkl"


def check_checkpoint(model_zip: Path) -> dict[str, Any]:
    """The json metadata of checkpoint ``model_zip`` once its files check out; ValueError says what is wrong.

    Checks that the json parses and matches the file name, that every member of the
    zip passes its CRC check, and that the companion files the json names exist: the
    VecNormalize statistics (small) must unpickle, a replay buffer (too big to load
    twice) must end with pickle's STOP opcode. ``meta["files"]`` maps kind to file
    name; for jsons older than that key it lists the companions found on disk.
    """
    match = _CKPT.search(model_zip.name)
    if match is None:
        raise ValueError(f"not a checkpoint name: {model_zip.name}")
    meta_path = model_zip.with_suffix(".json")
    if not meta_path.exists():
        raise ValueError(f"incomplete: no {meta_path.name} (killed while saving?)")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"unreadable {meta_path.name} ({e})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("wall_time_s"), (int, float)) \
            or meta.get("num_timesteps") != int(match.group(1)):
        raise ValueError(f"{meta_path.name} does not describe a checkpoint at {match.group(1)} steps: {meta!r}")
    try:
        with zipfile.ZipFile(model_zip) as archive:
            bad = archive.testzip()
            names = set(archive.namelist())
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise ValueError(f"unreadable zip ({e})") from None
    if bad is not None:
        raise ValueError(f"CRC check failed for zip member {bad!r}")
    if not {"data", "policy.pth"} <= names:
        raise ValueError(f"not an SB3 model: members {sorted(names)}")
    files = meta.get("files")
    if files is None:
        files = {k: checkpoint_file(model_zip, k).name for k in _COMPANIONS if checkpoint_file(model_zip, k).exists()}
    if not isinstance(files, dict) or not set(files) <= set(_COMPANIONS):
        raise ValueError(f"{meta_path.name}: bad 'files' entry {files!r}")
    for kind, name in files.items():
        path = model_zip.parent / name
        if not path.is_file():
            raise ValueError(f"missing {kind} file {name}")
        if kind == "vecnormalize":
            try:
                with path.open("rb") as f:
                    stats = pickle.load(f)
            except Exception as e:  # garbage unpickles into almost any exception type
                raise ValueError(f"unreadable {name} ({type(e).__name__}: {e})") from None
            if not isinstance(stats, VecNormalize):
                raise ValueError(f"{name} holds a {type(stats).__name__}, not VecNormalize statistics")
        else:
            with path.open("rb") as f:
                f.seek(0, os.SEEK_END)
                size = f.tell()
                if size:
                    f.seek(-1, os.SEEK_END)
                if size == 0 or f.read(1) != pickle.STOP:
                    raise ValueError(f"truncated {name} ({size} bytes, no pickle STOP opcode at the end)")
    return {**meta, "files": files}


def last_checkpoint(folder: Path) -> tuple[Path, dict[str, Any]] | None:
    """The valid checkpoint with the most timesteps (its .zip and json metadata), or None.

    Candidates are checked newest first with :func:`check_checkpoint`; each corrupt or
    incomplete one is skipped with a ``RuntimeWarning`` naming the file and the reason.
    """
    found = []
    for path in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        match = _CKPT.search(path.name)
        if match:
            found.append((int(match.group(1)), path))
    for _, path in sorted(found, reverse=True):
        try:
            return path, check_checkpoint(path)
        except ValueError as e:
            warnings.warn(f"skipping checkpoint {path}: {e}", RuntimeWarning, stacklevel=2)
    return None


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
