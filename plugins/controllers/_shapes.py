"""Shape functions and row helpers shared by the Flacco, Ding and Escobedo controllers.

Everything here is scalar Python (``math``) because it runs per obstacle in the 1 kHz loop,
where a numpy call on a scalar costs more than the arithmetic.  Distances are in [m],
speeds in [m/s].

* :func:`repulsion` — eq. (6), Flacco's sigmoid magnitude (also Ding's eq. 13 weights).
* :func:`ding_approach_velocity` — Ding's stepwise approach velocity for eq. (12).
* :func:`escobedo_approach_velocity` — eqs. (15)-(16).
* :func:`point_rows` — the rows ``n^T J_p`` of points fixed on links, from the WORLD joint
  Jacobian alone, without forming any ``J_p``.
* :func:`joint_placements` — every joint placement as one live numpy view.
* :func:`soften` — the feasibility guard for rows with a negative right-hand side.

These functions define the shapes; the tests check them against the paper, and the
controllers call them (a Python call costs ~0.1 us, nothing next to a numpy call).
"""

from __future__ import annotations

import math

import numpy as np

_EXP_MAX = 700.0  # math.exp overflows above ~709.78

#: Squared norm [m^2] below which a row ``n^T J_p`` is dropped: the point moves less than
#: 1 mm/s along ``n`` per rad/s of joint speed (it sits on a joint axis it cannot leave along
#: ``n``, e.g. the top of the shoulder capsule seen from straight above).  Such a row with a
#: negative bound would demand near-full joint speeds for nothing, or make the QP infeasible.
G_MIN2 = 1e-6


def _logistic(x: float) -> float:
    """``1 / (1 + exp(x))`` without overflow."""
    if x > _EXP_MAX:
        return 0.0
    return 1.0 / (1.0 + math.exp(x))


def repulsion(d: float, v_max: float, rho: float, alpha: float) -> float:
    """Eq. (6): ``v = V_max / (1 + exp((d (2/rho) - 1) alpha))`` for ``d < rho``, else 0.

    ``v(rho/2) = V_max/2``; ``v -> V_max/(1 + e^-alpha)`` (~V_max) as ``d -> 0`` and it keeps
    rising towards ``V_max`` for ``d < 0`` (penetration).  Interpretation: ``rho`` is the
    radius of the region of surveillance, so ``v = 0`` for ``d >= rho`` (the printed formula
    would leave ``V_max/(1 + e^alpha)``, 0.25 % of ``V_max`` for ``alpha = 6``, at ``rho``).

    Args:
        d: distance [m] (any float; NaN gives 0).
        v_max: maximum magnitude [m/s] (or 1 for a unitless weight).
        rho: distance where the repulsion vanishes [m], > 0.
        alpha: shape factor [1], > 0.
    """
    if not d < rho:  # also False for NaN
        return 0.0
    return v_max * _logistic((d * (2.0 / rho) - 1.0) * alpha)


def repulsion_array(d: np.ndarray, v_max: float, rho: float, alpha: float) -> np.ndarray:
    """:func:`repulsion` (eq. 6) of every entry of ``d`` [m], shape kept; 0 at ``d >= rho``
    and for NaN."""
    d = np.asarray(d, float)
    x = np.minimum((d * (2.0 / rho) - 1.0) * alpha, _EXP_MAX)
    return np.where(d < rho, v_max / (1.0 + np.exp(x)), 0.0)


def ding_approach_velocity(d: float, d_r: float, d_0l: float, d_0u: float, d_a: float,
                           xdot_r: float, xdot_a: float) -> float:
    """Ding's approach velocity for the eq. (12) row ``n^T J_c qd <= xdot_a(d)``.

    Piecewise linear in ``d`` (Ding & Thomas 2020; the authors' code)::

        d <  d_r          : xdot_r                       (retreat, < 0)
        d_r  <= d < d_0l  : xdot_r -> 0 linearly
        d_0l <= d < d_0u  : 0                            (hold the distance)
        d_0u <= d < d_a   : 0 -> xdot_a linearly         (limited approach, > 0)
        d >= d_a          : NaN, no row

    Published: d_r, d_0l, d_0u, d_a = 0.17, 0.22, 0.25, 0.30 m; xdot_r = -0.2, xdot_a = 0.2
    m/s.  NaN ``d`` gives NaN.
    """
    if d < d_r:
        return xdot_r
    if d < d_0l:
        return xdot_r * (d_0l - d) / (d_0l - d_r)
    if d < d_0u:
        return 0.0
    if d < d_a:
        return xdot_a * (d - d_0u) / (d_a - d_0u)
    return math.nan


