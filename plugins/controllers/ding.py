"""Ding & Thomas (ICRA 2020) as formalised by the paper, section III-C, eqs. (11)-(13)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

import oacfw
from oacfw.controller import QPContext
from oacfw.types import Obstacles, RobotState
from oacfw_plugins.controllers._relax import (RestrictionController, RestrictionParams,
                                                    report)
from oacfw_plugins.controllers._shapes import (G_MIN2, ding_approach_velocity, point_rows,
                                               repulsion, sq_norm, usable)


class DingParams(RestrictionParams):
    """Ding's stepwise approach velocity (eq. 12) and the eq. (13) gradient weights.

    ``mu`` of eq. (11) is the base rule ``lambda0 (1 - w/w0)^2`` for ``w < w0`` (the
    authors' code: lambda0 = 0.1, w0 = 0.001), see
    :class:`~oacfw.controller.QPControllerParams`.
    """

    d_r: float = Field(0.17, ge=0.0, le=5.0, description="below this distance the point "
                       "must retreat at xdot_r [m]")
    d_0l: float = Field(0.22, ge=0.0, le=5.0, description="lower end of the hold band, "
                        "xdot_a = 0 [m]")
    d_0u: float = Field(0.25, ge=0.0, le=5.0, description="upper end of the hold band [m]")
    d_a: float = Field(0.30, gt=0.0, le=5.0, description="beyond this distance no eq. 12 "
                       "row [m]")
    xdot_r: float = Field(-0.2, ge=-5.0, le=0.0, description="retreat velocity below d_r "
                          "(negative: away) [m/s]")
    xdot_a: float = Field(0.2, ge=0.0, le=5.0, description="approach velocity allowed at d_a "
                          "[m/s]")
    gradient: bool = Field(True, description="add the eq. 13 weighted distance-gradient row")
    grad_rho: float = Field(0.4, gt=0.0, le=5.0, description="rho of the eq. 6 weights of "
                            "eq. 13: radius of its region of surveillance [m]")
    grad_alpha: float = Field(6.0, gt=0.0, le=100.0, description="alpha of the eq. 6 weights "
                              "of eq. 13 [1]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.d_r <= self.d_0l <= self.d_0u <= self.d_a:
            raise ValueError(f"need d_r <= d_0l <= d_0u <= d_a [m], got {self.d_r}, "
                             f"{self.d_0l}, {self.d_0u}, {self.d_a}")
        return self


class Ding(RestrictionController):
    r"""Approach-velocity rows at dynamic control points (eq. 12) and a gradient row (eq. 13).

    Control law, one QP per step (eq. 1)::

        min 1/2 |xd - J qd|^2 + mu/2 |qd|^2                          (eq. 11)
        s.t. eq. (2) bounds,
             n_i^T J_ci qd <= xdot_a(d_i)   for each obstacle i with d_i < d_a   (eq. 12)
             -J_c qd <= 0,  J_c = sum_i w_i grad_q d_i  over d_i < grad_rho     (eq. 13)

    **Dynamic control points.**  For each visible obstacle ``i`` the control point is the
    closest point ``c_i`` of the robot's capsule model (as
    :class:`oacfw.distance.DistanceQuery` computes it, here by
    :meth:`oacfw.distance.DistanceQuery.closest_lists`; base capsule excluded
    since no joint moves it), ``d_i`` the signed surface-to-surface distance, and ``J_ci``
    the 3x7 translational Jacobian of ``c_i`` *as a point fixed on its link* (the point
    changes between steps; within a step it moves with the link).  The
    paper's ``d_hat`` ("the unit vector of the distance between an obstacle and control
    point") is taken from the point towards the obstacle, ``n_i`` (the capsule's outward
    normal at ``c_i``, also the direction when the obstacle's centre is inside the capsule),
    so ``n_i^T J_ci qd`` is the point's approach velocity and a negative ``xdot_a`` demands
    a retreat — the sign of the authors' code.

    **Eq. (12)'s stepwise xdot_a**
    (:func:`~oacfw_plugins.controllers._shapes.ding_approach_velocity`): ``xdot_r = -0.2
    m/s`` below ``d_r = 0.17 m``, rising linearly to 0 at ``d_0l = 0.22``, 0 up to
    ``d_0u = 0.25``, rising linearly to ``xdot_a = 0.2 m/s`` at ``d_a = 0.30``; no row at or
    beyond ``d_a`` (a jump from 0.2 m/s to unrestricted, as published).

    **Eq. (13).**  ``grad_q d_i = -n_i^T J_ci`` analytically (the distance's derivative
    w.r.t. the robot point is ``-n_i``; envelope theorem for the closest point — the
    authors' code used finite differences of ``|o - c_i(q)|``, which agree where the
    closest point is unique; ``tests/test_ding.py`` checks it).  Weights
    ``w_i = v(d_i)/V_max`` from eq. (6) with ``rho = grad_rho = 0.4 m`` and ``alpha = 6``
    (Flacco's published shape, as the paper says it uses eq. 6; the row is homogeneous so
    ``V_max`` is irrelevant), so the region of surveillance is ``d_i < 0.4 m``.  One row
    ``-J_c qd <= 0``: the weighted sum of distances must not decrease.

    **Feasibility.**  A row with ``xdot_a < 0`` asks for a retreat the joints may not be able
    to produce.  (i) A point that cannot move along ``n_i`` at all — ``|n_i^T J_ci| < 1e-3``
    m per rad/s, e.g. the top of the shoulder capsule with the obstacle straight above, or
    a point on link 1 approached along its axis — gets no eq. (12) row (``0 <= -0.2`` would
    be infeasible, and a near-zero row with a negative bound demands near-full joint speeds
    for nothing; SRDO hits this case); it still enters eq. (13), whose row is likewise
    dropped if it is near zero.  (ii) Otherwise the right-hand side is raised to at most
    ``soften`` (0.5) of the fastest retreat the eq. (2) box allows
    (:func:`~oacfw_plugins.controllers._shapes.soften`).  (iii) If the QP still fails (rows
    that contradict each other, e.g. obstacles on opposite sides of the hand), it is solved
    once more with every retreat relaxed to a hold (``h = 0``), as the authors' code does
    (:mod:`~oacfw_plugins.controllers._relax`; status FALLBACK, counted); only if that fails
    too does the base class's safe stop ``qd = 0`` stand (``relax=False``: at once).

    **One point per obstacle, and switch hysteresis** (docs/fidelity.md, item 3).  Only
    one closest point per obstacle is constrained.  The paper's rule, and the authors' code
    (no memory, on skeleton segments), choose it afresh every step.  On capsules, which
    overlap at the joints, two parts are often almost equally close; the one not
    constrained in a step approaches and is the closest in the next, so with no memory
    (``switch_hysteresis=0``) the point alternates step by step: a numerical limit cycle
    the authors' skeleton distances do not have, and nearly all of the switches in DRDO
    (``cp_chatter`` against the genuine ``cp_switches``).  The default
    ``switch_hysteresis=0.01`` keeps an obstacle's point on its body part while that part
    is at most 1 cm farther than the nearest one: the chatter is gone, the genuine jumps
    stay, and so does the authors' behaviour (their point changes body only when another
    part is clearly closer).  The kinematic plant's DRDO self-collision of Ding rides on
    the chatter: it happens with ``switch_hysteresis=0`` only.

    **Distances** (``distance_geometry``, item 11): to the capsule surfaces (the robot's
    body, the paper's "closest point on the robot body"; default) or, as the authors' code,
    to the segments between joint origins (:mod:`oacfw.distance`): the thresholds of eq. (12)
    then sit 0.045-0.09 m (the capsule radius) closer to the surface.

    **Degenerate cases and time.**  Invisible obstacles (NaN) are ignored this step (no
    memory).  A closest point with a non-finite normal (cannot happen with coal's
    capsule-sphere distance, but guarded) gets no row.  Nothing is kept between steps.

    **Diagnostics.**  Slot ``i`` is obstacle ``i``'s closest point (link, position, distance
    always filled for visible obstacles); ``active``, direction ``-n_i`` and magnitude
    ``-h`` [m/s] (``-xdot_a`` after the feasibility guard) when its eq. (12) row is in the
    QP.  :attr:`distance_gradient` holds
    this step's ``J_c`` of eq. (13), shape (7,) (zero when no obstacle is within
    ``grad_rho``), :attr:`weights` the ``w_i``.
    """

    name = "ding"
    Params: ClassVar[type[DingParams]] = DingParams

    def __init__(self, params: DingParams, robot, dt: float):
        super().__init__(params, robot, dt)
        p = params
        self._steps = (float(p.d_r), float(p.d_0l), float(p.d_0u), float(p.d_a),
                       float(p.xdot_r), float(p.xdot_a))
        self._grad = bool(p.gradient)
        self._grho, self._galpha = float(p.grad_rho), float(p.grad_alpha)
        self._soften = float(p.soften)
        self._relax = bool(p.relax)
        # [m] distances below which a point enters eq. (12) or (13): its normal is needed
        self._reach = max(float(p.d_a), float(p.grad_rho)) if p.gradient else float(p.d_a)

    def max_rows(self, n_obstacles: int) -> int:
        return n_obstacles + (1 if n_obstacles else 0)

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        super().reset(state, obstacles)
        self._n = obstacles.count
        self._grad_list: list | None = None  # J_c of eq. (13) this step (None: zero)
        self._w_list: list | None = None  # the w_i (None: all zero)

    @property
    def distance_gradient(self) -> np.ndarray:
        """``J_c`` of eq. (13) at the last step, shape (7,) (zero when no obstacle is
        within ``grad_rho``)."""
        return np.array(self._grad_list or [0.0] * 7)

    @property
    def weights(self) -> np.ndarray:
        """The eq. (13) weights ``w_i`` of the last step, shape (N,) [1]."""
        return np.array(self._w_list or [0.0] * self._n)

    def avoid(self, ctx: QPContext) -> None:
        # 1 kHz, ~1 us per numpy call here: plain floats and lists, few numpy calls
        self._grad_list = self._w_list = None
        obs = ctx.obstacles
        n = obs.count
        if n == 0:
            return
        use = usable(obs.visible.tolist(), obs.position.tolist())
        if not use:
            return
        dist, pts, nrm, links, seen = self._closest(obs.position, obs.radius.tolist(),
                                                             use, self._reach)
        if not seen:
            return
        report(ctx.control_points, use, seen, dist, pts, links, n)
        steps, grho, galpha, use_grad = self._steps, self._grho, self._galpha, self._grad
        act, xas, ws = [], [], []  # act: positions in ``use`` of the points that enter G
        for k in seen:
            d = dist[k]
            xa = ding_approach_velocity(d, *steps)
            w = repulsion(d, 1.0, grho, galpha) if use_grad else 0.0  # eq. (13) weight
            if (xa == xa or w > 0.0) and math.isfinite(sum(nrm[k])):
                act.append(k)
                xas.append(xa)
                ws.append(w)
        if not act:
            return
        G = point_rows(self._jac, [links[k] for k in act], [pts[k] for k in act],
                       [nrm[k] for k in act])
        rows, hs, slots, normals = self._restriction_rows(ctx, act, xas, G, use, nrm)
        wl = [0.0] * n
        for k, w in zip(act, ws):
            wl[use[k]] = w
        self._w_list = wl
        wmax = max(ws)
        if wmax > 0.0:  # eq. (13): J_c = sum_i w_i grad_q d_i, with grad_q d_i = -n_i^T J_ci
            grad = [sum(w * g[j] for w, g in zip(ws, G)) for j in range(7)]  # sum w_i n_i^T J_ci
            self._grad_list = [-a for a in grad]  # J_c
            if sq_norm(grad) >= G_MIN2 * wmax * wmax:
                rows.append(grad)  # -J_c qd <= 0: the weighted distances may not decrease
                hs.append(0.0)
                slots.append(-1)
                normals.append(_NO_NORMAL)
        self._write_rows(ctx, rows, hs, slots, normals)


_NO_NORMAL = (0.0, 0.0, 0.0)


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Ding)
