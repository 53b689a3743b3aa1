"""The QP of eq. (1), solved with PIQP's dense interior-point solver.

    min_qd 1/2 qd^T H qd + c^T qd   s.t.   G qd <= h,   lb <= qd <= ub

PIQP's ``update()`` cannot change the number of rows (it prints "G has wrong dimensions"
and then solves the old problem), so :class:`QP` keeps one PIQP workspace per row count
``m`` in use, each set up on its first use with exactly ``m`` rows and updated afterwards
(setup costs about one solve, and a controller uses only a few distinct counts).  The
``m = 0`` workspace has no ``G`` at all.  Compared with padding to a fixed maximum with
inert rows, every iteration factorises only the rows that exist.

Settings: ``eps_abs`` 1e-9 with no relative tolerance (velocities are O(1) rad/s, so an
absolute tolerance is what a user reads), and no Ruiz preconditioning
(``preconditioner_iter = 0``): the problem is already well scaled -- H = J^T J + mu I has
entries O(0.01-1), bounds O(1) rad/s, rows are unit directions times Jacobians -- and
equilibrating it every step cost 5 us and one interior-point iteration.

**Null space and the duality gap.**  The controllers' H is ``J^T J + (mu + k + 1e-6) I``:
along the task null space (4 directions for the 3-D task) its curvature is only the 1e-6
Tikhonov term (plus eq. 11/14's mu, k where they are on).  The QP is meant to return the
*unique* minimiser of that strictly convex problem, i.e. (without active constraints) the
damped least-squares, essentially minimum-norm, joint velocity -- what the authors' ALGLIB
BLEIC active-set solver, started from zero, returns for their singular ``H = J^T J``.  An
interior-point answer is only that minimiser up to the duality gap: the objective is flat
to ``1e-6/2 |dx|^2`` along the null space, so PIQP's default ``eps_duality_gap_abs`` 1e-8
let it answer SOLVED up to 0.066 rad/s away from it (issue 14, item 10).  We set
``eps_duality_gap_abs`` = 1e-14 and ``eps_duality_gap_rel`` = 0 (objectives are O(0.01-1),
so 1e-14 is still ~100x the round-off of the gap itself): on the recorded ill-conditioned
problems of real runs (``tests/data/qp_ill_conditioned.npz``, ``tools/record_qp_problems.py``)
the answer is within 1e-4 rad/s of the exact KKT point (``tests/kkt_reference.py``), at the
cost of about 2-4 more iterations (at most 16 of ``max_iter`` = 60 seen in the paper's runs).
``tests/test_qp.py`` checks both, and the answers against PIQP with its default settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import piqp

from oacfw.errors import OacfwError
from oacfw.types import SolveStatus

_SOLVED = piqp.Status.PIQP_SOLVED
_STATUS = {
    piqp.Status.PIQP_SOLVED: SolveStatus.SOLVED,
    piqp.Status.PIQP_MAX_ITER_REACHED: SolveStatus.MAX_ITER,
    piqp.Status.PIQP_PRIMAL_INFEASIBLE: SolveStatus.INFEASIBLE,
    piqp.Status.PIQP_DUAL_INFEASIBLE: SolveStatus.INFEASIBLE,
}


#: a constraint "binds" when its multiplier exceeds this; an interior-point solution sits
#: ~1e-6 inside a binding bound, so comparing x with the bound would miss it
ACTIVE_TOL = 1e-7

_NO_ROWS = np.zeros(0)

#: [same unit as the rows' bounds, m/s for the controllers] margin below its bound that a
#: row's largest value over the box must keep for :func:`box_redundant`: the sum of 7
#: products is exact to ~1e-15 for O(1) entries, so 1e-9 leaves six orders to spare
REDUNDANT_MARGIN = 1e-9

#: absolute duality-gap tolerance: resolves the 1e-6-curvature null space to ~1e-4 rad/s
EPS_GAP = 1e-14


def box_max(G: np.ndarray, lb, ub) -> np.ndarray:
    """``max G[i] x`` over the box ``lb <= x <= ub``, shape (r,), for rows ``G`` (r, n):
    ``sum_j max(G_ij lb_j, G_ij ub_j)``."""
    return np.maximum(G * lb, G * ub).sum(axis=1)


def box_redundant(top: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Which rows ``G[i] x <= h[i]`` every ``x`` of the box satisfies, bool (r,), from their
    :func:`box_max` ``top``: ``top <= h - REDUNDANT_MARGIN``.

    Such a row does not change the feasible set, so the QP without it has the same
    minimiser; a soft row ``G[i] x <= h[i] + s_i`` (``s_i >= 0`` costing ``w_i/2 s_i^2``)
    has ``s_i = 0`` for every ``x`` of the box, so it changes neither the feasible set nor
    the cost.  The command, clipped to the box, satisfies it exactly
    (``tests/test_qp.py``).
    """
    return top <= h - REDUNDANT_MARGIN


