"""Reliability, in one process: run directories, atomic writes, nothing lost, input contract.

The cases and the tests that show them are listed in docs/reliability.md (checked by
``test_reliability_matrix_names_only_existing_tests``).
"""

from __future__ import annotations

import ast
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

import oacfw.trace
from oacfw.controller import QPController
from oacfw.errors import NonFiniteError, ParameterError, RunDirectoryInUseError
from oacfw.run.files import atomic_path
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.registry import Registry, default_registry
from oacfw.results import RunResult
from oacfw.runner import config_hash, invalid_result, run, validate_spec
from oacfw.trace import Trace
from oacfw_plugins.plants.kinematic import KinematicPlant
from oacfw_plugins.scenarios.drdo import DRDO

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"duration": 0.3, "obstacle_delay": 0.0}


def spec(controller="baseline", scenario="drdo", plant="kinematic", **top):
    return {"controller": {"name": controller}, "scenario": {"name": scenario, "params": SHORT},
            "plant": {"name": plant}, **top}


# --- plugins that misbehave on purpose ------------------------------------------------
class NonFiniteObstacle(DRDO):
    """DRDO whose obstacle gets ``value`` in component ``axis`` of ``field`` in steps 100-149."""

    name = "nonfinite_obstacle"
    field, axis, value = "position", 0, float("nan")

    def obstacles(self, t):
        obs = super().obstacles(t)
        if 0.1 - 1e-9 <= t < 0.15 - 1e-9:
            getattr(obs, self.field)[0, self.axis] = self.value
        return obs


def _obstacle_scenario(field, axis, value):
    return type(f"NF_{field}_{axis}", (NonFiniteObstacle,),
                {"name": f"nf_{field}_{axis}_{value}", "field": field, "axis": axis,
                 "value": value})


class NaNReference(DRDO):
    name = "nan_reference"

    def reference(self, t):
        ref = super().reference(t)
        if t >= 0.05 - 1e-9:
            ref = type(ref)(ref.position.copy(), ref.rotation, ref.linear_velocity,
                            ref.angular_velocity, ref.space)
            ref.position[2] = np.inf
        return ref


class NaNStatePlant(KinematicPlant):
    name = "nan_state"

    def step(self, qd, obstacles):
        state = super().step(qd, obstacles)
        if self._k == 30:
            state.q[4] = np.nan
        return state


class CtrlCPlant(KinematicPlant):
    """Ctrl-C (a KeyboardInterrupt) arrives in its step 40, as SIGINT would."""

    name = "ctrl_c"

    def step(self, qd, obstacles):
        if self._k == 40:
            raise KeyboardInterrupt
        return super().step(qd, obstacles)


def _shape_controller(shape):
    class Shaped(QPController):
        name = f"shape_{'x'.join(map(str, shape))}"

        def step(self, state, obstacles, reference):
            out = super().step(state, obstacles, reference)
            out.qd = np.zeros(shape)
            return out
    return Shaped


class Slow(QPController):
    """Busy for 150 us per step: over a 100 us budget (10 kHz) every step."""

    name = "slow"

    def step(self, state, obstacles, reference):
        end = time.perf_counter() + 150e-6
        while time.perf_counter() < end:
            pass
        return super().step(state, obstacles, reference)


def _metric(name, result):
    return type(name, (Metric,), {"name": name, "scalars": (ScalarSpec(f"{name}_v", "1", "lower"),),
                                  "compute": lambda self, run: result})


GARBAGE = {"returns_none": None, "scalar_none": MetricOutput({"scalar_none_v": None}),
           "scalar_text": MetricOutput({"scalar_text_v": "abc"}),
           "scalar_vector": MetricOutput({"scalar_vector_v": np.ones(3)}),
           "scalars_list": MetricOutput([1.0])}  # type: ignore[arg-type]
OBSTACLE_CASES = [(f, a, v) for f in ("position", "velocity") for a in (0, 1, 2)
                  for v in (float("nan"), float("inf"))]


