"""oacfw's reproducibility contract (oacfw.run.reproduce, oacfw.reporting.headline_reproduce,
docs/reproducibility.md): its rules on planted values, its classes, and its tolerances against
the spread measured across numerical paths (docs/data/numerical-spread.json.gz,
tools/numerical_spread.py): per run over the runs whose paths agree, and on the suite
headline over all of them."""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path

import pytest

from oacfw.reporting.headline_reproduce import HEADLINE_TOLERANCE, compare_headline
from oacfw.reporting.readme import Sweep
from oacfw.results import MetricInfo, RunResult
from oacfw.run.reproduce import MAX_MARGIN, TOLERANCES, Tolerance, compare, metric_class

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "docs" / "data" / "suite-v1.jsonl.gz"


@functools.cache
def _tool():
    spec = importlib.util.spec_from_file_location("numerical_spread",
                                                  ROOT / "tools" / "numerical_spread.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def spread() -> dict:
    return _tool().load()


@pytest.fixture(scope="module")
def digest() -> list[dict]:
    return _tool().load_digest()


@pytest.fixture(scope="module", params=["suite-v1", "plant-sensitivity-v1"])
def measured(request) -> tuple[str, dict, list[dict]]:
    """Each committed digest with its measurement: (name, measurement, digest)."""
    tool, target = _tool(), _tool().TARGETS[request.param]
    return request.param, tool.load(target.measurement), tool.load_digest(target.digest)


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


def test_a_sensitive_run_holds_its_outcome_and_reports_its_metrics_moves():
    base = dict(collision_steps=0, self_collision_steps=0, min_clearance=0.05,
                jerk_peak=1.4e-11)
    recorded = _result(**base)
    moved = compare(recorded, _result(**{**base, "min_clearance": 0.09}), sensitive=True)
    assert moved.ok and [m.what for m in moved.moved] == ["min_clearance"]
    assert "numerically sensitive" in str(moved) and "min_clearance" in str(moved)
    hit = compare(recorded, _result(**{**base, "collision_steps": 3}), sensitive=True)
    assert not hit.ok and [m.what for m in hit.mismatches] == ["success"]
    other = recorded.model_copy(update={"n_steps": 9})
    assert [m.what for m in compare(recorded, other, sensitive=True).mismatches] == [
        "n_steps"]
    # a run that stopped early stops where its trajectory crosses the stop's threshold
    stopped = recorded.model_copy(update={"status": "terminated"})
    later = stopped.model_copy(update={"n_steps": 12})
    assert compare(stopped, later, sensitive=True).ok
    assert [m.what for m in compare(stopped, later).mismatches] == ["n_steps"]


def test_the_measurement_covers_every_run_of_the_digest_every_class_and_three_paths(
        measured):
    name, spread, digest = measured
    assert spread["digest"] == name
    label = _tool().label
    assert len(spread["paths"]) == 3  # docs/reproducibility.md says three
    assert {v["class"] for v in spread["metrics"].values()} == set(TOLERANCES)
    assert sorted(spread["runs"]) == sorted(map(label, digest))
    hashes = {label(r): r["config_hash"] for r in digest}
    assert spread["config_hashes"] == [hashes[run] for run in spread["runs"]]
    assert spread["runs_with_another_outcome"] == 0


def test_the_sensitive_runs_are_those_whose_paths_disagree_and_a_minority(measured):
    _, spread, _ = measured
    assert spread["sensitive"] == _tool().sensitive_runs(spread)
    assert 0 < len(spread["sensitive"]) < len(spread["runs"]) / 2
    assert len(spread["outcomes"]) == len(spread["runs"])


def test_every_value_of_a_suite_run_whose_paths_agree_is_within_its_class_s_tolerance(
        spread):
    tool = _tool()
    stable = tool.stable(spread)
    assert len(stable["runs"]) == len(spread["runs"]) - len(spread["sensitive"])
    outside = [(run, name, vals) for name, row in stable["metrics"].items()
               for run, vals in zip(stable["runs"], row["values"])
               if not all(TOLERANCES[row["class"]].agree(vals[0], v) for v in vals[1:])]
    assert not outside, outside
    assert tool.outside(spread) == spread["outside"] == []


def test_what_of_the_plant_sensitivity_run_is_outside_the_contract_is_on_physics_plants_only():
    """docs/reproducibility.md: a few physics-engine runs whose paths agree here moved from
    the recording machine (the engine's own arithmetic, which no path of this machine
    varies); no kinematic run, no outcome and no headline is outside."""
    tool = _tool()
    spread = tool.load(tool.TARGETS["plant-sensitivity-v1"].measurement)
    assert tool.outside(spread) == spread["outside"] != []  # the doc: the tool exits 1 on it
    suite = tool.load()  # the doc: a physics engine's contacts make more runs sensitive
    assert len(spread["sensitive"]) / len(spread["runs"]) > (
        len(suite["sensitive"]) / len(suite["runs"]))
    moved = tool.agreeing_but_moved(spread)
    assert len(moved) < len(spread["runs"]) / 10
    assert all(run.endswith((" on pybullet", " on mujoco")) for run in moved), moved
    assert all(line.split(":", 1)[0] in moved for line in spread["outside"]), spread["outside"]


def test_no_tolerance_is_far_wider_than_the_measured_spread_needs(spread):
    tool = _tool()
    stable = tool.stable(spread)
    for cls, tol in TOLERANCES.items():
        need, who = tool.needed_rel(stable, cls, tol.abs_tol)
        assert need <= tol.rel_tol <= MAX_MARGIN * max(need, 1e-6), (cls, need, who)


def test_the_headline_on_every_path_is_within_its_contract(measured):
    _, spread, digest = measured
    again = _tool().headline(digest, spread)
    assert set(again) == set(spread["paths"]) and all(h["ok"] for h in again.values()), again
    # recomputed here: the means and the bootstrap may round otherwise on another machine
    for path, h in again.items():
        committed = spread["headline"][path]
        assert set(h) == set(committed), path
        for key, value in h.items():
            assert value == (pytest.approx(committed[key], abs=1e-9)
                             if isinstance(value, float) else committed[key]), (path, key)


def test_the_suite_headline_s_tolerance_is_not_far_wider_than_what_moved(spread):
    again = spread["headline"]
    assert all(h["positions_changed"] == 0 for h in again.values()), again
    for key in ("score", "p_first"):
        moved = max(h[key] for h in again.values())
        tol = getattr(HEADLINE_TOLERANCE, key)
        assert moved <= tol <= MAX_MARGIN * moved, (key, moved, tol)


def test_a_headline_whose_scores_or_successes_moved_is_outside_its_contract(digest):
    results = [RunResult.model_validate(r) for r in digest]
    recorded = Sweep.from_results(results, "recorded")
    assert compare_headline(recorded, Sweep.from_results(results, "again")).ok

    def changed(controller, **metrics):
        return Sweep.from_results([r.model_copy(update={"metrics": {**r.metrics, **metrics}})
                                   if r.controller.name == controller else r
                                   for r in results], "again")

    best = max({r.controller.name for r in results},
               key=lambda c: sum(r.metrics["score"] for r in results
                                 if r.controller.name == c))
    worse = compare_headline(recorded, changed(best, score=0.0))
    assert not worse.ok and f"{best}: position" in {m.what for m in worse.mismatches}
    nudged = compare_headline(recorded, Sweep.from_results(
        [r.model_copy(update={"metrics": {**r.metrics, "score": r.metrics["score"] + 0.004}})
         if r.controller.name == best and r.seed == 0 else r for r in results], "again"))
    assert nudged.ok, str(nudged)
    hit = compare_headline(recorded, changed(best, collision_steps=1))
    assert any(m.what.endswith(": success") for m in hit.mismatches), str(hit)


def test_the_doc_s_block_is_the_committed_measurement(measured):
    name, spread, _ = measured
    target = _tool().TARGETS[name]
    doc = (ROOT / "docs" / "reproducibility.md").read_text()
    assert (f"<!-- oacfw:{target.block} -->\n{_tool().render_block(spread)}\n"
            f"<!-- /oacfw:{target.block} -->") in doc, (
        f"docs/reproducibility.md's block is stale: python tools/numerical_spread.py "
        f"--digest {name} --recompute {target.measurement.relative_to(ROOT)}")


def _digest_of(records: list[dict], path: Path) -> Path:
    Sweep.from_results([RunResult.model_validate(r) for r in records], path).write_digest(path)
    return path


def test_a_suite_re_run_on_another_path_conforms_with_its_sensitive_runs_named_only(
        spread, digest, tmp_path, capsys):
    from oacfw.reporting.headline_reproduce import main

    again = _digest_of(_tool().on_path(digest, spread, 2), tmp_path / "again.jsonl.gz")
    measurement = str(ROOT / "docs" / "data" / "numerical-spread.json.gz")
    assert main([str(DIGEST), str(again), "--sensitive", measurement]) == 0
    out = capsys.readouterr().out
    assert (f"{len(digest)} of {len(digest)} runs within the reproducibility contract "
            f"({len(spread['sensitive'])} compared as numerically sensitive") in out
    assert main([str(DIGEST), str(again)]) == 1  # the sensitive runs held per run: outside
    strict = capsys.readouterr().out
    assert "outside the contract" in strict.splitlines()[-1]
    assert "oacfw_ref on crossing-v1 seed 5: outside the reproducibility contract" in strict


def test_a_suite_check_names_a_moved_metric_a_missing_run_and_a_bad_measurement(
        digest, tmp_path, capsys):
    from oacfw.reporting.headline_reproduce import main

    moved = [dict(r) for r in digest[1:]]  # the first run not re-run
    moved[0] = {**moved[0], "metrics": {**moved[0]["metrics"],
                                        "min_clearance": moved[0]["metrics"]["min_clearance"]
                                        + 0.01}}
    again = _digest_of(moved, tmp_path / "again.jsonl.gz")
    assert main([str(DIGEST), str(again)]) == 1
    out = capsys.readouterr().out
    assert "min_clearance: recorded" in out and "length: abs 1e-06" in out
    assert f"not in both: {digest[0]['config_hash']}" in out and "recorded, not re-run" in out
    bad = tmp_path / "bad.json"
    bad.write_text('{"runs": []}')
    assert main([str(DIGEST), str(again), "--sensitive", str(bad)]) == 2
    assert f"{bad}: not a measurement of tools/numerical_spread.py" in capsys.readouterr().err
    assert main([str(DIGEST), str(tmp_path / "nothing")]) == 2
    assert f"no run directory or result.json at {tmp_path / 'nothing'}" in (
        capsys.readouterr().err)


def test_most_sensitive_runs_are_oacfw_refs_as_docs_suite_md_says(spread):
    theirs = [r for r in spread["sensitive"] if r.split()[0] == "oacfw_ref"]
    assert len(theirs) > len(spread["sensitive"]) / 2, spread["sensitive"]
    assert "most of them `oacfw_ref`'s" in " ".join(
        (ROOT / "docs" / "suite.md").read_text().split())


def test_a_plant_headline_holds_its_taus_and_conclusions_exactly():
    from oacfw.reporting.headline_reproduce import compare_plant_headline

    tool = _tool()
    results = [RunResult.model_validate(r)
               for r in tool.load_digest(tool.TARGETS["plant-sensitivity-v1"].digest)]
    recorded = Sweep.from_results(results, "recorded")
    assert compare_plant_headline(recorded, Sweep.from_results(results, "again")).ok
    best = max(results, key=lambda r: r.metrics["score"]).controller.name
    sunk = Sweep.from_results([r.model_copy(update={"metrics": {**r.metrics, "score": 0.0}})
                               if r.controller.name == best and r.plant.name == "pybullet"
                               else r for r in results], "again")
    worse = compare_plant_headline(recorded, sunk)
    assert not worse.ok and any("tau kinematic–pybullet" in m.what for m in worse.mismatches)
    assert any(m.what.endswith("(order)") for m in worse.mismatches), str(worse)
