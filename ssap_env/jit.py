"""The one place where the package's numba options are set: ``@kernel`` and ``@kernel(inline=True)``.

Every compiled function of ssap (env, Monte Carlo engine, policies) is declared with
:func:`kernel`, so that its options are stated explicitly, never inherited:

* ``cache=True``: compiled once per machine and version of the source, then loaded from numba's cache.
* ``error_model="numpy"``: division by zero gives inf/nan as in numpy, no exception
  checks on the hot path.
* ``fastmath`` off (``contract=True`` allows FMA contraction and nothing else) and
  ``forceinline`` set, both explicitly. numba copies an option that a function does
  not set from the function that first calls it, and keeps the first compiled
  version for every later caller. Left unset, a helper first compiled inside the
  opt-in FMA build of the Monte Carlo engine would carry its FMAs into the env's
  kernel, which must stay bit-identical.
* ``inline=True`` is LLVM's ``alwaysinline`` (numba's ``forceinline``): the helper is
  compiled once and LLVM inlines it into each caller. numba's own ``inline="always"``
  copies and re-types its IR at every call site instead, which made the env's step
  take minutes to compile.

**The cache is keyed by the whole source.** numba checks a cached function against its own
file only, while a compiled kernel also holds what it took from other files: the row offsets
of :mod:`ssap_env.layout` and :mod:`ssap_env.realism.knobs` (frozen as constants) and the
helpers LLVM inlined. A change there (a new version, a ``git pull``) left a kernel whose own
file had not changed running stale code, silently (seen: the realistic variant's rollouts
changed after the realism row grew). Importing this module therefore points numba's cache at
a folder named after a digest of every source file of ``ssap_env`` and ``baselines``
(:func:`source_digest`): under ``NUMBA_CACHE_DIR`` when it is set, else under the user's cache
folder; any change of the source compiles everything once more. The four most recently used
digests are kept.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, overload

from numba import njit
from numba.core import config as _numba_config

__all__ = ["kernel", "source_digest", "CACHE_DIR"]

#: digests of the source kept in the cache folder (the others are removed)
KEEP_DIGESTS = 4


def _package_roots() -> list[Path]:
    roots = [Path(__file__).resolve().parent]
    spec = importlib.util.find_spec("baselines")  # a top-level name: found, not imported
    if spec is not None and spec.submodule_search_locations:
        roots += [Path(p).resolve() for p in spec.submodule_search_locations]
    return roots


def source_digest(roots: list[Path] | None = None) -> str:
    """16 hex digits of SHA-256 over every ``.py`` file (relative path and bytes) under ``roots``
    (default: the ``ssap_env`` and ``baselines`` packages, whose kernels numba caches)."""
    h = hashlib.sha256()
    for root in roots if roots is not None else _package_roots():
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(b"\0")
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    base = Path(os.environ.get("NUMBA_CACHE_DIR") or
                Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ssap" / "numba")
    here = base / f"ssap-{source_digest()}"
    try:
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)  # most recently used
        others = sorted((p for p in base.glob("ssap-*") if p != here and p.is_dir()),
                        key=lambda p: p.stat().st_mtime, reverse=True)
        for old in others[KEEP_DIGESTS - 1:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:  # an unwritable place: numba then falls back to its own locations (and their staleness)
        return str(base)
    return str(here)


#: numba's cache folder for this source (set before any kernel below is declared)
CACHE_DIR = _cache_dir()
_numba_config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]  # set by numba at import

F = TypeVar("F", bound=Callable[..., Any])


@overload
def kernel(fn: F, /) -> F: ...


@overload
def kernel(*, inline: bool = False, parallel: bool = False, contract: bool = False,
           cache: bool = True) -> Callable[[F], F]: ...


def kernel(fn: Any = None, /, *, inline: bool = False, parallel: bool = False, contract: bool = False,
           cache: bool = True) -> Any:
    """numba's ``njit`` with the package's options (module docstring); ``@kernel`` or ``@kernel(...)``.

    Args:
        inline: inline into every caller (LLVM ``alwaysinline``).
        parallel: numba's ``parallel=True`` (``prange`` loops over threads).
        contract: allow FMA contraction (the opt-in ``simd`` build of the Monte Carlo engine only).
        cache: numba's on-disk cache; off for closures over compiled functions, which are
            compiled as part of a cached caller and never called from Python.
    """
    options: dict[str, Any] = {"cache": cache, "error_model": "numpy", "forceinline": inline,
                               "fastmath": {"contract"} if contract else False}
    if parallel:
        options["parallel"] = True
    decorate = njit(**options)
    return decorate if fn is None else decorate(fn)
