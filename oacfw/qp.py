"""The QP of eq. (1), solved with PIQP's dense interior-point solver.

    min_qd 1/2 qd^T H qd + c^T qd   s.t.   G qd <= h,   lb <= qd <= ub

The solver workspace is set up once and updated every step.  PIQP's ``update()`` cannot
change the number of rows (it prints "G has wrong dimensions" and then solves the old
problem), so the workspace always holds ``max_rows`` rows: unused rows are ``0 qd <= 1``,
which is always satisfied and well scaled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import piqp

from oacfw.errors import OacfwError
from oacfw.types import SolveStatus

_STATUS = {
    piqp.Status.PIQP_SOLVED: SolveStatus.SOLVED,
    piqp.Status.PIQP_MAX_ITER_REACHED: SolveStatus.MAX_ITER,
    piqp.Status.PIQP_PRIMAL_INFEASIBLE: SolveStatus.INFEASIBLE,
    piqp.Status.PIQP_DUAL_INFEASIBLE: SolveStatus.INFEASIBLE,
}


#: a constraint "binds" when its multiplier exceeds this; an interior-point solution sits
#: ~1e-6 inside a binding bound, so comparing x with the bound would miss it
ACTIVE_TOL = 1e-7


@dataclass(slots=True)
class QPSolution:
    """Result of one solve.

    Attributes:
        x: minimiser, shape (n,); meaningless unless ``status`` is SOLVED.
        status: solver outcome.
        iterations: interior-point iterations.
        z_lower, z_upper: multipliers of ``lb <= x`` and ``x <= ub``, shape (n,).
        z_rows: multipliers of the rows, shape (max_rows,) (inert rows have ~0).
    """

    x: np.ndarray
    status: SolveStatus
    iterations: int
    z_lower: np.ndarray
    z_upper: np.ndarray
    z_rows: np.ndarray

    def active_bounds(self, tol: float = ACTIVE_TOL) -> np.ndarray:
        """Variables whose bound binds (positive multiplier), shape (n,) bool."""
        return np.maximum(self.z_lower, self.z_upper) > tol

    def active_rows(self, m: int, tol: float = ACTIVE_TOL) -> int:
        """Number of the first ``m`` rows that bind."""
        return int(np.count_nonzero(self.z_rows[:m] > tol)) if m else 0


class QP:
    """A reusable dense QP with ``n`` variables and at most ``max_rows`` inequality rows.

    Args:
        n: number of variables.
        max_rows: the largest number of rows any step will use (>= 0).
        eps_abs: absolute tolerance of the solver.
        max_iter: iteration cap; reaching it is reported as MAX_ITER.
    """

    def __init__(self, n: int, max_rows: int, eps_abs: float = 1e-9, max_iter: int = 60):
        if n < 1 or max_rows < 0:
            raise OacfwError(f"QP needs n >= 1 and max_rows >= 0, got n={n}, max_rows={max_rows}")
        self.n, self.max_rows = n, max_rows
        rows = max(max_rows, 1)  # PIQP wants G; one inert row when the problem has none
        #: row buffer (max_rows, n), F-ordered for PIQP; callers write rows [0, m)
        self.G = np.zeros((rows, n), order="F")
        #: right-hand sides (max_rows,)
        self.h = np.ones(rows)
        self._m = 0
        self._h_l = np.full(rows, -np.inf)
        self._solver = piqp.DenseSolver()
        s = self._solver.settings
        s.eps_abs, s.eps_rel, s.max_iter, s.verbose = eps_abs, 0.0, max_iter, False
        self._ready = False

    def solve(self, H: np.ndarray, c: np.ndarray, lb: np.ndarray, ub: np.ndarray,
              m: int = 0) -> QPSolution:
        """Solve with the first ``m`` rows of :attr:`G`/:attr:`h` (written by the caller).

        Args:
            H: (n, n) symmetric positive (semi)definite; passed transposed (its F-order
                view, free because H is symmetric).
            c: (n,) linear term.
            lb, ub: (n,) variable bounds; ``lb <= ub`` is required.
            m: number of rows in use, ``0 <= m <= max_rows``.

        Returns:
            The solution; a non-SOLVED status is returned, never raised.
        """
        if not 0 <= m <= self.max_rows:
            raise OacfwError(f"QP got {m} rows but was built for at most {self.max_rows}")
        s = self._solver
        if m < self._m:  # rows used last time but not now become inert
            self.G[m:self._m] = 0.0
            self.h[m:self._m] = 1.0
        if not self._ready:
            s.setup(H.T, c, None, None, self.G, self._h_l, self.h, lb, ub)
            self._ready = True
        elif m or self._m:
            s.update(P=H.T, c=c, G=self.G, h_u=self.h, x_l=lb, x_u=ub)
        else:
            s.update(P=H.T, c=c, x_l=lb, x_u=ub)
        self._m = m
        status = s.solve()
        res = s.result
        return QPSolution(res.x, _STATUS.get(status, SolveStatus.NUMERICS), res.info.iter,
                          res.z_bl, res.z_bu, res.z_u)

    def solve_rows(self, H: np.ndarray, c: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                   G: np.ndarray | None = None, h: np.ndarray | None = None) -> QPSolution:
        """Like :meth:`solve`, copying the rows ``G`` (m, n) and ``h`` (m,) in first."""
        m = 0 if G is None else G.shape[0]
        if m > self.max_rows:
            raise OacfwError(f"QP got {m} rows but was built for at most {self.max_rows}")
        if m:
            self.G[:m] = G
            self.h[:m] = h
        return self.solve(np.ascontiguousarray(H), c, lb, ub, m)
