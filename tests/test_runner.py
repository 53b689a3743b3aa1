"""The runner: reproducibility, failures that keep what was computed, fallbacks counted."""

from __future__ import annotations

import json

import numpy as np
import pytest

import oacfw
from oacfw.controller import QPController
from oacfw.errors import ParameterError, TraceError, UnknownPluginError
from oacfw.metric import Metric, ScalarSpec
from oacfw.registry import Registry, default_registry
from oacfw.results import RunResult
from oacfw.runner import run
from oacfw.trace import DETERMINISTIC_EXCLUDE, RunData, Trace

SHORT = {"duration": 0.6, "obstacle_delay": 0.0}


def _spec(controller="baseline", scenario="drdo", **params):
    return {"controller": {"name": controller}, "scenario": {"name": scenario, "params": {**SHORT, **params}}}


class Exploding(QPController):
    name = "exploding"

    def avoid(self, ctx):
        if ctx.state.t >= 0.05:
            raise RuntimeError("controller bug")


class Infeasible(QPController):
    name = "infeasible"

    def max_rows(self, n):
        return 2

    def avoid(self, ctx):
        g = np.zeros(7)
        g[0] = 1.0
        ctx.add_row(g, -1.0)  # qd0 <= -1
        ctx.add_row(-g, -1.0)  # qd0 >= 1


class Recovering(Infeasible):
    """Infeasible rows, then a recover() that drops them: the step uses the second solve."""

    name = "recovering"

    def recover(self, ctx, H, c):
        ctx.n_rows = 0
        return self.qp.solve(H, c, ctx.lb, ctx.ub, 0)


class NaNCommand(QPController):
    name = "nan_command"

    def step(self, state, obstacles, reference):
        out = super().step(state, obstacles, reference)
        out.qd[:] = np.nan
        return out


class BrokenMetric(Metric):
    name = "broken"
    scalars = (ScalarSpec("broken_value", "1", "lower"),)

    def compute(self, run):
        raise ValueError("metric bug")


@pytest.fixture(scope="module")
def test_registry():
    reg = Registry()
    base = default_registry()
    for spec in base:
        reg.register(spec.kind, spec.cls, spec.distribution, spec.version)
    for cls in (Exploding, Infeasible, Recovering, NaNCommand):
        reg.register("controller", cls)
    reg.register("metric", BrokenMetric)
    return reg


def test_same_config_and_seed_give_identical_metrics_and_trace(tmp_path):
    a = run(_spec(), tmp_path / "a")
    b = run(_spec(), tmp_path / "b")
    assert a.metrics == b.metrics and a.status == b.status == "completed"
    ta, tb = Trace.load(tmp_path / "a" / "trace.npz"), Trace.load(tmp_path / "b" / "trace.npz")
    assert set(ta.keys()) == set(tb.keys())
    for key in ta.keys():
        if key not in DETERMINISTIC_EXCLUDE:
            np.testing.assert_array_equal(ta[key], tb[key], err_msg=key)
    ja = json.loads((tmp_path / "a" / "result.json").read_text())
    jb = json.loads((tmp_path / "b" / "result.json").read_text())
    assert ja["metrics"] == jb["metrics"] and ja["controller"] == jb["controller"]


def test_run_directory_holds_a_loadable_result_and_trace(tmp_path):
    result = run(_spec(), tmp_path)
    loaded = RunResult.load(tmp_path / "result.json")
    assert loaded == result
    assert loaded.schema_version == 1 and loaded.oacfw_version == oacfw.__version__
    assert loaded.controller.params["lambda0"] == 0.1
    assert loaded.n_steps == 600 and loaded.compute_time.p50_us > 0
    data = RunData.load(tmp_path)
    tr = data.trace
    assert len(tr) == 600 and tr.q.shape == (600, 7) and tr.obs_pos.shape == (600, 1, 3)
    assert tr.dt == pytest.approx(1e-3)
    np.testing.assert_allclose(np.diff(tr.t), 1e-3)
    # clearance in the trace is the distance query's, recomputable from q
    data.robot.update(tr.q[300])
    from oacfw.distance import DistanceQuery
    d = DistanceQuery(data.robot, 1).compute(tr.obs_pos[300], tr.obs_radius).distance[0]
    assert d == pytest.approx(tr.clearance[300, 0], abs=1e-12)


def test_a_failing_controller_keeps_the_trace_and_metrics_so_far(tmp_path, test_registry):
    result = run(_spec("exploding"), tmp_path, registry=test_registry)
    assert result.status == "failed" and result.error.phase == "episode"
    assert result.error.step == 50 and "controller bug" in result.error.message
    assert result.n_steps == 50 and (tmp_path / "trace.npz").is_file()
    assert result.metrics["ee_error_max"] is not None
    assert RunResult.load(tmp_path / "result.json").status == "failed"