@pytest.fixture(scope="module")
def reg():
    reg = Registry()
    for s in default_registry():
        reg.register(s.kind, s.cls, s.distribution, s.version)
    for cls in (NaNReference, BrokenSetup, *(_obstacle_scenario(*c) for c in OBSTACLE_CASES)):
        reg.register("scenario", cls)
    for cls in (Slow, _shape_controller((6,)), _shape_controller((7, 1))):
        reg.register("controller", cls)
    reg.register("plant", NaNStatePlant)
    reg.register("plant", CtrlCPlant)
    for name, out in GARBAGE.items():
        reg.register("metric", _metric(name, out))
    return reg


# --- run directories and ids ------------------------------------------------------------
def test_every_run_gets_its_own_id_and_a_stable_config_hash(tmp_path):
    a, b = run(spec(), tmp_path / "a"), run(spec(), tmp_path / "b")
    assert a.run_id != b.run_id and re.fullmatch(r"[0-9a-f]{32}", a.run_id)
    assert a.config_hash == b.config_hash == config_hash(spec())
    explicit = spec()
    explicit["controller"]["params"] = {"lambda0": 0.1}  # the default, given explicitly
    assert config_hash(explicit) == a.config_hash
    assert config_hash(spec(seed=1)) != a.config_hash
    assert RunResult.load(tmp_path / "a" / "result.json").run_id == a.run_id


def test_default_directory_stamps_are_unique_within_a_second():
    from oacfw.cli.resolvers import stamp

    stamps = [stamp() for _ in range(2000)]
    assert len(set(stamps)) == len(stamps)
    assert re.fullmatch(r"\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d\.\d{6}_[0-9a-f]{8}", stamps[0])


def test_a_directory_with_another_runs_results_is_refused_unless_overwrite(tmp_path):
    first = run(spec(), tmp_path)
    before = (tmp_path / "result.json").read_bytes()
    with pytest.raises(RunDirectoryInUseError, match=f"results of run {first.run_id}.*"
                       "overwrite=true"):
        run(spec(seed=3), tmp_path)
    assert (tmp_path / "result.json").read_bytes() == before
    again = run(spec(seed=3), tmp_path, overwrite=True)
    assert RunResult.load(tmp_path / "result.json").run_id == again.run_id != first.run_id


def test_a_directory_of_a_live_run_is_refused_even_with_overwrite(tmp_path):
    from oacfw.run.rundir import claim

    claim(tmp_path, "0" * 32)  # this (alive) process holds it
    with pytest.raises(RunDirectoryInUseError, match="still running"):
        run(spec(), tmp_path, overwrite=True)
    assert not (tmp_path / "result.json").exists()


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "result.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half a fi")
            raise RuntimeError("killed")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [
        "result.json"]


# --- run() never loses a run ----------------------------------------------------------------
@pytest.mark.parametrize("top, field, allowed", [
    ({"seed": -1}, "seed=-1", "greater than or equal to 0"),
    ({"seed": "abc"}, "seed='abc'", "valid integer"),
    ({"control_rate_hz": 0}, "control_rate_hz=0", "greater than 0"),
    ({"save_trace": "maybe"}, "save_trace='maybe'", "valid boolean"),
])
def test_top_level_config_errors_name_field_value_and_allowed(top, field, allowed):
    with pytest.raises(ParameterError) as exc:
        validate_spec(spec(**top))
    msg = str(exc.value)
    assert field in msg and allowed in msg and "\n" not in msg
    result = invalid_result(spec(**top), exc.value)
    assert result.status == "invalid" and field in result.error.message
    assert RunResult.model_validate_json(result.model_dump_json()) == result


