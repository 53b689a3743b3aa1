"""oacfw: a benchmark framework for object-aware controllers (OACs).

The folders are the layers, each importing only those below it:

* contracts (this folder): the per-step data (:mod:`oacfw.types`), errors, parameters, the
  four interfaces (:mod:`oacfw.controller`, :mod:`oacfw.scenario`, :mod:`oacfw.plant`,
  :mod:`oacfw.metric`), the hooks and the registry;
* :mod:`oacfw.model`: the Panda, distances, the QP;
* :mod:`oacfw.run`: an episode, its trace, result and directory;
* :mod:`oacfw.sweep`: Hydra multirun at sweep scale;
* :mod:`oacfw.cli` and :mod:`oacfw.reporting` on top; :mod:`oacfw.testing`, the
  conformance checks plugins run in their own CI.

``oacfw.robot``, ``oacfw.distance``, ``oacfw.qp``, ``oacfw.runner``, ``oacfw.trace``,
``oacfw.trace_storage`` and ``oacfw.results`` are the public short paths of modules in
:mod:`oacfw.model` and :mod:`oacfw.run` (:mod:`oacfw._aliases`).  Everything else is a
plugin discovered through entry points.
"""

from oacfw import _aliases
from oacfw.hookspecs import hookimpl

_aliases.install()

__version__ = "0.1.0"
__all__ = ["hookimpl", "__version__"]
