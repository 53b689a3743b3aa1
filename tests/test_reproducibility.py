"""oacfw's reproducibility contract (oacfw.run.reproduce, docs/reproducibility.md): its rules
on planted values, its classes, and its tolerances against the spread measured across
numerical paths (docs/data/numerical-spread.json, tools/numerical_spread.py)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from oacfw.results import MetricInfo, RunResult
from oacfw.run.reproduce import MAX_MARGIN, TOLERANCES, Tolerance, compare, metric_class

ROOT = Path(__file__).resolve().parent.parent
SPREAD = ROOT / "docs" / "data" / "numerical-spread.json"


def _tool():
    spec = importlib.util.spec_from_file_location("numerical_spread",
                                                  ROOT / "tools" / "numerical_spread.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def spread() -> dict:
    return json.loads(SPREAD.read_text())


def test_values_agree_within_abs_plus_rel_and_below_the_floor():
    tol = Tolerance(abs_tol=1e-6, rel_tol=1e-3, floor=1e-9)
    assert tol.agree(1.0, 1.0 + 1e-3)          # rel
    assert not tol.agree(1.0, 1.0 + 2.1e-3)
    assert tol.agree(0.0, 1e-6)                # abs
    assert not tol.agree(0.0, 3e-6)
    assert tol.agree(1.4e-11, 1.8e-11)        # round-off by nature, both below the floor
    assert not tol.agree(1e-10, 1e-8 + 5e-6)
    assert tol.agree(None, float("nan")) and not tol.agree(None, 0.0)
    assert tol.agree(float("inf"), float("inf")) and not tol.agree(float("inf"), 1e300)


@pytest.mark.parametrize("name, unit, cls", [
    ("collision_steps", "steps", "count"), ("manip_jumps", "events", "count"),
    ("min_clearance", "m", "length"), ("ee_error_rms", "m", "length"),
    ("jerk_peak", "rad/s^3", "derivative"), ("jerk_limit_ratio_q3", "1", "derivative"),
    ("cmd_jerk_limit_ratio", "1", "derivative"), ("vc_magnitude_rate_max", "m/s^2",
                                                   "derivative"),
    ("ee_manip_min", "m^3", "kinematic"), ("projection_mean", "1", "kinematic"),
    ("my_plugin_score", "1", "kinematic")])
def test_a_metric_s_class_follows_from_its_unit_and_name(name, unit, cls):
    assert metric_class(name, unit) == cls


def _result(**metrics) -> RunResult:
    units = {"collision_steps": "steps", "self_collision_steps": "steps",
             "min_clearance": "m", "jerk_peak": "rad/s^3"}
    return RunResult(
        run_id="x", config_hash="h", oacfw_version="0", created_at="2026-01-01T00:00:00Z",
        controller={"kind": "controller", "name": "c"}, scenario={"kind": "scenario", "name": "s"},
        plant={"kind": "plant", "name": "p"}, seed=0,
        control_rate_hz=1000, status="completed", n_steps=10, scenario_id="s-v1",
        metrics=metrics, metric_info={k: MetricInfo(metric="m", unit=units[k],
                                                    direction="lower", aggregation="mean")
                                      for k in metrics})


def test_a_rerun_within_round_off_conforms_and_a_changed_outcome_does_not():
    base = dict(collision_steps=0, self_collision_steps=0, min_clearance=0.05,
                jerk_peak=1.4e-11)
    recorded = _result(**base)
    assert compare(recorded, _result(**{**base, "min_clearance": 0.05 + 1e-12,
                                        "jerk_peak": 1.8e-11})).ok
    hit = compare(recorded, _result(**{**base, "collision_steps": 3}))
    assert not hit.ok and {m.what for m in hit.mismatches} == {"success", "collision_steps"}
    far = compare(recorded, _result(**{**base, "min_clearance": 0.06}))
    assert [m.what for m in far.mismatches] == ["min_clearance"]
    assert "min_clearance" in str(far) and "0.06" in str(far)
    other = recorded.model_copy(update={"status": "failed"})
    assert [m.what for m in compare(recorded, other).mismatches] == ["status"]


def test_the_measured_spread_covers_every_class_and_several_numerical_paths(spread):
    assert len(spread["paths"]) == 3  # docs/reproducibility.md says three
    assert {v["class"] for v in spread["metrics"].values()} == set(TOLERANCES)
    assert len(spread["runs"]) >= 7
    assert spread["runs_with_another_outcome"] == 0


def test_every_measured_value_agrees_with_the_recorded_one_within_its_class_s_tolerance(
        spread):
    outside = [(name, vals) for name, row in spread["metrics"].items()
               for vals in row["values"]
               if not all(TOLERANCES[row["class"]].agree(vals[0], v) for v in vals[1:])]
    assert not outside, outside


def test_no_tolerance_is_far_wider_than_the_measured_spread_needs(spread):
    tool = _tool()
    for cls, tol in TOLERANCES.items():
        need, who = tool.needed_rel(spread, cls, tol.abs_tol)
        assert need <= tol.rel_tol <= MAX_MARGIN * max(need, 1e-6), (cls, need, who)


def test_the_doc_s_table_is_the_committed_measurement(spread):
    doc = (ROOT / "docs" / "reproducibility.md").read_text()
    assert _tool().render_table(spread) in doc, (
        "docs/reproducibility.md's table is stale: python tools/numerical_spread.py")