def test_the_trace_is_written_while_the_metrics_run_and_is_complete_when_run_returns(
        tmp_path, monkeypatch):
    import threading

    writes, original = [], oacfw.trace.save_npz

    def slow_write(path, arrays):  # still writing when the metrics are done
        writes.append(threading.current_thread().name)
        time.sleep(0.3)
        original(path, arrays)

    monkeypatch.setattr(oacfw.trace, "save_npz", slow_write)
    result = run(spec(), tmp_path)
    assert writes == ["oacfw-trace-writer"] and result.status == "completed"
    times = result.phase_times  # the 0.3 s of writing overlap the metrics
    assert result.trace_file == "trace.npz" and times.write_s + times.metrics_s >= 0.3
    stored = Trace.load(tmp_path / "trace.npz")
    assert len(stored) == result.n_steps and RunResult.load(tmp_path / "result.json") == result


def test_a_trace_that_cannot_be_written_fails_the_run_but_keeps_result_and_metrics(
        tmp_path, monkeypatch):
    def disk_full(path, arrays):
        Path(path).write_bytes(b"PK\x03\x04 half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(oacfw.trace, "save_npz", disk_full)  # the trace.npz writer
    result = run(spec(), tmp_path)
    assert result.status == "failed" and result.error.phase == "write"
    assert "trace.npz" in result.error.message and "No space left" in result.error.message
    assert result.trace_file is None and result.metrics["min_clearance"] is not None
    assert not (tmp_path / "trace.npz").exists()  # never a torn trace
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".trace")] == []
    assert RunResult.load(tmp_path / "result.json").error.phase == "write"


def test_a_metric_returning_garbage_is_that_metrics_error_only(tmp_path, reg):
    result = run(spec(), tmp_path, registry=reg)
    assert result.status == "completed"
    assert set(GARBAGE) <= set(result.metric_errors)
    assert "returned NoneType, expected MetricOutput" in result.metric_errors["returns_none"]
    assert "scalar_none_v=None" in result.metric_errors["scalar_none"]
    assert "scalar_text_v='abc'" in result.metric_errors["scalar_text"]
    assert all(result.metrics[f"{m}_v"] is None for m in GARBAGE)
    assert result.metrics["min_clearance"] is not None and result.metrics["jerk_peak"] is not None


class BrokenSetup(DRDO):
    name = "broken_setup"

    def initial_configuration(self, robot):
        raise RuntimeError("no inverse kinematics solution")


def test_a_failing_setup_leaves_a_failed_result_naming_the_phase(tmp_path, reg):
    result = run(spec(scenario="broken_setup"), tmp_path, registry=reg)
    assert result.status == "failed" and result.error.phase == "setup"
    assert "no inverse kinematics solution" in result.error.message and result.n_steps == 0
    assert RunResult.load(tmp_path / "result.json").error.phase == "setup"


def test_a_result_that_cannot_be_written_is_an_error_naming_the_file(tmp_path, monkeypatch):
    from oacfw.errors import RunError

    def read_only(self, path):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(RunResult, "save", read_only)
    with pytest.raises(RunError, match="cannot write .*result.json: .*Permission denied"):
        run(spec(), tmp_path)


# --- the non-finite contract (oacfw/types.py) -----------------------------------------------
@pytest.mark.parametrize("field, axis, value", OBSTACLE_CASES)
def test_non_finite_obstacle_data_follows_the_contract(tmp_path, reg, field, axis, value):
    name = f"nf_{field}_{axis}_{value}"
    result = run(spec(scenario=name), tmp_path, registry=reg)
    ref = run(spec(), None)
    assert result.status == "completed", result.error
    tr = Trace.load(tmp_path / "trace.npz")
    window = slice(100, 150)
    if field == "position":  # not visible at those steps, counted, clearance without them
        assert result.hidden_obstacle_steps == 50
        assert not tr.obs_visible[window].any() and tr.obs_visible[:100].all()
        assert np.isinf(tr.clearance[window]).all()
        assert result.metrics["min_clearance"] == pytest.approx(
            np.min(np.delete(tr.clearance[:, 0], np.r_[window])))
        assert any("step 100" in w for w in result.warnings)
    else:  # velocity unknown: the obstacle stays visible, nothing else changes
        assert result.hidden_obstacle_steps == 0 and tr.obs_visible.all()
        assert result.metrics["min_clearance"] == ref.metrics["min_clearance"]


