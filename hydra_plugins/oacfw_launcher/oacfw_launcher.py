"""``hydra/launcher=oacfw_joblib``: Hydra's joblib launcher (same parameters, loky workers,
``execute_job``) sending each job a lean payload (:mod:`oacfw.sweep.launch`).

It is oacfw's default launcher for ``-m`` (``conf/config.yaml``); ``hydra/launcher=joblib``
restores Hydra's own.  Kept in Hydra's ``hydra_plugins`` namespace, where Hydra looks for
plugins.
"""

# no ``from __future__ import annotations``: Hydra's plugin scanner executes this module
# before it is in sys.modules, where a dataclass with string annotations cannot be made
from dataclasses import dataclass
from typing import Any, Sequence

from hydra.core.config_store import ConfigStore
from hydra_plugins.hydra_joblib_launcher.config import JobLibLauncherConf
from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher


@dataclass
class OacfwJoblibLauncherConf(JobLibLauncherConf):
    """Hydra's joblib launcher's parameters (``n_jobs``, ``batch_size``, ...)."""

    _target_: str = "hydra_plugins.oacfw_launcher.oacfw_launcher.OacfwJoblibLauncher"


ConfigStore.instance().store(group="hydra/launcher", name="oacfw_joblib",
                             node=OacfwJoblibLauncherConf, provider="oacfw")


class OacfwJoblibLauncher(JoblibLauncher):
    """Hydra's joblib launcher launching through :func:`oacfw.sweep.launch.launch`."""

    def launch(self, job_overrides: Sequence[Sequence[str]],
               initial_job_idx: int) -> Sequence[Any]:  # noqa: D102
        from oacfw.sweep.launch import launch

        return launch(self, job_overrides, initial_job_idx)
