"""An exact reference for the small QPs of eq. (1): a certified KKT point, numpy only.

``exact_qp`` runs a simple active-set iteration -- solve the KKT system of the current
working set exactly (``numpy.linalg.solve``), drop the constraint with the most negative
multiplier, or add the most violated one -- and returns ``x`` only once it is *certified*:
primal feasible and every working multiplier >= 0 (to 1e-12).  For a strictly convex QP
(H positive definite, as the 1e-6 Tikhonov term makes every oacfw QP) that point is the
unique minimiser, whatever the iteration did to get there.  The iteration starts from the
empty working set and, if that does not reach a certificate (it can cycle), from ``seed``
(e.g. the constraints some solver reports as binding): the seed only speeds the search up,
the certificate alone makes the answer exact.
"""

from __future__ import annotations

import numpy as np

TOL = 1e-12


def exact_qp(H: np.ndarray, c: np.ndarray, lb: np.ndarray, ub: np.ndarray,
             G: np.ndarray, h: np.ndarray, seed: list[int] | None = None,
             max_changes: int = 60) -> np.ndarray | None:
    """Minimiser of ``1/2 x^T H x + c^T x`` s.t. ``G x <= h``, ``lb <= x <= ub``.

    Args:
        H: (n, n) symmetric positive definite; c, lb, ub: (n,); G: (m, n); h: (m,).
        seed: a second starting working set: indices into the stacked constraints
            ``[x <= ub (n); -x <= -lb (n); G x <= h (m)]``.

    Returns:
        The certified minimiser (n,), or None if no certificate was reached.
    """
    n = H.shape[0]
    A = np.vstack([np.eye(n), -np.eye(n), G.reshape(-1, n)])
    b = np.concatenate([ub, -lb, h])
    for start in ([], seed):
        if start is not None:
            x = _iterate(H, c, A, b, list(start), max_changes)
            if x is not None:
                return x
    return None


def seed_from_multipliers(z_upper: np.ndarray, z_lower: np.ndarray, z_rows: np.ndarray,
                          tol: float = 1e-9) -> list[int]:
    """The constraints with a multiplier above ``tol``, indexed as :func:`exact_qp` wants."""
    return [int(i) for i in np.nonzero(np.concatenate([z_upper, z_lower, z_rows]) > tol)[0]]


def _iterate(H, c, A, b, work: list[int], max_changes: int) -> np.ndarray | None:
    n = H.shape[0]
    for _ in range(max_changes):
        Aw = A[work]
        k = len(work)
        K = np.block([[H, Aw.T], [Aw, np.zeros((k, k))]])
        try:
            sol = np.linalg.solve(K, np.concatenate([-c, b[work]]))
        except np.linalg.LinAlgError:
            return None
        x, lam = sol[:n], sol[n:]
        if k and lam.min() < -TOL:
            work.pop(int(np.argmin(lam)))
            continue
        viol = A @ x - b
        worst = int(np.argmax(viol))
        if viol[worst] > TOL * max(1.0, abs(b[worst])):
            if worst in work:
                return None
            work.append(worst)
            continue
        return x
    return None
