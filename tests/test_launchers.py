"""Sweeps on Hydra's launchers: joblib (the default for -m, ``oacfw_joblib``: Hydra's with a
lean per-job payload; and Hydra's own), a real local Ray cluster and submitit's local
executor run the same sweep to the same metrics; progress, exit codes and the leaderboard
work whichever process ran the jobs.  Ray stays on loopback."""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

SWEEP = ("+controller=baseline,flacco", "+scenario=drdo", "scenario.duration=0.3")


def oacfw(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})}
    return subprocess.run([sys.executable, "-m", "oacfw", *args], capture_output=True,
                          text=True, env=env, timeout=300)


def metrics_by_run(sweep: Path) -> dict[str, dict]:
    """controller -> metrics of every run below ``sweep``."""
    out = {}
    for f in sorted(sweep.glob("*/result.json")):
        r = json.loads(f.read_text())
        assert r["status"] == "completed", (f, r.get("error"))
        out[r["controller"]["name"]] = r["metrics"]
    return out


@pytest.fixture(scope="module")
def joblib_sweep(tmp_path_factory):
    sweep = tmp_path_factory.mktemp("joblib") / "sweep"
    proc = oacfw("-m", *SWEEP, "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return sweep, proc


def test_a_sweep_runs_on_joblib_workers_by_default_with_its_leaderboard(joblib_sweep):
    sweep, proc = joblib_sweep
    launcher = yaml.safe_load((sweep / "multirun.yaml").read_text())["hydra"]["launcher"]
    assert launcher["_target_"].endswith("JoblibLauncher") and launcher["n_jobs"] == 2
    log = proc.stdout + proc.stderr  # Hydra logs to stdout
    assert "Joblib.Parallel(n_jobs=2" in log
    assert set(metrics_by_run(sweep)) == {"baseline", "flacco"}
    assert "oacfw: 2 runs in" in log and "done 2, failed 0" in log
    md = (sweep / "leaderboard.md").read_text()
    assert "| baseline | 1 completed |" in md and "| flacco | 1 completed |" in md
    # one line per run from the workers, no bar without a terminal
    assert proc.stdout.count("(kinematic): completed ->") == 2 and "it/s" not in proc.stderr


_BASE_INSTALL = """
import sys
for name in ("cloudpickle", "ray", "submitit", "pandas", "hypothesis"):  # extras only
    sys.modules[name] = None
from oacfw.console import oacfw
sys.argv = ["oacfw", *sys.argv[1:]]
oacfw()
"""


def test_a_parallel_sweep_needs_no_extra_and_its_workers_compose_every_seed(tmp_path):
    """On a base install (no ray/slurm extra; with joblib < 1.6, as here, no top-level
    ``cloudpickle`` then: joblib carries its own), a 2-worker sweep runs.  Each worker
    composes its first job of a shape in full and its later ones from a copy of it, whose
    classes may be ones Hydra's plugin scan re-made in that worker: every run is there
    with its own seed."""
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-c", _BASE_INSTALL, "-m", "+controller=baseline", "+scenario=srdo",
         "seed=range(0,6)", "scenario.duration=0.05", "hydra.launcher.n_jobs=2",
         f"hydra.sweep.dir={sweep}"], capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    seeds = sorted(json.loads(f.read_text())["seed"] for f in sweep.glob("*/result.json"))
    assert seeds == list(range(6))
    for run in sweep.glob("*_s*"):
        cfg = yaml.safe_load((run / ".hydra" / "config.yaml").read_text())
        assert run.name.endswith(f"_s{cfg['seed']}")


def test_failed_and_invalid_runs_of_a_parallel_sweep_set_the_exit_code(tmp_path):
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", "+controller=baseline", "+scenario=srdo,drdo", "seed=0,-1",
                 "scenario.duration=0.2", "hydra.launcher.n_jobs=2",
                 "hydra.callbacks.progress.bar=true", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 2, proc.stderr[-3000:]
    status = sorted(json.loads(f.read_text())["status"] for f in sweep.glob("*/result.json"))
    assert status == ["completed", "completed", "invalid", "invalid"]
    assert "4/4" in proc.stderr and "done 2, failed 0, invalid 2" in proc.stderr  # the bar
    assert (sweep / "leaderboard.md").is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _group_members(pgid: int) -> list[int]:
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


