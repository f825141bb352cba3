"""The checkpoint format of :mod:`training.train`: saving, validating, and finding the newest valid one.

Checkpoint ``<n>`` in a run's ``checkpoints/`` folder is ``ckpt_<n>_steps.zip`` (the SB3
model), its companions ``ckpt_vecnormalize_<n>_steps.pkl`` and
``ckpt_replay_buffer_<n>_steps.pkl`` (SAC), and ``ckpt_<n>_steps.json``
(``num_timesteps``, the cumulative training ``wall_time_s``, and ``files``: kind ->
file name). Every file is written atomically and the json last, so a json means a
complete checkpoint even after SIGKILL.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

from stable_baselines3.common.vec_env import VecNormalize

from ssap_env.files import atomic_write, atomic_write_text

__all__ = ["CHECKPOINT_PREFIX", "check_checkpoint", "checkpoint_file", "last_checkpoint", "save_checkpoint"]

CHECKPOINT_PREFIX = "ckpt"
_CKPT = re.compile(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")
_BUFFER = re.compile(rf"{CHECKPOINT_PREFIX}_replay_buffer_(\d+)_steps\.pkl$")
_COMPANIONS = ("vecnormalize", "replay_buffer")


def checkpoint_file(model_zip: Path, kind: str) -> Path:
    """The ``"vecnormalize"`` or ``"replay_buffer"`` file saved with checkpoint ``model_zip``."""
    match = _CKPT.search(model_zip.name)
    if match is None:
        raise ValueError(f"not a checkpoint name: {model_zip.name}")
    return model_zip.parent / f"{CHECKPOINT_PREFIX}_{kind}_{match.group(1)}_steps.pkl"


def save_checkpoint(model: Any, folder: Path, wall_time_s: float, save_replay_buffer: bool) -> Path:
    """Save checkpoint ``model.num_timesteps`` of ``model`` in ``folder``; returns its ``.zip``.

    The replay buffer (~250 MB when full) is kept only with the newest checkpoint: the
    older ones lose theirs once this json is written.
    """
    model_zip = folder / f"{CHECKPOINT_PREFIX}_{model.num_timesteps}_steps.zip"
    meta_path = model_zip.with_suffix(".json")
    # Same step saved again (the final save, a resumed run): incomplete until its new json.
    meta_path.unlink(missing_ok=True)
    atomic_write(model_zip, model.save)
    files: dict[str, str] = {}
    buffer = None
    if save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
        buffer = checkpoint_file(model_zip, "replay_buffer")
        atomic_write(buffer, model.save_replay_buffer)
        files["replay_buffer"] = buffer.name
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        stats = checkpoint_file(model_zip, "vecnormalize")
        atomic_write(stats, vec_normalize.save)
        files["vecnormalize"] = stats.name
    _write_json(meta_path, {"num_timesteps": int(model.num_timesteps), "wall_time_s": wall_time_s, "files": files})
    if buffer is not None:
        _prune_buffers(buffer)
    return model_zip


def _write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj))


def _prune_buffers(keep: Path) -> None:
    """Delete the replay buffers other than ``keep``, first dropping them from their checkpoint's json.

    Pruning after ``keep``'s checkpoint json is written means a kill never leaves the
    newest complete checkpoint without its buffer.
    """
    for old in keep.parent.glob(f"{CHECKPOINT_PREFIX}_replay_buffer_*_steps.pkl"):
        match = _BUFFER.search(old.name)
        if old == keep or match is None:
            continue
        meta_path = keep.parent / f"{CHECKPOINT_PREFIX}_{match.group(1)}_steps.json"
        meta: Any
        try:
            meta = json.loads(meta_path.read_text())
            meta["files"].pop("replay_buffer", None)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            meta = None  # no json or an old-style one: nothing names the buffer
        if meta is not None:
            _write_json(meta_path, meta)
        old.unlink(missing_ok=True)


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
        _check_companion(model_zip.parent / name, kind)
    return {**meta, "files": files}


def _check_companion(path: Path, kind: str) -> None:
    name = path.name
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
        return
    with path.open("rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size:
            f.seek(-1, os.SEEK_END)
        if size == 0 or f.read(1) != pickle.STOP:
            raise ValueError(f"truncated {name} ({size} bytes, no pickle STOP opcode at the end)")


def last_checkpoint(folder: Path) -> tuple[Path, dict[str, Any]] | None:
    """The valid checkpoint with the most timesteps (its .zip and json metadata), or None.

    Candidates are checked newest first with :func:`check_checkpoint`; each corrupt or
    incomplete one is skipped with a ``RuntimeWarning`` naming the file and the reason.
    """
    if not folder.is_dir():
        return None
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
