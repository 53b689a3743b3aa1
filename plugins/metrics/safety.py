"""Safety and task metrics beyond clearance and tracking error."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.distance import SELF_CONTACT_TOLERANCE
from oacfw.types import FALLBACK_STATUSES
from oacfw_plugins.metrics._kinematics import JumpParams, control_point_jumps


class SafetyParams(JumpParams):
    stop_speed: float = Field(0.005, gt=0.0, description="EE slower than this is stopped [m/s]")
    stop_error: float = Field(
        0.01, gt=0.0, description="EE error above which a stopped robot should move [m]")
    limit_margin: float = Field(1e-3, gt=0.0, description="a joint within this of its "
                                "position limit is at the limit [rad]")


class Safety(Metric):
    """Safety, task and controller-health statistics of a run.

    * ``min_clearance``: smallest signed robot-surface to obstacle-surface clearance [m]
      on the capsule model (:mod:`oacfw.distance`), every obstacle, visible or not; NaN
      without obstacles.
    * ``collision_steps`` / ``collision_time``: steps / time [s] in collision; a step is in
      collision when any clearance is < 0 or the plant reported a robot-obstacle contact.
    * ``max_penetration``: ``max(0, -clearance)`` [m]; NaN without obstacles.
    * ``self_collision_steps``: steps in self-collision by the ground truth recorded for
      every plant (trace ``self_clearance`` below
      :data:`oacfw.distance.SELF_CONTACT_TOLERANCE`, 2 mm: SRDF-filtered pairs, convex
      hulls of the link meshes, :class:`oacfw.distance.SelfDistance`; the definition both
      plants' ``terminate_on_self_collision`` use);
      ``max_self_penetration``: its deepest interpenetration [m] (0 if none);
      ``self_collision_steps_capsule``: the same test on the capsule model alone (the
      conservative geometry of the clearance); ``plant_self_collision_steps``: steps the
      plant itself reported a self-collision (PyBullet's contacts; the kinematic plant
      reports one only with ``terminate_on_self_collision``).  The ground-truth scalars
      are NaN for a trace recorded before the ``self_clearance`` column existed.
    * ``path_length``: length of the EE path [m]; ``path_length_error``: its difference
      from the reference's path length, ``|L - L_des|`` [m] (leaving the path and stopping
      short both count).
    * ``time_stopped``: time the EE moved slower than ``stop_speed`` while it should have
      moved: the reference moved faster than ``stop_speed`` or the EE was farther than
      ``stop_error`` from it [s] (Escobedo stopping by design shows here).
    * ``joint_limit_hits``: times a joint arrived within ``limit_margin`` of a position
      limit (rising edges, summed over joints).
    * ``qp_fallbacks``: steps whose solve failed so that the controller's fallback was used
      (status MAX_ITER, INFEASIBLE, NUMERICS or FALLBACK); equals ``RunResult.qp_fallbacks``.
    * ``cp_switches``: genuine control-point jumps to another body or place: the point lands
      more than ``jump_distance`` (1 cm) from where it last held still and keeps its new
      place for ``jump_hold`` (20 ms); ``cp_chatter``: every other switch, e.g. a
      nearest-part rule alternating every step between two near-tied links (see
      :func:`~oacfw_plugins.metrics._kinematics.control_point_jumps`).

    Controller compute time (p50/p99 against the control period) is deliberately **not** a
    scalar here: it is the trace's only non-deterministic column, and ``metrics`` must be
    identical for the same config and seed.  The runner stores it in
    ``RunResult.compute_time`` and the leaderboard reads it from there.

    * ``ee_error_rms`` / ``ee_error_max``: EE position error ``|p_des - p|`` [m] over the
      whole run, transients included (an OAC that leaves the path pays for it).

    Series: ``clearance``, ``ee_error``, ``ee_speed`` (T,); ``in_collision``, ``stopped``,
    ``at_joint_limit`` (T,) bool.
    """

    name = "safety"
    Params = SafetyParams
    scalars = (
        ScalarSpec("min_clearance", "m", "higher", "min", "smallest robot-obstacle clearance"),
        ScalarSpec("collision_steps", "steps", "lower", "mean", "steps in collision"),
        ScalarSpec("collision_time", "s", "lower", "mean", "time in collision"),
        ScalarSpec("max_penetration", "m", "lower", "max", "deepest robot-obstacle overlap"),
        ScalarSpec("self_collision_steps", "steps", "lower", "mean",
                   "steps with a self-collision (ground truth, link mesh hulls)"),
        ScalarSpec("max_self_penetration", "m", "lower", "max",
                   "deepest self-interpenetration (ground truth)"),
        ScalarSpec("self_collision_steps_capsule", "steps", "lower", "mean",
                   "steps with overlapping capsules of the robot's own bodies"),
        ScalarSpec("plant_self_collision_steps", "steps", "lower", "mean",
                   "steps the plant reported a self-collision"),
        ScalarSpec("path_length", "m", "lower", "mean", "EE path length"),
        ScalarSpec("path_length_error", "m", "lower", "mean",
                   "|EE path length - reference path length|"),
        ScalarSpec("time_stopped", "s", "lower", "mean",
                   "time the EE stood still while it should have moved"),
        ScalarSpec("joint_limit_hits", "events", "lower", "mean",
                   "arrivals of a joint at a position limit"),
        ScalarSpec("qp_fallbacks", "steps", "lower", "mean", "steps that used the fallback"),
        ScalarSpec("cp_switches", "events", "lower", "mean",
                   "genuine control-point jumps (moved > jump_distance, held jump_hold)"),
        ScalarSpec("cp_chatter", "events", "lower", "mean",
                   "control-point switches that are not genuine jumps (chatter)"),
        ScalarSpec("ee_error_rms", "m", "lower", "mean", "RMS EE position error"),
        ScalarSpec("ee_error_max", "m", "lower", "max", "largest EE position error"),
    )

    def compute(self, run) -> MetricOutput:
        tr, p = run.trace, self.params
        T, dt = len(tr), tr.dt
        nan = float("nan")
        c = tr.clearance
        has_obs = c.ndim == 2 and c.shape[1] > 0
        per_step = c.min(axis=1) if has_obs else np.full(T, np.inf)
        in_coll = (per_step < 0.0) | tr.in_contact
        ee, des = tr.ee_pos, tr.ee_pos_des
        step = np.linalg.norm(np.diff(ee, axis=0), axis=1)
        step_des = np.linalg.norm(np.diff(des, axis=0), axis=1)
        L, L_des = float(step.sum()), float(step_des.sum())
        speed = np.r_[step, step[-1:]] / dt if T > 1 else np.zeros(T)
        speed_des = np.r_[step_des, step_des[-1:]] / dt if T > 1 else np.zeros(T)
        err = np.linalg.norm(des - ee, axis=1)
        stopped = (speed < p.stop_speed) & ((speed_des > p.stop_speed) | (err > p.stop_error))
        robot = run.robot
        at_lim = ((tr.q <= robot.q_lower + p.limit_margin)
                  | (tr.q >= robot.q_upper - p.limit_margin))
        arrivals = np.count_nonzero(at_lim[0]) + np.count_nonzero(at_lim[1:] & ~at_lim[:-1])
        fallbacks = np.isin(tr.status, [int(s) for s in FALLBACK_STATUSES])
        jumps = control_point_jumps(tr, p.switch_speed, p.jump_distance, p.jump_hold)
        if "self_clearance" in tr:
            self_c, self_caps = tr.self_clearance, tr.self_clearance_capsule
            self_scalars = {
                "self_collision_steps": float(np.count_nonzero(self_c < SELF_CONTACT_TOLERANCE)),
                "max_self_penetration": float(max(0.0, -self_c.min())) if T else 0.0,
                "self_collision_steps_capsule": float(np.count_nonzero(self_caps < 0.0)),
            }
        else:
            self_scalars = dict.fromkeys(("self_collision_steps", "max_self_penetration",
                                          "self_collision_steps_capsule"), nan)
        return MetricOutput(
            {
                "min_clearance": float(per_step.min()) if has_obs else nan,
                "collision_steps": float(np.count_nonzero(in_coll)),
                "collision_time": float(np.count_nonzero(in_coll)) * dt,
                "max_penetration": float(max(0.0, -per_step.min())) if has_obs else nan,
                **self_scalars,
                "plant_self_collision_steps": float(np.count_nonzero(tr.self_collision)),
                "path_length": L,
                "path_length_error": abs(L - L_des),
                "time_stopped": float(np.count_nonzero(stopped)) * dt,
                "joint_limit_hits": float(arrivals),
                "qp_fallbacks": float(np.count_nonzero(fallbacks)),
                "cp_switches": float(np.count_nonzero(jumps.genuine)),
                "cp_chatter": float(np.count_nonzero(jumps.chatter)),
                "ee_error_rms": float(np.sqrt(np.mean(err**2))),
                "ee_error_max": float(err.max()),
            },
            {"clearance": per_step, "ee_error": err, "in_collision": in_coll, "stopped": stopped, "at_joint_limit": at_lim.any(axis=1),
             "ee_speed": speed},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Safety)
