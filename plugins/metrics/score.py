"""oacfw's headline score of one run, in [0, 1]: safety gates, then the task, then the motion.

::

    score = success * task * motion                                              (S)
    success = 1 if no robot-obstacle collision step and no self-collision step, else 0
    task    = tracking * path
    tracking = mean_t clip(1 - e(t) / e_tol, 0, 1),   e(t) = |p_des(t) - p(t)|   [m]
    path     = min(1, (L_des + L_slack) / L)           L, L_des: EE / reference path [m]
    motion   = 1 - (commands a Panda would reject) / (commands)

**Safety is a gate, not a penalty.**  A collision step is contact with the obstacle, which in
the suite's scenes stands for a person or a part; no amount of tracking buys it back, and
there is no published exchange rate between seconds in contact and millimetres of tracking
that a penalty would need.  Benchmarks the field trusts gate the same way: BARN (success x
time efficiency), Habitat's SPL (success weighted by path length); CARLA's driving score
penalises infractions per event, but its infractions include ones a run survives (a red
light), while a collision here ends a real robot's run (its reflexes stop it).  The gate
uses the same ground truth as the suite's success rate and ``safety``'s scalars: the signed
capsule clearance (< 0) or a plant-reported robot-obstacle contact, and the self-collision
ground truth (``self_clearance`` below 2 mm, :class:`oacfw.distance.SelfDistance`, the
definition both plants terminate on).

**The task against the scenario's own reference.**  ``tracking`` is the time-averaged
fraction of the reference tracked: full credit while the EE is on it, linearly less up to
``e_tol`` (0.1 m: an EE 10 cm off its reference is not doing the task at that instant), none
beyond.  A controller that freezes or flees (task abandoned) drifts past ``e_tol`` and
scores 0 there; a short dodge costs in proportion to its size and duration.  ``path`` is a
path efficiency in the spirit of SPL: the EE's path length ``L`` against the reference's
``L_des``, with ``L_slack`` (0.1 m: a 5 cm dodge out and back) free; a controller that
wanders or shakes the EE pays.  Stopping short is not rewarded by ``path`` (it is 1 for
``L <= L_des + L_slack``): ``tracking`` already pays for it.

**Motion a real robot accepts: a penalty, not a gate.**  ``motion`` is the fraction of
commands that pass libfranka's commanded-motion checks (acceleration, jerk, velocity and
position limits on the commanded velocity, the robot at rest before the first command:
:func:`~oacfw_plugins.metrics._commanded.check_commands`, the ``cmd_*`` scalars of
``jerk``).  It is not a gate because every one of the paper's controllers (Flacco, Ding,
Escobedo) sends commands a Panda would reject, on DRDO and on every family of suite-v1
(docs/suite.md): a gate would score them all 0 and say nothing about their avoidance.  As a fraction it does not
depend on the episode's length, and one violating command costs 1/T.

Scalars: ``score`` [1] (higher is better), ``success`` (0/1), and the factors
``score_tracking``, ``score_path``, ``score_task``, ``score_motion`` [1], each in [0, 1].
All are computed from the trace (so old runs can be re-scored); a run that did not complete
(failed, invalid, missing) has no trace to score and the suite statistics count it as 0
(:mod:`oacfw.reporting.stats`).  The formula is documented in docs/suite.md.

Series: ``tracking_credit`` (T,) [1], the per-step credit ``clip(1 - e/e_tol, 0, 1)``;
``command_rejected`` (T,) bool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

import oacfw
from oacfw.distance import SELF_CONTACT_TOLERANCE
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams
from oacfw_plugins.metrics._commanded import check_commands


class ScoreParams(PluginParams):
    e_tol: float = Field(0.1, gt=0.0, description="EE error at which a step earns no "
                         "tracking credit [m]")
    path_slack: float = Field(0.1, ge=0.0, description="EE path length beyond the "
                              "reference's that costs nothing [m]")


@dataclass(frozen=True)
class ScoreFactors:
    """The factors of (S) for one run, each in [0, 1] (``success`` is 0 or 1)."""

    success: float
    tracking: float
    path: float
    motion: float

    @property
    def task(self) -> float:
        return self.tracking * self.path

    @property
    def score(self) -> float:
        return self.success * self.task * self.motion


def safe(trace) -> bool:
    """The safety gate: no robot-obstacle collision step and no self-collision step.

    Collision: any signed clearance < 0 or a plant-reported robot-obstacle contact (the
    ``collision_steps`` of ``safety``).  Self-collision: the one definition of
    ``self_collision_steps`` and of the plants' termination, the ground truth
    ``self_clearance`` below :data:`oacfw.distance.SELF_CONTACT_TOLERANCE` (2 mm); for a
    trace recorded before that column existed, the plant's own report.
    """
    c = trace.clearance
    hit = bool(np.any(trace.in_contact)) or bool(c.size and np.min(c) < 0.0)
    if "self_clearance" in trace:
        self_hit = bool(np.any(trace.self_clearance < SELF_CONTACT_TOLERANCE))
    else:
        self_hit = bool(np.any(trace.self_collision))
    return not (hit or self_hit)


def tracking_credit(ee: np.ndarray, ee_des: np.ndarray, e_tol: float) -> np.ndarray:
    """Per-step credit ``clip(1 - |ee_des - ee| / e_tol, 0, 1)``; ee, ee_des (T, 3) [m]."""
    err = np.linalg.norm(np.asarray(ee_des) - np.asarray(ee), axis=1)
    return np.clip(1.0 - err / e_tol, 0.0, 1.0)


def path_efficiency(ee: np.ndarray, ee_des: np.ndarray, slack: float) -> float:
    """``min(1, (L_des + slack) / L)``: EE path length L against the reference's L_des [m]."""
    L = float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum())
    L_des = float(np.linalg.norm(np.diff(ee_des, axis=0), axis=1).sum())
    return 1.0 if L <= L_des + slack else (L_des + slack) / L


