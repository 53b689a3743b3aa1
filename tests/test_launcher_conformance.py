"""oacfw's default launcher (``hydra/launcher=oacfw_joblib``) passes Hydra's own launcher
test suites (``hydra.test_utils.launcher_common_tests``, as Hydra's joblib launcher does),
one job per task and in chunks; a chunked sweep returns every job once, in job order."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hydra.test_utils.launcher_common_tests import (BatchedSweeperTestSuite,
                                                    IntegrationTestSuite, LauncherTestSuite)
from hydra.test_utils.test_utils import TSweepRunner

#: one job per task, and chunks as large as the guided bound allows (chunk_s far above a
#: job) on oacfw's lean ``run_job``: the suites' apps have no ``version_base``, with which
#: Hydra's ``run_job`` keeps its deprecated default ``chdir`` (oacfw hands such jobs to it),
#: and ``hydra.job.chdir`` set takes the lean path
MODES = [("oacfw_joblib", ["hydra.launcher.n_jobs=2", *extra])
         for extra in (["hydra.launcher.chunk_s=0"],
                       ["hydra.launcher.chunk_s=1000", "hydra.job.chdir=true"])]


@pytest.mark.parametrize("launcher_name, overrides", MODES)
class TestOacfwJoblibLauncher(LauncherTestSuite):
    pass


@pytest.mark.parametrize("launcher_name, overrides",
                         [(name, [*ov, "hydra.sweeper.max_batch_size=2"]) for name, ov in MODES])
class TestOacfwJoblibLauncherBatchedSweeps(BatchedSweeperTestSuite):
    pass


@pytest.mark.parametrize("task_launcher_cfg, extra_flags", [(
    {"defaults": [{"override hydra/launcher": "oacfw_joblib"}, "_self_"],
     "hydra": {"launcher": {"n_jobs": 2, "chunk_s": 1000}}}, ["-m"])])
class TestOacfwJoblibLauncherIntegration(IntegrationTestSuite):
    """The suite's apps are plain Hydra apps (they do not import oacfw), which find the
    launcher by walking the ``hydra_plugins`` namespace: in a wheel install it is in
    site-packages; from an editable install only the source tree on ``PYTHONPATH`` puts it
    there."""

    @pytest.fixture(autouse=True)
    def _plugins_on_the_path(self, monkeypatch):
        root = str(Path(__file__).resolve().parents[1])
        monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
            [root, *filter(None, [os.environ.get("PYTHONPATH")])]))


def test_a_chunked_sweep_returns_every_job_once_in_job_order(
        hydra_sweep_runner: TSweepRunner, tmp_path: Path, capsys):
    def task(cfg):
        import os
        return cfg.a, os.getpid()

    sweep = hydra_sweep_runner(
        calling_file=None, calling_module="hydra.test_utils.a_module", task_function=task,
        config_path="configs", config_name="compose",
        overrides=["hydra/launcher=oacfw_joblib", "hydra.launcher.n_jobs=2",
                   "hydra.launcher.chunk_s=1000", "hydra.job.chdir=true", "+a=range(0,20)"],
        temp_dir=tmp_path)
    with sweep:
        returns = sweep.returns[0]
        assert [r.return_value[0] for r in returns] == list(range(20))
        assert [r.hydra_cfg.hydra.job.num for r in returns] == list(range(20))
        assert [r.overrides for r in returns] == [[f"+a={i}"] for i in range(20)]
        assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == sorted(
            str(i) for i in range(20))
    ran = [ln.split("] ", 1)[1] for ln in capsys.readouterr().out.splitlines()
           if "] Ran 20 jobs" in ln]
    assert ran and int(ran[0].split(" as ")[1].split()[0]) < 20, ran  # some chunks of > 1
