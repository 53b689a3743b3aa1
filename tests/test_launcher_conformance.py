"""oacfw's default launcher (``hydra/launcher=oacfw_joblib``) passes Hydra's own launcher
test suites (``hydra.test_utils.launcher_common_tests``, as Hydra's joblib launcher does), on
Hydra's ``run_job`` and on oacfw's lean one; a 2-worker sweep returns every job's
``JobReturn`` once, in job order."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hydra.test_utils.launcher_common_tests import (BatchedSweeperTestSuite,
                                                    IntegrationTestSuite, LauncherTestSuite)
from hydra.test_utils.test_utils import TSweepRunner


@pytest.fixture(autouse=True)
def _version_base_of_a_fresh_process(hydra_restore_singletons):
    """The suites' apps give no ``version_base``, for which a fresh process takes Hydra's
    compatibility base (1.1); an earlier test in this process (an oacfw app, 1.3) may have
    set another, which the launch would carry to the workers.  Restored after the test."""
    from hydra.version import VersionBase, __compat_version__

    VersionBase.instance().setbase(__compat_version__)


#: the two ways a job runs: the suites' apps have no ``version_base``, so with
#: ``hydra.job.chdir`` unset oacfw hands the job to Hydra's own ``run_job`` (which keeps its
#: deprecated default), and with it set the job takes oacfw's lean ``run_job``
MODES = [("oacfw_joblib", ["hydra.launcher.n_jobs=2", *extra])
         for extra in ([], ["hydra.job.chdir=true"])]


@pytest.mark.parametrize("launcher_name, overrides", MODES)
class TestOacfwJoblibLauncher(LauncherTestSuite):
    pass


@pytest.mark.parametrize("launcher_name, overrides",
                         [(name, [*ov, "hydra.sweeper.max_batch_size=2"]) for name, ov in MODES])
class TestOacfwJoblibLauncherBatchedSweeps(BatchedSweeperTestSuite):
    pass


@pytest.mark.parametrize("task_launcher_cfg, extra_flags", [(
    {"defaults": [{"override hydra/launcher": "oacfw_joblib"}, "_self_"],
     "hydra": {"launcher": {"n_jobs": 2}}}, ["-m"])])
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


def test_a_parallel_sweep_returns_every_job_once_in_job_order(
        hydra_sweep_runner: TSweepRunner, tmp_path: Path):
    def task(cfg):
        return cfg.a

    sweep = hydra_sweep_runner(
        calling_file=None, calling_module="hydra.test_utils.a_module", task_function=task,
        config_path="configs", config_name="compose",
        overrides=["hydra/launcher=oacfw_joblib", "hydra.launcher.n_jobs=2",
                   "hydra.job.chdir=true", "+a=range(0,12)"], temp_dir=tmp_path)
    with sweep:
        returns = sweep.returns[0]
        assert [r.return_value for r in returns] == list(range(12))
        assert [r.hydra_cfg.hydra.job.num for r in returns] == list(range(12))
        assert [r.overrides for r in returns] == [[f"+a={i}"] for i in range(12)]
        assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == sorted(
            str(i) for i in range(12))
