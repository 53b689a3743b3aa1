"""Run directories: one run per directory, claimed before anything is written into it.

A run claims its directory by creating ``.oacfw-run`` exclusively (a hard link of a
complete temporary file, so the claim is atomic and never half-written).  The claim holds
the run id, the process id and the host.  A directory that is already claimed, or that
holds a ``result.json``, belongs to another run: :func:`claim` refuses it with
:class:`~oacfw.errors.RunDirectoryInUseError` unless ``overwrite`` is set (and even then
never while the owning run is in progress: claim not yet released by :func:`release` and
its process alive on this host).  ``takeover`` (used by a resumed
sweep for a run that did not complete) takes the directory over from a dead process.
A run that replaces another (``overwrite``, ``takeover``) first removes every file of the
old run (``result.json``, ``trace.npz``, ``.hydra/``, its log...): a replaced run keeps
nothing of the old one.  A directory that cannot be written (read-only, disk full) is
:class:`~oacfw.errors.RunDirectoryError`, with nothing left behind.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import logging
import os
import shutil
import socket
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from oacfw.errors import RunDirectoryError, RunDirectoryInUseError
from oacfw.run.files import write_text_atomic

CLAIM = ".oacfw-run"


def new_run_id() -> str:
    """A fresh run id (32 hex digits of a random UUID)."""
    return uuid.uuid4().hex


@dataclass(frozen=True)
class Claim:
    """Who owns a run directory."""

    run_id: str | None
    pid: int | None = None
    host: str | None = None
    created_at: str | None = None
    finished: bool = False

    def alive(self) -> bool:
        """Whether the owning run is still running: not released, and its process alive
        (on this host; a process elsewhere is taken as gone)."""
        if self.finished or self.pid is None or self.host != socket.gethostname():
            return False
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def describe(self) -> str:
        who = f"run {self.run_id}" if self.run_id else "another run"
        extra = [f"pid {self.pid} on {self.host}"] if self.pid else []
        if self.created_at:
            extra.append(f"started {self.created_at}")
        return who + (f" ({', '.join(extra)})" if extra else "")


def read_claim(run_dir: str | Path) -> Claim | None:
    """The claim of ``run_dir``; for an unclaimed directory holding a ``result.json``, a
    claim built from that result (run id only); ``None`` if the directory is free."""
    run_dir = Path(run_dir)
    try:
        raw = json.loads((run_dir / CLAIM).read_text())
        return Claim(raw.get("run_id"), raw.get("pid"), raw.get("host"), raw.get("created_at"),
                     bool(raw.get("finished")))
    except FileNotFoundError:
        pass
    except (OSError, ValueError, AttributeError):
        return Claim(None)
    result = run_dir / "result.json"
    if result.exists():
        try:
            return Claim(json.loads(result.read_text()).get("run_id"))
        except (OSError, ValueError, AttributeError):
            return Claim(None)
    return None


def release(run_dir: str | Path, run_id: str) -> None:
    """Mark the claim of ``run_id`` on ``run_dir`` finished (its result is written)."""
    holder = read_claim(run_dir)
    if holder is not None and holder.run_id == run_id:
        write_text_atomic(Path(run_dir) / CLAIM, json.dumps(
            {"run_id": run_id, "pid": holder.pid, "host": holder.host,
             "created_at": holder.created_at, "finished": True}))


def unclaim(run_dir: str | Path, run_id: str, remove_dir: bool) -> None:
    """Undo :func:`claim` of ``run_id`` before the run wrote anything (a configuration
    refused in setup): its claim goes, and with ``remove_dir`` (the claim made it) the
    directory too when nothing else is in it."""
    holder = read_claim(run_dir)
    if holder is None or holder.run_id != run_id:
        return
    with contextlib.suppress(OSError):
        (Path(run_dir) / CLAIM).unlink()
        if remove_dir:
            Path(run_dir).rmdir()  # (only if empty)


def result_status(run_dir: str | Path) -> str | None:
    """The ``status`` of ``run_dir``'s ``result.json`` (``None``: none, or unreadable)."""
    try:
        raw = json.loads((Path(run_dir) / "result.json").read_text())
    except (OSError, ValueError):
        return None
    return raw.get("status") if isinstance(raw, dict) else None