@dataclass(slots=True)
class QPSolution:
    """Result of one solve.

    The arrays are read-only views of the solver's result, valid until the next solve
    with the same row count: copy what you keep.

    Attributes:
        x: minimiser, shape (n,); meaningless unless ``status`` is SOLVED.
        status: solver outcome.
        iterations: interior-point iterations.
        z_lower, z_upper: multipliers of ``lb <= x`` and ``x <= ub``, shape (n,).
        z_rows: multipliers of the rows in use, shape (m,).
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

    def active_rows(self, m: int | None = None, tol: float = ACTIVE_TOL) -> int:
        """Number of the first ``m`` rows (default: all rows in use) that bind."""
        z = self.z_rows if m is None else self.z_rows[:m]
        return int(np.count_nonzero(z > tol)) if z.shape[0] else 0


class QP:
    """A reusable dense QP with ``n`` variables and at most ``max_rows`` inequality rows.

    Args:
        n: number of variables.
        max_rows: the largest number of rows any step will use (>= 0).
        eps_abs: absolute tolerance of the solver (primal and dual residuals).
        eps_gap: absolute duality-gap tolerance, see the module docstring.
        eps_gap_rel: relative duality-gap tolerance (default 0: none); for problems whose
            objective is far from O(1), e.g. with heavily weighted slacks.
        max_iter: iteration cap; reaching it is reported as MAX_ITER.
    """

    def __init__(self, n: int, max_rows: int, eps_abs: float = 1e-9, max_iter: int = 60,
                 eps_gap: float = EPS_GAP, eps_gap_rel: float = 0.0):
        if n < 1 or max_rows < 0:
            raise OacfwError(f"QP needs n >= 1 and max_rows >= 0, got n={n}, max_rows={max_rows}")
        self.n, self.max_rows = n, max_rows
        self.eps_abs, self.max_iter, self.eps_gap = eps_abs, max_iter, eps_gap
        self.eps_gap_rel = eps_gap_rel
        #: row buffer (max_rows, n); callers write rows [0, m) before :meth:`solve`
        self.G = np.zeros((max_rows, n))
        #: right-hand sides (max_rows,)
        self.h = np.zeros(max_rows)
        self._solvers: list[piqp.DenseSolver | None] = [None] * (max_rows + 1)
        # per row count: (x, z_bl, z_bu, z_u, info), live views of that solver's result
        self._views: list[tuple | None] = [None] * (max_rows + 1)

    def _setup(self, m: int, H, c, lb, ub) -> piqp.DenseSolver:
        s = piqp.DenseSolver()
        st = s.settings
        st.eps_abs, st.eps_rel, st.max_iter, st.verbose = self.eps_abs, 0.0, self.max_iter, False
        st.eps_duality_gap_abs, st.eps_duality_gap_rel = self.eps_gap, self.eps_gap_rel
        st.preconditioner_iter = 0
        if m:
            s.setup(H, c, None, None, self.G[:m], np.full(m, -np.inf), self.h[:m], lb, ub)
        else:
            s.setup(H, c, None, None, None, None, None, lb, ub)
        self._solvers[m] = s
        # PIQP's result vectors keep their memory across update()/solve() (a test checks
        # it), so their numpy views are taken once: reading them anew costs 1.6 us each
        r = s.result
        self._views[m] = (r.x, r.z_bl, r.z_bu, r.z_u if m else _NO_ROWS, r.info)
        return s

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
        s = self._solvers[m]
        if s is None:
            s = self._setup(m, H.T, c, lb, ub)
        elif m:  # update(P, c, A, b, G, h_l, h_u, x_l, x_u), positional: pybind11 matches
            s.update(H.T, c, None, None, self.G[:m], None, self.h[:m], lb, ub)  # keywords slower
        else:
            s.update(H.T, c, None, None, None, None, None, lb, ub)
        status = s.solve()
        x, z_bl, z_bu, z_u, info = self._views[m]
        return QPSolution(x, SolveStatus.SOLVED if status == _SOLVED else
                          _STATUS.get(status, SolveStatus.NUMERICS), info.iter, z_bl, z_bu, z_u)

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
