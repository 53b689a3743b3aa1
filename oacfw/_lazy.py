"""Heavy third-party modules imported on their first use, not when oacfw is imported.

``oacfw --help`` and ``oacfw-plugins list`` load every plugin module to list names and
parameters; those modules import :mod:`oacfw.controller`, :mod:`oacfw.model.robot` and
:mod:`oacfw.model.distance`, whose work needs Pinocchio and coal (about 0.15 s and 0.05 s
to import on a quiet machine) -- but listing does not.  :func:`lazy_import` gives the
module object at once and runs its import at the first attribute access
(:class:`importlib.util.LazyLoader`, the recipe of the ``importlib`` docs); from then on it
is the ordinary module, so the 1 kHz loops pay nothing for it.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def lazy_import(name: str) -> ModuleType:
    """The module ``name``, imported at its first attribute access (at once if it is
    already imported).  A module that is not installed raises ``ModuleNotFoundError`` here,
    not at first use."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    spec.loader = importlib.util.LazyLoader(spec.loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
