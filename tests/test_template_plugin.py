"""The plugin template (examples/oacfw-plugin-template) as a third party uses it: installed
with pip, its own tests (oacfw.testing) pass, it runs in a sweep and is on the leaderboard."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

from conftest import TEMPLATE
from oacfw.reporting.runs import load_runs


def _env(site):
    return {**os.environ, "PYTHONPATH": str(site), "PYTHONWARNINGS": "ignore"}


def test_the_templates_own_tests_pass_against_oacfw_testing(template_site, tmp_path):
    tests = tmp_path / "tests"
    shutil.copytree(TEMPLATE / "tests", tests)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(tests)], env=_env(template_site), cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "4 passed" in proc.stdout


def test_the_template_runs_in_a_sweep_and_is_ranked_on_the_leaderboard(template_site,
                                                                      tmp_path):
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+controller=baseline,template_damper",
         "+scenario=template_crossing", "scenario.duration=3", f"hydra.sweep.dir={sweep}"],
        env=_env(template_site), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    board = (sweep / "leaderboard.md").read_text()
    assert "template_damper" in board and "template_crossing" in board
    table = (sweep / "leaderboard.csv").read_text()  # every metric, the plugin's included
    assert "template_damper" in table and "near_time" in table
    runs, bad = load_runs([sweep])
    assert not bad and len(runs) == 2
    by = {r.result.controller.name: r.result for r in runs}
    damper = by["template_damper"]
    assert damper.controller.distribution == "oacfw-plugin-template"
    assert damper.metric_info["near_time"].metric == "template_near_time"
    assert damper.metrics["min_clearance"] > by["baseline"].metrics["min_clearance"] + 0.01
    assert damper.metrics["near_time"] < by["baseline"].metrics["near_time"]
