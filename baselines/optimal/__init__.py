"""The benchmark's ceiling: minimum-time maneuvers and the bound beside every policy.

* :mod:`.nlp`: the minimum-time NLP (CasADi + IPOPT, the ``optimal`` extra);
* :mod:`.solve`: solving it from a start (guesses, refinement) and replaying the maneuver in the env;
* :mod:`.ceiling`: a shipped or solved bound read back, t_f / t_opt per start (no CasADi needed);
* :mod:`.cli`: ``python -m baselines.optimal``.

Importing this package does not import CasADi: ``from baselines.optimal import solve_min_time``
loads :mod:`.solve` on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {"solve": ("OptimalOptions", "Solve", "Maneuver", "solve_to_attitude", "solve_min_time", "replay"),
         "ceiling": ("Bound", "load_bound", "ratios")}


def __getattr__(name: str) -> Any:
    for module, names in _LAZY.items():
        if name in names:
            return getattr(importlib.import_module(f"{__name__}.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