def test_a_non_finite_reference_fails_the_run_naming_field_and_step(tmp_path, reg):
    result = run(spec(scenario="nan_reference"), tmp_path, registry=reg)
    assert result.status == "failed" and result.error.type == "NonFiniteError"
    assert result.error.step == 50 and "task reference from scenario nan_reference" in (
        result.error.message) and "position=" in result.error.message
    assert result.n_steps == 50 and (tmp_path / "trace.npz").is_file()


def test_a_non_finite_plant_state_fails_the_run_naming_plant_and_step(tmp_path, reg):
    result = run(spec(plant="nan_state"), tmp_path, registry=reg)
    assert result.status == "failed" and result.error.step == 30
    assert "robot state from plant nan_state at step 30" in result.error.message
    assert issubclass(NonFiniteError, Exception) and result.n_steps == 30


def test_the_episode_runs_with_what_existed_before_it_frozen_out_of_the_collector(
        tmp_path, reg, monkeypatch):
    """A full collection of a large process must not stall a control step (a robot's
    watchdog): objects from before the episode are frozen during it, and thawed after."""
    import gc

    seen = []
    step = KinematicPlant.step

    def counting(self, qd, obstacles):
        seen.append(gc.get_freeze_count())
        return step(self, qd, obstacles)

    monkeypatch.setattr(KinematicPlant, "step", counting)
    assert gc.get_freeze_count() == 0
    assert run(spec(metrics=["safety"]), tmp_path, registry=reg).status == "completed"
    assert len(seen) == 300 and min(seen) > 1000  # (0.3 s at 1 kHz) the setup's objects
    assert gc.get_freeze_count() == 0  # thawed, also after a failure:
    with pytest.raises(KeyboardInterrupt):
        run(spec(plant="ctrl_c", metrics=["safety"]), tmp_path / "b", registry=reg)
    assert gc.get_freeze_count() == 0


def test_ctrl_c_in_the_episode_keeps_the_trace_and_a_failed_result_then_stops(tmp_path, reg):
    with pytest.raises(KeyboardInterrupt) as exc:
        run(spec(plant="ctrl_c", metrics=["safety", "jerk"]), tmp_path, registry=reg)
    result = exc.value.result
    assert result == RunResult.load(tmp_path / "result.json")
    assert result.status == "failed" and result.error.type == "KeyboardInterrupt"
    assert result.error.phase == "episode" and result.error.step == 40
    assert "interrupted (Ctrl-C, SIGINT) in the episode at step 40" in result.error.message
    assert result.n_steps == 41 and len(Trace.load(tmp_path / "trace.npz")) == 41
    assert result.metrics and not result.metric_errors


def test_ctrl_c_exits_130_naming_the_directory_without_a_traceback(tmp_path, monkeypatch,
                                                                    capsys):
    from oacfw.cli.app import INTERRUPTED
    from oacfw.console import oacfw

    step = KinematicPlant.step

    def ctrl_c_at_40(self, qd, obstacles):
        if self._k == 40:
            raise KeyboardInterrupt
        return step(self, qd, obstacles)

    monkeypatch.setattr(KinematicPlant, "step", ctrl_c_at_40)
    monkeypatch.setattr("sys.argv", ["oacfw", "+controller=baseline", "+scenario=drdo",
                                     "scenario.duration=0.1", f"hydra.run.dir={tmp_path}"])
    with pytest.raises(SystemExit) as exc:
        oacfw()
    assert exc.value.code == INTERRUPTED == 130
    err = capsys.readouterr().err
    assert f"oacfw: interrupted (Ctrl-C): the run's trace so far and its result (failed, " \
        f"KeyboardInterrupt) are in {tmp_path}" in err and "Traceback" not in err
    assert err.count("oacfw: interrupted") == 1, err
    assert RunResult.load(tmp_path / "result.json").error.step == 40


