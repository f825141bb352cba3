"""Classical baselines and tools around them, on top of :mod:`ssap_env`.

* :mod:`baselines.policies`: policies acting from observations (analytic, LQR, tracking) and their registry;
* :mod:`baselines.montecarlo`: the paper's law, its closed-loop Monte Carlo engine, campaigns, the paper's report;
* :mod:`baselines.optimal`: minimum-time maneuvers (the ceiling) and the bound beside every policy;
* :mod:`baselines.sweep`: Monte Carlo maps on Ray;
* :mod:`baselines.reporting`, :mod:`baselines.workers`: report tables and the ``--workers`` option.

The modules of the flat layout before these packages (``baselines.policy``, ``baselines.law``, ...) still
import, as the same module objects under their new names, with a ``DeprecationWarning`` naming the new
path; ``python -m baselines.paper`` and the other old commands still run.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from types import CodeType, ModuleType

#: old module -> its module now
MOVED = {
    "baselines.policy": "baselines.policies.analytic",
    "baselines.lqr": "baselines.policies.lqr",
    "baselines.tracking": "baselines.policies.tracking",
    "baselines.evaluation": "baselines.policies.evaluation",
    "baselines.law": "baselines.montecarlo.law",
    "baselines.closed_loop": "baselines.montecarlo.closed_loop",
    "baselines.closed_loop_blocks": "baselines.montecarlo.blocks",
    "baselines.vector_math": "baselines.montecarlo.vector_math",
    "baselines.campaigns": "baselines.montecarlo.campaigns",
    "baselines.rest_to_rest": "baselines.montecarlo.rest_to_rest",
    "baselines.paper": "baselines.montecarlo.paper",
    "baselines.bench": "baselines.montecarlo.bench",
    "baselines.plots": "baselines.montecarlo.plots",
    "baselines.optimal_nlp": "baselines.optimal.nlp",
    "baselines.optimal_cli": "baselines.optimal.cli",
    "baselines.ceiling": "baselines.optimal.ceiling",
    "baselines.sweep_spec": "baselines.sweep.spec",
    "baselines.sweep_engine": "baselines.sweep.engine",
    "baselines.sweep_report": "baselines.sweep.report",
    "baselines.sweep_bench": "baselines.sweep.bench",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old module name and loads it as the new module itself (no second copy of its
    classes or compiled kernels); ``python -m OLD`` runs the new module's code."""

    def __init__(self) -> None:
        self._own_spec: dict[str, importlib.machinery.ModuleSpec | None] = {}

    def find_spec(self, name: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        if name not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(name, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        self._own_spec[new] = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the new module has run already; importlib has just set its __spec__ to the alias's: give it back
        module.__spec__ = self._own_spec[module.__name__]

    def get_code(self, name: str) -> CodeType | None:  # runpy: python -m OLD
        spec = importlib.util.find_spec(MOVED[name])
        assert spec is not None and isinstance(spec.loader, importlib.abc.InspectLoader)
        return spec.loader.get_code(MOVED[name])


if not any(isinstance(f, _Alias) for f in sys.meta_path):
    sys.meta_path.append(_Alias())
