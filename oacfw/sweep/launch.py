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
launching process's objects for every job.

A job then runs Hydra's ``execute_job`` and ``run_job`` step by step (:func:`execute_job`,
:func:`run_job`: composition, ``HydraConfig``, output directory, logging, callbacks, the
``JobReturn``) with one copy of its config where Hydra's makes five (~45 ms per job on a
2 GHz core).  Everything else -- the loky backend, every ``hydra.launcher.*`` parameter,
the log lines -- is Hydra's joblib launcher's; the job directories, files, configs,
callbacks' view and ``JobReturn`` are tested equal to Hydra's launcher's.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import time
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn

log = logging.getLogger(__name__)

#: this process's unpickled launch contexts: blake2b digest of the pickle -> its objects
_CONTEXTS: dict[bytes, tuple] = {}


def cloudpickle() -> Any:
    """The ``cloudpickle`` module joblib uses: a dependency of joblib >= 1.6, a copy inside
    joblib before (``joblib.externals.cloudpickle``; top-level ``cloudpickle`` then comes
    only with the ray and slurm extras)."""
    try:
        import cloudpickle as module
    except ImportError:
        from joblib.externals import cloudpickle as module
    return module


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


def execute_packed(idx: int, overrides: Sequence[str], blob: bytes,
                   parent: int | None = None) -> Any:
    """Run job ``idx`` (:func:`execute_job`) with the launch context pickled in ``blob``
    (hydra context, sweep config, task function, singleton state); its ``JobReturn`` goes
    back as a :class:`PackedJobReturn`.  ``parent``: the launching process's id; the
    worker stops the moment that process is gone (:func:`watch_parent`)."""
    if parent is not None:
        watch_parent(parent)
    return PackedJobReturn.of(execute_job(idx, overrides, *context_of(blob)))


#: the launching process a worker watches (:func:`watch_parent`), once per worker
_WATCHED: dict[str, int] = {}


#: how often a worker checks that the launching process still lives [s]
WATCH_INTERVAL_S = 0.1


def watch_parent(parent: int, interval_s: float = WATCH_INTERVAL_S) -> None:
    """End this worker process as soon as ``parent`` (the process that launched the sweep)
    is gone: a SIGKILLed sweep's loky workers would otherwise run their queued jobs for
    seconds, writing into the sweep while a resume redoes the same runs.  A daemon thread
    polls ``os.getppid()`` every ``interval_s`` [s] (a worker is the launcher's child; an
    orphan is re-parented); an unfinished run's claim then names a dead process, which a
    resume takes over.  Checked at once too: a job dequeued after the parent died never
    starts."""
    import threading

    def gone() -> bool:
        return os.getppid() != parent

    if gone():
        os._exit(1)
    if _WATCHED.get("parent") == parent:
        return
    _WATCHED["parent"] = parent

    def watch() -> None:
        while not gone():
            time.sleep(interval_s)
        os._exit(1)  # nothing half-written is read: files are written atomically

    threading.Thread(target=watch, name="oacfw-watch-parent", daemon=True).start()


def _packed_config(name: str) -> property:
    """``JobReturn.<name>``, unpickled from ``_packed_<name>`` when first read."""
    def get(self: Any) -> Any:
        state = self.__dict__
        if name not in state:
            state[name] = pickle.loads(state.pop(f"_packed_{name}"))
        return state[name]

    def set_(self: Any, value: Any) -> None:
        self.__dict__.pop(f"_packed_{name}", None)
        self.__dict__[name] = value

    return property(get, set_, doc=f"the job's ``{name}`` (unpickled when first read)")


