"""The authors' fallback for an infeasible step of Ding and Escobedo: relax retreats to holds.

Their code (``algLib``) retries a failed QP once with every negative right-hand side set to
0 ("Trying easier constraints. Repulsive actions set to 0") and only then commands zero
velocities.  :class:`RelaxRetreats` does the same on top of
:class:`~oacfw.controller.QPController`: when the step's solve fails and some row asks for a
retreat (``h < 0``), those rows become "do not approach" (``h = 0``) and the same QP is
solved again.  The relaxed problem is always feasible (``qd = 0`` satisfies rows with
``h >= 0`` and the eq. 2 box contains 0), so the robot keeps doing the best it can without
approaching any obstacle instead of freezing while the obstacle keeps coming.  Such a step
reports :attr:`~oacfw.types.SolveStatus.FALLBACK` (counted by the runner like any fallback);
if even the relaxed solve fails, the base class's safe stop stands.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from oacfw.controller import QPController, QPControllerParams
from oacfw.distance import DistanceQuery


class RestrictionParams(QPControllerParams):
    """Feasibility parameters shared by the controllers with approach-velocity rows."""

    soften: float = Field(0.5, ge=0.0, le=1.0, description="a retreat row never asks more "
                          "than this fraction of the fastest retreat eq. 2 allows [1]")
    relax: bool = Field(True, description="if a step's QP fails, retry it once with every "
                        "retreat row relaxed to hold (h = 0), as the authors' code does; off: "
                        "the base class's safe stop")


class RelaxRetreats:
    """Mixin placed before :class:`~oacfw.controller.QPController` in the bases; it
    implements :meth:`~oacfw.controller.QPController.recover`.

    The subclass sets ``self._relax`` (bool) and records, for each row it adds, the
    control-point slot it belongs to in ``self._row_slot`` (-1 for a row of no slot), so the
    relaxed rows' diagnostics can be corrected (magnitude ``-h`` becomes 0).
    """

    _relax = True

    def recover(self, ctx, H, c):
        """Relax every retreat row (``h < 0``) to a hold (``h = 0``) and solve again."""
        m = ctx.n_rows
        if not self._relax or m == 0:
            return None
        h = ctx.h[:m]
        if not (h < 0.0).any():
            return None
        cp = ctx.control_points
        for r, hr in enumerate(h.tolist()):
            if hr < 0.0 and self._row_slot[r] >= 0:
                cp.magnitude[self._row_slot[r]] = 0.0
        np.maximum(h, 0.0, out=h)
        return self.qp.solve(H, c, ctx.lb, ctx.ub, m)


class RestrictionController(RelaxRetreats, QPController):
    """Base of Ding and Escobedo: one dynamic control point per obstacle (its closest point
    on the robot's capsules, base excluded), eq. (12) rows, and the relaxed re-solve.

    After :meth:`reset`: ``_dq`` is the closest-point query and ``_o7`` a reference to
    joint 7's placement (current after each :meth:`RobotModel.update`), from which
    :func:`~oacfw_plugins.controllers._shapes.point_rows` builds the rows.
    """

    def n_control_points(self, n_obstacles: int) -> int:
        return n_obstacles

    def reset(self, state, obstacles) -> None:
        super().reset(state, obstacles)
        self._dq = DistanceQuery(self.robot, obstacles.count, include_base=False)
        self._o7 = self.robot.data.oMi[7]
