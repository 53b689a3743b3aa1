"""Generated blocks in Markdown files: ``python -m oacfw.reporting.readme SWEEP FILE...``.

A block is a pair of markers with generated text between them::

    <!-- oacfw:paper-table -->
    | scenario | controller | ...
    <!-- /oacfw:paper-table -->

``NAME`` picks a generator from :data:`BLOCKS` (name -> function of a :class:`Sweep`
returning Markdown).  The command reads every run below ``SWEEP`` (a sweep or paper
directory, e.g. the one ``oacfw -m +experiment=paper`` writes), regenerates every block of
every file named and writes the files back; ``--check`` writes nothing and exits 1 with a
diff when a block differs.  Text outside the markers is never touched; a marker with no
generator is an error naming the known ones; a block whose generator needs another kind of
sweep (it raises :class:`OtherSweep`: the suite's blocks, ``python -m oacfw.reporting.readme
suite-v1/<run> README.md``) is kept as it is.  Numbers in README.md and docs/ come from
here, never from typing them in (``tests/test_readme_blocks.py`` holds that in place).

``--digest FILE`` also writes the sweep's results (every ``result.json``, one JSON line each,
gzip-compressed) to ``FILE``; ``SWEEP`` may be such a digest.  The suite's blocks are
committed with their digest (``docs/data/suite-v1.jsonl.gz``): a suite run takes minutes,
so the tests regenerate the blocks from the digest and re-run a sample of its runs
(``tests/test_suite_digest.py``) instead of the whole suite.

Adding a block: decorate a function ``(Sweep) -> str`` with ``@block("my-name")`` in a
module listed in :data:`BLOCK_MODULES` (imported on first use).
"""

from __future__ import annotations

import argparse
import datetime as dt
import difflib
import functools
import gzip
import importlib
import re
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from oacfw.errors import OacfwError
from oacfw.reporting.leaderboard import Leaderboard, build
from oacfw.run.results import RunResult
from oacfw.reporting.runs import Run, load_runs, variant_keys
from oacfw.run.trace import RunData

#: Modules whose ``@block`` generators the command knows (imported on first use).
BLOCK_MODULES = ("oacfw.reporting.blocks", "oacfw.reporting.blocks_controllers",
                 "oacfw.reporting.suite_blocks", "oacfw.reporting.sensitivity_blocks",
                 "oacfw.reporting.speed_blocks")
BLOCKS: dict[str, Callable[[Sweep], str]] = {}
MARKER = re.compile(r"<!-- oacfw:(?P<name>[a-z0-9][a-z0-9-]*) -->\n(?P<body>.*?)"
                    r"<!-- /oacfw:(?P=name) -->", re.S)


class OtherSweep(OacfwError):
    """Raised by a generator whose block comes from another kind of sweep (the suite's
    blocks from a suite run, the paper's from a paper run): :func:`render` keeps that
    block as it is, so one file can hold blocks of both."""


def block(name: str) -> Callable[[Callable[[Sweep], str]], Callable[[Sweep], str]]:
    """Register a block generator under ``name`` (a duplicate name is an error)."""
    def deco(fn):
        if name in BLOCKS and BLOCKS[name] is not fn:
            raise OacfwError(f"block {name!r} is defined twice: {BLOCKS[name].__module__} "
                             f"and {fn.__module__}")
        BLOCKS[name] = fn
        return fn
    return deco


def known_blocks() -> dict[str, Callable[[Sweep], str]]:
    for mod in BLOCK_MODULES:
        importlib.import_module(mod)
    return BLOCKS


@dataclass(frozen=True)
class Provenance:
    """What a generated block says of the runs behind it (:meth:`Sweep.provenance`).

    Attributes:
        runs: ``"N runs (k completed, ...)"``; seeds: ``"seeds a–b"``;
        span: ``"first to last run start S s on <CPU>"``.
    """

    runs: str
    seeds: str
    span: str


