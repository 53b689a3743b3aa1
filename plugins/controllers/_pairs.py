"""One control point per (obstacle, capsule) pair: the closest point of every link.

The paper's dynamic control points (Ding, Escobedo) follow the robot's single closest point
to each obstacle, which jumps between links when two are nearly equally close (section
V-A).  The controllers built on this module instead constrain the closest point of
*every* capsule of the collision model (base excluded: no joint moves it), each in its own
fixed slot ``obstacle * C + capsule``: a slot's body never changes, and its point --
the projection of the obstacle onto a convex capsule -- moves continuously.

:class:`PairController` computes the pairs (coal, :class:`oacfw.distance.PairQuery`), their
rows ``n^T J_p`` and fills the control-point diagnostics; :class:`PairBarrierController` is
the base of the controllers whose only avoidance term is one hard row per pair,
``n^T J_p qd <= b(d, n . v_obs)`` (velocity damper, CBF).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from oacfw.controller import QPContext, QPController, QPControllerParams
from oacfw.distance import PairQuery
from oacfw_plugins.controllers._relax import RelaxRetreats
from oacfw_plugins.controllers._shapes import G_MIN2, usable

_COLS = np.arange(7)


@dataclass(slots=True)
class PairTerms:
    """This step's P = M x C (obstacle, capsule) pairs, for the M usable obstacles.

    Attributes:
        slot: control-point slot of each pair, ``obstacle * C + capsule``, shape (P,) int.
        obstacle: obstacle index, shape (P,) int.
        link: Pinocchio joint index of the capsule's body, shape (P,) int.
        distance: signed surface distance d, shape (P,) [m].
        point: closest robot point p, shape (P, 3) [m]; normal: outward unit n, (P, 3).
        row: ``n^T J_p``, the point's approach velocity per joint velocity, shape (P, 7)
            [m/s per rad/s]: ``d_dot = n . v_obs - row . qd``, and ``-row = dd/dq``.
        along: ``n . v_obs``, the obstacle's velocity away from the point, shape (P,)
            [m/s]; 0 where the velocity is unknown (NaN) or not used.
    """

    slot: np.ndarray
    obstacle: np.ndarray
    link: np.ndarray
    distance: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    row: np.ndarray
    along: np.ndarray

    @property
    def reach(self) -> np.ndarray:
        """``|n^T J_p|`` (P,) [m/s per rad/s]: the fastest the point moves along ``n`` per
        unit joint-velocity norm, i.e. the size of its manipulability ellipsoid
        ``J_p J_p^T`` along ``n`` (``sqrt(n^T J_p J_p^T n)``; eq. 18's ellipsoid, the
        quantity eq. 19 projects onto)."""
        return np.sqrt(np.einsum("ij,ij->i", self.row, self.row))


def _row_map() -> np.ndarray:
    """(12, 6) map from the outer product ``[1 ; p] n^T`` (4 x 3, flattened) to ``[n ; p x n]``:
    its entries are 0 and +-1 and each output sums one or two products, so the result is
    the cross product's ``p_y n_z - p_z n_y`` to the bit."""
    E = np.zeros((4, 3, 6))
    for k in range(3):
        E[0, k, k] = 1.0  # n_k
    for i in range(3):  # (p x n)_i = p_j n_k - p_k n_j, (i, j, k) cyclic
        j, k = (i + 1) % 3, (i + 2) % 3
        E[1 + j, k, 3 + i], E[1 + k, j, 3 + i] = 1.0, -1.0
    return E.reshape(12, 6)


_ROW_MAP = _row_map()


def beyond_body(link: np.ndarray) -> np.ndarray:
    """(P, 7) bool: the joints that do not move a point on body ``link[k]`` (those after it)."""
    return _COLS[None, :] >= link[:, None]


