"""Reliability with real processes: the ``oacfw`` command, concurrent runs, killed sweeps.

Episodes are 0.1-0.2 s so that each ``oacfw`` process costs mostly its start-up.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from oacfw.cli.app import main
from oacfw.results import RunResult

RUN = ["+controller=baseline", "+scenario=srdo", "scenario.duration=0.1"]


def oacfw(*args, cwd=None, wait=True):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "oacfw", *args]
    if not wait:
        return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def seeds_agree(run_dir: Path) -> int:
    """The seed of a run directory, checked to be the same in all three of its files."""
    result = RunResult.load(run_dir / "result.json")
    with np.load(run_dir / "trace.npz") as f:
        trace_seed = json.loads(str(f["meta"]))["seed"]
    overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    given = [int(o.split("=", 1)[1]) for o in overrides if o.startswith("seed=")]
    assert result.seed == trace_seed == (given[0] if given else 0), run_dir
    return result.seed


# --- the config layer, through the command ---------------------------------------------
@pytest.mark.parametrize("override, named", [
    ("control_rate_hz=0", "control_rate_hz=0 is invalid: Input should be greater than 0"),
    ("save_trace=maybe", "save_trace='maybe' is invalid: Input should be a valid boolean"),
])
def test_top_level_config_errors_exit_2_with_an_invalid_result(tmp_path, capsys, override,
                                                                named):
    assert main([*RUN, override, f"hydra.run.dir={tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
    result = RunResult.load(tmp_path / "result.json")
    assert result.status == "invalid" and named in result.error.message


@pytest.mark.parametrize("typed", ["scenario.duration==1", "seed=[1", "controller.mu=(",
                                   "a b=1"])
def test_malformed_overrides_exit_2_and_echo_what_was_typed(capsys, typed):
    assert main([*RUN, typed]) == 2
    err = capsys.readouterr().err
    assert f"malformed override {typed!r}" in err and f"'++{typed}'" not in err


def test_an_override_hydra_refuses_exits_2(tmp_path, capsys):
    assert main([*RUN, "no_such_key=1", f"hydra.run.dir={tmp_path}"]) == 2
    assert "no_such_key" in capsys.readouterr().err


def test_a_sweep_of_invalid_and_valid_runs_ends_with_its_leaderboard(tmp_path):
    proc = oacfw("-m", *RUN, "seed=-1,abc,2", "hydra/launcher=basic",
                 f"hydra.sweep.dir={tmp_path}")
    assert proc.returncode == 2, proc.stderr
    results = {p.parent.name: RunResult.load(p) for p in tmp_path.glob("*/result.json")}
    assert sorted(r.status for r in results.values()) == ["completed", "invalid", "invalid"]
    messages = " ".join(r.error.message for r in results.values() if r.error)
    assert "seed=-1 is invalid" in messages and "seed='abc' is invalid" in messages
    board = (tmp_path / "leaderboard.md").read_text()
    assert "2 invalid (ParameterError)" in board and "1 completed" in board


def test_an_internal_error_in_one_job_keeps_the_sweep_and_its_leaderboard(tmp_path, capsys,
                                                                          monkeypatch):
    import oacfw.runner

    real = oacfw.runner.run

    def flaky(spec, out_dir, **kw):
        if spec.seed == 1:
            raise RuntimeError("simulated oacfw bug")
        return real(spec, out_dir, **kw)

    monkeypatch.setattr(oacfw.runner, "run", flaky)
    assert main(["-m", *RUN, "seed=0,1,2", "hydra/launcher=basic",  # jobs in this process
                 f"hydra.sweep.dir={tmp_path}"]) == 1
    err = capsys.readouterr().err
    assert "failed outside the episode: RuntimeError: simulated oacfw bug" in err
    assert sorted(RunResult.load(p).seed for p in tmp_path.glob("*/result.json")) == [0, 2]
    board = (tmp_path / "leaderboard.md").read_text()
    # seeds 0 and 2 of SRDO, which draws nothing from its seed: one experiment, one repeat
    assert "| baseline | 1 completed |" in board and "partial run" in board
    assert board.count("repeats run") == 1


# --- concurrency --------------------------------------------------------------------------
def test_two_runs_into_one_explicit_directory_one_refuses_nothing_is_mixed(tmp_path):
    run_dir = tmp_path / "shared"
    procs = [oacfw(*RUN, f"seed={s}", f"hydra.run.dir={run_dir}", wait=False) for s in (1, 2)]
    outs = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(o[0] for o in outs)
    assert codes == [0, 2], outs
    loser = next(o for o in outs if o[0] == 2)
    assert f"run directory {run_dir}" in loser[2] and "Traceback" not in loser[2]
    winner_seed = seeds_agree(run_dir)
    assert winner_seed in (1, 2)
    assert sorted(p.name for p in run_dir.iterdir() if p.name.startswith(".") and
                  p.name not in (".hydra", ".oacfw-run")) == []  # no temporary files left


def test_two_runs_with_default_directories_in_the_same_second_both_survive(tmp_path):
    procs = [oacfw(*RUN, f"seed={s}", cwd=tmp_path, wait=False) for s in (1, 2)]
    outs = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    assert [o[0] for o in outs] == [0, 0], outs
    dirs = sorted((tmp_path / "outputs").iterdir())
    assert len(dirs) == 2
    assert sorted(seeds_agree(d) for d in dirs) == [1, 2]
    ids = {RunResult.load(d / "result.json").run_id for d in dirs}
    assert len(ids) == 2


# --- process faults: a killed sweep, resumed ------------------------------------------------
def test_a_killed_sweep_resumes_every_run_once_and_keeps_the_completed_ones(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["-m", "+controller=baseline", "+scenario=srdo", "scenario.duration=0.2",
            "seed=0,1,2,3,4,5", "hydra/launcher=basic", f"hydra.sweep.dir={sweep}"]
    proc = oacfw(*args, wait=False)
    deadline = time.monotonic() + 240
    while len(list(sweep.glob("*/result.json"))) < 2:
        assert proc.poll() is None, "the sweep ended before the test could kill it"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    done = {p.parent.name: (p.stat().st_mtime_ns, RunResult.load(p).run_id)
            for p in sweep.glob("*/result.json")}
    assert 2 <= len(done) < 6
    from oacfw.reporting.runs import load_runs

    runs, bad = load_runs([sweep])  # the interrupted run is listed, not ignored
    assert len(runs) == len(done) and all("partial run" in why for _, why in bad)

    again = oacfw(*args, "resume=true")
    assert again.returncode == 0, again.stderr
    results = {p.parent.name: RunResult.load(p) for p in sweep.glob("*/result.json")}
    assert sorted(r.seed for r in results.values()) == [0, 1, 2, 3, 4, 5]
    assert all(r.status == "completed" and r.n_steps == 200 for r in results.values())
    for name, (mtime, run_id) in done.items():  # not redone
        assert (sweep / name / "result.json").stat().st_mtime_ns == mtime
        assert results[name].run_id == run_id
    assert again.stdout.count("skipped (resume=true)") == len(done)
    assert len({r.run_id for r in results.values()}) == 6
    for name in results:
        seeds_agree(sweep / name)
    board = (sweep / "leaderboard.md").read_text()  # SRDO draws nothing from its seed:
    assert "| baseline | 1 completed |" in board and board.count("repeats run") == 5  # one
    runs, bad = load_runs([sweep])
    assert len(runs) == 6 and bad == []


def _workers(pid: int) -> set[int]:
    """Process ids of the loky workers whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"popen_loky" in cmdline:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_killed_sweeps_workers_stop_at_once_and_write_nothing_more(tmp_path):
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", "+controller=baseline", "+scenario=srdo", "scenario.duration=0.4",
                 "seed=0,1,2,3,4,5,6,7", "hydra.launcher.n_jobs=2",
                 f"hydra.sweep.dir={sweep}", wait=False)
    deadline = time.monotonic() + 240
    while not list(sweep.glob("*/result.json")):
        assert proc.poll() is None, "the sweep ended before the test could kill it"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    workers = _workers(proc.pid)
    assert workers, "no worker processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)  # not communicate(): orphaned workers would hold its pipes open
    try:
        until = time.monotonic() + 5.0  # a worker notices within 0.1 s (a loaded machine:
        while any(_alive(w) for w in workers) and time.monotonic() < until:  # some slack)
            time.sleep(0.05)
        assert not [w for w in workers if _alive(w)], "workers outlived the killed sweep"
        written = sorted(sweep.glob("*/result.json"))
        time.sleep(2.0)
        assert sorted(sweep.glob("*/result.json")) == written
        assert len(written) < 8
    finally:
        for w in workers:  # only the processes this test started
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        proc.stdout.close()
        proc.stderr.close()
