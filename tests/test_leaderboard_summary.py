"""The leaderboard read first: the success/score summary, the metric groups (Markdown and
the page in Chromium), plugin metrics in their own group."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from chromium import CHROMIUM, MISSING, Browser
from oac_fixture_runs import fixture_runs
from scipy.stats import binomtest

from oacfw.reporting.leaderboard import build
from oacfw.reporting.publish import write_leaderboard
from oacfw.reporting.runs import load_runs
from oacfw.reporting.summary import board_markdown, summary_cell
from oacfw.results import MetricInfo, RunResult


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    return fixture_runs(tmp_path_factory)


@pytest.fixture(scope="module")
def board(runs_dir):
    return build(*load_runs([runs_dir]))


def _wilson(k: int, n: int) -> tuple[float, float]:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return ci.low, ci.high


def test_success_counts_every_run_of_a_row_with_wilson_intervals(board):
    ding = ("ding", "kinematic")
    c = summary_cell(board, ding, "srdo-v1")  # 1 completed without contact, 1 invalid
    assert (c.successes, c.runs) == (1, 2)
    assert (c.lo, c.hi) == pytest.approx(_wilson(1, 2))
    # the completed run's headline score and the invalid run's 0 (as the suite ranks)
    scored = [r.values["score"] for r in board.groups[(*ding, "srdo-v1")].runs
              if r.result.status == "completed"]
    assert len(scored) == 1 and c.score == pytest.approx(scored[0] / 2)
    assert c.text.endswith(f"1/2 [{c.lo:.2f}, {c.hi:.2f}]")
    hit = summary_cell(board, ding, "drdo-v1")  # completed, but the obstacle hit it
    assert (hit.successes, hit.runs) == (0, 1)
    crash = summary_cell(board, ("crashing", "kinematic"), "drdo-v1")  # failed: counted
    assert (crash.successes, crash.runs) == (0, 1)
    assert summary_cell(board, ("crashing", "kinematic"), "srdo-v1").text == "—"


def _with(src: Path, dst: Path, **metrics) -> None:
    res = RunResult.load(src / "result.json")
    info = {k: MetricInfo(metric="score", unit="1", direction="higher", aggregation="mean",
                          description=k) for k in metrics}
    dst.mkdir()
    res.model_copy(update={"metrics": {**res.metrics, **metrics},
                           "metric_info": {**res.metric_info, **info}}).save(dst / "result.json")


def test_the_score_plugins_scalars_are_used_when_runs_have_them(runs_dir, tmp_path):
    # the score plugin's success overrides the built-in rule (this run has a collision)
    _with(runs_dir / "1_baseline_drdo", tmp_path / "a", score=0.6, success=1.0)
    _with(runs_dir / "1_baseline_drdo", tmp_path / "b", score=0.8, success=0.0)
    lb = build(*load_runs([tmp_path]))
    c = summary_cell(lb, ("baseline", "kinematic"), "drdo-v1")
    assert (c.successes, c.runs) == (1, 2) and c.score == pytest.approx(0.7)
    assert c.score_ci == pytest.approx(12.706 * 0.1, rel=1e-3)  # t_{0.975,1} s / sqrt(2)
    assert c.text.startswith("score 0.7 ± ")
    md = board_markdown(lb)
    assert md.index("## Summary") < md.index("## score") < md.index("## safety")
    assert "| score [1] ↑ | success [1] ↑ |" in md  # in their own group, as any metric


def test_the_markdown_is_the_summary_then_each_group(board):
    md = board_markdown(board)
    heads = [ln for ln in md.splitlines() if ln.startswith("## ")]
    assert heads == ["## Summary", "## score", "## safety", "## task", "## motion",
                     "## kinematics", "## virtual constraints", "## compute"]
    first = md.split("## safety")[0]
    ding = next(ln for ln in first.splitlines() if ln.startswith("| ding |"))
    crashing = next(ln for ln in first.splitlines() if ln.startswith("| crashing |"))
    assert "· 1/2 [" in ding and "0/1 [" in crashing and "| — |" in crashing
    widest = max(ln.count("|") for ln in md.splitlines())
    assert widest < 20  # tables a phone can scroll: no table holds every metric
    for key in board.metrics:  # every metric but the per-joint ones is in a group
        if not key[-3:-1] == "_q":
            assert f"| {key} [" in md or f" {key} [" in md, key


def test_a_plugins_own_metric_gets_a_group_of_its_own(runs_dir, tmp_path):
    res = RunResult.load(runs_dir / "0_baseline_srdo" / "result.json")
    info = MetricInfo(metric="my_plugin", unit="m", direction="lower", aggregation="mean",
                      description="mine")
    (tmp_path / "r").mkdir()
    res.model_copy(update={"metrics": {**res.metrics, "my_thing": 0.25},
                           "metric_info": {**res.metric_info, "my_thing": info}}
                   ).save(tmp_path / "r" / "result.json")
    md = board_markdown(build(*load_runs([tmp_path])))
    heads = [ln for ln in md.splitlines() if ln.startswith("## ")]
    assert heads[-1] == "## my_plugin"
    assert "| my_thing [m] ↓ |" in md and "| 0.25 |" in md


@pytest.mark.skipif(CHROMIUM is None, reason=MISSING)
def test_the_page_shows_the_summary_first_and_groups_that_expand(runs_dir, tmp_path):
    board_dir = tmp_path / "runs"
    shutil.copytree(runs_dir, board_dir)
    paths = write_leaderboard(build(*load_runs([board_dir])), board_dir)
    b = Browser(tmp_path / "profile")
    try:
        b.open(paths["html"].as_uri())
        assert b.eval("document.querySelector('h2').textContent") == "Summary"
        rows = b.eval("Array.from(document.querySelectorAll('#summary tbody tr')).map(r =>"
                      " Array.from(r.cells).map(c => c.textContent))")
        assert [r[0] for r in rows] == ["baseline", "ding", "crashing"]
        assert rows[1][1].startswith("score ") and rows[1][1].endswith("1/2 [0.09, 0.91]")
        groups = b.eval("Array.from(document.querySelectorAll('details.group')).map(d =>"
                        " d.dataset.group)")
        assert groups == ["score", "safety", "task", "motion", "kinematics",
                          "virtual constraints", "compute"]
        shown = ("document.querySelector('details[data-group=\"motion\"] table')"
                 ".checkVisibility()")
        assert b.eval(shown) is False  # closed
        b.eval("document.querySelector('details[data-group=\"motion\"] summary').click()")
        assert b.eval(shown) is True
        heads = b.eval("Array.from(document.querySelectorAll('details[data-group=\"motion\"]"
                       " table')[0].tHead.rows[0].cells).map(c => c.firstChild.textContent)")
        assert heads[:3] == ["controller", "status", "jerk_peak"] and "cmd_would_abort" in heads
        assert b.errors() == []
    finally:
        b.close()
