"""Atomic file writes: a reader (or a process killed mid-write) never sees a truncated file."""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "atomic_write_text"]


def atomic_write(path: str | Path, write: Callable[[str], Any]) -> None:
    """Write ``path`` by calling ``write(tmp)`` on a temporary name beside it, then ``os.replace``.

    The parent folder is created. A process killed mid-write leaves the previous file
    (or none) and at most a stale ``.<name>.tmp``, never a truncated ``path``. The
    temporary name keeps a suffix (``.tmp``), so savers that append one when it is
    missing (SB3's ``.zip``/``.pkl``) write exactly where they are told; writers that
    infer a format from the suffix must be given it (``savefig(..., format="png")``,
    ``np.savez`` on an open file). The temporary name is unique to the writer (process
    id and a random part), so two writers of the same file (a retried task racing the
    original) never write into each other's temporary file; the last rename wins.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        write(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """:func:`atomic_write` of a text file (UTF-8)."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
