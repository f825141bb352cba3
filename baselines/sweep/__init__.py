"""Monte Carlo maps on Ray: ``python -m baselines.sweep SPEC.yml --out DIR``.

* :mod:`.spec`: the YAML specification, validated into points;
* :mod:`.engine`: seeded starts and one chunk of runs on the compiled engine;
* :mod:`.run`: the Ray driver (local cluster or ``--address``), resume, the command;
* :mod:`.report`: summary table and heat maps; :mod:`.bench`: Ray's overhead against the direct engine.

Importing this package does not import Ray.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {"run": ("run_sweep", "main", "SweepError"), "spec": ("load_spec", "parse_spec", "SpecError", "SweepSpec")}


def __getattr__(name: str) -> Any:
    for module, names in _LAZY.items():
        if name in names:
            return getattr(importlib.import_module(f"{__name__}.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