def test_a_failing_ground_truth_pass_fails_the_run_but_keeps_the_trace(tmp_path, monkeypatch):
    from oacfw.distance import DistanceQuery

    def broken(self, q, position, radius):
        raise RuntimeError("coal exploded")

    monkeypatch.setattr(DistanceQuery, "clearance_steps", broken)
    result = run(_spec(), tmp_path)
    assert result.status == "failed" and result.error.phase == "ground_truth"
    assert "coal exploded" in result.error.message
    assert result.n_steps == 600
    tr = Trace.load(tmp_path / "trace.npz")
    assert tr.q.shape == (600, 7) and "clearance" not in tr
    assert result.metrics["ee_error_max"] is None and result.metric_errors
    assert RunResult.load(tmp_path / "result.json").error.phase == "ground_truth"


def test_solver_failures_fall_back_to_a_safe_stop_and_are_counted(tmp_path, test_registry):
    result = run(_spec("infeasible"), tmp_path, registry=test_registry)
    assert result.status == "completed"
    assert result.qp_fallbacks == result.n_steps == 600
    tr = Trace.load(tmp_path / "trace.npz")
    assert not tr.qd_cmd.any()  # qd = 0 every step
    assert np.all(tr.status == int(oacfw.types.SolveStatus.INFEASIBLE))


def test_a_controller_fallback_solution_is_used_and_counted(tmp_path, test_registry):
    result = run(_spec("recovering"), tmp_path, registry=test_registry)
    assert result.qp_fallbacks == result.n_steps
    tr = Trace.load(tmp_path / "trace.npz")
    assert np.all(tr.status == int(oacfw.types.SolveStatus.FALLBACK))
    assert result.metrics["ee_error_max"] < 1e-3  # it tracked: the recovered QP was used


def test_a_non_finite_command_fails_the_run_naming_controller_and_step(tmp_path, test_registry):
    result = run(_spec("nan_command"), tmp_path, registry=test_registry)
    assert result.status == "failed" and result.error.type == "NonFiniteError"
    assert result.error.step == 0 and result.error.phase == "episode"
    assert "non-finite joint velocity command from controller nan_command at step 0" in (
        result.error.message)


def test_a_broken_metric_is_reported_and_the_others_survive(tmp_path, test_registry):
    result = run(_spec(), tmp_path, registry=test_registry)
    assert "broken" in result.metric_errors and "metric bug" in result.metric_errors["broken"]
    assert result.metrics["broken_value"] is None
    assert result.metrics["ee_error_rms"] is not None


def test_bad_configuration_raises_before_anything_runs(tmp_path):
    with pytest.raises(UnknownPluginError, match="Did you mean 'drdo'"):
        run({"controller": {"name": "baseline"}, "scenario": {"name": "drd"}}, tmp_path / "x")
    with pytest.raises(ParameterError, match="controller.lambda0=-1"):
        run({"controller": {"name": "baseline", "params": {"lambda0": -1}},
             "scenario": {"name": "drdo"}}, tmp_path / "y")
    assert not (tmp_path / "x").exists()


def test_unknown_schema_version_is_refused(tmp_path):
    run(_spec(), tmp_path)
    raw = json.loads((tmp_path / "result.json").read_text())
    raw["schema_version"] = 99
    (tmp_path / "result.json").write_text(json.dumps(raw))
    with pytest.raises(TraceError, match="schema_version 99"):
        RunResult.load(tmp_path / "result.json")


def test_an_invalid_result_names_only_the_rejected_parameters():
    from oacfw.runner import invalid_result

    spec = {"controller": {"name": "baseline", "params": {"lambda0": 0.1}},
            "scenario": {"name": "srdo", "params": {"duration": 1.0, "circle_radius": 0.2}}}
    with pytest.raises(ParameterError) as exc:
        run(spec)
    result = invalid_result(spec, exc.value)
    assert result.status == "invalid" and result.error.phase == "config"
    assert result.scenario.params == {"circle_radius": 0.2} and result.controller.params == {}


def test_a_run_is_rerun_from_its_recorded_parameters_even_infinite_ones(tmp_path):
    # cbf's d_detect defaults to inf: JSON has no infinity, so it is recorded as "inf"
    spec = {"controller": {"name": "cbf"},
            "scenario": {"name": "drdo", "params": {"duration": 0.05}}}
    first = run(spec, tmp_path / "a")
    raw = json.loads((tmp_path / "a" / "result.json").read_text())
    assert raw["controller"]["params"]["d_detect"] == "inf"
    recorded = RunResult.load(tmp_path / "a" / "result.json")
    again = run({kind: {"name": info.name, "params": info.params} for kind, info in
                 (("controller", recorded.controller), ("scenario", recorded.scenario),
                  ("plant", recorded.plant))}, tmp_path / "b")
    assert again.config_hash == first.config_hash and again.metrics == first.metrics
