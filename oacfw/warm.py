"""Warm workers: the joblib launcher's worker processes start while ``oacfw -m`` starts.

A joblib worker is a new Python process that imports Hydra, oacfw, Pinocchio and the
plugins before its first job (~1.5-2 s on a 2 GHz core), and Hydra only creates it when
the sweep launches, after the ``oacfw`` process itself has spent as long starting up on one
core.  :func:`start` creates joblib's reusable loky executor with the launcher's own
arguments at the top of ``oacfw -m``, in a thread, and has each worker import what a run
needs; the launcher's ``Parallel`` then reuses those processes (joblib reuses an executor
created with the same arguments).  :func:`wait` (called by ``hydra/sweeper=oacfw`` before
the first launch) lets the warm-up finish first.

Only for the default launcher: ``hydra/launcher=<other>`` or ``hydra.launcher.n_jobs=1``
(jobs in the ``oacfw`` process) start nothing.  ``OACFW_WARM_WORKERS=0`` turns it off.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Sequence

log = logging.getLogger(__name__)
_thread: threading.Thread | None = None
_pids: list[int] = []  # the warmed workers' process ids

#: the arguments of the joblib launcher's Parallel that decide whether joblib reuses an
#: executor (hydra_plugins.hydra_joblib_launcher.config.JobLibLauncherConf defaults)
_LAUNCHER_DEFAULTS = {"backend": "loky", "temp_folder": None, "max_nbytes": None,
                      "mmap_mode": "r"}


def n_jobs_of(argv: Sequence[str]) -> int | None:
    """The joblib launcher's ``n_jobs`` for the command line ``argv`` if it is a sweep on
    the default launcher with more than one worker, else ``None``."""
    if not {"-m", "--multirun"} & set(argv):
        return None
    n_jobs = -1  # conf/config.yaml: the joblib launcher's default, every core
    for arg in argv:
        key, _, value = arg.lstrip("+~").partition("=")
        if key == "hydra/launcher" and value != "joblib":
            return None
        if key == "hydra.launcher.n_jobs":
            try:
                n_jobs = int(value)
            except ValueError:  # Hydra reports it
                return None
    from joblib import effective_n_jobs

    return n_jobs if effective_n_jobs(n_jobs) > 1 else None


def _prepare() -> int:
    """Run in a worker: import and build what a run needs; its process id."""
    import oacfw.cli  # noqa: F401  (the task function's module)
    from oacfw.registry import default_registry
    from oacfw.robot import RobotModel

    default_registry()
    RobotModel()
    import scipy.signal  # noqa: F401  (the jerk metric's filter, ~0.6 s to import)

    return os.getpid()


def _warm(n_jobs: int) -> None:
    from joblib import Parallel, delayed, effective_n_jobs

    try:
        _pids[:] = sorted(set(Parallel(n_jobs=n_jobs, **_LAUNCHER_DEFAULTS)(
            delayed(_prepare)() for _ in range(effective_n_jobs(n_jobs)))))
    except Exception:  # the launcher starts its own workers then
        log.debug("oacfw: warming the workers failed", exc_info=True)


def start(argv: Sequence[str]) -> bool:
    """Start warming the workers of the sweep ``argv`` describes; whether it started."""
    global _thread
    if os.environ.get("OACFW_WARM_WORKERS", "1") == "0" or _thread is not None:
        return False
    n_jobs = n_jobs_of(argv)
    if n_jobs is None:
        return False
    _thread = threading.Thread(target=_warm, args=(n_jobs,), name="oacfw-warm", daemon=True)
    _thread.start()
    return True


def wait() -> list[int]:
    """Wait for the warm-up started by :func:`start`, if any; the warm workers' process
    ids (empty if none were warmed)."""
    global _thread
    if _thread is not None:
        _thread.join()
        _thread = None
        if _pids:
            log.info("oacfw: %d warm workers (pids %s)", len(_pids),
                     " ".join(map(str, _pids)))
    return list(_pids)
