"""Run directories: one run per directory, claimed before anything is written into it.

A run claims its directory by creating ``.oacfw-run`` exclusively (a hard link of a
complete temporary file, so the claim is atomic and never half-written).  The claim holds
the run id, the process id and the host.  A directory that is already claimed, or that
holds a ``result.json``, belongs to another run: :func:`claim` refuses it with
:class:`~oacfw.errors.RunDirectoryInUseError` unless ``overwrite`` is set (and even then
never while the owning run is in progress: claim not yet released by :func:`release` and
its process alive on this host).  ``takeover`` (used by a resumed
sweep for a run that did not complete) takes the directory over from a dead process.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import uuid
from dataclasses import dataclass
from pathlib import Path

from oacfw.errors import RunDirectoryInUseError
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


def complete_result(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a readable ``result.json`` of a run that ran to its end."""
    try:
        raw = json.loads((Path(run_dir) / "result.json").read_text())
        return isinstance(raw, dict) and raw.get("status") in ("completed", "terminated")
    except (OSError, ValueError):
        return False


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
    run_dir.mkdir(parents=True, exist_ok=True)
    body = json.dumps({"run_id": run_id, "pid": os.getpid(), "host": socket.gethostname(),
                       "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat()})
    target = run_dir / CLAIM
    if not (run_dir / "result.json").exists():
        tmp = run_dir / f".oacfw-run.{run_id}.tmp"
        tmp.write_text(body)
        try:
            os.link(tmp, target)  # atomic, and fails if a claim exists
            return
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    holder = read_claim(run_dir)
    if holder is None or holder.run_id == run_id:
        write_text_atomic(target, body)
        return
    if holder.alive():
        raise RunDirectoryInUseError(
            run_dir, holder.run_id,
            f"run directory {run_dir} is in use by {holder.describe()}, which is still "
            f"running; nothing was written. Choose another directory (hydra.run.dir=... or "
            f"leave the default, which is unique per run).")
    has_result = (run_dir / "result.json").exists()
    if overwrite or (takeover and not complete_result(run_dir)):
        write_text_atomic(target, body)
        return
    what = "holds the results of" if has_result else "belongs to"
    raise RunDirectoryInUseError(
        run_dir, holder.run_id,
        f"run directory {run_dir} {what} {holder.describe()}; refusing to write into it. "
        f"Choose another directory (hydra.run.dir=... / hydra.sweep.dir=..., or leave the "
        f"default, which is unique per run), resume an interrupted sweep with resume=true, "
        f"or replace it with overwrite=true.")


__all__ = ["CLAIM", "Claim", "claim", "complete_result", "new_run_id", "read_claim", "release"]
