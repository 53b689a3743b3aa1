"""A Hydra callback for tests/test_launchers.py: each job's ``JobReturn`` and the state a
callback sees at ``on_job_end``, written as JSON into the job's directory."""

from __future__ import annotations

import json
import os
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from omegaconf import OmegaConf


class JobReturnProbe(Callback):
    def on_job_start(self, config, **kwargs) -> None:
        self._env = os.environ.get("OACFW_PROBE")  # hydra.job.env_set holds until the task ends

    def on_job_end(self, config, job_return, **kwargs) -> None:
        out = Path(job_return.hydra_cfg.hydra.runtime.output_dir)
        dump = {
            "cfg": OmegaConf.to_container(job_return.cfg, resolve=True),
            "cfg_flags": [OmegaConf.is_struct(job_return.cfg),
                          OmegaConf.is_readonly(job_return.cfg)],
            "hydra_cfg": OmegaConf.to_container(job_return.hydra_cfg, resolve=False,
                                                enum_to_str=True),
            "overrides": job_return.overrides,
            "working_dir": job_return.working_dir,
            "status": job_return.status.name,
            "task_name": job_return.task_name,
            "return_value": repr(job_return.return_value),
            "singleton_output_dir": HydraConfig.get().runtime.output_dir,
            "config_output_dir": config.hydra.runtime.output_dir,
            "env": [self._env, os.environ.get("OACFW_PROBE")],
            "cwd": os.getcwd(),
        }
        (out / "job_return.json").write_text(json.dumps(dump, sort_keys=True))
