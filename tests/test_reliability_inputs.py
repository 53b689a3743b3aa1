"""Reliability, round two: what a hostile user still broke (issue 22), in one process.

Each case is in docs/reliability.md's matrix (``test_reliability_matrix_names_only_existing_tests``
checks that every test here is listed).
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import pytest

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


class _FrozenNow(_dt.datetime):
    """``datetime`` whose ``now()`` is one fixed instant: runs started in the same second."""

    @classmethod
    def now(cls, tz=None):
        return cls(2026, 12, 20, 15, 0, 0, 123456, tzinfo=tz)


#: every experiment shipped (a new one is held to the same rule)
EXPERIMENTS = sorted(p.stem for p in (Path(__file__).resolve().parent.parent / "conf" /
                                      "experiment").glob("*.yaml"))


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_experiment_sweeps_started_in_the_same_instant_get_their_own_directories(
        monkeypatch, experiment):
    import hydra.core.utils
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    import oacfw.cli.resolvers as resolvers
    from oacfw.cli.app import register_configs
    from oacfw.cli.help import load_registry

    register_configs(load_registry("oacfw"))
    monkeypatch.setattr(hydra.core.utils, "datetime", _FrozenNow, raising=False)
    monkeypatch.setattr(resolvers._dt, "datetime", _FrozenNow)
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("oacfw.conf", version_base="1.3"):
            dirs = [str(compose("config", [f"+experiment={experiment}"],
                                return_hydra_config=True).hydra.sweep.dir) for _ in range(2)]
    finally:
        GlobalHydra.instance().clear()
    assert dirs[0] != dirs[1], dirs
    assert all(d.startswith(f"{experiment}/2026-12-20_15-00-00") for d in dirs), dirs


# --- the command: helpers -------------------------------------------------------------------
RUN = ["+controller=baseline", "+scenario=srdo", "scenario.duration=0.1"]


def _main(*args):
    from oacfw.cli.app import main

    return main(list(args))


def _only_one_paragraph(err: str) -> None:
    assert "Traceback" not in err and err.count("oacfw: error:") == 1, err


# --- data mixed up --------------------------------------------------------------------------
def test_a_run_replacing_another_with_overwrite_keeps_nothing_of_the_old_one(tmp_path, capsys):
    from oacfw.results import RunResult

    run_dir = tmp_path / "run"
    assert _main(*RUN, "seed=7", f"hydra.run.dir={run_dir}") == 0
    old = RunResult.load(run_dir / "result.json")
    assert (run_dir / "trace.npz").is_file()
    for log in run_dir.glob("*.log"):  # the old run's log
        log.write_text("OLD RUN'S LOG\n")
    (run_dir / "figure.png").write_bytes(b"old")  # anything else the old run left
    assert _main(*RUN, "seed=1", "save_trace=false", "overwrite=true",
                 f"hydra.run.dir={run_dir}") == 0
    new = RunResult.load(run_dir / "result.json")
    assert new.run_id != old.run_id and new.seed == 1 and new.trace_file is None
    left = sorted(p.name for p in run_dir.iterdir())
    assert "trace.npz" not in left and "figure.png" not in left, left
    assert all("OLD RUN" not in p.read_text() for p in run_dir.glob("*.log"))
    assert yaml_seed(run_dir) == 1
    with pytest.raises(Exception, match="trace"):  # RunData no longer pairs seed 1 with seed 7's trace
        __import__("oacfw.trace").trace.RunData.load(run_dir)


def yaml_seed(run_dir) -> int:
    import yaml

    given = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    return int(next(o for o in given if o.startswith("seed=")).split("=")[1])


def test_a_huge_seed_with_a_config_error_still_writes_an_invalid_result(tmp_path, capsys):
    from oacfw.results import RunResult

    seed = 2**70
    assert _main(*RUN, f"seed={seed}", "scenario.duration=-1", f"hydra.run.dir={tmp_path}") == 2
    err = capsys.readouterr().err
    assert "scenario.duration=-1 is invalid" in err and "Traceback" not in err, err
    result = RunResult.load(tmp_path / "result.json")
    assert result.status == "invalid" and result.seed == seed


# --- silent or unclear failures: the command line --------------------------------------------
@pytest.mark.parametrize("typed", ["scenario.ee_position=[nan,0,0.45]",
                                   "scenario.obstacle_start=[inf,-0.5,0.6]",
                                   "controller.mu=nan"])
def test_a_nan_or_inf_parameter_is_a_config_error_not_a_nan_robot(tmp_path, capsys, typed):
    """Before: an unbounded parameter took NaN or inf and the run failed at step 0 with
    the plant's 'non-finite robot state'; a bounded one said 'should be <= 2'."""
    from oacfw.results import RunResult

    assert _main(*RUN, typed, f"hydra.run.dir={tmp_path}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert f"{typed.split('=')[0]}=" in err and "non-finite robot state" not in err, err
    assert "NaN is not a number" in err or "infinite value is allowed only" in err, err
    assert RunResult.load(tmp_path / "result.json").status == "invalid"


@pytest.mark.parametrize("typed, given", [
    (["scenario.duration=0.0001"], "scenario.duration=0.0001, control_rate_hz=1000.0"),
    (["scenario.duration=0.2", "control_rate_hz=2"], "scenario.duration=0.2, control_rate_hz=2.0"),
])
def test_an_episode_shorter_than_one_control_period_is_a_config_error(tmp_path, capsys,
                                                                     typed, given):
    """Before: a run of no step "completed" with exit 0 and no metric at all."""
    from oacfw.results import RunResult

    assert _main(*RUN, *typed, f"hydra.run.dir={tmp_path}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert f"{given} are invalid together: an episode of at least one control period" in err
    assert RunResult.load(tmp_path / "result.json").status == "invalid"


def test_a_configuration_refused_in_setup_leaves_nothing_from_the_python_api(tmp_path):
    """``run()`` raises a ConfigError "before anything runs": a refusal found in setup (no
    step) leaves neither the directory it made nor a claim on one it was given, so the
    corrected run goes into it (before: 'in use by run ..., which is still running')."""
    from oacfw.errors import ParameterError
    from oacfw.runner import run

    short = {"controller": "baseline", "scenario": {"name": "srdo", "params":
                                                    {"duration": 1e-4}}, "save_trace": False}
    with pytest.raises(ParameterError, match="scenario.duration=0.0001"):
        run(short, tmp_path / "made")
    assert not (tmp_path / "made").exists()
    (tmp_path / "given").mkdir()
    with pytest.raises(ParameterError):
        run(short, tmp_path / "given")
    assert list((tmp_path / "given").iterdir()) == []
    ok = {**short, "scenario": {"name": "srdo", "params": {"duration": 0.1}}}
    assert run(ok, tmp_path / "given").status == "completed"


def test_resume_refuses_a_result_made_by_other_versions_and_keeps_it(tmp_path, capsys):
    """Before: ``resume=true`` kept any complete result of the same configuration hash,
    so a sweep resumed after an upgrade mixed two releases of a controller."""
    import json

    import oacfw

    args = (*RUN, f"hydra.run.dir={tmp_path}", "resume=true")
    assert _main(*args) == 0
    first = json.loads((tmp_path / "result.json").read_text())
    assert _main(*args) == 0
    assert "skipped (resume=true)" in capsys.readouterr().out
    old = {**first, "controller": {**first["controller"], "version": "0.0.1"},
           "oacfw_version": "0.0.1"}
    (tmp_path / "result.json").write_text(json.dumps(old))
    assert _main(*args) == 2
    err = capsys.readouterr().err
    assert f"made by other versions (controller baseline 0.0.1 -> {oacfw.__version__}, " \
        f"oacfw 0.0.1 -> {oacfw.__version__}); resume=true would mix two releases" in err
    assert json.loads((tmp_path / "result.json").read_text()) == old  # kept as it was
    assert _main(*RUN, f"hydra.run.dir={tmp_path}", "overwrite=true") == 0  # as it says


def test_a_replay_without_a_trace_is_a_config_error_naming_both_keys(tmp_path, capsys,
                                                                    caplog):
    """Before: ``view=true save_trace=false`` ran, warned that there was no trace to draw
    the replay from, and exited 0."""
    from oacfw.results import RunResult

    assert _main(*RUN, "view=true", "save_trace=false", f"hydra.run.dir={tmp_path}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert "view=True, save_trace=False are invalid together: view=true draws the replay " \
        "from the trace, so it needs save_trace=true" in err
    assert RunResult.load(tmp_path / "result.json").status == "invalid"
    assert "no replay" not in caplog.text + err  # nothing ran, nothing to draw


@pytest.mark.parametrize("launcher", ["joblib", "oacfw_joblib"])
def test_a_launcher_refusing_its_parameters_is_exit_2_naming_them_not_a_traceback(
        tmp_path, capsys, launcher):
    """Before: ``hydra.launcher.n_jobs=0`` ended in joblib's ValueError traceback, exit 1."""
    sweep_dir = tmp_path / "sweep"
    assert _main("-m", *RUN, f"hydra/launcher={launcher}", "hydra.launcher.n_jobs=0",
                 f"hydra.sweep.dir={sweep_dir}") == 2
    err = capsys.readouterr().err
    assert f"the launcher {launcher} refused the sweep before any job started: ValueError: " \
        "n_jobs == 0" in err and "n_jobs=0" in err and "Traceback" not in err, err
    assert [p.name for p in sweep_dir.iterdir()] == ["multirun.yaml"]  # no job, no board
    # the directory takes the corrected sweep
    assert _main("-m", *RUN, f"hydra/launcher={launcher}", "hydra.launcher.n_jobs=1",
                 f"hydra.sweep.dir={sweep_dir}") == 0


@pytest.mark.parametrize("typed, hint", [
    ("+sed=3", "Did you mean seed=3?"),
    ("+scenaro=drdo", "Did you mean +scenario=drdo?"),
    ("++contrl.rho=0.3", "Did you mean controller.rho=0.3?"),
])
def test_an_unknown_top_level_key_added_with_plus_is_refused_with_the_closest_key(
        tmp_path, capsys, typed, hint):
    assert _main(*RUN, typed, f"hydra.run.dir={tmp_path / 'run'}") == 2
    err = capsys.readouterr().err
    assert typed in err and hint in err and "seed" in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("typed", ["hydra.run.dir=", "hydra.run.dir=''", "hydra.sweep.dir="])
def test_an_empty_run_or_sweep_directory_is_refused(tmp_path, monkeypatch, capsys, typed):
    monkeypatch.chdir(tmp_path)
    assert _main(*RUN, typed) == 2
    err = capsys.readouterr().err
    assert "is empty, which would write into the current directory" in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("experiment", ["suite-v1", "paper"])
def test_a_sweep_experiment_without_m_is_refused_with_the_command_that_runs_it(
        tmp_path, capsys, experiment):
    """Before: Hydra composed a single run without a controller and ended in an
    InterpolationKeyError traceback."""
    assert _main(f"+experiment={experiment}", f"hydra.run.dir={tmp_path / 'run'}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert f"+experiment={experiment} is a sweep" in err and \
        f"`oacfw -m +experiment={experiment} hydra.run.dir=" in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("flags", [("-m", "--cfg", "job"), ("-m", "--info"),
                                   ("--cfg", "job", "--info")])
def test_two_of_hydras_exclusive_modes_are_refused_naming_them(capsys, flags):
    """Before: Hydra's 'Only one of --run, --multirun, ...' ValueError traceback."""
    assert _main(*RUN, *flags) == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert "Hydra takes one of -m/--multirun, --cfg, --info and --shell-completion" in err


@pytest.mark.parametrize("key, sweep", [("hydra.run.dir", False), ("hydra.sweep.dir", True)])
@pytest.mark.parametrize("under", [False, True])
def test_a_run_or_sweep_directory_on_a_file_is_refused_naming_it(tmp_path, capsys, key,
                                                                 sweep, under):
    """Before: Hydra's own mkdir ended in a FileExistsError traceback."""
    file = tmp_path / "notes.txt"
    file.write_text("mine")
    target = file / "run" if under else file
    assert _main(*(["-m"] if sweep else []), *RUN, f"{key}={target}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert (f"{key} lies under the file {file}, not a directory" if under
            else f"{key} is a file, not a directory") in err, err
    assert file.read_text() == "mine"


# --- silent or unclear failures: directories that cannot be written --------------------------
def _fail_writes(monkeypatch, errno_, where):
    """Make every write of a file below ``where`` fail with ``errno_`` after writing half
    of it (a disk that fills up while the claim is written)."""
    import errno as _errno
    import os
    import pathlib

    real = pathlib.Path.write_text

    def write_text(self, data, *a, **kw):
        if str(self).startswith(str(where)):
            real(self, data[: len(data) // 2], *a, **kw)
            raise OSError(errno_, os.strerror(errno_), str(self))
        return real(self, data, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "write_text", write_text)
    return _errno


@pytest.mark.parametrize("code, said", [(28, "No space left on device (ENOSPC)"),
                                        (30, "Read-only file system (EROFS)"),
                                        (13, "Permission denied (EACCES)")])
def test_a_run_directory_that_cannot_be_written_is_one_paragraph_and_leaves_no_temporary(
        tmp_path, monkeypatch, capsys, code, said):
    run_dir = tmp_path / "run"
    _fail_writes(monkeypatch, code, run_dir)
    assert _main(*RUN, f"hydra.run.dir={run_dir}") == 1
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert f"cannot write the run directory {run_dir}: {said}" in err, err
    assert [p.name for p in run_dir.iterdir() if ".tmp" in p.name] == []


def test_a_sweep_directory_that_cannot_be_written_is_one_paragraph(tmp_path, monkeypatch,
                                                                    capsys):
    import errno
    import os
    import pathlib

    sweep = tmp_path / "sweep"
    real = pathlib.Path.mkdir

    def mkdir(self, *a, **kw):
        if str(self).startswith(str(sweep)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        return real(self, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "mkdir", mkdir)
    assert _main("-m", *RUN, "seed=0,1", "hydra/launcher=basic", f"hydra.sweep.dir={sweep}") == 1
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert f"cannot write the sweep directory {sweep}: Read-only file system" in err, err


def test_a_leaderboard_output_directory_that_cannot_be_written_is_one_paragraph(
        tmp_path, monkeypatch, capsys):
    from oacfw.reporting.publish import main as leaderboard

    assert _main(*RUN, f"hydra.run.dir={tmp_path / 'run'}") == 0
    out = tmp_path / "board"
    _fail_writes(monkeypatch, 30, out)
    import pathlib

    real_open = pathlib.Path.open

    def open_(self, *a, **kw):
        if str(self).startswith(str(out)) and a and "w" in a[0]:
            raise OSError(30, "Read-only file system", str(self))
        return real_open(self, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "open", open_)
    capsys.readouterr()
    assert leaderboard([str(tmp_path / "run"), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"cannot write the leaderboard into {out}" in err, err
    assert "Read-only file system" in err and "-o DIR" in err


# --- silent or unclear failures: files and plugins ----------------------------------------------
@pytest.mark.parametrize("content", [b"garbage, not a trace" * 10, b"", "npy", "zip"])
def test_a_garbage_trace_file_is_a_trace_error_naming_the_file(tmp_path, content):
    import zipfile

    import numpy as np

    from oacfw.errors import TraceError
    from oacfw.trace import Trace

    path = tmp_path / "trace.npz"
    if content == "npy":
        np.save(tmp_path / "x.npy", np.ones(3))
        (tmp_path / "x.npy").rename(path)
    elif content == "zip":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("q.npy", b"not an array")
    else:
        path.write_bytes(content)
    with pytest.raises(TraceError) as info:
        Trace.load(path)
    assert str(path) in str(info.value) and "allow_pickle" not in str(info.value)


XSS = "<script>alert(1)</script>|<img src=x onerror=alert(2)>"


def test_plugin_strings_are_escaped_in_the_markdown_leaderboard_and_statistics(tmp_path):
    from oacfw.errors import ConfigError
    from oacfw.reporting.leaderboard import build, to_markdown
    from oacfw.reporting.runs import load_runs
    from oacfw.reporting.stats import Rate, SuiteStats
    from oacfw.reporting.stats import to_markdown as stats_markdown
    from oacfw.runner import invalid_result

    # (an invalid run counts in its plugin's row, labelled by the plugin's name: the name
    # carries the string)
    spec = {"controller": {"name": f"baseline{XSS}", "params": {"label": XSS}},
            "scenario": {"name": "srdo"}, "plant": {"name": "kinematic"}}
    (tmp_path / "bad").mkdir()
    invalid_result(spec, ConfigError(f"bad {XSS}")).save(tmp_path / "bad" / "result.json")
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / "result.json").write_text(XSS)
    md = to_markdown(build(*load_runs([tmp_path])))
    st = SuiteStats(reference=XSS, rank_metric=None, n_boot=0, families=[XSS], seeds={},
                    paired=[], rates=[Rate(XSS, "baseline", k, 1, 2, 0.0, 1.0, {XSS: 1})
                                      for k in ("success", "collision")],
                    ranking=[], notes=[XSS])
    for text in (md, stats_markdown(st)):
        assert "<script" not in text and "<img" not in text, text
        assert "&lt;script&gt;" in text


def test_more_failures_of_a_check_name_what_each_was_about():
    from oacfw.testing.report import Report

    report = Report("controller", "x")
    for name in ("gain", "rho", "rho"):
        report.fail("params_documented", f"field {name!r} has no description; write one")
    text = report.format()
    assert "field 'gain' has no description" in text
    assert "(2 more like it: field 'rho' has no description)" in text, text


def test_plugins_check_reads_a_tuple_parameter_as_oacfw_does():
    from oacfw.cli.plugins import _params
    from oacfw.params import validate_params
    from oacfw.registry import default_registry

    cls = default_registry().get("scenario", "approach").cls
    given = validate_params(cls.Params, _params(["hit_time=[0.3,0.9]", "duration=2",
                                                 "tasks=[hold,line]"]),
                            "scenario", "scenario approach")
    assert given.hit_time == (0.3, 0.9) and given.duration == 2.0
    assert given.tasks == ("hold", "line")


def test_a_family_that_cannot_sample_with_a_short_duration_names_the_duration():
    import numpy as np

    from oacfw.errors import ScenarioSamplingError
    from oacfw.registry import default_registry

    cls = default_registry().get("scenario", "approach").cls
    scenario = cls(cls.Params(duration=1.0, max_attempts=20))
    with pytest.raises(ScenarioSamplingError) as info:
        scenario.reset(np.random.default_rng(2))
    msg = str(info.value)
    assert "hit time window" in msg and "scenario.duration=1" in msg, msg
    assert "lengthen scenario.duration (>= " in msg


def test_a_scenario_returning_a_flat_obstacle_position_fails_the_run_naming_it_and_the_field(
        tmp_path):
    import numpy as np

    from oacfw.registry import Registry, default_registry
    from oacfw.runner import run
    from oacfw.types import Obstacles
    from oacfw_plugins.scenarios.drdo import DRDO

    class Flat(DRDO):
        name = "flat_obstacle"

        def obstacles(self, t):
            obs = super().obstacles(t)
            return Obstacles(obs.position[0], obs.velocity, obs.radius, obs.visible)

    reg = Registry()
    for s in default_registry():
        reg.register(s.kind, s.cls, s.distribution, s.version)
    reg.register("scenario", Flat)
    result = run({"controller": {"name": "baseline"},
                  "scenario": {"name": "flat_obstacle", "params": {"duration": 0.05}}},
                 tmp_path / "run", reg)
    assert result.status == "failed" and result.error.phase == "setup"
    msg = result.error.message
    assert "scenario flat_obstacle" in msg and "Obstacles.position has shape (3,)" in msg, msg
    assert "expected (1, 3)" in msg and "velocity" not in msg
    assert (tmp_path / "run" / "result.json").is_file()


@pytest.fixture()
def broken_metric(monkeypatch):
    """The built-in ``safety`` metric raising, and ``jerk`` returning an array."""
    import numpy as np

    from oacfw.metric import MetricOutput
    from oacfw.registry import default_registry

    reg = default_registry()

    def boom(self, run):
        raise RuntimeError("simulated metric bug")

    monkeypatch.setattr(reg.get("metric", "safety").cls, "compute", boom)
    jerk = reg.get("metric", "jerk").cls
    key = jerk.scalars[0].name
    monkeypatch.setattr(jerk, "compute", lambda self, run: MetricOutput({key: np.ones(3)}))


def test_a_metric_that_raises_or_returns_an_array_is_printed_and_fails_the_exit_code(
        tmp_path, capsys, broken_metric):
    assert _main(*RUN, f"hydra.run.dir={tmp_path}") == 1
    out = capsys.readouterr().out
    assert "error: metric safety could not be computed: RuntimeError: simulated metric bug" \
        in out, out
    assert "error: metric jerk could not be computed: TypeError" in out


def test_a_metric_error_in_a_sweep_is_printed_and_fails_the_exit_code(tmp_path, capsys,
                                                                       broken_metric):
    assert _main("-m", *RUN, "seed=0,1", "hydra/launcher=basic",
                 f"hydra.sweep.dir={tmp_path}") == 1
    out = capsys.readouterr().out
    assert out.count("error: metric safety could not be computed") == 2, out


# --- a sweep's directory ------------------------------------------------------------------------
SWEEP = ["-m", *RUN, "seed=0,1", "hydra/launcher=basic"]


def test_a_sweep_into_a_finished_sweeps_directory_is_refused_and_leaves_it_as_it_was(
        tmp_path, capsys):
    sweep = tmp_path / "sweep"
    assert _main(*SWEEP, f"hydra.sweep.dir={sweep}") == 0
    recorded = (sweep / "multirun.yaml").read_text()
    board = (sweep / "leaderboard.md").stat().st_mtime_ns
    capsys.readouterr()
    assert _main(*SWEEP, f"hydra.sweep.dir={sweep}") == 2
    out, err = capsys.readouterr()
    _only_one_paragraph(err)
    assert f"sweep directory {sweep} holds the 2 run directories of an earlier sweep" in err
    assert "without a result" not in out + err and "0 runs in" not in out + err  # no tally
    assert "resume=true" in err and "overwrite=true" in err
    assert (sweep / "multirun.yaml").read_text() == recorded
    assert (sweep / "leaderboard.md").stat().st_mtime_ns == board
    # resume with a changed override: refused, not suggesting what was given
    assert _main(*SWEEP, "scenario.duration=0.2", "resume=true",
                 f"hydra.sweep.dir={sweep}") == 2
    err = capsys.readouterr().err
    _only_one_paragraph(err)
    assert "that sweep was started with other overrides" in err, err
    assert "new now: scenario.duration=0.2" in err
    assert "Resume it with resume=true" not in err and "resume an interrupted" not in err
    assert (sweep / "multirun.yaml").read_text() == recorded


def test_a_job_refused_by_its_directory_in_a_worker_fails_the_sweeps_exit_code(tmp_path,
                                                                               capsys):
    from oacfw.runner import run

    sweep = tmp_path / "sweep"
    taken = sweep / "0_baseline_srdo_kinematic_s0"  # job 0's directory: another run's results
    run({"controller": {"name": "baseline"},
         "scenario": {"name": "srdo", "params": {"duration": 0.05}}}, taken)
    assert _main("-m", *RUN, "seed=0,1", "hydra.launcher.n_jobs=2",
                 f"hydra.sweep.dir={sweep}") == 2
    assert sorted(p.parent.name for p in sweep.glob("*/result.json")) == [
        "0_baseline_srdo_kinematic_s0", "1_baseline_srdo_kinematic_s1"]


def test_the_panda_reach_bounds_every_sampled_pose_and_the_chain_length():
    import numpy as np
    import pinocchio as pin

    from oacfw.model.robot import RobotModel, reach

    r = reach()
    robot = RobotModel()
    far = []
    for q in np.random.default_rng(12345).uniform(robot.q_lower, robot.q_upper, (500, 7)):
        robot.update(q)
        far.append(np.linalg.norm(robot.ee_position() - r.centre))
    assert max(far) <= r.radius + 1e-9 and max(far) > r.radius - 0.05
    # triangle inequality along the chain: joint 2 .. joint 7, then the tool frame
    links = [np.linalg.norm(robot.model.jointPlacements[j].translation) for j in range(3, 8)]
    tcp = robot.model.frames[robot.ee_frame].placement.translation
    assert r.radius <= sum(links) + np.linalg.norm(tcp) + 1e-9


def test_a_reference_out_of_reach_is_warned_and_one_within_reach_is_not(tmp_path):
    import numpy as np

    from oacfw.registry import Registry, default_registry
    from oacfw.runner import run
    from oacfw_plugins.scenarios.srdo import SRDO

    class FarGoal(SRDO):
        name = "far_goal"

        def reference(self, t):
            ref = super().reference(t)
            if t > 0.02:
                ref.position[:] = (1.3, 0.0, 0.45)
            return ref

    reg = Registry()
    for s in default_registry():
        reg.register(s.kind, s.cls, s.distribution, s.version)
    reg.register("scenario", FarGoal)
    short = {"duration": 0.05}
    far = run({"controller": {"name": "baseline"},
               "scenario": {"name": "far_goal", "params": short}}, None, reg)
    note = " ".join(far.warnings)
    assert "scenario far_goal's reference is out of the robot's reach" in note, far.warnings
    # |(1.3, 0, 0.45) - (0, 0, 0.333)| = sqrt(1.3**2 + 0.117**2) = 1.305 m
    assert "1.305 m from the shoulder" in note and "reaches at most 0.94" in note
    near = run({"controller": {"name": "baseline"},
                "scenario": {"name": "srdo", "params": short}}, None, reg)
    assert not any("reach" in w for w in near.warnings), near.warnings