def pair_rows(jac: np.ndarray, link: np.ndarray, point: np.ndarray,
              normal: np.ndarray, beyond: np.ndarray | None = None,
              ph: np.ndarray | None = None) -> np.ndarray:
    """Rows ``n_k^T J_{p_k}`` (P, 7) of points ``p_k`` fixed on bodies ``link[k]``.

    Column i of a point's translational Jacobian is ``z_i x (p - o_i)`` for the joints up to
    its body (revolute joints), i.e. ``n^T J_p = [n ; p x n]^T J`` with ``J`` the (6, 7)
    WORLD joint Jacobian (``data.J``: rows ``v = o_i x z_i``, then ``z_i``) and the columns
    beyond the body set to 0 (as :func:`~oacfw_plugins.controllers._shapes.point_rows`).
    ``[n ; p x n]`` is one matmul of the outer products ``[1 ; p] n^T`` (:func:`_row_map`).

    ``beyond`` (:func:`beyond_body` of ``link``) and ``ph`` (a (P, 4) buffer whose first
    column is 1) may be passed in by a caller whose ``link`` stays the same from step to
    step; they are computed otherwise.
    """
    P = point.shape[0]
    if ph is None:
        ph = np.ones((P, 4))
    ph[:, 1:] = point
    W = (ph[:, :, None] * normal[:, None, :]).reshape(P, 12) @ _ROW_MAP  # [n ; p x n]
    rows = W @ jac
    rows[beyond_body(link) if beyond is None else beyond] = 0.0
    return rows


