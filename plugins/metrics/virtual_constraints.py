"""Virtual constraints: magnitude and distance of the avoidance terms (section V-D, Fig. 10)."""

from __future__ import annotations

import numpy as np

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec


class VirtualConstraints(Metric):
    """The repulsive vector / restriction as the controller applied it.

    Per step, the *closest* control point is the used slot (``cp_link >= 0``) with the
    smallest ``cp_dist``; the series follow it:

    * ``vc_magnitude`` (T,): its ``cp_mag`` [m/s] when its constraint acts, 0 when it does
      not; NaN when the controller uses no control point that step.  ``cp_mag`` is the
      repulsive velocity's norm (Flacco) or ``-xdot_a`` of a restriction row (Ding,
      Escobedo): positive = the point is pushed away (see :class:`oacfw.types.ControlPoints`).
      The paper calls it the repulsive force; it is a speed.
    * ``vc_distance`` (T,): its distance to the obstacle surface [m] (NaN as above).
    * ``vc_active`` (T,) bool: any constraint acted.  Fig. 10 plots magnitude and distance
      over time and magnitude against distance.

    Scalars: the largest magnitude of any active constraint, the fastest change of a slot's
    applied magnitude (``|d mag/dt|``, 0 when inactive, so an activation step counts: the
    paper's "sharp rise" of a repulsive profile) and the smallest control-point distance.
    NaN when the controller reports no control point (the baseline).
    """

    name = "virtual_constraints"
    scalars = (
        ScalarSpec("vc_magnitude_max", "m/s", "lower", "max",
                   "largest virtual-constraint magnitude"),
        ScalarSpec("vc_magnitude_rate_max", "m/s^2", "lower", "max",
                   "fastest change of an applied virtual-constraint magnitude"),
        ScalarSpec("vc_min_distance", "m", "higher", "min",
                   "smallest control-point to obstacle-surface distance"),
    )

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        T, K = tr.cp_link.shape
        used = tr.cp_link >= 0
        active = tr.cp_active & used
        dist = np.where(used & np.isfinite(tr.cp_dist), tr.cp_dist, np.inf)
        any_used = np.isfinite(dist).any(axis=1) if K else np.zeros(T, bool)
        nan = float("nan")
        if K == 0 or not any_used.any():
            none = np.full(T, np.nan)
            return MetricOutput(
                {s.name: nan for s in self.scalars},
                {"vc_magnitude": none, "vc_distance": none.copy(),
                 "vc_active": np.zeros(T, bool)})
        k = np.argmin(dist, axis=1)
        rows = np.arange(T)
        applied = np.where(active, tr.cp_mag, 0.0)
        mag = np.where(any_used, applied[rows, k], np.nan)
        d = np.where(any_used, dist[rows, k], np.nan)
        rate = np.abs(np.diff(applied, axis=0)) / tr.dt if T > 1 else np.zeros((0, K))
        mags = tr.cp_mag[active]
        return MetricOutput(
            {"vc_magnitude_max": float(mags.max()) if mags.size else nan,
             "vc_magnitude_rate_max": float(rate.max()) if rate.size and mags.size else nan,
             "vc_min_distance": float(dist[np.isfinite(dist)].min())},
            {"vc_magnitude": mag, "vc_distance": d, "vc_active": active.any(axis=1)},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(VirtualConstraints)
