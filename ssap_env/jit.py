"""The one place where the package's numba options are set: ``@kernel`` and ``@kernel(inline=True)``.

Every compiled function of ssap (env, Monte Carlo engine, policies) is declared with
:func:`kernel`, so that its options are stated explicitly, never inherited:

* ``cache=True``: compiled once per machine, then loaded from numba's cache.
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
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, overload

from numba import njit

__all__ = ["kernel"]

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
