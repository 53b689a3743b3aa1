"""Main-task tracking error of the end-effector."""

from __future__ import annotations

import numpy as np

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec


class TrackingError(Metric):
    """EE position error ``|p_des - p|`` [m] over the run: RMS and maximum.

    Both are over the whole run, transients included: an OAC that leaves the path to
    avoid an obstacle is charged for it, which is the trade-off the leaderboard shows.
    """

    name = "tracking"
    scalars = (
        ScalarSpec("ee_error_rms", "m", "lower", "mean", "RMS EE position error"),
        ScalarSpec("ee_error_max", "m", "lower", "max", "largest EE position error"),
    )

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        err = np.linalg.norm(tr.ee_pos_des - tr.ee_pos, axis=1)
        return MetricOutput(
            {"ee_error_rms": float(np.sqrt(np.mean(err**2))), "ee_error_max": float(err.max())},
            {"ee_error": err},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(TrackingError)
