"""The results index (oacfw.reporting.index): a cache of the runs' result.json files that
never serves a stale or vanished run and survives a corrupt index."""

from __future__ import annotations

import os
import shutil

import pytest
from oac_fixture_runs import fixture_runs

from oacfw.reporting.index import INDEX_NAME, RunIndex
from oacfw.reporting.runs import load_runs
from oacfw.results import RunResult


@pytest.fixture
def tree(tmp_path_factory, tmp_path):
    root = tmp_path / "runs"
    shutil.copytree(fixture_runs(tmp_path_factory), root, ignore=shutil.ignore_patterns("trace.npz", INDEX_NAME))
    return root


def _by_dir(runs):
    """run directory name -> result, from Run objects or the index's (path, result)."""
    pairs = [(r.path, r.result) if hasattr(r, "path") else (r[0].parent, r[1]) for r in runs]
    return {p.name: res for p, res in pairs}


def test_the_index_gives_what_reading_every_file_gives_and_reads_nothing_twice(tree):
    direct, bad_direct = load_runs([tree], use_index=False)
    assert not (tree / INDEX_NAME).exists()
    first = RunIndex(tree)
    runs, bad = first.refresh()
    assert first.read_files == len(direct) and (tree / INDEX_NAME).is_file()
    second = RunIndex(tree)
    again, bad2 = second.refresh()
    assert second.read_files == 0  # every run served by the index
    indexed, _ = load_runs([tree])
    assert _by_dir(indexed) == _by_dir(direct) and [r.path for r in indexed] == [
        r.path for r in direct]
    assert bad == bad2 == bad_direct == []


def test_a_changed_new_or_removed_result_is_seen_at_once(tree):
    load_runs([tree])
    runs = sorted(tree.glob("*/result.json"))
    changed, removed = runs[0], runs[1]
    res = RunResult.load(changed)
    res.metrics["min_clearance"] = 123.0
    res.save(changed)  # same size is possible: the stamp has mtime and inode too
    os.utime(changed, ns=(1, 1))
    shutil.copytree(changed.parent, tree / "new_run")
    shutil.rmtree(removed.parent)
    index = RunIndex(tree)
    got = _by_dir(index.refresh()[0])
    assert index.read_files == 2  # the changed and the new one, nothing else
    assert got[changed.parent.name].metrics["min_clearance"] == 123.0
    assert got["new_run"].metrics["min_clearance"] == 123.0
    assert removed.parent.name not in got


def test_a_corrupt_index_is_rebuilt_and_a_corrupt_result_is_reported_not_cached(tree):
    load_runs([tree])
    (tree / INDEX_NAME).write_text('{"oacfw_index": 1, "trunc')
    broken = sorted(tree.glob("*/result.json"))[0]
    broken.write_text("{not json")
    runs, bad = load_runs([tree])
    assert [p.name for p, _ in bad] == ["result.json"] and bad[0][0] == broken.resolve()
    assert broken.parent.name not in _by_dir(runs)
    index = RunIndex(tree)
    _, bad_again = index.refresh()
    assert bad_again == bad and index.read_files == 0  # reported again, never cached
