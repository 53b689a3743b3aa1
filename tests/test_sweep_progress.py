"""The sweep's progress watcher (oacfw/sweep/progress.py): what it counts, that it reads each result
once, and that its periodic scans stay cheap as a sweep directory fills."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import OmegaConf

from oacfw.sweep.progress import SweepProgress, last_exit_code


def sweep_config(sweep: Path, subdir: str = "${hydra.job.num}_run"):
    return OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep), "subdir": subdir},
                                       "sweeper": {"_target_": "another.Sweeper"},
                                       "overrides": {"task": []}}})


def finish(run_dir: Path, status: str) -> Path:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "result.json").write_text(json.dumps({"status": status}))
    return run_dir / "result.json"


def watcher(sweep: Path, subdir: str = "${hydra.job.num}_run") -> SweepProgress:
    p = SweepProgress(interval_s=3600, bar=False)  # scans by hand here, not by its thread
    p.on_multirun_start(sweep_config(sweep, subdir))
    return p


def test_each_new_result_counts_once_and_those_there_before_do_not(tmp_path):
    finish(tmp_path / "0_old", "completed")  # a resumed sweep's earlier run
    p = watcher(tmp_path)
    finish(tmp_path / "1_a", "completed")
    finish(tmp_path / "2_b", "failed")
    (tmp_path / "3_c").mkdir()  # started, no result yet
    (tmp_path / "leaderboard.md").write_text("not a run")
    p._scan()
    p._scan()
    assert p.counts() == {"done": 1, "failed": 1, "invalid": 0}
    finish(tmp_path / "3_c", "invalid")
    p.on_multirun_end(sweep_config(tmp_path))
    assert p.counts() == {"done": 1, "failed": 1, "invalid": 1}
    assert last_exit_code() == 2


def test_a_scan_lists_the_sweep_directory_once_and_reads_only_unfinished_runs(
        tmp_path, monkeypatch):
    """Not a walk of every run directory (with 10^4 finished runs a recursive glob took
    1.1 s, every half second): one listing, and a read of each run still in flight."""
    import os

    p = watcher(tmp_path)
    for i in range(50):
        (finish(tmp_path / f"{i}_run", "completed").parent / ".hydra").mkdir()
    (tmp_path / "50_run").mkdir()
    p._scan()
    assert p.counts()["done"] == 50
    listed, opened = [], []
    scandir, read_text = os.scandir, Path.read_text
    monkeypatch.setattr(os, "scandir", lambda path=".": (listed.append(Path(path)),
                                                         scandir(path))[1])
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: (
        opened.append(self.parent.name), read_text(self, *a, **k))[1])
    p._scan()
    assert listed == [tmp_path]
    assert opened == ["50_run"]  # the one still running, not the 50 finished ones


def test_nested_run_directories_are_found_by_every_scan(tmp_path):
    p = watcher(tmp_path, "${controller.name}/${hydra.job.num}")
    finish(tmp_path / "flacco" / "0", "completed")
    finish(tmp_path / "ding" / "1", "failed")
    p._scan()
    assert p.counts() == {"done": 1, "failed": 1, "invalid": 0}


def test_the_last_scan_finds_every_result_whatever_the_layout(tmp_path):
    """A subdir template without ``/`` whose value still made a nested directory: the
    periodic scans look at the top level only, the last one walks the whole tree, so the
    counts and the exit code are exact."""
    p = watcher(tmp_path, "${oc.env:ODD_SUBDIR}")
    finish(tmp_path / "a" / "b", "failed")
    p._scan()
    assert p.counts()["failed"] == 0
    p.on_multirun_end(sweep_config(tmp_path))
    assert p.counts()["failed"] == 1 and last_exit_code() == 1
