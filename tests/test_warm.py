"""Warm workers (oacfw/warm.py): a sweep's joblib workers start while ``oacfw -m`` starts,
and the launcher runs its jobs in those same processes."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from oacfw.warm import n_jobs_of


@pytest.mark.parametrize("argv, expected", [
    (["-m", "+controller=flacco", "+scenario=drdo"], -1),
    (["--multirun", "hydra.launcher.n_jobs=2"], 2),
    (["-m", "hydra.launcher.n_jobs=1"], None),           # jobs in the oacfw process
    (["+controller=flacco", "+scenario=drdo"], None),    # a single run has no launcher
    (["-m", "hydra/launcher=ray"], None),
    (["-m", "hydra/launcher=basic", "hydra.launcher.n_jobs=2"], None),
    (["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"], 2),
    (["-m", "hydra.launcher.n_jobs=two"], None),         # Hydra reports it
])
def test_only_a_multi_worker_joblib_sweep_warms_workers(argv, expected, monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert n_jobs_of(argv) == expected


def test_a_sweep_runs_its_jobs_in_the_workers_warmed_at_start(tmp_path):
    sweep = tmp_path / "sweep"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("OACFW_WARM_WORKERS", None)
    proc = subprocess.run([sys.executable, "-m", "oacfw", "-m", "+controller=baseline",
                           "+scenario=srdo", "seed=range(0,4)", "scenario.duration=0.2",
                           "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    found = re.search(r"oacfw: 2 warm workers \(pids ([\d ]+)\)", proc.stdout + proc.stderr)
    assert found, proc.stdout[-2000:]
    warm = {int(p) for p in found.group(1).split()}
    ran = {json.loads(f.read_text())["pid"] for f in sweep.glob("*/.oacfw-run")}
    assert len(ran) >= 1 and ran <= warm
    assert len(list(sweep.glob("*/result.json"))) == 4
