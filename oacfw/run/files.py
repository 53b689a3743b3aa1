"""Atomic file writes: a reader sees the old file or the whole new one, never a torn one.

Every file oacfw writes for others to read (``result.json``, ``trace.npz``, the run
directory's claim and ``.hydra/`` copies, the leaderboard files) goes through
:func:`atomic_path`: the content is written to a temporary file in the same directory,
which then replaces the target with :func:`os.replace` (atomic on POSIX and Windows).
A process killed mid-write leaves at most a hidden ``.<name>.<hex>.tmp<suffix>`` file,
which no reader looks for.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    The temporary name keeps ``path``'s suffix (``np.savez`` appends ``.npz`` otherwise).
    On an exception the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


__all__ = ["atomic_path", "write_text_atomic"]