def factors(run, e_tol: float = 0.1, path_slack: float = 0.1) -> tuple[ScoreFactors,
                                                                        np.ndarray, np.ndarray]:
    """(S)'s factors of ``run`` (a :class:`~oacfw.trace.RunData`), the per-step tracking
    credit (T,) and the rejected-command mask (T,) bool."""
    tr, robot = run.trace, run.robot
    credit = tracking_credit(tr.ee_pos, tr.ee_pos_des, e_tol)
    chk = check_commands(tr.qd_cmd, tr.q, tr.dt, robot.qd_max, robot.q_lower, robot.q_upper)
    T = len(tr)
    f = ScoreFactors(
        success=float(safe(tr)),
        tracking=float(credit.mean()) if T else 0.0,
        path=path_efficiency(tr.ee_pos, tr.ee_pos_des, path_slack) if T > 1 else 1.0,
        motion=1.0 - float(np.count_nonzero(chk.violating)) / T if T else 0.0)
    return f, credit, chk.violating


class Score(Metric):
    __doc__ = __doc__

    name = "score"
    Params = ScoreParams
    scalars = (
        ScalarSpec("score", "1", "higher", "mean",
                   "headline score: success x tracking x path efficiency x accepted motion"),
        ScalarSpec("success", "1", "higher", "mean",
                   "1 without a collision or self-collision step, else 0"),
        ScalarSpec("score_task", "1", "higher", "mean", "tracking x path efficiency"),
        ScalarSpec("score_tracking", "1", "higher", "mean",
                   "mean per-step tracking credit clip(1 - e/e_tol, 0, 1)"),
        ScalarSpec("score_path", "1", "higher", "mean",
                   "min(1, (reference path + slack) / EE path)"),
        ScalarSpec("score_motion", "1", "higher", "mean",
                   "fraction of commands within libfranka's limits"),
    )

    def compute(self, run) -> MetricOutput:
        p = self.params
        f, credit, rejected = factors(run, p.e_tol, p.path_slack)
        return MetricOutput(
            {"score": f.score, "success": f.success, "score_task": f.task,
             "score_tracking": f.tracking, "score_path": f.path, "score_motion": f.motion},
            {"tracking_credit": credit, "command_rejected": rejected})


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Score)