@dataclass
class Sweep:
    """The runs below one directory, found by controller and scenario (variant) key.

    Attributes:
        root: the directory.
        runs: every readable run.
        leaderboard: the runs aggregated as the sweep's leaderboard is.
    """

    root: Path
    runs: list[Run]
    leaderboard: Leaderboard

    def provenance(self, seeds: Iterable[int]) -> Provenance:
        """What a block says of the runs behind it, ``seeds`` being the seeds they ran."""
        status: dict[str, int] = {}
        for r in self.runs:
            status[r.result.status] = status.get(r.result.status, 0) + 1
        stamps = sorted(dt.datetime.fromisoformat(r.result.created_at) for r in self.runs)
        span = (stamps[-1] - stamps[0]).total_seconds() if stamps else 0.0
        cpus = sorted({r.result.host.cpu for r in self.runs if r.result.host is not None})
        on = f" on {', '.join(cpus)}" if cpus else ""
        seeds = sorted(seeds)
        return Provenance(
            f"{len(self.runs)} runs ({', '.join(f'{n} {k}' for k, n in sorted(status.items()))})",
            f"seeds {seeds[0]}–{seeds[-1]}", f"first to last run start {span:.0f} s{on}")

    @classmethod
    def load(cls, root: str | Path) -> Sweep:
        """The runs below directory ``root``, or of the digest file ``root``."""
        if Path(root).is_file():
            return cls.from_digest(root)
        runs, bad = load_runs([root])
        if not runs:
            raise OacfwError(f"no run (result.json) below {root}")
        return cls(Path(root), runs, build(runs, bad))

    @classmethod
    def from_digest(cls, path: str | Path) -> Sweep:
        """The runs of a digest written by :meth:`write_digest` (no traces: blocks that
        read a trace need the sweep directory)."""
        path = Path(path)
        try:
            lines = gzip.decompress(path.read_bytes()).decode().splitlines()
            runs = [Run(path / str(i), RunResult.model_validate_json(line))
                    for i, line in enumerate(lines) if line.strip()]
        except (OSError, ValueError) as exc:
            raise OacfwError(f"{path}: not a readable digest ({type(exc).__name__}: {exc})")
        if not runs:
            raise OacfwError(f"{path}: an empty digest")
        return cls(path, runs, build(runs, []))

    @classmethod
    def from_results(cls, results: Iterable[RunResult], root: str | Path) -> Sweep:
        """A sweep of results held in memory (e.g. re-runs of a digest's runs), named
        ``root``; like a digest's, its runs have no trace."""
        root = Path(root)
        runs = [Run(root / str(i), r) for i, r in enumerate(results)]
        return cls(root, runs, build(runs, []))

    def write_digest(self, path: str | Path) -> None:
        """Write every run's result as one JSON line, gzip-compressed, ordered by
        controller, scenario, seed and run id (the same sweep gives the same file)."""
        from oacfw.run.files import atomic_path

        key = (lambda r: (r.result.controller.name, r.result.scenario_id or "",
                          r.result.scenario.name, r.result.seed, r.result.run_id or ""))
        text = "".join(r.result.model_dump_json() + "\n" for r in sorted(self.runs, key=key))
        with atomic_path(Path(path)) as tmp:
            Path(tmp).write_bytes(gzip.compress(text.encode(), mtime=0))

    @functools.cached_property
    def _keys(self) -> dict[int, tuple[str, str, str]]:
        # by the scenarios' plain names (``drdo``), as the paper names them
        c = variant_keys(self.runs, "controller")
        s = variant_keys(self.runs, "scenario", versioned=False)
        return {id(r): (c[id(r)], s[id(r)], r.result.plant.name) for r in self.runs}

    def find(self, controller: str, scenario: str, plant: str = "kinematic") -> Run:
        """The run (lowest seed) of ``controller`` on ``scenario`` (display keys, e.g.
        ``"drdo [obstacle_enabled=False]"``)."""
        hits = sorted((r for r in self.runs if self._keys[id(r)] == (controller, scenario, plant)),
                      key=lambda r: r.result.seed)
        if not hits:
            have = sorted({" / ".join(k) for k in self._keys.values()})
            raise OacfwError(f"{self.root}: no {controller} / {scenario} / {plant} run; "
                             f"found: {', '.join(have)}")
        return hits[0]

    @functools.cache
    def data(self, controller: str, scenario: str, plant: str = "kinematic") -> RunData:
        """Result and trace of :meth:`find`'s run."""
        return RunData.load(self.find(controller, scenario, plant).path)

    def __hash__(self) -> int:  # for functools.cache on methods
        return id(self)


def render(text: str, sweep: Sweep, path: str = "<text>") -> str:
    """``text`` with every block regenerated from ``sweep`` (blocks of another kind of
    sweep kept)."""
    blocks = known_blocks()

    def one(m: re.Match) -> str:
        name = m["name"]
        if name not in blocks:
            raise OacfwError(f"{path}: unknown block <!-- oacfw:{name} -->; known: "
                             f"{', '.join(sorted(blocks))}")
        try:
            body = blocks[name](sweep).rstrip("\n") + "\n"
        except OtherSweep:
            return m.group(0)
        return f"<!-- oacfw:{name} -->\n{body}<!-- /oacfw:{name} -->"

    return MARKER.sub(one, text)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m oacfw.reporting.readme SWEEP FILE... [--check]``."""
    ap = argparse.ArgumentParser(
        prog="python -m oacfw.reporting.readme",
        description="Regenerate the <!-- oacfw:NAME --> blocks of Markdown files from the "
        "runs below SWEEP (e.g. the directory of `oacfw -m +experiment=paper`).")
    ap.add_argument("sweep", help="sweep or paper directory")
    ap.add_argument("files", nargs="+", help="Markdown files (README.md, docs/*.md)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 with a diff if a block is out of date")
    ap.add_argument("--digest", metavar="FILE",
                    help="also write the sweep's results to FILE (JSON lines, gzip)")
    args = ap.parse_args(argv)
    try:
        sweep = Sweep.load(args.sweep)
        if args.digest:
            sweep.write_digest(args.digest)
            print(f"digest of {len(sweep.runs)} runs -> {args.digest}")
        stale = 0
        for f in map(Path, args.files):
            old = f.read_text()
            new = render(old, sweep, str(f))
            if new == old:
                continue
            stale += 1
            if args.check:
                sys.stdout.writelines(difflib.unified_diff(
                    old.splitlines(True), new.splitlines(True), str(f), f"{f} (generated)"))
            else:
                f.write_text(new)
                print(f"updated {f}")
    except (OacfwError, FileNotFoundError) as exc:
        print(f"oacfw.reporting.readme: error: {exc}", file=sys.stderr)
        return 2
    return 1 if args.check and stale else 0


if __name__ == "__main__":  # pragma: no cover
    # run the imported module's main, so the generators register where main looks them up
    from oacfw.reporting import readme as _module

    sys.exit(_module.main())