@pytest.mark.parametrize("shape", [(6,), (7, 1)])
def test_a_command_of_the_wrong_shape_names_qd_and_its_shape(tmp_path, reg, shape):
    name = f"shape_{'x'.join(map(str, shape))}"
    result = run(spec(controller=name), tmp_path, registry=reg)
    assert result.status == "failed" and result.error.step == 0
    assert f"returned qd of shape {shape}" in result.error.message
    assert "shape (7,)" in result.error.message


# --- warnings -------------------------------------------------------------------------------
def test_a_controller_over_budget_every_step_is_warned(tmp_path, reg, caplog):
    s = spec(controller="slow", control_rate_hz=10000.0)
    s["scenario"]["params"] = {**SHORT, "duration": 0.05}
    result = run(s, tmp_path, registry=reg)
    assert result.compute_time.over_budget_steps > 0.5 * result.n_steps
    assert any("exceeded its 100 us control period" in w for w in result.warnings)
    assert "exceeded its 100 us" in caplog.text


def test_a_huge_trace_is_announced_with_its_memory_before_it_is_reserved(
        tmp_path, monkeypatch, caplog):
    import oacfw.runner as runner
    from oacfw.trace import TraceRecorder

    reserved = []
    monkeypatch.setattr(runner, "TRACE_WARN_BYTES", 1000)
    real = TraceRecorder.__init__
    monkeypatch.setattr(TraceRecorder, "__init__", lambda self, *a: (
        reserved.append(caplog.text), real(self, *a))[1])
    result = run(spec(), tmp_path)
    assert "the trace buffer needs" in reserved[0]  # said before the buffer existed
    assert any("the trace buffer needs" in w and "MiB" in w for w in result.warnings)
    # 3600 s at 10 kHz (the issue's 15 GB of rows, plus the ground-truth pass)
    assert TraceRecorder.bytes_needed(36_000_000, 1, 0) > 15e9


def test_a_run_larger_than_the_machines_memory_fails_in_setup_before_reserving(
        tmp_path, monkeypatch):
    import os

    import oacfw.runner as runner

    monkeypatch.setattr(runner, "TRACE_WARN_BYTES", 0)
    monkeypatch.setattr(os, "sysconf", lambda name: {"SC_PAGE_SIZE": 4096,
                                                     "SC_PHYS_PAGES": 10}[name])
    result = run(spec(), tmp_path)
    assert result.status == "failed" and result.error.phase == "setup"
    assert "more than this machine's 0.0 MiB of memory" in result.error.message
    assert "shorten scenario.duration or lower control_rate_hz" in result.error.message


# --- the matrix ---------------------------------------------------------------------------
def test_reliability_matrix_names_only_existing_tests():
    doc = (ROOT / "docs" / "reliability.md").read_text()
    named = re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", doc)
    assert len(named) >= 20
    defined: dict[str, set[str]] = {}
    for path, test in named:
        if path not in defined:
            tree = ast.parse((ROOT / path).read_text())
            defined[path] = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert test in defined[path], f"docs/reliability.md names {path}::{test}, which is gone"
    for path in ("tests/test_reliability.py", "tests/test_reliability_processes.py",
                 "tests/test_reliability_inputs.py"):
        tree = ast.parse((ROOT / path).read_text())
        here = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)
                and n.name.startswith("test_")}
        missing = here - {t for p, t in named if p == path}
        assert not missing, f"tests of {path} missing from docs/reliability.md: {missing}"


# --- leaderboard inputs -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("one") / "run"
    run(spec(), d)
    return d


