"""Unknown keyword arguments get an error that lists the allowed ones (and the nearest match)."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["check_keywords", "keyword_names"]


def keyword_names(func: Callable[..., Any]) -> list[str]:
    """Names of the explicit keyword parameters of ``func`` (``self`` and ``**kwargs`` excluded)."""
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return [p.name for p in inspect.signature(func).parameters.values() if p.kind in kinds and p.name != "self"]


def check_keywords(owner: str, given: Mapping[str, Any], allowed: Iterable[str]) -> None:
    """Raise ``TypeError`` naming each unknown keyword in ``given``, its value and the allowed names.

    Each is named in Python's own words (``unexpected keyword argument 'k'``), which
    wrappers such as torchrl's ``GymEnv`` match to drop keywords they try speculatively.
    """
    allowed = sorted(set(allowed))
    unknown = [k for k in given if k not in allowed]
    if not unknown:
        return
    parts = []
    for k in unknown:
        close = difflib.get_close_matches(k, allowed, n=1)
        hint = f", did you mean {close[0]!r}?" if close else ""
        parts.append(f"an unexpected keyword argument {k!r} ({k}={given[k]!r}{hint})")
    raise TypeError(f"{owner} got {' and '.join(parts)}; allowed: {', '.join(allowed)}")
