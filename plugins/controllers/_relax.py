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

from typing import Literal

import numpy as np
from pydantic import Field

from oacfw.controller import QPController, QPControllerParams
from oacfw.distance import DistanceQuery
from oacfw_plugins.controllers._shapes import G_MIN2, soften, sq_norm


#: [m] default switch hysteresis of the dynamic control points (docs/fidelity.md, item 3):
#: 1 cm, which ends the step-by-step alternation between near-tied capsules (a numerical
#: limit cycle the authors' skeleton distances do not have) and keeps the genuine jumps;
#: 0 is the memoryless nearest-part rule of the paper and the authors' code
HYSTERESIS = 0.01


class RestrictionParams(QPControllerParams):
    """Feasibility parameters shared by the controllers with approach-velocity rows."""

    soften: float = Field(0.5, ge=0.0, le=1.0, description="a retreat row never asks more "
                          "than this fraction of the fastest retreat eq. 2 allows [1]")
    relax: bool = Field(True, description="if a step's QP fails, retry it once with every "
                        "retreat row relaxed to hold (h = 0), as the authors' code does; off: "
                        "the base class's safe stop")
    distance_geometry: Literal["capsules", "skeleton"] = Field(
        "capsules", description="what the control points and eq. 12/15 distances are "
        "measured on: the capsule surfaces (the robot's body, the paper) or the segments "
        "between joint origins (the authors' code; distances larger by the capsule radius)")
    switch_hysteresis: float = Field(
        HYSTERESIS, ge=0.0, le=0.5, description="an obstacle's control point stays on its "
        "body part while that part is at most this much farther than the nearest one [m]; "
        "0 = always the nearest part (switches every step between near-tied parts)")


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

    After :meth:`reset`: ``_dq`` is the closest-point query and ``_jac`` a live view of the
    WORLD joint Jacobian (current after each :meth:`RobotModel.update`), from which
    :func:`~oacfw_plugins.controllers._shapes.point_rows` builds the rows.
    """

    def n_control_points(self, n_obstacles: int) -> int:
        return n_obstacles

    def reset(self, state, obstacles) -> None:
        super().reset(state, obstacles)
        p = self.params
        self._dq = DistanceQuery(self.robot, obstacles.count, include_base=False,
                                 geometry=p.distance_geometry)
        self._jac = self.robot.data.J
        self._hyst = float(p.switch_hysteresis)
        self._part = [-1] * obstacles.count  # body part of each obstacle's control point

    def _closest(self, position, radius: list, use: list, reach):
        """Closest points of the obstacles ``use`` (see ``DistanceQuery.closest_lists``),
        keeping each obstacle's previous body part within ``switch_hysteresis``."""
        part = self._part
        out = self._dq.closest_lists(position, radius, use, reach,
                                     [part[i] for i in use], self._hyst)
        for i, c in zip(use, self._dq.last_parts):
            part[i] = c
        return out

    def _restriction_rows(self, ctx, act: list, xas: list, G: list, use: list,
                          nrm: list) -> tuple[list, list, list, list]:
        """Eq. (12) rows ``G[j] . qd <= xas[j]`` of the closest points ``act[j]``.

        A NaN ``xa`` (no approach-velocity limit at that distance) and a point that cannot
        move along its normal (``|G[j]|^2 < G_MIN2``) give no row; a retreat (``xa < 0``)
        is softened to at most ``soften`` x the fastest retreat the bounds allow along
        ``G[j]``.  Returns ``(rows, hs, slots, normals)`` for :meth:`_write_rows`.
        """
        lb = ub = None
        rows, hs, slots, normals = [], [], [], []
        soft = self._soften
        for k, h, g in zip(act, xas, G):
            if h != h or sq_norm(g) < G_MIN2:  # no limit here, or a point that cannot move
                continue
            if h < 0.0:
                if lb is None:  # the bounds as floats, once per step
                    lb, ub = ctx.lb.tolist(), ctx.ub.tolist()
                h = soften(h, g, lb, ub, soft)
            rows.append(g)
            hs.append(h)
            slots.append(use[k])
            normals.append(nrm[k])
        return rows, hs, slots, normals

    def _write_rows(self, ctx, rows: list, hs: list, slots: list, normals: list) -> None:
        """Put the rows ``rows[r] . qd <= hs[r]`` into the solver's buffers (what
        ``ctx.add_row`` does, in one write) and, for each row with ``slots[r] >= 0``, that
        control point's diagnostics: active, direction ``-normals[r]``, magnitude ``-h``."""
        m = len(rows)
        if m > ctx.max_rows:
            raise IndexError(f"more than max_rows={ctx.max_rows} rows added; "
                             "raise the controller's max_rows()")
        if not m:
            return
        ctx.G[:m] = rows
        ctx.h[:m] = hs
        ctx.n_rows = m
        self._row_slot = slots
        cp = ctx.control_points
        direction, magnitude, active = cp.direction, cp.magnitude, cp.active
        if m > 2:  # many rows: whole-array writes (the slots were cleared this step)
            dirs, mags = direction.tolist(), magnitude.tolist()
            for i, h, (nx, ny, nz) in zip(slots, hs, normals):
                if i >= 0:
                    dirs[i] = (-nx, -ny, -nz)
                    mags[i] = -h
            direction[:] = dirs
            magnitude[:] = mags
            for i in slots:
                if i >= 0:
                    active[i] = True
            return
        for i, h, (nx, ny, nz) in zip(slots, hs, normals):  # a few rows: element writes
            if i >= 0:
                direction[i] = (-nx, -ny, -nz)
                magnitude[i] = -h
                active[i] = True


def report(cp, use: list, seen: list, dist: list, pts: list, links: list, n: int) -> None:
    """Copy obstacle ``use[k]``'s closest point into its slot, for ``k`` in ``seen``."""
    if len(seen) == n > 2:  # every obstacle has a point: whole-array writes pay off
        cp.link[:] = links
        cp.position[:] = pts
        cp.distance[:] = dist
        cp.obstacle[:] = use
        return
    link, obstacle, distance, position = cp.link, cp.obstacle, cp.distance, cp.position
    for k in seen:
        i = use[k]
        link[i], obstacle[i], distance[i] = links[k], i, dist[k]
        position[i] = pts[k]
