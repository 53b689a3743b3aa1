"""Escobedo et al. (IROS 2021) as formalised by the paper, section III-D, eqs. (14)-(17)."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

import oacfw
from oacfw.controller import QPContext
from oacfw.types import Obstacles, RobotState
from oacfw_plugins.controllers._relax import (RestrictionController, RestrictionParams,
                                                    report)
from oacfw_plugins.controllers._shapes import escobedo_approach_velocity, point_rows, usable


class EscobedoParams(RestrictionParams):
    """Eqs. (14)-(17) and the decay of vanished obstacles.

    ``mu`` of eq. (14)'s second term is the base rule ``lambda0 (1 - w/w0)^2`` for
    ``w < w0`` (see :class:`~oacfw.controller.QPControllerParams`).
    """

    d_crit: float = Field(0.12, gt=0.0, le=5.0, description="distance where xdot_a turns "
                          "negative, eqs. 15-16 [m]")
    d_notice: float = Field(0.30, gt=0.0, le=5.0, description="distance where restrictions "
                            "start, eq. 15 [m]")
    d_repulse: float = Field(0.12, ge=0.0, le=5.0, description="distance where the repulsive "
                             "branch V_a - V_max ends, eq. 15 [m] (= d_crit, as in the "
                             "authors' code)")
    v_max: float = Field(0.3, gt=0.0, le=5.0, description="V_max of eq. 16 [m/s]")
    alpha: float = Field(10.0, gt=0.0, le=100.0, description="steepness alpha of eq. 16 [1]")
    d_max: float = Field(0.5, gt=0.0, le=5.0, description="distance within which eq. 17 "
                         "scales the EE velocity [m]")
    k: float = Field(5e-5, ge=0.0, le=10.0, description="weight k of eq. 14's mid-joint "
                     "term [1]")
    mid_joint_gain: float = Field(2.0, ge=0.0, le=100.0, description="qd_mid = gain (q_mid "
                                  "- q) of eq. 14 [1/s]")
    ee_scale_distance: Literal["ee", "closest_point"] = Field(
        "ee", description="d_lowest of eq. 17: from the EE (tool point; the authors' code) or "
        "from the closest point of the robot (each obstacle's control point)")
    ee_scale_law: Literal["paper", "authors"] = Field(
        "paper", description="eq. 17 as printed, xd * d_lowest/d_max inside d_max, or the "
        "authors' code: xd * |o - ee|/0.8 inside 0.5 m (0 below 0.08 m) plus an EE repulsion "
        "(0.5 - |o - ee|) (1.5, 1.5, 0.2) along (ee - o)/|ee - o|, per obstacle")
    decay_time: float = Field(0.5, ge=0.0, le=60.0, description="a vanished obstacle recedes "
                              "linearly and is forgotten after this time [s]; 0 = at once")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.d_crit < self.d_notice:
            raise ValueError(f"need d_crit < d_notice [m], got {self.d_crit}, {self.d_notice}")
        if not self.d_repulse <= self.d_notice:
            raise ValueError(f"need d_repulse <= d_notice [m], got {self.d_repulse}, "
                             f"{self.d_notice}")
        return self


class Escobedo(RestrictionController):
    r"""Mid-joint main task (eq. 14), sigmoid approach rows (eqs. 12, 15-16), EE slow-down (17).

    Control law, one QP per step (eq. 1)::

        min 1/2 |s xd - J qd|^2 + mu/2 |qd|^2 + k/2 |qd_mid - qd|^2        (eqs. 14, 17)
        s.t. eq. (2) bounds,
             n_i^T J_ci qd <= xdot_a(d_i)   for each obstacle i with d_i < d_notice

    **Eq. (14).**  ``qd_mid = mid_joint_gain (q_mid - q)`` with ``q_mid`` the middle of each
    joint's range (libfranka limits).  The paper leaves ``k`` and ``qd_mid`` open; the
    authors' code adds ``5e-5 I`` to H and ``1e-4 (q - q_mid)`` to f, i.e. ``k = 5e-5`` and
    a gain of 2 1/s, our defaults.  With ``k`` this small the term barely perturbs the
    task (``k << sigma(J J^T)``) but steers the null space towards the middle of the range.

    **Eqs. (12), (15)-(16).**  Dynamic control points exactly as
    :class:`~oacfw_plugins.controllers.ding.Ding`'s (closest capsule point ``c_i`` per
    obstacle, base excluded, ``J_ci`` of ``c_i`` fixed on its link, ``n_i`` from ``c_i``
    towards the obstacle, signed surface distance ``d_i``; one point per obstacle with the
    same ``switch_hysteresis`` (default 1 cm) and ``distance_geometry`` choices).  With no
    hysteresis (``switch_hysteresis=0``, the memoryless published rule) the SRDO point
    alternates between links 5 and 4 every step from about 4 s (q6 +0.99/-1.04 rad/s), all
    of it chatter (``cp_chatter``; no genuine jump): two nearly tied capsules, the
    unconstrained one approaching; the default 1 cm ends it and the EE drift it causes on
    PyBullet (docs/fidelity.md, item 3).  ``xdot_a`` from
    :func:`~oacfw_plugins.controllers._shapes.escobedo_approach_velocity` — with the
    exponent's sign of the authors' code (see there):
    about ``-V_max`` at contact, 0 at ``d_crit`` (sign change), about ``+V_max`` near
    ``d_notice``; rows are dropped at ``d >= d_notice``.  ``d_repulse`` is not given by the
    paper: default ``d_crit`` (0.12 m; the authors' code has only the two thresholds).

    **Eq. (17).**  ``d_lowest`` is the smallest EE-to-obstacle distance — from the tool frame
    ``panda_hand_tcp`` (the eq. 3 task point) to the obstacle's surface, ``|p - c| - R``, as
    in the authors' code (EE position to obstacle; ``ee_scale_distance="closest_point"``
    takes the smallest control-point distance instead).  If ``d_lowest < d_max`` the whole
    desired task velocity (feed-forward plus feedback) is scaled by ``max(d_lowest, 0) /
    d_max``; beyond ``d_max`` it is unchanged, so the scale is continuous at ``d_max``.
    ``d_max`` is not given by the paper: 0.5 m, the region in which the authors' code slows
    the EE.  The EE stops when an obstacle touches the tool point.  The paper's "slowed to a
    stop by design as the obstacle approached the end-effector" (V-C) does not follow in
    DRDO: the obstacle never comes within 0.22 m of the EE, so the factor stays >= 0.44 and
    the EE keeps >= 0.22 m/s after 4 s; only the closest-point reading slows it (mean
    0.06 m/s) -- docs/fidelity.md, item 2.

    ``ee_scale_law="authors"`` applies what the authors' code does instead (ROS 2 port of
    their ``HIROAvoidance::alterEEVelocityFromObstacles``): per obstacle within 0.5 m of
    the EE (centre distance), ``xd <- xd |o - ee|/0.8 + (1.5, 1.5, 0.2) (0.5 - |o - ee|)
    (ee - o)/|ee - o|`` -- a scale that jumps to 0.625 at 0.5 m and is 0 below 0.08 m, plus
    an EE repulsion the paper does not print.

    **Vanishing obstacles** (the linear decay of [5]).  The last reading of each obstacle is
    kept.  While obstacle ``i`` is invisible, it is taken at its last position but as if it
    were receding from the robot at a constant speed: every distance to it (rows and
    eq. 17) is increased by ``L tau / decay_time``, ``tau`` the time since it vanished and
    ``L = max(d_notice, d_max)``; after ``decay_time`` (0.5 s, not given by the paper) it
    is forgotten.  So a vanished obstacle's restriction and slow-down fade out within
    ``decay_time`` instead of jumping off.  The robot's current configuration is used for
    the remembered obstacle, so moving towards it is still restricted while it fades.  An
    obstacle that reappears is used as read.

    **Feasibility.**  As Ding: a point that cannot move along ``n_i``
    (``|n_i^T J_ci| < 1e-3`` m per rad/s) gets no row; a retreat row (``xdot_a < 0``) asks at
    most ``soften`` (0.5) of the fastest retreat the eq. (2) box allows; a QP that still
    fails is solved once more with the retreats relaxed to holds (``h = 0``, the authors'
    code; status FALLBACK, counted), and only then does the base class's safe stop stand.

    **Diagnostics.**  Slot ``i`` is obstacle ``i``'s closest point (with the decayed
    distance for a remembered obstacle); ``active``, direction ``-n_i`` and magnitude
    ``-h`` [m/s] (``-xdot_a`` after the feasibility guard) when its row is in the QP.
    :attr:`ee_scale` is eq. (17)'s factor.
    """

    name = "escobedo"
    Params: ClassVar[type[EscobedoParams]] = EscobedoParams

    def __init__(self, params: EscobedoParams, robot, dt: float):
        super().__init__(params, robot, dt)
        p = params
        self._shape = (float(p.v_max), float(p.alpha), float(p.d_crit), float(p.d_notice),
                       float(p.d_repulse))
        self._d_max = float(p.d_max)
        self._k, self._gain = float(p.k), float(p.mid_joint_gain)
        self._decay = float(p.decay_time)
        self._recede = max(float(p.d_notice), float(p.d_max))  # [m] over decay_time
        self._soften = float(p.soften)
        self._relax = bool(p.relax)
        self._q_mid = 0.5 * (robot.q_lower + robot.q_upper)
        self._from_ee = p.ee_scale_distance == "ee"
        self._authors17 = p.ee_scale_law == "authors"

    def max_rows(self, n_obstacles: int) -> int:
        return n_obstacles

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        super().reset(state, obstacles)
        n = obstacles.count
        self._mem: list = [None] * n  # last reading of each obstacle [m] (3-list; None: none)
        self._mem_r = [0.0] * n
        self._gone = [math.nan] * n  # time each remembered obstacle vanished [s]
        self._pos = np.full((n, 3), np.nan)  # effective positions this step
        self._offset = [0.0] * n  # decay distance added this step [m]
        self._zeros, self._nans = [0.0] * n, [math.nan] * n
        self.ee_scale = 1.0
        # live view of the EE position (current after each RobotModel.update)
        self._ee_t = self.robot.data.oMf[self.robot.ee_frame].translation

    def _effective(self, obs: Obstacles, t: float):
        """Positions (numpy (N, 3) and lists), radii and decay offsets to use this step.

        Returns ``(pos, centres, radii, use, read)``: ``use`` lists the obstacles to query,
        visible or remembered; ``centres[i]`` is None for an obstacle that is neither;
        ``read`` is this step's readings, the very ``centres`` list when every obstacle was
        read (no decay offsets).
        """
        n = obs.count
        vis = obs.visible.tolist()
        cl = obs.position.tolist()
        live = usable(vis, cl)
        off = self._offset
        if len(live) == n:  # every obstacle read this step
            self._mem = cl  # a fresh list: our own copy of the readings
            self._mem_r = rad = obs.radius.tolist()
            off[:] = self._zeros
            self._gone[:] = self._nans
            return obs.position, cl, rad, live, cl
        mem, mem_r, gone = self._mem, self._mem_r, self._gone
        radius = obs.radius.tolist()
        use = []
        for i in range(n):
            if vis[i] and math.isfinite(cl[i][0]):
                mem[i] = cl[i]
                mem_r[i] = radius[i]
                gone[i] = math.nan
                off[i] = 0.0
                use.append(i)
                continue
            if mem[i] is None:
                continue  # never seen, or forgotten
            if gone[i] != gone[i]:
                gone[i] = t
            tau = t - gone[i]
            if tau < self._decay:
                off[i] = self._recede * tau / self._decay
                use.append(i)
            else:
                mem[i] = None  # forgotten
        nan3 = [math.nan] * 3
        self._pos[:] = [nan3 if m is None else m for m in mem]
        return self._pos, mem, mem_r, use, cl

    def avoid(self, ctx: QPContext) -> None:
        # 1 kHz, ~1 us per numpy call here: plain floats and lists, few numpy calls
        if self._k > 0.0:
            ctx.k = self._k
            np.subtract(self._q_mid, ctx.state.q, out=ctx.qd_mid)
            ctx.qd_mid *= self._gain
        obs = ctx.obstacles
        n = obs.count
        self.ee_scale = 1.0
        if n == 0:
            return
        pos, cl, radius, use, obs_cl = self._effective(obs, ctx.state.t)
        if not use:
            return
        off, d_notice = self._offset, self._shape[3]
        # the normals are needed for the rows only, i.e. below d_notice after the decay
        decayed = cl is not obs_cl
        reach = [d_notice - off[i] for i in use] if decayed else d_notice
        dist, pts, nrm, links, seen = self._closest(pos, radius, use, reach)
        if not seen:  # (visible or remembered, with a finite distance)
            return
        if decayed:
            for k in seen:  # remembered obstacles: distances grow with the decay
                dist[k] += off[use[k]]
        report(ctx.control_points, use, seen, dist, pts, links, n)
        # eq. (17): the EE's distance to the nearest (possibly remembered) obstacle
        if self._authors17:
            self._authors_eq17(ctx, seen, use, cl, off)
        else:
            d_low = self._d_lowest(seen, use, cl, radius, off, dist)
            if d_low < self._d_max:
                self.ee_scale = s = max(d_low, 0.0) / self._d_max
                ctx.xd *= s  # eq. (17)
        shape = self._shape  # eqs. (12), (15)-(16)
        act, xas = [], []
        for k in seen:
            xa = escobedo_approach_velocity(dist[k], *shape)  # NaN beyond d_notice: no row
            if xa == xa and math.isfinite(sum(nrm[k])):
                act.append(k)
                xas.append(xa)
        if not act:
            return
        G = point_rows(self._jac, [links[k] for k in act], [pts[k] for k in act],
                       [nrm[k] for k in act])
        rows, hs, slots, normals = self._restriction_rows(ctx, act, xas, G, use, nrm)
        self._write_rows(ctx, rows, hs, slots, normals)


    def _d_lowest(self, seen, use, cl, radius, off, dist) -> float:
        """d_lowest of eq. (17) [m]: the EE's surface distance to the nearest obstacle, or
        (``ee_scale_distance="closest_point"``) the smallest control-point distance."""
        if not self._from_ee:
            return min(dist[k] for k in seen)
        ex, ey, ez = self._ee_t.tolist()
        d_low = math.inf
        for k in seen:
            i = use[k]
            cx, cy, cz = cl[i]
            de = math.sqrt((ex - cx) ** 2 + (ey - cy) ** 2 + (ez - cz) ** 2) - radius[i] + off[i]
            d_low = min(d_low, de)
        return d_low

    def _authors_eq17(self, ctx, seen, use, cl, off) -> None:
        """Eq. (17) as the authors' code applies it, obstacle by obstacle within 0.5 m of the
        EE (``alterEEVelocityFromObstacles``): ``xd <- xd |o - ee|/0.8 + g (0.5 - |o - ee|)
        e`` with ``e = (ee - o)/|ee - o|``, ``g = (1.5, 1.5, 0.2)``, and the scale 0 below
        0.08 m; centre distances (their obstacles are points), plus the decay offset."""
        ee = self._ee_t
        xd = ctx.xd
        for k in seen:
            i = use[k]
            rel = ee - np.asarray(cl[i])
            d = float(np.linalg.norm(rel)) + off[i]
            if d > 0.5 or d == 0.0:
                continue
            scale = 0.0 if d < 0.08 else d / 0.8
            xd[:3] = xd[:3] * scale + _AUTHORS_GAIN * (0.5 - d) * rel / np.linalg.norm(rel)
            if len(xd) > 3:
                xd[3:] *= scale
            self.ee_scale = min(self.ee_scale, scale)


_AUTHORS_GAIN = np.array([1.5, 1.5, 0.2])  # their per-axis EE repulsion gains [1/s]


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Escobedo)
