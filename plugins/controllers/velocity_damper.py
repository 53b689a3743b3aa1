"""Velocity damper (Faverjon & Tournassoud 1987) on every link, as NEO uses it."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

import oacfw
from oacfw.controller import QPContext
from oacfw_plugins.controllers._pairs import PairBarrierController, PairBarrierParams, PairTerms


class VelocityDamperParams(PairBarrierParams):
    """NEO's damper gains (Haviland & Corke 2021, and robotics-toolbox-python's
    ``link_collision_damper`` defaults ``di = 0.3, ds = 0.05, xi = 1.0``)."""

    xi: float = Field(1.0, gt=0.0, le=10.0, description="damper gain xi: the approach speed "
                      "allowed at the influence distance [m/s]")
    d_i: float = Field(0.3, gt=0.0, le=5.0, description="influence distance d_i: pairs "
                       "closer than this get a row [m]")
    d_s: float = Field(0.05, ge=0.0, le=5.0, description="stopping distance d_s: the row asks "
                       "for zero approach speed here and a retreat below it [m]")
    slack: bool = Field(False, description="NEO's slack formulation of the main task "
                        "(J qd + delta = nu, cost lambda_q/2 |qd|^2 + 1/(2 e) |delta|^2)")
    lambda_q: float = Field(0.01, ge=0.0, le=10.0, description="NEO's joint-velocity weight "
                            "lambda_q (rtb's example: 0.01) [1]; used with slack only")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.d_s < self.d_i:
            raise ValueError(f"need d_s < d_i [m], got d_s={self.d_s}, d_i={self.d_i}")
        return self


class VelocityDamper(PairBarrierController):
    r"""Faverjon & Tournassoud's velocity damper on the closest point of every link.

    Control law, one QP per step (eq. 1 of the paper, its eq. 2 bounds and eq. 11 task)::

        min 1/2 |xd - J qd|^2 + mu/2 |qd|^2
        s.t. n_k^T J_k qd <= xi (d_k - d_s)/(d_i - d_s) + n_k . v_o     for every pair
                                                          with d_k < d_i        (D)

    Source: B. Faverjon, P. Tournassoud, "A local based approach for path planning of
    manipulators with a high number of degrees of freedom", ICRA 1987 (the damper
    ``d_dot >= -xi (d - d_s)/(d_i - d_s)``), as used by J. Haviland, P. Corke, "NEO: A Novel
    Expeditious Optimisation Algorithm for Reactive Motion Control of Manipulators", RA-L
    6(2), 2021, eqs. (14)-(16) and robotics-toolbox-python's
    ``Robot.link_collision_damper`` (the ``+ n . v_o`` term is its ``dp = norm_h @
    shape.v``).

    **Pairs (interpretation).**  "Every link" is every capsule of the collision model
    except the base's (12 on the Panda; links 5 and 7 carry several): pair ``k`` is
    (obstacle, capsule), ``d_k`` the signed surface distance, ``p_k`` the capsule's closest
    point, ``n_k`` the unit normal from ``p_k`` towards the obstacle (coal, via
    :func:`oacfw.distance.pair_points`), ``J_k`` the translational Jacobian of ``p_k``
    fixed on its link.  Since ``d_dot = n_k . v_o - n_k^T J_k qd``, (D) is the damper
    ``d_dot >= -xi (d_k - d_s)/(d_i - d_s)``.  ``v_o`` is the obstacle's velocity when the
    scenario gives it (``obstacle_velocity=True``), else 0.  Each pair has its own slot, so
    no control point jumps; a row appears at ``d_i`` with bound ``xi`` (plus ``n . v_o``):
    it is not binding there unless the point already approaches faster than ``xi``.

    **Difference to robotics-toolbox-python's rows.**  rtb builds ``n^T J_e`` with
    ``J_e = jacobe(q, end=link, tool=shape.T)``: the Jacobian of the collision shape's
    origin expressed in that shape's frame, multiplied with a world-frame normal.  We use
    the world-frame Jacobian of the closest point itself, which is ``-dd/dq`` exactly (the
    envelope theorem; ``tests/test_velocity_damper.py`` checks both rows against finite
    differences of the distance on rtb's own Panda, and ours against coal's distance).
    The bound formula is rtb's.

    **No slack (default).**  (D) are hard rows.  A point that cannot move along ``n_k``
    (``|n_k^T J_k| < 1e-3`` m/s per rad/s) gets no row, and a QP that still fails is
    re-solved with the retreat rows (``d < d_s``) relaxed to holds (status FALLBACK, counted;
    ``relax=False``: the safe stop).  NEO has neither guard.

    **NEO's slack formulation** (``slack=True``).  NEO solves
    ``min 1/2 lambda_q |qd|^2 + 1/(2 e) |delta|^2`` s.t. ``J qd + delta = nu``, (D), with
    ``e`` the task error's 1-norm (rtb's ``examples/neo.py``: ``Q[:n,:n] = 0.01``,
    ``Q[n:,n:] = 1/et``).  Eliminating ``delta = nu - J qd`` and multiplying the cost by
    ``e`` gives exactly the shared QP with ``mu = lambda_q e`` and ``xd = nu``: so the
    option sets eq. (11)'s damping to ``lambda_q e`` (``e = |p_ref - p|_1`` [m], plus the
    orientation error [rad] for a pose task) instead of the manipulability rule.  NEO's
    manipulability-gradient term and its ``|delta| <= 10`` bound are not part of it (the
    main task is the shared one; the bound never binds here).
    ``tests/test_velocity_damper.py`` checks the equivalence against the explicit
    ``(qd, delta)`` QP.

    **Diagnostics.**  Every pair's slot is filled; ``active``, direction ``-n_k`` and
    magnitude ``-bound`` [m/s] for the pairs with a row.
    """

    name = "velocity_damper"
    Params: ClassVar[type[VelocityDamperParams]] = VelocityDamperParams

    def __init__(self, params: VelocityDamperParams, robot, dt: float):
        super().__init__(params, robot, dt)
        p = params
        self._xi, self._di, self._ds = float(p.xi), float(p.d_i), float(p.d_s)
        self._slack, self._lq = bool(p.slack), float(p.lambda_q)
        self.row_cut = self._di  # no row at or beyond d_i

    def bound(self, t: PairTerms) -> np.ndarray:
        b = self._xi * (t.distance - self._ds) / (self._di - self._ds) + t.along  # (D)
        b[~(t.distance < self._di)] = np.nan
        return b

    def avoid(self, ctx: QPContext) -> None:
        if self._slack:  # NEO's task slack = damping lambda_q * |task error|_1
            ctx.mu = self._lq * neo_task_error(ctx)
        super().avoid(ctx)


def neo_task_error(ctx: QPContext) -> float:
    """NEO's ``e``: the 1-norm of the task error, position [m] (+ orientation [rad])."""
    ref, robot = ctx.reference, ctx.robot
    e = float(np.abs(ref.position - robot.ee_position()).sum())
    if ref.space == "pose":
        import pinocchio as pin

        e += float(np.abs(pin.log3(ref.rotation @ robot.ee_rotation().T)).sum())
    return e


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(VelocityDamper)
