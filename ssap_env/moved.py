"""Old module names that still import: each loads as the module under its new name (one copy).

A package lists its moved modules in a dict and calls :func:`alias_modules`; ``import OLD`` then
returns the new module itself (no second copy of its classes or compiled kernels) with a
``DeprecationWarning`` naming the new path, and ``python -m OLD`` runs the new module's code.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from collections.abc import Mapping
from types import CodeType, ModuleType

__all__ = ["alias_modules"]


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old module name and loads it as the new module."""

    def __init__(self, moved: Mapping[str, str]) -> None:
        self.moved = dict(moved)
        self._own_spec: dict[str, importlib.machinery.ModuleSpec | None] = {}

    def find_spec(self, name: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        if name not in self.moved:
            return None
        # the new file as origin: ``python -m OLD`` sets sys.argv[0] (argparse's prog) and __file__ from it
        new = importlib.util.find_spec(self.moved[name])
        return importlib.machinery.ModuleSpec(name, self, origin=new.origin if new else None)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = self.moved[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        self._own_spec[new] = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the new module has run already; importlib has just set its __spec__ to the alias's: give it back
        module.__spec__ = self._own_spec[module.__name__]

    def get_code(self, name: str) -> CodeType | None:  # runpy: python -m OLD
        spec = importlib.util.find_spec(self.moved[name])
        assert spec is not None and isinstance(spec.loader, importlib.abc.InspectLoader)
        return spec.loader.get_code(self.moved[name])


def alias_modules(moved: Mapping[str, str]) -> None:
    """Make every old name in ``moved`` (old -> new) import as its new module; once per set of names."""
    for finder in sys.meta_path:
        if isinstance(finder, _Alias) and finder.moved == dict(moved):
            return
    sys.meta_path.append(_Alias(moved))
