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

import math

import numpy as np

from oacfw.types import ControlOutput, SolveStatus


class RelaxRetreats:
    """Mixin placed before :class:`~oacfw.controller.QPController` in the bases.

    The subclass sets ``self._relax`` (bool) and records, for each row it adds, the
    control-point slot it belongs to in ``self._row_slot`` (-1 for a row of no slot), so the
    relaxed rows' diagnostics can be corrected (magnitude ``-h`` becomes 0).
    """

    _relax = True

    def step(self, state, obstacles, reference) -> ControlOutput:
        out = super().step(state, obstacles, reference)
        d = out.diagnostics
        ctx = self.ctx
        m = ctx.n_rows
        if d.status is SolveStatus.SOLVED or not self._relax or m == 0:
            return out
        h = ctx.h[:m]
        if not (h < 0.0).any():
            return out
        cp = ctx.control_points
        for r, hr in enumerate(h.tolist()):
            if hr < 0.0 and self._row_slot[r] >= 0:
                cp.magnitude[self._row_slot[r]] = 0.0
        np.maximum(h, 0.0, out=h)
        # the base class's objective (eqs. 3, 11, 14), unchanged
        J = ctx.J
        H = J.T @ J
        H.flat[::8] += ctx.mu + ctx.k + self.params.regularization
        c = ctx.xd @ J
        if ctx.k:
            c += ctx.k * ctx.qd_mid
        np.negative(c, out=c)
        sol = self.qp.solve(H, c, ctx.lb, ctx.ub, m)
        d.iterations += sol.iterations
        x = sol.x
        if sol.status is not SolveStatus.SOLVED or not math.isfinite(x.sum()):
            return out  # the safe stop of the first attempt
        d.status = SolveStatus.FALLBACK
        d.bounds_active = sol.active_bounds()
        d.n_rows_active = sol.active_rows(m)
        return ControlOutput(np.minimum(np.maximum(x, ctx.lb), ctx.ub), d)
