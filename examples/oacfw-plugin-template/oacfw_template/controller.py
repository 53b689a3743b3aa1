"""A velocity-damper controller: the QP main task plus one distance-rate row per obstacle."""

from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

import oacfw
from oacfw.controller import QPContext, QPController, QPControllerParams
from oacfw.distance import DistanceQuery


class TemplateDamperParams(QPControllerParams):
    """Eq. (D) parameters; the main-task ones (mu, lambda0, w0) come from the base class."""

    influence_distance: float = Field(0.3, gt=0.0, le=2.0, description="d_i: obstacles "
                                      "farther than this add no row [m]")
    stopping_distance: float = Field(0.05, ge=0.0, le=1.0, description="d_s: the distance "
                                     "the damper never lets the robot close below [m]")
    gain: float = Field(1.0, gt=0.0, le=5.0, description="xi: approach speed allowed at "
                        "d_i, scaled down linearly to 0 at d_s [m/s]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.stopping_distance < self.influence_distance:
            raise ValueError("need stopping_distance < influence_distance [m]")
        return self


class TemplateDamper(QPController):
    r"""Velocity damper (Faverjon and Tournassoud 1987, as in NEO, Haviland and Corke 2021).

    The QP of oacfw's :class:`~oacfw.controller.QPController` (eq. 1 with the eq. 2 bounds,
    objective eq. 11) plus, for each visible obstacle ``i`` closer than ``d_i``, one row::

        n_i^T J_ci qd <= xi (d - d_s) / (d_i - d_s)                                   (D)

    ``c_i`` is the closest point of the robot's capsule model to the obstacle
    (:class:`oacfw.distance.DistanceQuery`, base capsule excluded: no joint moves it),
    ``d`` the signed surface distance, ``n_i`` the unit normal from ``c_i`` towards the
    obstacle and ``J_ci`` the 3x7 translational Jacobian of ``c_i`` as a point fixed on its
    link.  ``n_i^T J_ci qd`` is the approach speed, ``-d(d)/dt``: the row lets the robot
    approach at up to ``xi`` at ``d_i``, not at all at ``d_s``, and makes it retreat inside
    ``d_s`` (the right-hand side is negative there).  Interpretation: the obstacle's own
    velocity is not fed forward (a static-obstacle damper).

    Fallback (:meth:`recover`): retreat rows of obstacles on opposite sides can contradict
    each other; the QP is then solved again with every retreat relaxed to a hold
    (right-hand side ``max(rhs, 0)``), which ``qd = 0`` always satisfies.

    Diagnostics: one control-point slot per obstacle; ``direction = -n_i`` (away from the
    obstacle) and ``magnitude = -rhs`` [m/s], the convention of
    :class:`oacfw.types.ControlPoints` for a restriction row.
    """

    name = "template_damper"
    Params = TemplateDamperParams

    def max_rows(self, n_obstacles: int) -> int:
        return n_obstacles

    def n_control_points(self, n_obstacles: int) -> int:
        return n_obstacles

    def reset(self, state, obstacles) -> None:
        super().reset(state, obstacles)
        self.query = DistanceQuery(self.robot, obstacles.count, include_base=False)

    def avoid(self, ctx: QPContext) -> None:
        p, obs, cp = self.params, ctx.obstacles, ctx.control_points
        near = self.query.compute(obs.position, obs.radius, obs.visible)  # robot is updated
        span = p.influence_distance - p.stopping_distance
        for i in range(obs.count):
            d = near.distance[i]
            if not d < p.influence_distance:  # also inf: not visible
                continue
            link, point, n = int(near.link[i]), near.point[i], near.normal[i]
            rhs = p.gain * (d - p.stopping_distance) / span
            ctx.add_row(n @ ctx.robot.point_jacobian(link, point), rhs)       # (D)
            cp.link[i], cp.position[i], cp.direction[i] = link, point, -n
            cp.magnitude[i], cp.distance[i], cp.obstacle[i], cp.active[i] = -rhs, d, i, True


    def recover(self, ctx: QPContext, H: np.ndarray, c: np.ndarray):
        m = ctx.n_rows
        np.maximum(ctx.h[:m], 0.0, out=ctx.h[:m])  # retreats become holds
        cp = ctx.control_points
        np.minimum(cp.magnitude, 0.0, out=cp.magnitude)  # = -max(rhs, 0)
        return self.qp.solve(H, c, ctx.lb, ctx.ub, m)


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(TemplateDamper)