class PackedJobReturn(JobReturn):
    """A worker's ``JobReturn`` whose two configs (``cfg``, ``hydra_cfg``) travel as
    pickles made in the worker and are unpickled in the launching process only when read.

    Unpickling them is most of what the launching process does per job (~5 ms of ~8 on a
    2 GHz core: every OmegaConf node is rebuilt), on the cores the workers share, while
    Hydra's sweeper reads only ``return_value``.  The object is a ``JobReturn`` and
    compares equal to the plain one, field by field (Hydra's launcher test suites run on
    it).
    """

    cfg = _packed_config("cfg")
    hydra_cfg = _packed_config("hydra_cfg")

    @classmethod
    def of(cls, ret: Any) -> PackedJobReturn:
        """``ret`` (a ``JobReturn``) as a :class:`PackedJobReturn`."""
        return _unpack_job_return(dict(ret.__dict__))

    def __eq__(self, other: object) -> bool:  # as a JobReturn's: field by field
        if not isinstance(other, JobReturn):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name) for f in fields(JobReturn))

    __hash__ = None  # type: ignore[assignment]  # as a JobReturn's (mutable, eq)

    def __reduce__(self) -> tuple:
        state = dict(self.__dict__)
        for name in ("cfg", "hydra_cfg"):
            if name in state:  # structured configs' classes may be remade in a worker
                state[f"_packed_{name}"] = cloudpickle().dumps(state.pop(name))
        return _unpack_job_return, (state,)


def _unpack_job_return(state: dict) -> PackedJobReturn:
    """A :class:`PackedJobReturn` with the attributes ``state``."""
    packed = PackedJobReturn.__new__(PackedJobReturn)
    packed.__dict__.update(state)
    return packed


def execute_job(idx: int, overrides: Sequence[str], hydra_context: Any, config: Any,
                task_function: Any, singleton_state: dict) -> Any:
    """Hydra's joblib ``execute_job``: compose job ``idx``'s config, give it its id and
    number, and run it (:func:`run_job`)."""
    from hydra.core.singleton import Singleton
    from hydra.core.utils import setup_globals
    from omegaconf import open_dict

    setup_globals()
    Singleton.set_state(singleton_state)
    sweep_config = hydra_context.config_loader.load_sweep_config(config, list(overrides))
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = f"{sweep_config.hydra.job.name}_{idx}"
        sweep_config.hydra.job.num = idx
    return run_job(task_function, sweep_config, hydra_context)