def test_the_same_run_given_twice_or_copied_counts_once(one_run, tmp_path):
    import shutil

    from oacfw.reporting.leaderboard import build
    from oacfw.reporting.runs import load_runs

    shutil.copytree(one_run, tmp_path / "copy")
    runs, bad = load_runs([one_run, one_run / "result.json", tmp_path / "copy", one_run])
    assert len(runs) == 1 and bad == []
    lb = build(runs, bad)
    assert lb.cell(lb.rows[0], lb.scenarios[0], "min_clearance").n == 1


def test_a_rerun_of_the_same_configuration_counts_once_unless_its_numbers_differ(
        one_run, tmp_path, capsys):
    """A sweep or a run repeated into another directory (new run id, same config hash) on a
    deterministic plant gives the same numbers: counted twice, it would narrow every
    interval by sqrt(2).  Repeats whose numbers differ (a real robot) are all counted."""
    import json

    from oacfw.reporting.leaderboard import build, to_markdown
    from oacfw.reporting.publish import main as leaderboard_main
    from oacfw.reporting.runs import load_runs

    again = run(spec(), tmp_path / "again")
    first = json.loads((one_run / "result.json").read_text())
    assert again.run_id != first["run_id"] and again.config_hash == first["config_hash"]
    runs, bad = load_runs([one_run, tmp_path / "again"])
    assert len(runs) == 2 and bad == []  # on disk: two runs
    lb = build(runs, bad)  # one experiment
    (path, why), = lb.unreadable
    assert path == (tmp_path / "again").resolve() and "repeats run" in why
    assert first["run_id"] in why and "counted once" in why
    assert len(lb.runs) == 1
    assert lb.cell(lb.rows[0], lb.scenarios[0], "min_clearance").n == 1
    assert "repeats run" in to_markdown(lb)
    assert leaderboard_main([str(one_run), str(tmp_path / "again"), "-o",
                             str(tmp_path / "lb")]) == 0
    assert "repeats run" in capsys.readouterr().err
    # the same configuration with other numbers (a robot's second trial): both counted
    other = {**first, "run_id": "f" * 32,
             "metrics": {**first["metrics"], "min_clearance": first["metrics"]["min_clearance"]
                         + 0.01}}
    (tmp_path / "trial2").mkdir()
    (tmp_path / "trial2" / "result.json").write_text(json.dumps(other))
    lb = build(*load_runs([one_run, tmp_path / "trial2"]))
    assert len(lb.runs) == 2 and lb.unreadable == []
    # a robot's trials are real repeats, however alike their numbers: all counted
    for i in (1, 2):
        robot = {**first, "run_id": f"{i:032x}", "plant": {**first["plant"], "name": "franka"}}
        (tmp_path / "robot" / f"t{i}").mkdir(parents=True)
        (tmp_path / "robot" / f"t{i}" / "result.json").write_text(json.dumps(robot))
    lb = build(*load_runs([tmp_path / "robot"]))
    assert len(lb.runs) == 2 and lb.unreadable == []


def test_the_seeds_of_a_scenario_without_random_variation_count_once(tmp_path):
    """``seed=0,1,2`` on DRDO is three runs of one scenario: counted as three, they gave a
    0 +- 0 interval and a Wilson interval of three successes.  A seeded family's seeds are
    different scenarios and all count."""
    from oacfw.reporting.leaderboard import build
    from oacfw.reporting.runs import load_runs

    for seed in (0, 1, 2):
        assert run(spec(seed=seed, metrics=["safety"]), tmp_path / "drdo" / f"s{seed}"
                   ).seed_used is False
        family = {"controller": {"name": "baseline"}, "scenario": {
            "name": "crossing", "params": {"duration": 2.5}}, "seed": seed, "metrics": ["safety"]}
        assert run(family, tmp_path / "crossing" / f"s{seed}").seed_used is True
    lb = build(*load_runs([tmp_path / "drdo"]))
    assert [r.result.seed for r in lb.runs] == [0] and len(lb.unreadable) == 2
    assert all("draws nothing from its seed: every seed is the same scenario" in why
               for _, why in lb.unreadable)
    assert lb.cell(lb.rows[0], lb.scenarios[0], "min_clearance").n == 1
    lb = build(*load_runs([tmp_path / "crossing"]))
    assert sorted(r.result.seed for r in lb.runs) == [0, 1, 2] and lb.unreadable == []