def complete_result(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a readable ``result.json`` of a run that ran to its end."""
    return result_status(run_dir) in ("completed", "terminated")


def claim(run_dir: str | Path, run_id: str, *, overwrite: bool = False,
          takeover: bool = False) -> None:
    """Make ``run_dir`` the directory of run ``run_id`` (created if needed).

    Idempotent for the same ``run_id``.

    Args:
        overwrite: replace another run's (finished or dead) directory.
        takeover: replace the claim of a run whose process is no longer alive, when the
            directory has no complete ``result.json`` (a killed or failed run: resume).

    Raises:
        RunDirectoryInUseError: the directory belongs to another run, naming it and what to do.
    """
    run_dir = Path(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        if _link_claim(run_dir, run_id):
            return
    except OSError as exc:
        raise unwritable(run_dir, exc) from None
    holder = read_claim(run_dir)
    if holder is None or holder.run_id == run_id:
        _write_claim(run_dir, run_id)
        return
    if holder.alive():
        raise RunDirectoryInUseError(
            run_dir, holder.run_id,
            f"run directory {run_dir} is in use by {holder.describe()}, which is still "
            f"running; nothing was written. Choose another directory (hydra.run.dir=... or "
            f"leave the default, which is unique per run)"
            + ("; a worker of a killed sweep stops within a second: resume again then."
               if takeover else "."))
    has_result = (run_dir / "result.json").exists()
    if overwrite or (takeover and not complete_result(run_dir)):
        _write_claim(run_dir, run_id)
        try:
            _clear_old_run(run_dir)
        except OSError as exc:
            raise unwritable(run_dir, exc) from None
        return
    what = "holds the results of" if has_result else "belongs to"
    if takeover:  # resume=true was given: it skips only a complete run of the same config
        todo = ("resume=true skips a complete run only when its configuration (config_hash) "
                "is the one asked for now: give the overrides of the sweep being resumed, "
                "replace it with overwrite=true, or choose another directory "
                "(hydra.sweep.dir=...).")
    else:
        todo = ("Choose another directory (hydra.run.dir=... / hydra.sweep.dir=..., or leave "
                "the default, which is unique per run), resume an interrupted sweep with "
                "resume=true, or replace it with overwrite=true.")
    raise RunDirectoryInUseError(
        run_dir, holder.run_id,
        f"run directory {run_dir} {what} {holder.describe()}; refusing to write into it. "
        + todo)


#: top-level options that change how a sweep treats its directory, not what it runs
_OPTIONS = ("resume", "overwrite")


def _run_overrides(overrides: list[str]) -> list[str]:
    """A sweep's task overrides without :data:`_OPTIONS`, as a sorted list, each as typed
    (``oacfw`` forces a plugin parameter with ``++``: ``scenario.duration=5``)."""
    out = []
    for o in overrides:
        if o.lstrip("+~").split("=")[0] in _OPTIONS:
            continue
        if o.startswith("++") and o[2:].startswith(("controller.", "scenario.", "plant.")):
            o = o[2:]
        out.append(o)
    return sorted(out)


def _sweeper_params(config: Any) -> dict:
    """``hydra.sweeper.params`` of a sweep's config, unresolved (``{}`` if none)."""
    from omegaconf import DictConfig, OmegaConf

    node = OmegaConf.select(config, "hydra.sweeper.params")
    return OmegaConf.to_container(node, resolve=False) if isinstance(node, DictConfig) else {}


def check_sweep_dir(config: Any) -> None:
    """Refuse a sweep (before anything is written) whose ``hydra.sweep.dir`` holds the runs
    of an earlier sweep, unless ``overwrite=true``, or ``resume=true`` with the overrides
    that sweep was started with: its ``multirun.yaml`` and runs then stay as they are, and
    a directory's ``multirun.yaml`` always describes its runs.

    Args:
        config: the sweep's composed config (with its ``hydra`` node).

    Raises:
        RunDirectoryInUseError: naming the directory, what it holds and what to do.
        RunDirectoryError: the directory cannot be created or written.
    """
    from omegaconf import OmegaConf

    sweep_dir = Path(str(config.hydra.sweep.dir))
    try:  # a read-only or full disk: one message now, not a traceback from Hydra
        sweep_dir.mkdir(parents=True, exist_ok=True)
        probe = sweep_dir / f".oacfw-probe.{uuid.uuid4().hex[:12]}.tmp"
        try:
            probe.write_text("")
        finally:
            with contextlib.suppress(OSError):
                probe.unlink()
    except OSError as exc:
        raise unwritable(sweep_dir, exc, "sweep directory") from None
    recorded = sweep_dir / "multirun.yaml"
    if bool(config.get("overwrite")) or not recorded.is_file():
        return
    n_runs = sum(1 for _ in sweep_dir.glob("*/result.json"))
    n_claims = sum(1 for _ in sweep_dir.glob(f"*/{CLAIM}"))
    if not (n_runs or n_claims):
        return
    holds = f"{max(n_runs, n_claims)} run directories"
    if not bool(config.get("resume")):
        raise RunDirectoryInUseError(
            sweep_dir, None,
            f"sweep directory {sweep_dir} holds the {holds} of an earlier sweep; refusing "
            f"to start (its runs and multirun.yaml are untouched). Resume it with "
            f"resume=true and the same overrides, replace it with overwrite=true, or choose "
            f"another directory (hydra.sweep.dir=..., or leave the default, which is unique "
            f"per sweep).")
    try:
        old = OmegaConf.load(recorded)
        before = [str(o) for o in OmegaConf.to_container(old.hydra.overrides.task)]
        params_before = _sweeper_params(old)
    except Exception as exc:  # a hand-edited or torn file: cannot tell what ran there
        raise RunDirectoryInUseError(
            sweep_dir, None, f"resume=true into {sweep_dir}: its multirun.yaml cannot be "
            f"read ({type(exc).__name__}: {exc}), so the sweep that ran there is unknown; "
            f"replace it with overwrite=true or choose another directory.") from None
    now = [str(o) for o in OmegaConf.to_container(config.hydra.overrides.task)]
    params_now = _sweeper_params(config)
    a, b = _run_overrides(before), _run_overrides(now)
    if a == b and params_before == params_now:
        return
    gone = [o for o in a if o not in b]
    new = [o for o in b if o not in a]
    changed = "; ".join(filter(None, [
        f"given before, not now: {' '.join(gone)}" if gone else "",
        f"new now: {' '.join(new)}" if new else "",
        "the sweeper's params differ" if params_before != params_now else ""]))
    raise RunDirectoryInUseError(
        sweep_dir, None,
        f"resume=true into {sweep_dir}: that sweep was started with other overrides "
        f"({changed}); refusing to start, so that its runs and multirun.yaml keep "
        f"describing each other. A resume redoes the missing and failed runs of the same "
        f"sweep: give its overrides ({' '.join(a) or 'none'}), replace it with "
        f"overwrite=true, or choose another directory (hydra.sweep.dir=...).")


def _body(run_id: str) -> str:
    return json.dumps({"run_id": run_id, "pid": os.getpid(), "host": socket.gethostname(),
                       "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat()})


def _link_claim(run_dir: Path, run_id: str) -> bool:
    """Claim a directory with no ``result.json`` atomically (hard link of a complete
    temporary file; fails if a claim exists); whether it was claimed.  The temporary file
    is removed whatever happens (a disk full half-way through writing it)."""
    if (run_dir / "result.json").exists():
        return False
    tmp = run_dir / f".oacfw-run.{run_id}.tmp"
    try:
        tmp.write_text(_body(run_id))
        os.link(tmp, run_dir / CLAIM)
        return True
    except FileExistsError:
        return False
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _write_claim(run_dir: Path, run_id: str) -> None:
    try:
        write_text_atomic(run_dir / CLAIM, _body(run_id))
    except OSError as exc:
        raise unwritable(run_dir, exc) from None


def _open_logs(run_dir: Path) -> set[Path]:
    """The files in ``run_dir`` this process's logging handlers write (Hydra's job log)."""
    loggers = [logging.getLogger(), *logging.Logger.manager.loggerDict.values()]
    out = set()
    for lg in loggers:
        for h in getattr(lg, "handlers", ()):
            if isinstance(h, logging.FileHandler):
                path = Path(h.baseFilename)
                if path.parent.resolve() == run_dir.resolve():
                    out.add(path.name)
    return out


def _clear_old_run(run_dir: Path) -> None:
    """Remove every file of the run being replaced, but the new claim; a log file this
    process already writes there (Hydra opened it before the job started) is emptied."""
    logs = _open_logs(run_dir)
    for entry in run_dir.iterdir():
        if entry.name == CLAIM:
            continue
        if entry.name in logs:
            os.truncate(entry, 0)
        elif entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def unwritable(run_dir: str | Path, exc: OSError, what: str = "run directory"
               ) -> RunDirectoryError:
    """The one-paragraph error for a directory that cannot be written (``exc``)."""
    code = errno.errorcode.get(exc.errno, "") if exc.errno else ""
    why = f"{exc.strerror or exc}" + (f" ({code})" if code else "")
    hint = {errno.ENOSPC: "free some space", errno.EDQUOT: "free some space",
            errno.EROFS: "choose a directory on a writable file system"}.get(
        exc.errno, "make it writable")
    return RunDirectoryError(
        run_dir, f"cannot write the {what} {run_dir}: {why}. Nothing of this "
        f"{what.split()[0]} was kept there. {hint[0].upper() + hint[1:]}, or choose another directory "
        f"(hydra.run.dir=... / hydra.sweep.dir=...).")


__all__ = ["check_sweep_dir", "unwritable", "CLAIM", "Claim", "claim", "complete_result", "new_run_id", "read_claim", "release"]
