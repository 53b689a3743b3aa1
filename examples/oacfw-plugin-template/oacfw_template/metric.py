"""A metric: how long the robot spent near an obstacle."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams


class NearTimeParams(PluginParams):
    margin: float = Field(0.05, gt=0.0, le=1.0, description="clearance below which the "
                          "robot counts as near an obstacle [m]")


class NearTime(Metric):
    """``near_time``: time [s] during which any robot-obstacle clearance (trace column
    ``clearance``, signed, capsule model) was below ``margin``; NaN for a run without
    obstacles (undefined, shown as n/a).  Series ``near`` (T,) bool."""

    name = "template_near_time"
    Params = NearTimeParams
    scalars = (ScalarSpec("near_time", "s", "lower", "mean",
                          "time closer than the margin to an obstacle"),)

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        if tr.clearance.shape[1] == 0:
            return MetricOutput({"near_time": float("nan")})
        near = np.any(tr.clearance < self.params.margin, axis=1)
        return MetricOutput({"near_time": float(near.sum() * tr.dt)}, {"near": near})


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(NearTime)