class PairController(QPController):
    """Base of the pair controllers: per-pair terms and the control-point diagnostics.

    Every pair of a usable obstacle is reported in its slot (link, position, distance,
    obstacle); a subclass marks the slots its constraints act on (``active``, direction
    ``-n``, magnitude) with :meth:`mark`.
    """

    use_obstacle_velocity = True
    #: [m] no pair at or beyond this distance gets a row (a subclass's constraint is off
    #: there); inf: any pair may get one
    row_cut: float = math.inf

    def reset(self, state, obstacles) -> None:
        super().reset(state, obstacles)
        self._pq = PairQuery(self.robot, obstacles.count)
        self._jac = self.robot.data.J  # live WORLD joint Jacobian
        self._layout_key = None

    def n_control_points(self, n_obstacles: int) -> int:
        return n_obstacles * self.n_capsules

    @property
    def n_capsules(self) -> int:
        """C: capsules of the collision model without the base's."""
        return sum(1 for g in self.robot.capsules.geometryObjects if g.parentJoint != 0)

    def pairs(self, ctx: QPContext) -> PairTerms | None:
        """This step's pairs (``None`` without a usable obstacle); fills their slots."""
        obs = ctx.obstacles
        if obs.count == 0:
            return None
        use = usable(obs.visible.tolist(), obs.position.tolist())
        if not use:
            return None
        pp = self._pq.compute(obs.position, obs.radius.tolist(), use)
        key = tuple(use)
        if key != self._layout_key:  # (obstacle, link, slot) of each pair: per set of obstacles
            M, C = pp.distance.shape
            obstacle = np.repeat(np.array(use, np.int64), C)
            slot = obstacle * C + np.tile(np.arange(C), M)
            # the slots as a slice when they are the first P ones (every obstacle usable)
            where = slice(0, M * C) if np.array_equal(slot, np.arange(M * C)) else slot
            link = np.tile(pp.link, len(use))
            self._layout = (obstacle, link, slot, where, beyond_body(link), np.ones((M * C, 4)))
            self._layout_key, self._where = key, where
        obstacle, link, slot, where, beyond, ph = self._layout
        point, normal = pp.point.reshape(-1, 3), pp.normal.reshape(-1, 3)
        t = PairTerms(slot, obstacle, link, pp.distance.reshape(-1), point, normal,
                      pair_rows(self._jac, link, point, normal, beyond, ph),
                      self._along(obs, obstacle, normal))
        cp = ctx.control_points
        cp.link[where], cp.position[where] = link, point
        cp.distance[where], cp.obstacle[where] = t.distance, obstacle
        return t

    def row_pairs(self, ctx: QPContext) -> PairTerms | None:
        """This step's pairs (:meth:`pairs`: their slots filled; kept in ``self.terms``)
        when at least one is closer than :attr:`row_cut`; ``None`` otherwise, when no pair
        can get a row and the rows' terms need not be computed."""
        self.terms = t = self.pairs(ctx)
        if t is None or self.row_cut == math.inf:
            return t
        return t if (t.distance < self.row_cut).any() else None

    def _along(self, obs, obstacle: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """``n . v_obs`` of each pair (P,) [m/s]; 0 where the obstacle's velocity is unknown
        (any component NaN) or not used."""
        vel = obs.velocity
        if not (self.use_obstacle_velocity and vel.size):
            return np.zeros(obstacle.shape[0])
        v = vel[obstacle]
        if not math.isfinite(sum(vel.ravel().tolist())):  # some velocity unknown: 0 there
            v[~np.isfinite(v).all(axis=1)] = 0.0
        return np.einsum("ij,ij->i", normal, v)

    def mark(self, ctx: QPContext, t: PairTerms, sel, magnitude) -> None:
        """Diagnostics of the pairs ``sel`` (bool (P,), or their indices; ``None``: every
        pair) whose constraint acts this step; ``magnitude`` one per selected pair [m/s]."""
        cp = ctx.control_points
        if sel is None:  # every pair: its slots, a slice when they are the first P
            s = self._where
            cp.active[s] = True
            if isinstance(s, slice):
                np.negative(t.normal, out=cp.direction[s])
            else:
                cp.direction[s] = -t.normal
            cp.magnitude[s] = magnitude
            return
        s = t.slot[sel]
        cp.active[s] = True
        cp.direction[s] = -t.normal[sel]
        cp.magnitude[s] = magnitude


class PairBarrierParams(QPControllerParams):
    """Feasibility and obstacle-velocity options shared by the pair-row controllers."""

    obstacle_velocity: bool = Field(True, description="add the obstacle's velocity along the "
                                    "normal, n . v_obs, to each row's bound when it is known")
    relax: bool = Field(True, description="if a step's QP fails, retry it once with every "
                        "retreat row relaxed to hold (h = 0); off: the safe stop qd = 0")


class PairBarrierController(RelaxRetreats, PairController):
    """One hard row per pair: ``n^T J_p qd <= b`` where :meth:`bound` is finite.

    A pair whose point cannot move along its normal (``|n^T J_p|^2 < 1e-6``) gets no row
    (as Ding's and Escobedo's): its bound could not be met by any joint velocity.  A QP
    that still fails is re-solved with the retreat rows (``b < 0``) relaxed to holds
    (:class:`~oacfw_plugins.controllers._relax.RelaxRetreats`, status FALLBACK, counted).
    """

    def __init__(self, params, robot, dt: float):
        super().__init__(params, robot, dt)
        self.use_obstacle_velocity = bool(params.obstacle_velocity)
        self._relax = bool(params.relax)

    def max_rows(self, n_obstacles: int) -> int:
        return n_obstacles * self.n_capsules

    def bound(self, t: PairTerms) -> np.ndarray:
        """Right-hand side of each pair's row (P,) [m/s]; NaN: no row for that pair."""
        raise NotImplementedError

    def avoid(self, ctx: QPContext) -> None:
        t = self.row_pairs(ctx)
        if t is None:
            return
        b = self.bound(t)
        keep = np.isfinite(b)
        keep &= np.vecdot(t.row, t.row) >= G_MIN2
        m = int(np.count_nonzero(keep))
        if not m:
            return
        ctx.n_rows = m
        if m == b.shape[0]:  # every pair has its row (the usual step): no selection
            ctx.G[:m], ctx.h[:m] = t.row, b
            self._row_slot = t.slot
            self.mark(ctx, t, None, -b)  # (b may be a subclass's own array: not in place)
            return
        b = b[keep]
        ctx.G[:m], ctx.h[:m] = t.row[keep], b
        self._row_slot = t.slot[keep]
        self.mark(ctx, t, keep, -b)
