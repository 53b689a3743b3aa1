"""Flacco et al. (ICRA 2012) as formalised by the paper, section III-B, eqs. (5)-(10)."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

import oacfw
from oacfw.controller import QPContext, QPController, QPControllerParams
from oacfw.types import Obstacles, RobotState
from oacfw_plugins.controllers._shapes import joint_placements, repulsion

#: The static control points along the chain: (capsule of ``panda_collision.urdf``, fraction
#: along its axis from the end at local -z (0) to the end at +z (1)).  Five points, as in the
#: paper's Fig. 6, none on the base column (links 1-2; section V-B: "control points and
#: restrictions should not be placed near the base").
CONTROL_POINTS: tuple[tuple[str, float], ...] = (
    ("panda_link3", 0.5),   # upper arm, below the elbow
    ("panda_link4", 0.5),   # elbow
    ("panda_link5", 0.5),   # forearm, elbow end (the 9 cm capsule)
    ("panda_link6", 0.5),   # wrist
    ("panda_link7", 0.5),   # flange, above the hand
)

#: The authors' seven static points (HIRO-group/ros_robotic_skin ``src/FlaccoAvoidance.cpp``,
#: ``computeBodyRestrictions``): (Pinocchio joint of the body, fraction along the skeleton
#: segment from that joint's origin to the next distinct one -- to the tool point for link 7).
#: Their code computes ``A + t B`` where ``A + t (B - A)`` is meant; we use the latter.
AUTHORS_POINTS: tuple[tuple[int, float], ...] = (
    (2, 0.33), (2, 0.66), (3, 0.5), (4, 0.33), (4, 0.66), (6, 0.5), (7, 0.5))

_ZEROS = [0.0] * 7
_EPS = 1e-9  # [m] below this an obstacle coincides with a point: no direction is defined
_S0 = 1e-12  # |s_i| [m/s per rad/s] below which joint i does not move the point at all


class FlaccoParams(QPControllerParams):
    """Eq. (6) shape, the pivot switch, and eq. (3)'s damping (off: the paper's eq. 3 only)."""

    lambda0: float = Field(
        0.0, ge=0.0, description="maximum manipulability damping of eq. 11 [1]; 0 = the "
        "paper's eq. 3 only (the authors' code used 0.1)")
    v_max: float = Field(0.4, gt=0.0, le=5.0, description="V_max of eq. 6: largest "
                         "repulsive speed at the EE [m/s]")
    rho: float = Field(0.4, gt=0.0, le=5.0, description="rho of eq. 6: distance at which the "
                       "repulsion vanishes, radius of the region of surveillance [m]")
    alpha: float = Field(6.0, gt=0.0, le=100.0, description="shape factor alpha of eq. 6 [1]")
    pivot: bool = Field(True, description="pivot algorithm: turn each repulsion normal to the "
                        "approaching obstacle's velocity when it is known")
    pivot_min_speed: float = Field(
        1e-3, ge=0.0, description="obstacle speed below which its velocity is ignored by the "
        "pivot [m/s]")
    body_limits: bool = Field(True, description="apply the eq. 8-10 joint-velocity limits "
                              "at the static control points")
    control_points: Literal["paper", "authors"] = Field(
        "paper", description="static control points of eqs. 8-10: 'paper' = five at capsule "
        "midpoints of links 3-7 (Fig. 6), 'authors' = the authors' code's seven on the "
        "skeleton segments of links 2, 3, 4, 6, 7")
    eq9: Literal["transpose", "pinv"] = Field(
        "transpose", description="s of eq. 9 from J_p^T (the paper) or pinv(J_p) (the "
        "authors' code); only the signs of s_i matter for eq. 10")


class Flacco(QPController):
    r"""Repulsive EE velocity (eqs. 5-7) and joint-velocity limits from static points (8-10).

    Control law, one QP per step (eq. 1), no inequality rows (section III-A)::

        min 1/2 |xd + V(p_EE) - J qd|^2 + mu/2 |qd|^2      (eq. 3; mu = 0 by default)
        s.t. max(eq. 2 lower, eq. 10 lower) <= qd <= min(eq. 2 upper, eq. 10 upper)

    **Eqs. (5)-(7), at the EE.**  ``p`` is the tool frame ``panda_hand_tcp`` (the task
    point of eq. 3).  For every visible obstacle ``o`` (centre ``c``, radius ``R``):
    ``d = |p - c| - R`` — the distance from the point to the obstacle's *surface* (eq. 6
    reads "the distance between the two points"; for a point obstacle, R = 0, it is exactly
    that).  The region of surveillance is ``S = {o : d < rho}``, where eq. (6) is cut to 0
    (see :func:`~oacfw_plugins.controllers._shapes.repulsion`).  Sign: eq. (7) sums
    ``v d_hat_{p,o}`` with ``d_hat`` from ``p`` to ``o``, which points *towards* the
    obstacles; a repulsive vector must point away, so we sum ``v (p - c)/|p - c|`` (the
    authors' code does the same by subtracting V from xd).  ``V = v(p, o_min) V_a/|V_a|``
    with ``o_min`` the obstacle of smallest ``d``, and ``V`` is added to the linear part of
    the desired task velocity ``xd`` of eq. (3) (Flacco 2012: ``xdot_c = xdot_d + V``).

    **Pivot algorithm** (``pivot=True``, applied only to an obstacle whose velocity ``u`` is
    known and faster than ``pivot_min_speed``).  The paper says only that it "alters the
    repulsive vector to move in a direction normal to the obstacle's velocity".  We apply it
    per obstacle term of eq. (7), and only while that obstacle approaches ``p``
    (``u . e > 0`` with ``e`` the away direction): ``e <- (e - (e.u_hat) u_hat)/|...|``, i.e.
    step aside of the obstacle's path instead of fleeing ahead of it.  The rotation is
    continuous where the approach starts (``u . e = 0`` gives ``e`` itself); for a
    head-on approach (``|e - (e.u_hat)u_hat| < 1e-6``) ``e`` is kept.

    **Eqs. (8)-(10), at the static control points** (:data:`CONTROL_POINTS`): five points
    fixed on the links, at the midpoints of capsule axes of ``panda_collision.urdf`` (upper
    arm, elbow, forearm, wrist, flange; none near the base, following section V-B).  The
    authors' code placed seven at fixed fractions of the segments between joint origins; we
    keep the paper's five (Fig. 6) and put one on the flange (link 7) rather than a second on
    the forearm, because the hand is what the DRDO obstacle meets; ``control_points=
    "authors"`` uses their seven (:data:`AUTHORS_POINTS`).  For each point ``p``:
    its closest visible obstacle by ``d = |p - c| - R``, ``r = v(p, o_min) / V_max``
    (eq. 8, i.e. eq. 6 with the same ``V_max, rho, alpha``), and ``s = J_p^T d_hat r``
    (eq. 9) with ``J_p`` the point's 3x7 translational Jacobian (the paper's transpose; the
    authors' code used the pseudo-inverse: ``eq9="pinv"``) and ``d_hat`` from ``p`` to the
    obstacle.
    Eq. (10): ``s_i > 0`` (positive motion of joint i moves ``p`` towards the obstacle) caps
    the upper bound at ``V_max,i (1 - r)``, ``s_i < 0`` the lower bound at ``-V_max,i (1 -
    r)``; ``V_max,i`` is joint i's velocity limit (libfranka's).  Interpretation of
    ``s_i = 0``: the printed ``s_i >= 0`` would also cap the upper bound of every joint that
    does not move ``p`` at all (the joints beyond the point's link, whose Jacobian columns
    are exactly zero); we leave those free (``|s_i| <= 1e-12``), the constraint has no
    influence on them.  Only points with ``r > 0`` restrict.  The bounds of all points and
    eq. (2) are intersected (the most restrictive wins); a joint whose bounds cross stops
    (``lb = ub``, see :class:`~oacfw.controller.QPController`).  Since ``v(0) = V_max/(1 +
    e^-alpha)``, the bound towards an obstacle at the point is ``V_max,i e^-alpha/(1 +
    e^-alpha)`` (0.25 % of the joint limit for alpha = 6), not exactly 0.  Eq. (10) only
    *limits* motion towards an obstacle: a body point is never pushed away, so an obstacle
    moving into a robot that holds still (SRDO, whose obstacle never comes within rho of
    the EE) is not avoided — by construction, not by accident.  The same holds in DRDO:
    the links between the points (5 and 7) are hit for 1.1 s (clearance -0.030 m) while
    the obstacle never comes within 0.097 m of a control point -- the distance the paper
    plots (Fig. 10) and calls "avoids"; the authors' points or pinv collide as well
    (docs/fidelity.md, item 1).

    **Main task.**  ``lambda0 = 0`` by default: the paper gives Flacco eq. (3) only (eq. 11's
    damping is introduced with Ding); the authors' code used 0.1, ``controller.lambda0=0.1``.

    **Degenerate cases.**  An obstacle within 1e-9 m of a control point has no direction:
    both bounds of every joint are capped at ``V_max,i (1 - r)``.  An obstacle at the EE
    contributes no direction to eq. (7); if ``V_a`` vanishes (or all obstacles coincide
    with ``p``) the last valid repulsion direction of the episode is reused (none: no
    repulsion).  Invisible obstacles (NaN) are ignored: the paper gives Flacco no memory.

    **Between steps** only that last repulsion direction is kept; everything else uses the
    current readings.

    **Diagnostics.**  Slots 0-4 are the static points (always reported, ``active`` when
    ``r > 0``; direction away from their closest obstacle; magnitude ``v(p, o_min)`` [m/s]),
    slot 5 the EE (``V``'s direction and norm).
    """

    name = "flacco"
    Params: ClassVar[type[FlaccoParams]] = FlaccoParams

    def __init__(self, params: FlaccoParams, robot, dt: float):
        super().__init__(params, robot, dt)
        p = params
        self._vmax, self._rho, self._alpha = float(p.v_max), float(p.rho), float(p.alpha)
        self._pivot, self._pmin = bool(p.pivot), float(p.pivot_min_speed)  # (pivot off:
        # readings() drops the velocities, so repulsion_sum never turns a direction)
        self._body = bool(p.body_limits)
        self._qd_max = robot.qd_max.tolist()
        self._ee_joint = int(robot.model.frames[robot.ee_frame].parentJoint)
        self._pinv = p.eq9 == "pinv"
        self._points = (_static_points(robot) if p.control_points == "paper"
                        else _authors_points(robot))  # [(joint, local (3,))]

    def n_control_points(self, n_obstacles: int) -> int:
        return len(self._points) + 1

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        super().reset(state, obstacles)
        self._last_dir: tuple | None = None  # the last V_a / |V_a| of the episode
        self._rep: tuple | None = None  # V of eq. (5) [m/s], None: 0
        K = self._K = len(self._points)
        data, cp = self.robot.data, self.ctx.control_points
        # live views into the Data (current after each RobotModel.update): no Pinocchio
        # call per step for the placements and the Jacobian
        self._jac = data.J  # WORLD joint Jacobian, see _shapes.point_rows
        self._ee_t = data.oMf[self.robot.ee_frame].translation
        self._links = np.array([j for j, _ in self._points] + [self._ee_joint], np.int64)
        joints = self._joints = [j for j, _ in self._points]
        blk = joint_placements(data)
        self._place = None
        if blk is not None and joints == list(range(joints[0], joints[0] + K)):
            # one batched matmul writes the points straight into the diagnostics
            self._place = (np.array([[[*local, 1.0]] for _, local in self._points]),
                           blk[joints[0]:joints[0] + K], cp.position[:K, None, :])
        self._frames = [(data.oMi[j], local) for j, local in self._points]

    @property
    def repulsive_velocity(self) -> np.ndarray:
        """V of eq. (5) at the last step, shape (3,) [m/s] (zero without repulsion)."""
        return np.array(self._rep or (0.0, 0.0, 0.0))

    # ------------------------------------------------------------------------------------
    def avoid(self, ctx: QPContext) -> None:
        # Vectors are 3-tuples of floats and the per-obstacle work lives in the small
        # helpers below: at 1 kHz a numpy call on a 3-vector costs more than its arithmetic
        # (a numpy version of this method measured 4x slower; docs/fidelity.md, item 9).
        obs, cp, K = ctx.obstacles, ctx.control_points, self._K
        self._rep = None
        self._place_points(cp)  # p_1..p_K (the static points) and p_EE -> cp.position
        cp.link[:] = self._links
        seen = readings(obs, self._pivot)  # the visible obstacles o
        if not seen:
            return
        vmax, rho, alpha = self._vmax, self._rho, self._alpha
        points = cp.position.tolist()
        distance, obstacle = [math.inf] * (K + 1), [-1] * (K + 1)

        # --- eqs. (5)-(7): the repulsive velocity V at the EE ----------------------------
        p = points[K]
        d_min, o_min, _ = nearest(p, seen)  # o_min and |d_{p,o_min}| (to its surface)
        distance[K], obstacle[K] = d_min, o_min
        v_a = repulsion_sum(p, seen, vmax, rho, alpha, self._pmin)  # eq. (7), with the pivot
        v_min = repulsion(d_min, vmax, rho, alpha)  # eq. (6): v(p, o_min)
        if v_min > 0.0 and norm(v_a) > 1e-12:
            self._last_dir = scale(1.0 / norm(v_a), v_a)  # V_a / |V_a|
        if v_min > 0.0 and self._last_dir is not None:
            self._rep = V = scale(v_min, self._last_dir)  # eq. (5): V = v(p, o_min) V_a/|V_a|
            xd = ctx.xd  # xdot_c = xdot_d + V (the linear part)
            xd[0], xd[1], xd[2] = xd[0] + V[0], xd[1] + V[1], xd[2] + V[2]
            cp.direction[K], cp.magnitude[K], cp.active[K] = self._last_dir, v_min, True

        # --- eqs. (8)-(10): joint-velocity limits from the static points ----------------
        risky = []  # (k, r, d_hat) of the points with r > 0
        for k in range(K):
            d, o, d_hat = nearest(points[k], seen)  # d_hat: from p_k to o_min (None: at p_k)
            distance[k], obstacle[k] = d, o
            v = repulsion(d, vmax, rho, alpha)
            if v > 0.0:
                cp.magnitude[k], cp.active[k] = v, True
                risky.append((k, v / vmax, d_hat))  # eq. (8): r = v(p, o_min) / V_max
        cp.distance[:], cp.obstacle[:] = distance, obstacle
        if not (self._body and risky):
            return
        lb, ub = ctx.lb.tolist(), ctx.ub.tolist()
        aimed = [(k, d_hat) for k, _, d_hat in risky if d_hat is not None]
        toward = iter(self._toward(aimed, points))  # J_p^T d_hat of each aimed point
        for k, r, d_hat in risky:
            lim = [(1.0 - r) * q for q in self._qd_max]  # V_max,i (1 - r)
            if d_hat is None:  # an obstacle at the point: every direction approaches it
                limit_both(lb, ub, lim)
                continue
            cp.direction[k] = scale(-1.0, d_hat)
            s = [r * t for t in next(toward)]  # eq. (9): s = J_p^T d_hat r
            limit_towards(lb, ub, s, lim)  # eq. (10)
        ctx.bounds[:] = (lb, ub)

    def _place_points(self, cp) -> None:
        """Write the static points and the EE into ``cp.position`` (K + 1, 3) [m]."""
        if self._place is not None:  # one batched matmul over the live joint placements
            np.matmul(self._place[0], self._place[1], out=self._place[2])
        else:
            cp.position[:self._K] = [M.act(local) for M, local in self._frames]
        cp.position[self._K] = self._ee_t

    def _toward(self, aimed: list, points: list) -> list[list[float]]:
        """``J_p^T d_hat`` (7-lists) of the static points ``aimed = [(k, d_hat)]``: how fast
        each joint moves ``p_k`` towards its obstacle (eq. 9 without r; with ``eq9="pinv"``
        the authors' ``pinv(J_p) d_hat``).  Joints beyond a point's link give 0."""
        if not aimed:
            return []
        if self._pinv:
            return [(np.linalg.pinv(self.robot.point_jacobian(
                self._joints[k], np.array(points[k]))) @ np.array(n)).tolist()
                for k, n in aimed]
        # n^T J_p = [n ; p x n]^T J with J the WORLD joint Jacobian (see _shapes.point_rows):
        # one matmul for all points, then the joints beyond each point's link set to 0
        w = [(*n, *cross(points[k], n)) for k, n in aimed]
        rows = (np.array(w) @ self._jac).tolist()
        for row, (k, _) in zip(rows, aimed):
            row[self._joints[k]:] = _ZEROS[self._joints[k]:]
        return rows


# --- vectors and the per-obstacle work of eqs. (5)-(10), in floats -----------------------
Vec = tuple  # (x, y, z) floats


def norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def scale(k: float, a: Vec) -> Vec:
    return (k * a[0], k * a[1], k * a[2])


def readings(obs: Obstacles, with_velocity: bool) -> list[tuple[Vec, float, int, Vec | None]]:
    """The visible obstacles with a finite position: ``(centre, radius, index, velocity)``
    (velocity None when not used or unknown)."""
    vel = obs.velocity.tolist() if with_velocity else None
    return [(tuple(c), r, i, tuple(vel[i]) if vel and math.isfinite(vel[i][0]) else None)
            for i, (v, c, r) in enumerate(zip(obs.visible.tolist(), obs.position.tolist(),
                                              obs.radius.tolist()))
            if v and math.isfinite(c[0])]


def nearest(p: Vec, seen: list) -> tuple[float, int, Vec | None]:
    """The obstacle nearest to ``p`` by surface distance ``|p - c| - R`` (first on ties):
    ``(distance [m], index, unit vector from p to its centre)``; the vector is None when
    the centre is within 1e-9 m of ``p`` (no direction)."""
    px, py, pz = p  # (unrolled: this runs K x N times a step)
    best, index, to_c, length = math.inf, -1, None, 0.0
    for (cx, cy, cz), radius, i, _ in seen:
        ax, ay, az = cx - px, cy - py, cz - pz
        size = math.sqrt(ax * ax + ay * ay + az * az)
        if size - radius < best:
            best, index, to_c, length = size - radius, i, (ax, ay, az), size
    if to_c is None or length < _EPS:
        return best, index, None
    return best, index, scale(1.0 / length, to_c)


def repulsion_sum(p: Vec, seen: list, v_max: float, rho: float, alpha: float,
                  pivot_min_speed: float) -> Vec:
    """Eq. (7): ``V_a = sum_{o in S} v(p, o) e_o``, S = the obstacles within ``rho`` of
    ``p``, ``e_o`` the unit vector from ``o`` to ``p`` (away from it: the repulsive sign),
    turned by :func:`pivot` for an obstacle with a known velocity."""
    px, py, pz = p  # (unrolled: this runs N times a step)
    sx = sy = sz = 0.0
    for (cx, cy, cz), radius, _, u in seen:
        ax, ay, az = px - cx, py - cy, pz - cz
        size = math.sqrt(ax * ax + ay * ay + az * az)
        d = size - radius
        if not d < rho or size < _EPS:  # outside S, or no direction
            continue
        e = (ax / size, ay / size, az / size)
        if u is not None:
            e = pivot(e, u, pivot_min_speed)
        v = repulsion(d, v_max, rho, alpha)  # eq. (6)
        sx += v * e[0]
        sy += v * e[1]
        sz += v * e[2]
    return (sx, sy, sz)


def pivot(e: Vec, u: Vec, min_speed: float) -> Vec:
    """The pivot algorithm: an obstacle moving at ``u`` [m/s] (faster than ``min_speed``)
    towards ``p`` (``e . u_hat > 0``) turns the away direction ``e`` normal to its path,
    ``(e - (e . u_hat) u_hat)/|...|``; head-on (that shorter than 1e-6) ``e`` is kept."""
    speed = norm(u)
    if not speed > min_speed:
        return e
    u_hat = scale(1.0 / speed, u)
    along = e[0] * u_hat[0] + e[1] * u_hat[1] + e[2] * u_hat[2]
    if not along > 0.0:
        return e
    side = (e[0] - along * u_hat[0], e[1] - along * u_hat[1], e[2] - along * u_hat[2])
    size = norm(side)
    return scale(1.0 / size, side) if size >= 1e-6 else e


def limit_towards(lb: list, ub: list, s: list, lim: list) -> None:
    """Eq. (10) in place: ``s_i > 0`` caps ``ub_i`` at ``lim_i``, ``s_i < 0`` caps ``lb_i``
    at ``-lim_i``; ``|s_i| <= 1e-12`` (joint i does not move the point) leaves it free."""
    for i, (si, li) in enumerate(zip(s, lim)):
        if si > _S0:
            if li < ub[i]:
                ub[i] = li
        elif si < -_S0 and -li > lb[i]:
            lb[i] = -li


def limit_both(lb: list, ub: list, lim: list) -> None:
    """Both bounds of every joint capped at ``lim_i`` (in place)."""
    for i, li in enumerate(lim):
        ub[i], lb[i] = min(ub[i], li), max(lb[i], -li)


def _authors_points(robot) -> list[tuple[int, np.ndarray]]:
    """Resolve :data:`AUTHORS_POINTS` to (joint, point in the joint's frame)."""
    model = robot.model
    ends = {j: np.array(model.jointPlacements[j + 1].translation) for j in range(1, 7)}
    ends[7] = np.array(model.frames[robot.ee_frame].placement.translation)
    return [(j, frac * ends[j]) for j, frac in AUTHORS_POINTS]


def _static_points(robot) -> list[tuple[int, np.ndarray]]:
    """Resolve :data:`CONTROL_POINTS` to (joint, point in the joint's frame)."""
    caps: dict[str, list] = {}
    for g in robot.capsules.geometryObjects:
        caps.setdefault(g.name.rsplit("_capsule", 1)[0], []).append(g)
    out = []
    for name, frac in CONTROL_POINTS:
        base, _, idx = name.partition("#")
        g = caps[base][int(idx or 1) - 1]
        half = g.geometry.halfLength
        local = g.placement.act(np.array([0.0, 0.0, (2.0 * frac - 1.0) * half]))
        out.append((int(g.parentJoint), np.array(local, float)))
    return out


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Flacco)