def test_partial_runs_are_listed_not_ignored(one_run, tmp_path, capsys):
    import shutil

    from oacfw.reporting.leaderboard import build, to_markdown
    from oacfw.reporting.publish import main as leaderboard_main
    from oacfw.reporting.runs import load_runs

    shutil.copytree(one_run, tmp_path / "ok")
    (tmp_path / "killed" / ".hydra").mkdir(parents=True)  # Hydra's files, then SIGKILL
    (tmp_path / "claimed").mkdir()
    (tmp_path / "claimed" / ".oacfw-run").write_text('{"run_id": "x", "pid": null}')
    runs, bad = load_runs([tmp_path])
    assert len(runs) == 1
    assert sorted(p.name for p, _ in bad) == ["claimed", "killed"]
    assert all("partial run: no result.json (killed" in why for _, why in bad)
    assert "not counted: " in to_markdown(build(runs, bad))
    assert leaderboard_main([str(tmp_path), "-o", str(tmp_path / "lb")]) == 0
    assert "not counted" in capsys.readouterr().err


def test_a_leaderboard_over_only_unreadable_runs_fails_clearly(tmp_path, capsys):
    from oacfw.reporting.publish import main as leaderboard_main

    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "result.json").write_text("{half a res")
    (tmp_path / "b" / ".hydra").mkdir(parents=True)
    assert leaderboard_main([str(tmp_path), "-o", str(tmp_path / "lb")]) == 1
    err = capsys.readouterr().err
    assert "no readable run" in err and "2 result(s) could not be counted" in err
    assert "partial run" in err and "cannot read result" in err
    assert not (tmp_path / "lb").exists()


# --- fuzzing (hypothesis, bounded) ---------------------------------------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ANY_SCALAR = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                       st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))
JSON = st.recursive(ANY_SCALAR, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=5), inner, max_size=3)),
    max_leaves=6)
FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(top=st.dictionaries(st.sampled_from(["seed", "control_rate_hz", "save_trace", "metrics",
                                            "bogus"]), JSON, max_size=4),
       params=st.dictionaries(st.sampled_from(["lambda0", "mu", "rho", "bogus"]), JSON,
                              max_size=3))
def test_fuzzed_configurations_are_valid_or_a_config_error_with_an_invalid_result(top, params):
    from oacfw.errors import ConfigError

    s = spec(**top)
    s["controller"]["params"] = params
    try:
        config_hash(s)
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg and ("=" in msg or "Unknown" in msg)
        result = invalid_result(s, exc)
        assert result.status == "invalid"
        assert RunResult.model_validate_json(result.model_dump_json()) == result


def _mutate(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()


def _paths(doc, prefix=()):
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out += _paths(v, (*prefix, k))
    return out


@FUZZ
@given(data=st.data())
def test_fuzzed_result_files_load_or_raise_a_trace_error(one_run, tmp_path, data):
    from oacfw.errors import TraceError

    text = (one_run / "result.json").read_text()
    doc = json.loads(text)
    kind = data.draw(st.sampled_from(["replace", "delete", "truncate"]))
    if kind == "truncate":
        text = text[:data.draw(st.integers(0, len(text) - 1))]
    else:
        path = data.draw(st.sampled_from(_paths(doc)))
        _mutate(doc, path, _DELETE if kind == "delete" else data.draw(JSON))
        text = json.dumps(doc)
    f = tmp_path / "result.json"
    f.write_text(text)
    try:
        RunResult.load(f)
    except TraceError as exc:
        assert str(f) in str(exc)