@pytest.fixture
def ray_cluster():
    """A Ray head on 127.0.0.1 with 2 CPUs, token auth, its own temp dir; stopped at the
    end by signalling the process group this fixture created (only what it started)."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip("ray is not installed (pip install -e '.[test]' or '.[ray]')")
    tmp = Path(tempfile.mkdtemp(prefix="oacfw-ray-", dir="/tmp"))  # short: socket paths
    token = tmp / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    env = {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
           "RAY_AUTH_TOKEN_PATH": str(token)}
    port = _free_port()
    head = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats", f"--port={port}",
         f"--ray-client-server-port={_free_port()}", f"--dashboard-port={_free_port()}",
         f"--temp-dir={tmp}"], env=env, start_new_session=True, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = head.communicate(timeout=120)
        assert head.returncode == 0, out[-3000:]
        assert "Local node IP: 127.0.0.1" in out.replace("\x1b[39m", "").replace(
            "\x1b[1m", "").replace("\x1b[22m", "").replace("\x1b[37m", ""), out[-2000:]
        yield f"127.0.0.1:{port}", env
    finally:
        for sig, wait in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
            if not _group_members(head.pid):
                break
            os.killpg(head.pid, sig)
            end = time.monotonic() + wait
            while _group_members(head.pid) and time.monotonic() < end:
                time.sleep(0.2)
        assert not _group_members(head.pid), "Ray processes survived SIGKILL"
        shutil.rmtree(tmp, ignore_errors=True)


def test_a_ray_cluster_sweep_gives_the_metrics_of_the_joblib_sweep(joblib_sweep, ray_cluster,
                                                                    tmp_path):
    address, env = ray_cluster
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", *SWEEP, "hydra/launcher=ray", f"+hydra.launcher.ray.init.address={address}",
                 "+hydra.launcher.ray.init.object_store_memory=null",
                 f"hydra.sweep.dir={sweep}", env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"Connecting to existing Ray cluster at address: {address}" in (proc.stdout +
                                                                           proc.stderr)
    assert metrics_by_run(sweep) == metrics_by_run(joblib_sweep[0])
    assert (sweep / "leaderboard.md").is_file()


def test_submitit_local_runs_the_sweep_to_the_same_metrics(joblib_sweep, tmp_path):
    if importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None:
        pytest.skip("hydra-submitit-launcher is not installed (pip install -e '.[slurm]')")
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", *SWEEP, "hydra/launcher=submitit_local", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert metrics_by_run(sweep) == metrics_by_run(joblib_sweep[0])
    assert (sweep / ".submitit").is_dir() and (sweep / "leaderboard.md").is_file()


def test_hydras_own_joblib_launcher_runs_the_sweep_to_the_same_configs_and_metrics(
        joblib_sweep, tmp_path):
    # the default (hydra/launcher=oacfw_joblib) changes how a job's context travels, never
    # what runs: the same job directories, composed configs and metrics
    sweep = tmp_path / "sweep"
    proc = oacfw("-m", *SWEEP, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                 f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert metrics_by_run(sweep) == metrics_by_run(joblib_sweep[0])
    ours = sorted(p.parent.name for p in joblib_sweep[0].glob("*/result.json"))
    assert sorted(p.parent.name for p in sweep.glob("*/result.json")) == ours
    for name in ours:
        for f in ("config.yaml", "overrides.yaml"):
            assert ((sweep / name / ".hydra" / f).read_text()
                    == (joblib_sweep[0] / name / ".hydra" / f).read_text()), (name, f)


def _job_returns(sweep: Path) -> dict[str, dict]:
    """job number -> its JobReturnProbe dump, with the sweep's directory and launcher (the
    only intended differences) taken out."""
    out = {}
    for f in sorted(sweep.glob("*/job_return.json")):
        d = json.loads(f.read_text().replace(str(sweep), "<sweep>"))
        h = d["hydra_cfg"]["hydra"]
        for key in ("launcher", "overrides.hydra", "runtime.choices.hydra/launcher"):
            *path, last = key.split(".")
            node = h
            for p in path:
                node = node[p]
            del node[last]
        out[f.parent.name] = d
    return out


def test_the_lean_job_path_returns_what_hydras_run_job_returns(tmp_path):
    """oacfw_joblib runs a job with one copy of its config where Hydra's ``run_job`` makes
    five (:func:`oacfw.sweep.launch.run_job`): on one worker and on two, every job's
    ``JobReturn`` (task config and its flags, Hydra config, overrides, working directory
    with ``hydra.job.chdir=true``, status, task name), what a callback sees of
    ``HydraConfig`` and ``hydra.job.env_set``, and the files are those of Hydra's own
    joblib launcher."""
    args = ("+controller=baseline", "+scenario=srdo", "seed=0,1", "scenario.duration=0.05",
            "hydra.job.chdir=true", "+hydra.job.env_set.OACFW_PROBE=yes",
            "+hydra.callbacks.probe._target_=job_return_probe.JobReturnProbe")
    env = {"PYTHONPATH": os.pathsep.join([str(Path(__file__).parent),
                                          os.environ.get("PYTHONPATH", "")])}
    dumps = {}
    for name, launcher in (("hydra", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=1"]),
                           ("one", ["hydra.launcher.n_jobs=1"]),
                           ("two", ["hydra.launcher.n_jobs=2"])):
        sweep = tmp_path / name
        proc = oacfw("-m", *args, *launcher, f"hydra.sweep.dir={sweep}", env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        dumps[name] = _job_returns(sweep)
        assert len(dumps[name]) == 2
        for job in dumps[name].values():
            assert job["status"] == "COMPLETED" and job["env"] == ["yes", None]
            assert job["cwd"] == job["working_dir"] == job["singleton_output_dir"]
        hydra_files = sorted(p.name for p in sweep.glob("*/.hydra/*"))
        assert hydra_files == sorted(["config.yaml", "hydra.yaml", "overrides.yaml"] * 2)
    assert dumps["one"] == dumps["hydra"]
    assert dumps["two"] == dumps["hydra"]


def test_a_worker_unpickles_a_launch_context_once_and_a_new_launch_replaces_it():
    import pickle

    from oacfw.sweep.launch import context_of

    blob = pickle.dumps(({"sweep": 1}, [1, 2]))
    first = context_of(blob)
    assert first == ({"sweep": 1}, [1, 2]) and context_of(bytes(blob)) is first
    other = context_of(pickle.dumps(({"sweep": 2},)))
    assert other == ({"sweep": 2},) and context_of(blob) is not first


def test_released_workers_exit_and_the_next_parallel_call_starts_new_ones():
    from joblib import Parallel, delayed
    from joblib.externals.loky import reusable_executor

    from oacfw.sweep.launch import release_workers

    first = set(Parallel(n_jobs=2, backend="loky")(delayed(os.getpid)() for _ in range(4)))
    executor = reusable_executor._executor
    release_workers()
    assert executor._flags.shutdown
    second = set(Parallel(n_jobs=2, backend="loky")(delayed(os.getpid)() for _ in range(4)))
    assert second and not second & first
    release_workers()
    release_workers()  # nothing left to stop


def test_a_workers_job_return_unpickles_its_configs_only_when_they_are_read():
    import pickle

    from hydra.core.utils import JobReturn, JobStatus
    from omegaconf import OmegaConf

    from oacfw.sweep.launch import PackedJobReturn

    plain = JobReturn(overrides=["seed=3"], cfg=OmegaConf.create({"seed": 3}),
                      hydra_cfg=OmegaConf.create({"hydra": {"job": {"num": 3}}}),
                      working_dir="/w", task_name="oacfw", status=JobStatus.COMPLETED,
                      _return_value={"status": "completed"})
    back = pickle.loads(pickle.dumps(PackedJobReturn.of(plain)))
    assert isinstance(back, JobReturn)
    assert back.return_value == {"status": "completed"} and back.overrides == ["seed=3"]
    assert "cfg" not in back.__dict__ and "hydra_cfg" not in back.__dict__  # still bytes
    assert back.hydra_cfg.hydra.job.num == 3 and "hydra_cfg" in back.__dict__
    assert back == plain and plain == back  # field by field, either way round
    again = pickle.loads(pickle.dumps(back))
    again.cfg = OmegaConf.create({"seed": 4})
    assert again.cfg.seed == 4 and again != plain

    failed = JobReturn(overrides=[], status=JobStatus.FAILED, _return_value=ValueError("x"))
    with pytest.raises(ValueError, match="x"):
        _ = pickle.loads(pickle.dumps(PackedJobReturn.of(failed))).return_value
