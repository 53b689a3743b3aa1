"""Progress and outcome of a ``--multirun`` sweep, seen from the process that launched it.

Registered in ``conf/config.yaml`` as ``hydra.callbacks.progress``.  Whatever the launcher
(joblib workers, a Ray cluster, SLURM through submitit), the runs of a sweep write their
``result.json`` below the sweep directory, so the launching process follows the sweep by
watching those files: a background thread counts the new ones (and reads their
``status``) every ``interval_s`` seconds.

- On a terminal: a live bar (tqdm) with runs done / failed and the ETA.  Not on a terminal
  (pytest, CI, a log file): no bar, one summary line at the end.
- The number of runs is the basic sweeper's (the product of the swept values); with another
  sweeper it is unknown and the bar shows no ETA.
- :func:`last_exit_code` gives the sweep's exit code (0 all completed/terminated, 1 a run
  failed, 2 a configuration was rejected) for ``oacfw``'s own exit code, whichever process
  ran the jobs.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)
_EXIT = {"completed": 0, "terminated": 0, "failed": 1, "invalid": 2}
_last: dict[str, Any] = {}


def count_jobs(config: DictConfig) -> int | None:
    """Number of jobs the basic sweeper makes of this sweep config (None for others)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    sweeper = config.hydra.sweeper
    if sweeper.get("_target_") not in (
            "hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
            "hydra_plugins.oacfw_sweeper.oacfw_sweeper.OacfwSweeper"):
        return None
    try:
        params = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
        task = OmegaConf.to_container(config.hydra.overrides.task, resolve=False)
        overrides = OverridesParser.create().parse_overrides([*params, *task])
        return sum(len(b) for b in BasicSweeper.split_arguments(overrides, None))
    except Exception:  # an unusual override: no total, no ETA
        log.debug("could not count the jobs of the sweep", exc_info=True)
        return None


def started() -> bool:
    """Whether this process launched a sweep (its jobs may have failed to complete)."""
    return bool(_last.get("started"))


def last_exit_code() -> int | None:
    """Exit code of the last sweep this process launched (None if none): the worst of its
    runs' results, of the codes its jobs returned (a job refused by its run directory
    writes no result) and of the sweep's own refusal (:func:`refuse`)."""
    codes = [_last[k] for k in ("exit_code", "job_codes", "refused") if k in _last]
    return max(codes) if codes else None


def record_jobs(returns: Any) -> None:
    """Record the exit codes the jobs of a sweep returned (``oacfw``'s task returns its
    code; a job that raised counts 1).  ``returns``: the sweeper's batches of
    ``JobReturn``."""
    from hydra.core.utils import JobStatus

    codes = []
    for batch in returns or []:
        for ret in batch:
            if ret.status == JobStatus.FAILED:
                codes.append(1)
            else:
                value = getattr(ret, "_return_value", None)
                codes.append(value if isinstance(value, int) and not isinstance(value, bool)
                             else 0)
    _last["job_codes"] = max(codes, default=0)


def refuse(sweep_dir: str | Path, message: str, code: int = 2) -> None:
    """The sweep into ``sweep_dir`` was refused before any job started (exit ``code``):
    say why, once."""
    print(f"oacfw: error: {message}", file=sys.stderr, flush=True)
    _last["refused"] = code
    _last["refused_dir"] = str(Path(sweep_dir))


def refused(sweep_dir: str | Path) -> bool:
    """Whether the last sweep, into ``sweep_dir``, was refused before any job started."""
    return _last.get("refused_dir") == str(Path(sweep_dir))


