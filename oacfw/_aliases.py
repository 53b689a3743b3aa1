"""The public short import paths of modules that live in a layer's sub-package.

Plugins and notebooks import ``oacfw.robot``, ``oacfw.trace``, ``oacfw.results``, ... (the
paths documented since 0.1); the modules live in :mod:`oacfw.model` and :mod:`oacfw.run`.
A short path is the same module object as its real one (``oacfw.trace is oacfw.run.trace``),
imported on first use: nothing is imported before it is asked for.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

#: short path -> real path
ALIASES = {
    "oacfw.robot": "oacfw.model.robot",
    "oacfw.distance": "oacfw.model.distance",
    "oacfw.qp": "oacfw.model.qp",
    "oacfw.runner": "oacfw.run.runner",
    "oacfw.trace": "oacfw.run.trace",
    "oacfw.trace_storage": "oacfw.run.trace_storage",
    "oacfw.results": "oacfw.run.results",
}


class _AliasLoader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(ALIASES[spec.name])
        spec.loader_state = module.__spec__  # the import system sets __spec__ to the alias's
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to execute (the real module ran on import); restore its own spec."""
        module.__spec__ = module.__spec__.loader_state


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):  # noqa: D102
        if fullname in ALIASES:
            return importlib.machinery.ModuleSpec(fullname, _AliasLoader())
        return None


def install() -> None:
    """Put the finder on :data:`sys.meta_path` once."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _AliasFinder())
