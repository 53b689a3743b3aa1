"""Hydra's joblib launcher with a lean per-task payload (``hydra/launcher=oacfw_joblib``).

Hydra's joblib launcher sends every job its whole context: the config loader, the sweep's
config, the task function and a copy of Hydra's singletons (its ConfigStore, with every
plugin's config), ~130 kB that the launching process pickles again for every job (~40 ms
on a 2 GHz core) and the worker unpickles again (~20 ms).  Restoring those singletons also
makes Hydra rescan its plugins in the worker for every job (~25 ms).  For a short run that
is a third of the job, paid on a machine whose cores are busy running the other jobs.

This launcher pickles that context once per launch and sends each job the same bytes
(copying bytes costs microseconds); a worker unpickles them once and reuses them for every
later job of the sweep, exactly as joblib's sequential mode (``n_jobs=1``) reuses the
launching process's objects for every job.  Each job still runs through Hydra's own
``execute_job`` (composition, ``run_job``, callbacks); everything else -- the loky backend,
every ``hydra.launcher.*`` parameter, the log lines -- is Hydra's joblib launcher's.
"""

from __future__ import annotations

import hashlib
import logging
import pickle
from collections.abc import Sequence
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: this process's unpickled launch contexts: blake2b digest of the pickle -> its objects
_CONTEXTS: dict[bytes, tuple] = {}


def _digest(blob: bytes) -> bytes:
    return hashlib.blake2b(blob, digest_size=16).digest()


def context_of(blob: bytes) -> tuple:
    """The objects pickled in ``blob``, unpickled once per process (the last launch's
    context is kept; a new launch's replaces it)."""
    key = _digest(blob)
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        _CONTEXTS.clear()
        ctx = _CONTEXTS[key] = pickle.loads(blob)
    return ctx


def execute_packed(idx: int, overrides: Sequence[str], blob: bytes) -> Any:
    """Run job ``idx`` through Hydra's joblib ``execute_job`` with the launch context
    pickled in ``blob`` (hydra context, sweep config, task function, singleton state)."""
    from hydra_plugins.hydra_joblib_launcher._core import execute_job

    return execute_job(idx, overrides, *context_of(blob))


def release_workers() -> None:
    """Stop joblib's idle loky workers now, without waiting for them to exit (they would
    otherwise be stopped at interpreter exit, after the leaderboard, ~0.5 s on 2 cores).
    A no-op when no loky executor was started (one worker, another launcher)."""
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=False, kill_workers=True)


def launch(launcher: Any, job_overrides: Sequence[Sequence[str]],
           initial_job_idx: int) -> Sequence[Any]:
    """Launch ``job_overrides`` on joblib's loky workers, as Hydra's joblib launcher does,
    with the context pickled once (see the module docstring).  One worker
    (``hydra.launcher.n_jobs=1``) is Hydra's launcher itself: its jobs run in this process,
    nothing is pickled."""
    from hydra.core.singleton import Singleton
    from hydra.core.utils import JobReturn, configure_log, filter_overrides, setup_globals
    from hydra_plugins.hydra_joblib_launcher import _core
    from joblib import Parallel, delayed, effective_n_jobs
    from joblib.externals import cloudpickle  # joblib's own copy: no extra dependency

    if effective_n_jobs(launcher.joblib.get("n_jobs", -1)) == 1:
        return _core.launch(launcher, job_overrides, initial_job_idx)
    setup_globals()
    assert launcher.config is not None and launcher.task_function is not None
    assert launcher.hydra_context is not None
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)

    joblib_cfg = launcher.joblib
    joblib_cfg["backend"] = "loky"  # as Hydra's: its threading backend cannot run Hydra jobs
    _core.process_joblib_cfg(joblib_cfg)
    log.info("Joblib.Parallel({}) is launching {} jobs".format(
        ",".join(f"{k}={v}" for k, v in joblib_cfg.items()), len(job_overrides)))
    log.info("Launching jobs, sweep output dir : {}".format(sweep_dir))
    for idx, overrides in enumerate(job_overrides):
        log.info("\t#{} : {}".format(idx, " ".join(filter_overrides(overrides))))

    blob = cloudpickle.dumps((launcher.hydra_context, launcher.config, launcher.task_function,
                              Singleton.get_state()))
    runs = Parallel(**joblib_cfg)(delayed(execute_packed)(initial_job_idx + i, ov, blob)
                                  for i, ov in enumerate(job_overrides))
    assert isinstance(runs, list) and all(isinstance(r, JobReturn) for r in runs)
    return runs