class SweepProgress(Callback):
    """Live progress (done / failed / ETA) and the outcome of a sweep.

    Args:
        interval_s: how often the sweep directory is scanned [s].
        bar: ``True``/``False`` forces the bar on/off; ``None`` = only on a terminal.
    """

    def __init__(self, interval_s: float = 0.5, bar: bool | None = None) -> None:
        self.interval_s = float(interval_s)
        self.bar = bar
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seen: dict[Path, str] = {}
        self._before: set[Path] = set()
        self._nested = False
        self._done_names: set[str] = set()  # top-level run directories read or there before
        self._lock = threading.Lock()
        self._tqdm: Any = None

    # the launcher ships the callbacks to its workers with the job: only the settings travel
    def __getstate__(self) -> dict[str, Any]:
        return {"interval_s": self.interval_s, "bar": self.bar}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)

    # -- scanning ---------------------------------------------------------------------
    def _candidates(self, full: bool) -> list[Path]:
        """The ``result.json`` files a scan reads: none it has read, none there before the
        sweep.  Periodically, one listing of the sweep directory: the result of each run
        directory not finished yet (where Hydra puts them, unless ``hydra.sweep.subdir``
        has a ``/``); a recursive walk with ``full`` (the last scan, so the counts and the
        exit code hold whatever the layout) or nested subdirectories.  With 10^4 finished
        runs: ~10 ms for the listing, 1.1 s for the walk (AMD EPYC), every ``interval_s``."""
        if full or self._nested:
            found = self.sweep_dir.glob("**/result.json")
            return [f for f in found if f not in self._seen and f not in self._before]
        try:
            with os.scandir(self.sweep_dir) as entries:  # names only: no Path per run
                return [Path(e.path) / "result.json" for e in entries
                        if e.name not in self._done_names and e.is_dir()]
        except FileNotFoundError:  # no run has started yet
            return []

    def _scan(self, full: bool = False) -> None:
        """Read the status of every ``result.json`` new since the sweep started."""
        for f in self._candidates(full):
            try:
                status = json.loads(f.read_text())["status"]
            except (OSError, ValueError, KeyError):  # not there or being written: next scan
                continue
            with self._lock:
                self._seen[f] = status
                if f.parent.parent == self.sweep_dir:
                    self._done_names.add(f.parent.name)
                if self._tqdm is not None:
                    self._tqdm.set_postfix_str(self._counts_str(), refresh=False)
                    self._tqdm.update(1)

    def counts(self) -> dict[str, int]:
        """Runs finished so far: ``done`` (completed or terminated), ``failed``, ``invalid``."""
        st = list(self._seen.values())
        return {"done": sum(s in ("completed", "terminated") for s in st),
                "failed": st.count("failed"), "invalid": st.count("invalid")}

    def _counts_str(self) -> str:
        c = self.counts()
        return f"done {c['done']}, failed {c['failed']}" + (
            f", invalid {c['invalid']}" if c["invalid"] else "")

    def _poll(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self._scan()
            except Exception:  # progress must never break a sweep
                log.debug("progress scan failed", exc_info=True)

    # -- Hydra callback ---------------------------------------------------------------
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self.sweep_dir = Path(str(config.hydra.sweep.dir))
        subdir = OmegaConf.to_container(config.hydra.sweep, resolve=False).get("subdir")
        self._nested = "/" in str(subdir)
        self.total = count_jobs(config)
        self._before = set(self.sweep_dir.glob("**/result.json")) if self.sweep_dir.is_dir() \
            else set()
        self._done_names = {f.parent.name for f in self._before
                            if f.parent.parent == self.sweep_dir}
        self._seen.clear()
        self._t0 = time.perf_counter()
        _last.clear()
        _last["started"] = True
        show = sys.stderr.isatty() if self.bar is None else self.bar
        if show:
            from tqdm import tqdm

            self._tqdm = tqdm(total=self.total, unit="run", desc="oacfw sweep",
                              dynamic_ncols=True, file=sys.stderr)
        self._stop.clear()
        self._thread = threading.Thread(target=self._poll, name="oacfw-sweep-progress",
                                        daemon=True)
        self._thread.start()

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._scan(full=True)
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None
        if refused(self.sweep_dir):  # no job ran: the refusal said why, and there is no tally
            return
        c = self.counts()
        n = sum(c.values())
        missing = (self.total - n) if self.total is not None else 0
        _last["exit_code"] = max([_EXIT.get(s, 1) for s in self._seen.values()], default=0)
        _last["counts"] = c
        log.info("oacfw: %d runs in %.1f s: %s%s", n, time.perf_counter() - self._t0,
                 self._counts_str(), f"; {missing} without a result" if missing > 0 else "")