def escobedo_approach_velocity(d: float, v_max: float, alpha: float, d_crit: float,
                               d_notice: float, d_repulse: float) -> float:
    """Eqs. (15)-(16): Escobedo's approach velocity, NaN beyond ``d_notice`` (no row).

    ::

        d < d_notice and d <  d_repulse :  V_a - V_max
        d < d_notice and d >= d_repulse :  V_b
        otherwise                       :  drop the restriction

        V_a = V_max / (1 + e^{-alpha (2 d / d_crit - 1)})
        V_b = V_max / (1 + e^{-alpha (2 (d - d_crit) / (d_notice - d_crit) - 1)})

    Interpretation (sign of the exponent): the paper prints ``e^{+alpha(...)}``.  With a
    positive steepness ``alpha`` that makes ``V_a - V_max`` fall from ~0 at contact to
    ``-V_max`` at ``d_crit`` and ``V_b`` fall from ``V_max`` at ``d_crit`` to 0 at
    ``d_notice`` — a retreat demand that grows with distance and a jump from ``-V_max`` to
    ``+V_max`` at ``d_crit``, contradicting the text ("d_crit is the distance at which xdot_a
    becomes negative").  The authors' code uses ``e^{-10(...)}``; we follow it: ``xdot_a``
    rises from about ``-V_max`` at contact through 0 at ``d_crit`` (exactly
    ``-V_max/(1+e^alpha)`` just below, ``+V_max/(1+e^alpha)`` at it: the sign change) to
    about ``+V_max`` at ``d_notice``, where the row is dropped.  ``d_repulse`` equal to
    ``d_crit`` (the default) is the authors' code and makes the sign change sit at ``d_crit``.
    """
    if not d < d_notice:
        return math.nan
    if d < d_repulse:
        return v_max * _logistic(-alpha * (2.0 * d / d_crit - 1.0)) - v_max
    return v_max * _logistic(-alpha * (2.0 * (d - d_crit) / (d_notice - d_crit) - 1.0))


def point_rows(jac: np.ndarray, links: list, points: list,
               normals: list) -> list[list[float]]:
    """Rows ``n_k^T J_k`` (K 7-lists) for points ``p_k`` fixed on links ``links[k]``.

    All Panda joints are revolute, so column i of a point's Jacobian is
    ``z_i x (p - o_i) = v_i + z_i x p`` for the joints up to its link and 0 beyond, with
    ``[v_i ; z_i] = [o_i x z_i ; z_i]`` column i of the WORLD-frame joint Jacobian that
    ``computeJointJacobians`` leaves in ``data.J``.  Hence ``n^T J_p = [n ; p x n]^T J``
    with the columns beyond the point's link set to 0: no per-point Jacobian and no joint
    origin.  Up to two rows in plain floats, more with one matmul (each numpy call costs
    about as much as one row's 42 products here).

    Args:
        jac: the (6, 7) WORLD joint Jacobian (rows v, then z), e.g. a view of ``data.J``.
        links: Pinocchio joint index (1..7) of each point's body.
        points: world positions [m], K 3-lists; normals: unit directions, K 3-lists.
    """
    w = [(nx, ny, nz, py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx)
         for (px, py, pz), (nx, ny, nz) in zip(points, normals)]
    if len(w) > 2:
        out = (np.array(w) @ jac).tolist()
    else:
        cols = list(zip(*jac.tolist()))
        out = [[nx * a + ny * b + nz * c + mx * d + my * e + mz * f
                for a, b, c, d, e, f in cols] for nx, ny, nz, mx, my, mz in w]
    for row, j in zip(out, links):
        if j < 7:
            row[j:] = _ZEROS[j:]
    return out


_ZEROS = [0.0] * 7


def joint_placements(data) -> np.ndarray | None:
    """A live (njoints, 4, 3) view of ``data.oMi``: ``[j, c]`` is column c of joint j's
    rotation for c < 3 and its translation for c = 3 [m], world frame.

    Pinocchio returns each placement's rotation and translation as views into its
    ``std::vector<SE3>`` (column-major 3x3, then the translation: 96 bytes per joint), and
    the vector is never reallocated after ``createData``; one strided view over it lets
    a single matmul place every control point (``p = [l ; 1]^T [R^T ; t]``) instead of one
    Pinocchio call per point (~2 us each).  The layout is checked against ``data.oMi``;
    ``None`` if it is not the expected one (the caller then uses ``SE3.act``).
    """
    oMi = data.oMi
    n = len(oMi)
    rot = [oMi[j].rotation for j in range(n)]
    addr = [r.__array_interface__["data"][0] for r in rot]
    stride = addr[1] - addr[0] if n > 1 else 96
    if rot[0].strides != (8, 24) or any(a != addr[0] + j * stride for j, a in enumerate(addr)):
        return None
    blk = np.lib.stride_tricks.as_strided(rot[0], shape=(n, 4, 3), strides=(stride, 24, 8),
                                          writeable=False)
    for j in range(n):
        M = oMi[j]
        if not (np.array_equal(blk[j, :3].T, M.rotation)
                and np.array_equal(blk[j, 3], M.translation)):
            return None
    return blk


def sq_norm(g: list) -> float:
    """``|g|^2`` of a row (a list of floats)."""
    return sum(x * x for x in g)


def box_min(g: list, lb: list, ub: list) -> float:
    """``min g . qd`` over the box ``lb <= qd <= ub`` (<= 0 when the box contains 0)."""
    total = 0.0
    for gi, lo, hi in zip(g, lb, ub):
        total += gi * lo if gi > 0.0 else gi * hi
    return total


def soften(h: float, g: list, lb: list, ub: list, fraction: float) -> float:
    """Feasibility guard for a row ``g . qd <= h`` with ``h < 0`` (a required retreat).

    A retreat faster than what the joints can produce inside the eq. (2) box makes the QP
    infeasible — e.g. a point on link 1 approached along its rotation axis, whose row is
    (nearly) zero.  The right-hand side is therefore raised to at most ``fraction`` of the
    fastest retreat the box allows: ``h' = max(h, fraction * min_box(g . qd))``.  A zero row
    gets ``h' = 0`` (always satisfied).  Rows with ``h >= 0`` are returned unchanged.
    """
    if h >= 0.0:
        return h
    return max(h, fraction * box_min(g, lb, ub))


def usable(visible: list, position: list) -> list[int]:
    """Indices of the obstacles with a reading: visible and a finite position."""
    return [i for i, (v, p) in enumerate(zip(visible, position)) if v and math.isfinite(p[0])]