def run_job(task_function: Any, config: Any, hydra_context: Any) -> Any:
    """Hydra's ``hydra.core.utils.run_job`` for a sweep job, with one copy of the config
    where Hydra makes five.

    The same steps, results and side effects: ``HydraConfig`` set for the job (and
    restored after), ``hydra.runtime.output_dir`` from ``hydra.sweep.dir``/``subdir``, the
    job's directory, ``hydra.job.chdir``, the job's logging, ``.hydra/`` files when
    ``hydra.output_subdir`` is set, ``hydra.job.env_set``, the callbacks and the
    ``JobReturn`` (``cfg`` the config without ``hydra``, ``hydra_cfg``, ``overrides``,
    ``working_dir``, ``status``, ``return_value``, ``task_name``) -- tested equal to
    Hydra's.  What differs is only how they are made: Hydra sets ``HydraConfig`` three
    times per job (each a masked copy of the ``hydra`` node, ~9 ms on a 2 GHz core), deep
    copies the whole config for the task (~13 ms) and the ``HydraConfig`` copy for the
    return (~9 ms).  Here ``HydraConfig`` is set once, ``hydra.runtime.output_dir`` is
    written into both the config and that copy, the task's config is a masked copy of the
    config without ``hydra`` (with the root's flags and resolver cache), and the return's
    ``hydra_cfg`` is the job's ``HydraConfig`` copy itself (dropped by the singleton when
    the job ends).
    """
    import os
    from pathlib import Path

    from hydra import version
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.utils import (JobReturn, JobRuntime, JobStatus, _flush_loggers,
                                  _save_config, configure_log, env_override)
    from omegaconf import OmegaConf, open_dict, read_write

    if config.hydra.job.chdir is None and not version.base_at_least("1.2"):
        from hydra.core.utils import run_job as hydra_run_job  # its deprecated default

        return hydra_run_job(task_function=task_function, config=config,
                             job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir",
                             hydra_context=hydra_context)
    callbacks = hydra_context.callbacks
    old_cwd = os.getcwd()
    holder = HydraConfig.instance()
    orig_hydra_cfg = holder.cfg
    holder.set_config(config)  # for ${hydra:...} in hydra.sweep.dir and subdir
    output_dir = os.path.join(str(OmegaConf.select(config, "hydra.sweep.dir")),
                              str(OmegaConf.select(config, "hydra.sweep.subdir")))
    for cfg in (config, holder.cfg):
        with read_write(cfg.hydra.runtime), open_dict(cfg.hydra.runtime):
            cfg.hydra.runtime.output_dir = os.path.abspath(output_dir)
    _chdir = None
    try:
        ret = JobReturn()
        task_cfg = OmegaConf.masked_copy(config, [k for k in config if k != "hydra"])
        for flag, value in config._metadata.flags.items():  # struct, as Hydra composes
            task_cfg._set_flag(flag, value)
        OmegaConf.copy_cache(from_config=config, to_config=task_cfg)
        ret.cfg = task_cfg
        ret.hydra_cfg = hydra_cfg = holder.cfg
        ret.overrides = OmegaConf.to_container(config.hydra.overrides.task)
        Path(output_dir).mkdir(parents=True, exist_ok=True)
        _chdir = bool(hydra_cfg.hydra.job.chdir)  # None: False since version_base 1.2
        if _chdir:
            os.chdir(output_dir)
            ret.working_dir = output_dir
        else:
            ret.working_dir = os.getcwd()
        configure_log(config.hydra.job_logging, config.hydra.verbose)
        if config.hydra.output_subdir is not None:
            hydra_output = Path(config.hydra.runtime.output_dir) / Path(
                config.hydra.output_subdir)
            _save_config(task_cfg, "config.yaml", hydra_output)
            _save_config(hydra_cfg, "hydra.yaml", hydra_output)
            _save_config(config.hydra.overrides.task, "overrides.yaml", hydra_output)
        with env_override(hydra_cfg.hydra.job.env_set):
            callbacks.on_job_start(config=config, task_function=task_function)
            try:
                ret.return_value = task_function(task_cfg)
                ret.status = JobStatus.COMPLETED
            except Exception as e:
                ret.return_value = e
                ret.status = JobStatus.FAILED
        ret.task_name = JobRuntime.instance().get("name")
        _flush_loggers()
        callbacks.on_job_end(config=config, job_return=ret)
        # from here self-contained, as Hydra's copy is: what a worker pickles back is the
        # Hydra config alone, not also the job's config it interpolated into (33 -> 18 kB)
        hydra_cfg.hydra._set_parent(hydra_cfg)
        return ret
    finally:
        holder.cfg = orig_hydra_cfg
        if _chdir:
            os.chdir(old_cwd)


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
    with the context pickled once (see the module docstring).  With one worker
    (``hydra.launcher.n_jobs=1``) the jobs run in this process, nothing pickled, as
    joblib runs them then."""
    from hydra.core.singleton import Singleton
    from hydra.core.utils import JobReturn, configure_log, filter_overrides, setup_globals
    from hydra_plugins.hydra_joblib_launcher import _core
    from joblib import Parallel, delayed, effective_n_jobs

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

    context = (launcher.hydra_context, launcher.config, launcher.task_function,
               Singleton.get_state())
    if effective_n_jobs(joblib_cfg.get("n_jobs", -1)) == 1:  # in this process, as joblib
        runs = [execute_job(initial_job_idx + i, ov, *context)
                for i, ov in enumerate(job_overrides)]
    else:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        blob = cloudpickle().dumps(context)
        parent = os.getpid()  # the workers stop when this process is gone
        runs = Parallel(**joblib_cfg)(delayed(execute_packed)(initial_job_idx + i, ov, blob,
                                                              parent)
                                      for i, ov in enumerate(job_overrides))
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        log.info("Ran {} jobs in {:.2f} s; this process used {:.3f} s of CPU meanwhile "
                 "({:.1f} ms per job)".format(len(runs), wall, cpu, 1e3 * cpu / max(1, len(runs))))
    assert isinstance(runs, list) and all(isinstance(r, JobReturn) for r in runs)
    return runs
