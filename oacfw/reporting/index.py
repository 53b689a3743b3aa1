"""The results index: every run's ``result.json`` below a directory, read once and kept.

``result.json`` stays the source of truth; the index is a cache of what was read from it,
one JSON line per run in ``<dir>/.oacfw-index.jsonl`` (plus a header line), so that a
leaderboard over 10^4 run directories reads one file instead of 10^4.  Each entry carries
the ``(size, mtime_ns, inode)`` the file had *when it was read* (taken from the open file,
so content and stamp belong together); an entry is used only while the file still has that
stamp, else the file is read again.  Files that appeared are read, files that vanished are
dropped, a file that cannot be read is reported (never cached), and an index that is
missing, unreadable or written by another oacfw / result schema is rebuilt.  The index is
replaced atomically (:func:`oacfw.run.files.write_text_atomic`); a directory that cannot be
written gets no index and is simply read.

The per-metric declarations (``metric_info``) are the same for nearly every run, so the
index stores each distinct set once and the runs refer to it.

Hidden directories (``.hydra``, ``.submitit``, ...) are not searched for runs.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

import oacfw
from oacfw.run.results import SCHEMA_VERSION, MetricInfo, RunResult
from oacfw.run.rundir import CLAIM

log = logging.getLogger(__name__)
INDEX_NAME = ".oacfw-index.jsonl"
INDEX_FORMAT = 1


#: what a run directory holds from its start: its claim or Hydra's .hydra/ (oacfw.run.rundir)
_STARTED = (CLAIM, ".hydra")


def _walk(root: Path) -> tuple[list[Path], list[Path]]:
    """Every ``result.json`` below ``root``, and every *partial* run directory (started,
    see :data:`_STARTED`, but without a ``result.json``: killed or still running); hidden
    directories are skipped.  Both sorted; one ``scandir`` per directory."""
    found, partial = [], []
    stack = [str(root)]
    while stack:
        d = stack.pop()
        try:
            with os.scandir(d) as it:
                entries = list(it)
        except OSError:
            continue
        names = {e.name for e in entries}
        if "result.json" in names:
            found.append(Path(d) / "result.json")
        elif any(m in names for m in _STARTED):
            partial.append(Path(d))
        stack += [e.path for e in entries
                  if not e.name.startswith(".") and e.is_dir(follow_symlinks=False)]
    return sorted(found), sorted(partial)


def _stamp(st: os.stat_result) -> list[int]:
    return [st.st_size, st.st_mtime_ns, st.st_ino]


def _header() -> dict[str, Any]:
    return {"oacfw_index": INDEX_FORMAT, "oacfw_version": oacfw.__version__,
            "schema_version": SCHEMA_VERSION}


class RunIndex:
    """The index of one directory (see the module docstring)."""

    def __init__(self, root: str | Path, write: bool = True):
        self.root = Path(root)
        self.write = write
        self.path = self.root / INDEX_NAME
        self.entries: dict[str, dict[str, Any]] = {}  # relative path -> entry
        self.infos: dict[str, dict[str, Any]] = {}  # digest -> metric_info (raw)
        self.read_files = 0  # result.json files read (not served by the index)
        self.partial: list[Path] = []  # run directories without a result (last refresh)

    def _load(self) -> None:
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
            if not lines or json.loads(lines[0]) != _header():
                return
            for line in lines[1:]:
                rec = json.loads(line)
                if "info" in rec:
                    self.infos[rec["digest"]] = rec["info"]
                else:
                    self.entries[rec["path"]] = rec
        except (OSError, ValueError, KeyError, TypeError):
            self.entries, self.infos = {}, {}  # unreadable: rebuilt from the files

    def _read(self, f: Path) -> dict[str, Any]:
        """Read and validate one ``result.json``; the entry to index."""
        with open(f, "rb") as fh:  # the stamp is taken before the read: never newer
            stamp = _stamp(os.fstat(fh.fileno()))
            result = RunResult.load(f)  # the schema's own checks and messages
        raw = result.model_dump(mode="json")
        info = raw.pop("metric_info")
        digest = hashlib.sha1(json.dumps(info, sort_keys=True).encode()).hexdigest()
        self.infos.setdefault(digest, info)
        self.read_files += 1
        return {"path": str(f.relative_to(self.root)), "stamp": stamp, "info_ref": digest,
                "result": raw}

    def refresh(self, use: bool = True
                ) -> tuple[list[tuple[Path, RunResult]], list[tuple[Path, str]]]:
        """Bring the index up to date with the files and return (runs, unreadable);
        ``use=False`` ignores a stored index (every file is read)."""
        if use:
            self._load()
        files, partial = _walk(self.root)
        fresh: dict[str, dict[str, Any]] = {}
        bad: list[tuple[Path, str]] = []
        changed = False
        for f in files:
            rel = str(f.relative_to(self.root))
            entry = self.entries.get(rel)
            try:
                if entry is None or _stamp(f.stat()) != entry["stamp"]:
                    entry = self._read(f)
                    changed = True
            except Exception as exc:  # a corrupt file must not hide the others
                bad.append((f.resolve(), f"{type(exc).__name__}: {exc}"))
                continue
            fresh[rel] = entry
        changed |= fresh.keys() != self.entries.keys()
        self.entries = fresh
        if changed and self.write:
            self._save()
        infos = {d: {k: MetricInfo.model_construct(**v) for k, v in i.items()}
                 for d, i in self.infos.items()}
        runs = []
        root = self.root.resolve()  # once: per run it was 10^4 syscall chains
        self.partial = [root / p.relative_to(self.root) for p in partial]
        for rel, entry in fresh.items():
            result = RunResult.model_validate(entry["result"])
            result.metric_info = infos[entry["info_ref"]]
            runs.append((root / rel, result))
        return runs, bad

    def _save(self) -> None:
        from oacfw.run.files import write_text_atomic

        used = {e["info_ref"] for e in self.entries.values()}
        self.infos = {d: i for d, i in self.infos.items() if d in used}
        lines = [json.dumps(_header())]
        lines += [json.dumps({"digest": d, "info": i}) for d, i in self.infos.items()]
        lines += [json.dumps(e, separators=(",", ":")) for e in self.entries.values()]
        try:
            write_text_atomic(self.path, "\n".join(lines) + "\n")
        except OSError as exc:  # a read-only tree: no index, nothing lost
            log.debug("no results index in %s: %s", self.root, exc)
