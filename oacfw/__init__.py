"""oacfw: a benchmark framework for object-aware controllers (OACs).

The core is small: interfaces (:mod:`oacfw.controller`, :mod:`oacfw.scenario`,
:mod:`oacfw.plant`, :mod:`oacfw.metric`), the per-step data contract (:mod:`oacfw.types`),
the registry (:mod:`oacfw.registry`), the runner and the result schema.  Everything else
is a plugin discovered through entry points.
"""

from oacfw.hookspecs import hookimpl

__version__ = "0.1.0"
__all__ = ["hookimpl", "__version__"]
