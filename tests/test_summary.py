"""What a run prints: the headline block after a single run, ``oacfw show`` and the groups
metrics are shown in."""

from __future__ import annotations

from pathlib import Path

import pytest
from oac_fixture_runs import fixture_runs

from oacfw.cli.app import main
from oacfw.cli.summary import details, headline
from oacfw.metric_groups import GROUPS, group_of, group_order
from oacfw.results import MetricInfo, RunResult


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    return fixture_runs(tmp_path_factory)


def _result(runs_dir: Path, name: str) -> RunResult:
    return RunResult.load(runs_dir / name / "result.json")


def test_every_built_in_metric_has_a_built_in_group(registry):
    for name in registry.names("metric"):
        for spec in registry.get("metric", name).cls.scalars:
            assert group_of(spec.name, name) in GROUPS, (name, spec.name)
    assert group_of("my_score", "myplugin") == "myplugin"  # a plugin's own key
    assert group_order({"myplugin", "motion", "safety", "aaa"}) == [
        "safety", "motion", "aaa", "myplugin"]


def test_the_headline_is_a_short_block_with_what_to_read_first(runs_dir):
    res = _result(runs_dir, "2_ding_srdo")
    text = headline(res, "/runs/x")
    lines = text.splitlines()
    assert lines[0] == "ding on srdo (kinematic): completed"
    assert len(lines) <= 12  # it replaced ~60 metric lines
    labels = [ln.split("  ")[1].strip() for ln in lines[1:8]]
    assert labels == ["score", "collisions", "self-collisions", "min clearance", "EE error",
                      "real Panda", "step time"]
    m = res.metrics
    assert f"min clearance    {m['min_clearance']:.3g} m" in text
    assert f"RMS {m['ee_error_rms'] * 1e3:.3g} mm" in text
    ct = res.compute_time
    assert f"p99 {ct.p99_us:.0f} us; budget {ct.budget_us:.0f} us" in text
    assert lines[-2:] == ["  -> /runs/x", f"  all {len(m)} metrics: oacfw show /runs/x"]


def test_the_headline_says_whether_a_panda_would_take_the_commands(runs_dir):
    res = _result(runs_dir, "0_baseline_srdo")
    ok = res.model_copy(update={"metrics": {**res.metrics, "cmd_would_abort": 0.0}})
    assert "would accept the command stream" in headline(ok, "d")
    bad = res.model_copy(update={"metrics": {**res.metrics, "cmd_would_abort": 1.0,
                                             "cmd_time_to_abort": 0.25,
                                             "cmd_jerk_limit_ratio": 12.5}})
    assert "would ABORT the command stream at t = 0.25 s" in headline(bad, "d")
    assert "jerk 12.5x" in headline(bad, "d")
    only_safety = res.model_copy(update={"metrics": {
        k: v for k, v in res.metrics.items() if res.metric_info[k].metric == "safety"}})
    assert "real Panda       n/a (jerk metric not computed)" in headline(only_safety, "d")


def test_the_headline_of_a_failed_run_and_of_a_scored_one(runs_dir):
    failed = _result(runs_dir, "failed_crashing_drdo")
    first = headline(failed, "d").splitlines()[0]
    assert first.startswith("crashing on drdo (kinematic): failed: RuntimeError: ")
    res = _result(runs_dir, "0_baseline_srdo")
    scored = res.model_copy(update={"metrics": {**res.metrics, "score": 0.75, "success": 1.0}})
    assert "  score            0.75 (success 1)" in headline(scored, "d").splitlines()


def test_show_lists_every_metric_once_in_its_group(runs_dir):
    res = _result(runs_dir, "3_ding_drdo")
    info = MetricInfo(metric="myplugin", unit="1", direction="higher", aggregation="mean",
                      description="a plugin's own number")
    res = res.model_copy(update={"metrics": {**res.metrics, "my_number": 0.5},
                                 "metric_info": {**res.metric_info, "my_number": info}})
    text = details(res, "d")
    lines = text.splitlines()
    heads = [ln for ln in lines if ln and not ln.startswith(" ")][1:]
    assert heads == ["score", "safety", "task", "motion", "kinematics",
                     "virtual constraints", "compute", "myplugin"]
    for key in res.metrics:
        assert sum(ln.split()[0] == key for ln in lines if ln.startswith("  ")) == 1, key
    row = next(ln for ln in lines if ln.startswith("  min_clearance "))
    assert " m " in row and "↑ higher is better; " in row
    assert lines[lines.index("myplugin") + 1].split()[:3] == ["my_number", "0.5", "1"]
    assert any(ln.startswith("  step p99 ") for ln in lines)


def test_oacfw_show_prints_a_run_and_refuses_a_path_that_is_not_one(runs_dir, tmp_path,
                                                                   capsys):
    assert main(["show", str(runs_dir / "0_baseline_srdo")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("baseline on srdo (kinematic): completed") and "\nmotion\n" in out
    assert main(["show", str(runs_dir / "0_baseline_srdo"), "--bogus"]) == 2
    out, err = capsys.readouterr()  # an unknown option: refused before anything is shown
    assert not out and "unrecognized arguments: --bogus" in err and "usage: oacfw show" in err
    assert main(["show"]) == 2
    assert "the following arguments are required: RUN" in capsys.readouterr().err
    assert main(["show", str(tmp_path)]) == 2
    assert f"{tmp_path} is not a run directory (no result.json)" in capsys.readouterr().err
    (tmp_path / "result.json").write_text("[]")
    assert main(["show", str(tmp_path)]) == 2
    assert "not a result" in capsys.readouterr().err
