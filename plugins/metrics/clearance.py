"""Safety: clearance between the robot body and the obstacles, and collisions."""

from __future__ import annotations

import numpy as np

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec


class Clearance(Metric):
    """Minimum signed clearance robot surface to obstacle surface [m], and collisions.

    Clearance is measured on the capsule model (see :mod:`oacfw.distance`) for every
    obstacle, visible or not.  A step is "in collision" when any clearance is < 0 or the
    plant reported a robot-obstacle contact.  Runs without obstacles give NaN clearance.
    """

    name = "clearance"
    scalars = (
        ScalarSpec("min_clearance", "m", "higher", "min", "smallest robot-obstacle clearance"),
        ScalarSpec("collision_steps", "steps", "lower", "mean", "steps in collision"),
    )

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        c = tr.clearance
        per_step = c.min(axis=1) if c.shape[1] else np.full(len(tr), np.nan)
        colliding = (per_step < 0.0) | tr.in_contact
        return MetricOutput(
            {"min_clearance": float(np.min(per_step)) if c.shape[1] else float("nan"),
             "collision_steps": float(np.count_nonzero(colliding))},
            {"clearance": per_step, "in_collision": colliding},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Clearance)
