"""oacfw's reference OAC: the controller the paper's three conclusions call for."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field, model_validator

import oacfw
from oacfw.controller import QPContext, QPControllerParams
from oacfw.qp import REDUNDANT_MARGIN, box_max, box_redundant
from oacfw.types import ControlOutput, Obstacles, RobotState, SolveStatus, TaskReference
from oacfw.distance import SelfPairs
from oacfw_plugins.controllers._pairs import PairController, pair_rows
from oacfw_plugins.controllers._shapes import G_MIN2


_USABLE = (SolveStatus.SOLVED, SolveStatus.FALLBACK)
#: [rad/s] a joint's box narrower than this is a fixed joint (lb = ub); far below what a
#: command resolves (the solver's tolerance is 1e-9 rad/s)
FIXED_WIDTH = 1e-9


def smoothstep(x: float) -> float:
    """``S(x) = 3x^2 - 2x^3`` on ``[0, 1]``, 0 below, 1 above: C1, so nothing blended with it
    ever switches on or off with a jump.  The clip is numpy's rule, ``min(max(x, 0), 1)``,
    so it equals ``np.clip``'s to the bit."""
    x = x if x > 0.0 else 0.0
    x = x if x < 1.0 else 1.0
    return x * x * (3.0 - 2.0 * x)


def motion_bounds(u: float, a: float, q: float, dt: float, A: float, Jm: float, V: float,
                  b: float, q_lower: float, q_upper: float) -> tuple[float, float]:
    """R4 for one joint: the bounds ``(u + a_lo dt, u + a_hi dt)`` [rad/s] on its command.

    ``u`` the previous command [rad/s], ``a`` its finite-difference acceleration [rad/s^2],
    ``q`` the position [rad], ``dt`` [s], ``A``, ``Jm`` the acceleration [rad/s^2] and jerk
    [rad/s^3] limits used, ``V`` the velocity ceiling [rad/s], ``b`` the braking
    deceleration [rad/s^2], ``q_lower``, ``q_upper`` the position limits [rad] (formulas:
    :class:`OacfwRef`, "Motion limits"; each line's comment is its formula).

    Scalar code with conditional expressions for ``max``/``min``: seven joints cost less
    than the twenty numpy calls of the same formulas on 7-vectors, and a conditional
    expression costs a fraction of a call of the ``max``/``min`` builtins (1.2 against
    4.3-5.9 us per joint, AMD EPYC).  ``tests/test_oacfw_ref.py`` holds it equal to the
    vector formulas to the bit: each ``max(x, y)`` is written ``y if y > x else x`` and each
    ``min(x, y)`` ``y if y < x else x``, the builtins' own rule (the first argument unless
    the second is larger, or smaller), so signed zeros and NaN come out as they would.
    """
    lo, hi = a - Jm * dt, a + Jm * dt
    j_lo = lo if lo > -A else -A  # max(-A, a - Jm dt): |acceleration|, |jerk|
    j_hi = hi if hi < A else A  # min(A, a + Jm dt)
    # braking ceilings before the position limits, and the rate at which they fall
    gap_hi, gap_lo = q_upper - q - 1e-3, q - q_lower - 1e-3
    vb_hi = math.sqrt(2.0 * b * (0.0 if 0.0 > gap_hi else gap_hi))  # sqrt(2 b max(gap, 0))
    vb_lo = math.sqrt(2.0 * b * (0.0 if 0.0 > gap_lo else gap_lo))
    fall_hi = b * (0.0 if 0.0 > u else u) / (1e-9 if 1e-9 > vb_hi else vb_hi)  # b u+ / Vb
    fall_lo = b * (0.0 if 0.0 > -u else -u) / (1e-9 if 1e-9 > vb_lo else vb_lo)
    fall_hi = A if A < fall_hi else fall_hi  # min(., A)
    fall_lo = A if A < fall_lo else fall_lo
    e_v, e_b = V - u, vb_hi - u  # c_hi = min(sqrt(2 Jm (V - u)+), sqrt(2 Jm (Vb - u)+) - fall)
    c_v = math.sqrt(2.0 * Jm * (0.0 if 0.0 > e_v else e_v))
    c_b = math.sqrt(2.0 * Jm * (0.0 if 0.0 > e_b else e_b)) - fall_hi
    c_hi = c_b if c_b < c_v else c_v
    e_v, e_b = V + u, vb_lo + u  # c_lo: the mirror image, a max
    c_v = -math.sqrt(2.0 * Jm * (0.0 if 0.0 > e_v else e_v))
    c_b = -math.sqrt(2.0 * Jm * (0.0 if 0.0 > e_b else e_b)) + fall_lo
    c_lo = c_b if c_b > c_v else c_v
    x = j_lo if j_lo > c_hi else c_hi  # a_hi = min(max(c_hi, j_lo), j_hi): the jerk box wins
    a_hi = j_hi if j_hi < x else x
    x = j_lo if j_lo > c_lo else c_lo  # a_lo = min(max(c_lo, j_lo), a_hi)
    a_lo = a_hi if a_hi < x else x
    return u + a_lo * dt, u + a_hi * dt


def pair_terms(d: float, r: float, along: float, k: tuple[float, ...]
               ) -> tuple[float, float, float, bool]:
    """R2 and R3 of one pair, in floats: ``(w, h_soft, b_hard, hard)``.

    ``d`` the pair's distance [m], ``r`` its reach along the normal [m/s per rad/s],
    ``along`` ``n . v_o`` [m/s]; ``k`` the parameters ``(d_avoid, d_full, d_hold, d_hard,
    d_safe, gamma, weight, reach_min, reach_full, qd_budget, v_retreat)`` (SI).  Returns
    the soft row's weight ``w`` (a row when ``w > 0``) and bound ``h_soft = n . v_o - v``
    [m/s], the hard row's bound ``b_hard = gamma (d - d_safe) + n . v_o`` [m/s] and whether
    it has one (formulas: :class:`OacfwRef`).  A step computes this only for its pairs
    closer than ``max(d_avoid, d_hard)``, a few, where a dozen numpy calls on every pair
    cost more; equal to the vector formulas to the bit (``tests/test_oacfw_ref.py``:
    ``min``/``clip`` as conditional expressions, the products in the same order).
    """
    d_avoid, d_full, d_hold, d_hard, d_safe, gamma, weight, reach_min, reach_full, \
        qd_budget, v_retreat = k
    beta = smoothstep((d_avoid - d) / (d_avoid - d_full))  # blend-in
    chi = smoothstep((r - reach_min) / (reach_full - reach_min))  # can comply
    w = weight * beta * chi
    if v_retreat:
        c = qd_budget * r / v_retreat
        capable = c if c < 1.0 else 1.0  # min(1, qd_budget r / v_retreat)
    else:
        capable = 0.0 * r
    x = (d_hold - d) / (d_hold - d_full)
    v = capable * v_retreat * (x if x < 1.0 else 1.0)  # retreat asked
    return w, along - v, gamma * (d - d_safe) + along, d < d_hard and r >= reach_min


class OacfwRefParams(QPControllerParams):
    """Priorities (hard safety rows, weighted soft avoidance, main task) and the command
    stream's limits.  The main task is eq. 3 with eq. 11's damping (shared)."""

    d_safe: float = Field(0.02, ge=0.0, le=1.0, description="hard barrier distance: "
                          "h = d - d_safe (priority 1) [m]")
    gamma: float = Field(5.0, gt=0.0, le=1e3, description="gain of the hard barrier rows, "
                         "d_dot >= -gamma (d - d_safe) [1/s]")
    d_hard: float = Field(0.2, gt=0.0, le=5.0, description="pairs closer than this get a "
                          "hard barrier row [m]")
    d_avoid: float = Field(0.2, gt=0.0, le=5.0, description="soft avoidance blends in below "
                           "this distance (weight 0 here) [m]")
    d_full: float = Field(0.05, ge=0.0, le=5.0, description="soft avoidance has its full "
                          "weight and retreat speed at and below this distance [m]")
    d_hold: float = Field(0.1, gt=0.0, le=5.0, description="distance a soft row holds: it "
                          "asks for a retreat below it and allows an approach above it [m]")
    v_retreat: float = Field(0.25, ge=0.0, le=2.0, description="retreat speed asked at "
                             "d_full and below of a point that can produce it [m/s]")
    qd_budget: float = Field(1.0, gt=0.0, le=5.0, description="joint-speed norm a point's "
                             "retreat may ask for: the retreat asked is at most "
                             "qd_budget x reach along the normal [rad/s]")
    weight: float = Field(100.0, gt=0.0, le=1e6, description="weight W of a fully engaged "
                          "soft avoidance row's squared slack, relative to the task's "
                          "squared velocity error [1]")
    reach_min: float = Field(0.02, ge=0.0, le=2.0, description="a point whose reach along "
                             "its normal is below this cannot comply: no row at all "
                             "[m/s per rad/s]")
    reach_full: float = Field(0.1, gt=0.0, le=2.0, description="reach along the normal at "
                              "and above which a point's soft row has its full weight "
                              "[m/s per rad/s]")
    limit_fraction: float = Field(0.9, gt=0.0, le=1.0, description="fraction of libfranka's "
                                  "joint acceleration and jerk limits the commands use [1]")
    brake_fraction: float = Field(0.5, gt=0.0, le=1.0, description="fraction of the "
                                  "acceleration limit assumed for braking before a joint "
                                  "position limit [1]")
    self_collision: bool = Field(True, description="hard barrier rows between the robot's "
                                 "own capsules (the SRDF-filtered pairs) as well")
    d_self: float = Field(0.1, gt=0.0, le=1.0, description="self pairs closer than this "
                          "(capsule distance) get a hard barrier row [m]")
    d_self_safe: float = Field(0.01, ge=0.0, le=0.5, description="barrier distance of the "
                               "self pairs' capsules [m]")
    posture_weight: float = Field(0.0, ge=0.0, le=1.0, description="weight k of the "
                                  "posture term k/2 |qd_post - qd|^2 (eq. 14's form) [1]")
    posture_gain: float = Field(1.0, ge=0.0, le=100.0, description="qd_post = gain (q_0 - q), "
                                "q_0 the configuration at reset [1/s]")
    hard_weight: float = Field(1e4, gt=0.0, le=1e9, description="weight the hard rows get "
                               "when they cannot all be met within the acceleration box [1]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.d_full < self.d_hold <= self.d_avoid:
            raise ValueError(f"need d_full < d_hold <= d_avoid [m], got {self.d_full}, "
                             f"{self.d_hold}, {self.d_avoid}")
        if not self.reach_min < self.reach_full:
            raise ValueError(f"need reach_min < reach_full [m/s per rad/s], got "
                             f"{self.reach_min}, {self.reach_full}")
        return self


class OacfwRef(PairController):
    r"""Reference OAC: continuous control points, kinematics-aware weights, priorities, and a
    command stream within libfranka's acceleration and jerk limits.

    It answers the paper's three conclusions (section VI): OACs (1) ignore kinematic
    information such as manipulability, (2) set discontinuous virtual constraints, (3) use
    unweighted constraints.  One QP per step over ``x = (qd, s)``::

        min 1/2 |xd - J qd|^2 + mu/2 |qd|^2 + k/2 |qd_post - qd|^2 + sum_k w_k/2 s_k^2    (R1)
        s.t. n_k^T J_k qd <= gamma (d_k - d_safe) + n_k . v_o     d_k < d_hard, r_k >= r_min  (R2: hard)
             n_k^T J_k qd <= n_k . v_o - v_k + s_k,  s_k >= 0     w_k > 0                     (R3: soft)
             lb <= qd <= ub                                        (R4: eq. 2 ∩ motion limits)

    R1 is the main task of eqs. 3 and 11, optionally with a posture term of eq. 14's form,
    ``qd_post = posture_gain (q_0 - q)`` towards the configuration at reset (``k =
    posture_weight``, default 0: off).  Measured on the kinematic plant: without the self
    barrier, the soft rows' null-space motion folds link 5 into link 2 in DRDO (t ~ 9 s);
    ``posture_weight=0.01`` alone avoids that but raises the DRDO tracking error (RMS
    0.048 m), ``1e-3`` with the self barrier gives 0.008 m in DRDO but 0.0015 m in SRDO
    (0 without); the self barrier alone (default) 0.012 m and 0.

    **Control points (conclusion 2).**  Pair ``k`` is (obstacle, capsule) for every capsule
    but the base's: the capsule's closest point ``p_k`` to the obstacle, distance ``d_k``,
    normal ``n_k`` towards the obstacle, ``J_k`` the point's Jacobian
    (:class:`~oacfw_plugins.controllers._pairs.PairController`).  Each pair keeps its own
    slot for the whole episode, so no control point ever changes link, and ``p_k`` (a
    projection onto a convex capsule) moves continuously.  Soft rows are blended in with
    ``beta_k = S((d_avoid - d_k)/(d_avoid - d_full))`` (:func:`smoothstep`, C1): weight and
    retreat demand are 0 where a pair enters, so nothing switches with a jump.

    **Kinematics (conclusion 1).**  ``r_k = |J_k^T n_k|`` is the point's reach along the
    avoidance direction: the largest speed along ``n_k`` per unit joint-speed norm, the
    radius of its manipulability ellipsoid ``J_k J_k^T`` (eq. 18) along ``n_k``, i.e. the
    quantity eq. 19 measures when it projects a repulsion onto the ellipsoid's weakest axis.
    The soft row's retreat demand is the damper-like profile
    ``v_k = c_k v_retreat min(1, (d_hold - d_k)/(d_hold - d_full))`` -- a retreat below
    ``d_hold``, an allowed approach (``v_k < 0``) above it, so a held pair settles at
    ``d_hold`` instead of being pushed out to ``d_avoid`` -- scaled by the point's
    capability ``c_k = min(1, qd_budget r_k / v_retreat)`` (never more than the point can
    produce with ``qd_budget`` rad/s of joint speed), and its weight
    ``w_k = W beta_k chi_k`` with ``chi_k = S((r_k - r_min)/(r_full - r_min))``: points that
    can move away are used first, points that can hardly move along ``n_k`` -- the proximal
    links: every point on links 1-3 has a rank-2 Jacobian, the shoulder capsule's top none
    at all -- are faded out, and below ``r_min`` get no row, hard or soft (they cannot
    comply; section V-B's "no restrictions near the base").

    **Priorities (conclusion 3).**  R2 is a hard control-barrier row (Ames et al. 2019,
    ``h = d - d_safe``, ``h_dot >= -gamma h``, with the obstacle's velocity along ``n_k`` as
    ``dh/dt``) -- and the same barrier between the robot's own capsules (the pairs the
    Panda's SRDF leaves, :class:`oacfw.distance.SelfPairs`, capsule distance below
    ``d_self``: ``n^T (J_a - J_b) qd <= gamma (d - d_self_safe)``), since keeping clear of
    an obstacle must not fold the arm into itself; R3 is soft, one slack per pair, weighted by ``w_k``; R1 is the main task,
    which yields to R3 in proportion to ``w_k``.  If R2 cannot be met inside R4 (an
    obstacle faster than the arm may accelerate away) the step is re-solved with R2 as soft
    rows of weight ``hard_weight`` (status FALLBACK, counted by the runner): the motion
    limits are never given up for it.  Should even that solve fail, the command keeps the
    previous acceleration, clipped to R4 and eq. (2) (instead of the base class's stop
    ``qd = 0``, which the acceleration limit forbids); the step keeps its failing status.

    **Motion limits (R4, by construction).**  libfranka rejects a joint-velocity command
    stream whose finite-difference acceleration or jerk exceeds its limits
    (:data:`oacfw.robot.QDD_MAX`, :data:`oacfw.robot.JERK_MAX`, from the Franka "Robot and
    interface specifications" page).  With ``u`` the previous command, ``a`` the previous
    finite-difference acceleration, ``A = f QDD_MAX``, ``Jm = f JERK_MAX`` (``f =
    limit_fraction``), ``dt`` the period::

        [j_lo, j_hi] = [max(-A, a - Jm dt), min(A, a + Jm dt)]           (acceleration, jerk)
        a_hi = clip(min(sqrt(2 Jm (V - u)), sqrt(2 Jm (Vb - u)) - min(b u+/Vb, A)), j_lo, j_hi)
        a_lo = the mirror image (lower position limit), clipped to [j_lo, a_hi]
        u + a_lo dt <= qd <= u + a_hi dt,      V = qd_max - A^2/(2 Jm)

    so the acceleration and jerk of the commands stay within ``A`` and ``Jm``, and the
    acceleration can always be ramped (at ``Jm``) to what the ceiling needs before the
    velocity reaches it.  Two ceilings: the velocity limit ``V`` (constant), and near a
    joint position limit the braking ceiling ``Vb = sqrt(2 b (q_max - q - 1e-3))`` with
    ``b = brake_fraction A``, which keeps the joint able to stop and falls at ``b u/Vb``
    as the joint approaches its limit (hence that term: the gap ``Vb - u`` closes at
    ``a + b u/Vb``).  Both always apply, so no bound switches.  Where the jerk box and a
    ceiling disagree the jerk box wins; eq. (2) wins over everything (the base
    class clips to it), so the commands always stay inside eq. (2).  The previous command is
    this controller's own (``reset``: the measured velocity, acceleration 0).

    **Rows that cannot act.**  A row of R2 or R3 that every command inside this step's
    box (R4 ∩ eq. 2) satisfies, ``max_box n_k^T J_k qd <= bound - 1e-9``
    (:func:`oacfw.qp.box_redundant`), changes neither the feasible set nor the cost (its
    slack is 0 for every such command), so the QP is solved without it: R4's box is only
    ``2 A dt`` wide (0.027 rad/s per joint at 1 kHz), and most pairs' rows are of that kind.
    Their diagnostics are those of a row that acts.  A step whose pairs are all at or
    beyond ``max(d_avoid, d_hard)`` (weight 0, no barrier) computes no row terms at all.

    **Diagnostics.**  Every pair's slot is filled (link, point, distance, obstacle);
    ``active`` where R2 or R3 acts, direction ``-n_k``, magnitude the retreat speed asked
    (``v_k - n_k . v_o`` for R3, else ``-(gamma h_k + n_k . v_o)``) [m/s].
    """

    name = "oacfw_ref"
    Params: ClassVar[type[OacfwRefParams]] = OacfwRefParams
    motion_limited = True  # R4 applies with and without obstacles
    #: leave out of the QP the rows that cannot act ("Rows that cannot act"); off only to
    #: check that leaving them out changes no command (``tests/test_oacfw_ref.py``)
    prune: ClassVar[bool] = True

    def __init__(self, params: OacfwRefParams, robot, dt: float):
        super().__init__(params, robot, dt)
        p = params
        f = float(p.limit_fraction)
        self._A, self._Jm = f * robot.qdd_max, f * robot.jerk_max
        self._V = robot.qd_max - self._A ** 2 / (2.0 * self._Jm)
        self._brake = float(p.brake_fraction) * self._A
        #: per joint (A, Jm, V, b, q_lower, q_upper) for :func:`motion_bounds`
        self._limits = list(zip(self._A.tolist(), self._Jm.tolist(), self._V.tolist(),
                                self._brake.tolist(), robot.q_lower.tolist(),
                                robot.q_upper.tolist()))
        # pairs at or beyond this get no row: beta = 0 (no soft row), d >= d_hard (no hard)
        self.row_cut = max(float(p.d_avoid), float(p.d_hard))
        #: the parameters of :func:`pair_terms`, as floats
        self._terms = tuple(float(getattr(p, n)) for n in (
            "d_avoid", "d_full", "d_hold", "d_hard", "d_safe", "gamma", "weight", "reach_min",
            "reach_full", "qd_budget", "v_retreat"))
        self._self = SelfPairs(robot) if p.self_collision else None
        self._n_self = 0 if self._self is None else len(self._self.links)

    def max_rows(self, n_obstacles: int) -> int:
        return n_obstacles * self.n_capsules + self._n_self

    def max_soft_rows(self, n_obstacles: int) -> int:
        return 2 * n_obstacles * self.n_capsules + self._n_self  # R3, and R2 gone soft

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        super().reset(state, obstacles)
        self._u = np.array(state.qd, float)  # previous command [rad/s]
        self._a = np.zeros(7)  # previous finite-difference acceleration [rad/s^2]
        self._q0 = np.array(state.q, float)  # the posture term's configuration [rad]

    def step(self, state: RobotState, obstacles: Obstacles,
             reference: TaskReference) -> ControlOutput:
        out = super().step(state, obstacles, reference)
        if out.diagnostics.status not in _USABLE:  # last resort: keep the acceleration
            ctx = self.ctx  # (inside R4 and eq. 2; the failing status stays, and counts)
            out.qd[:] = np.clip(self._u + self._a * self.dt, ctx.lb, ctx.ub)
        self._a = (out.qd - self._u) / self.dt
        self._u = out.qd.copy()
        return out

    def motion_box(self, q: np.ndarray, lb: list[float], ub: list[float]
                   ) -> tuple[list[float], list[float]]:
        """This step's box R4 ∩ eq. (2) [rad/s], 7 floats each: :func:`motion_bounds` per
        joint intersected with eq. (2)'s ``lb``, ``ub``.  A joint whose box is narrower than
        :data:`FIXED_WIDTH` is fixed at its upper bound (PIQP converges on ``lb = ub`` but
        did not within 100 iterations on a width of 1.4e-11 rad/s, DRDO t = 6.965 s)."""
        dt, lo, hi = self.dt, [], []
        for u, a, qi, lim, l2, u2 in zip(self._u.tolist(), self._a.tolist(), q.tolist(),
                                         self._limits, lb, ub):
            u_lo, u_hi = motion_bounds(u, a, qi, dt, *lim)
            u_lo = u_lo if u_lo > l2 else l2  # max(l2, u_lo), min(u2, u_hi): eq. (2)
            u_hi = u_hi if u_hi < u2 else u2
            lo.append(u_hi if u_hi - u_lo < FIXED_WIDTH else u_lo)
            hi.append(u_hi)
        return lo, hi

    def avoid(self, ctx: QPContext) -> None:
        p = self.params
        if p.posture_weight > 0.0:  # R1's posture term: the null space returns to q_0
            ctx.k = p.posture_weight
            np.subtract(self._q0, ctx.state.q, out=ctx.qd_mid)
            ctx.qd_mid *= p.posture_gain
        ctx.bounds[:] = self.motion_box(ctx.state.q, ctx.lb.tolist(), ctx.ub.tolist())  # R4
        if self._self is not None:
            self.self_rows(ctx)
        t = self.row_pairs(ctx)  # None: no pair within d_avoid or d_hard, no R2/R3 row
        if t is None:
            return
        # R2 and R3 of the pairs that may have a row (closer than max(d_avoid, d_hard))
        near = np.flatnonzero(t.distance < self.row_cut)
        rows = t.row[near]
        # a row every command inside R4 meets cannot act: the QP is solved without it
        # (oacfw.qp.box_redundant's test, top <= bound - REDUNDANT_MARGIN, per pair)
        top = box_max(rows, ctx.lb, ctx.ub).tolist()
        d, r, along = t.distance.tolist(), t.reach.tolist(), t.along.tolist()
        act, magnitude, hard, b_hard, soft, h_soft, w_soft = [], [], [], [], [], [], []
        for j, i in enumerate(near.tolist()):
            w, h_s, b_h, is_hard = pair_terms(d[i], r[i], along[i], self._terms)
            if w > 0.0 or is_hard:
                act.append(i)
                magnitude.append(-h_s if w > 0.0 else -b_h)
            if is_hard and not (self.prune and top[j] <= b_h - REDUNDANT_MARGIN):
                hard.append(j)
                b_hard.append(b_h)
            if w > 0.0 and not (self.prune and top[j] <= h_s - REDUNDANT_MARGIN):
                soft.append(j)
                h_soft.append(h_s)
                w_soft.append(w)
        if act:
            self.mark(ctx, t, act, magnitude)
        if hard:
            ctx.add_rows(rows[hard], b_hard)
        if soft:
            ctx.add_soft_rows(rows[soft], h_soft, w_soft)

    def self_rows(self, ctx: QPContext) -> None:
        """R2 between the robot's own capsules: for each SRDF pair (a, b) closer than
        ``d_self``, ``n^T (J_a - J_b) qd <= gamma (d - d_self_safe)`` (``n`` from a to b,
        ``d_dot = n^T (J_b - J_a) qd``): the same barrier as against an obstacle."""
        p, sp = self.params, self._self
        sd = sp.compute()
        near = sd.distance < p.d_self
        if not near.any():
            return
        jac, links, n = self._jac, sp.links[near], sd.normal[near]
        rows = pair_rows(jac, links[:, 0], sd.point_a[near], n) - pair_rows(
            jac, links[:, 1], sd.point_b[near], n)
        b = p.gamma * (sd.distance[near] - p.d_self_safe)
        movable = np.vecdot(rows, rows) >= G_MIN2  # (same-body pairs: 0)
        if self.prune:  # (a row that cannot act)
            movable &= ~box_redundant(box_max(rows, ctx.lb, ctx.ub), b)
        ctx.add_rows(rows[movable], b[movable])

    def recover(self, ctx: QPContext, H: np.ndarray, c: np.ndarray):
        """R2 could not be met inside R4: solve again with R2 as heavy soft rows."""
        m = ctx.n_rows
        if m == 0 or not self.qp_soft:
            return None
        ctx.add_soft_rows(ctx.G[:m], ctx.h[:m], self.params.hard_weight)
        ctx.n_rows = 0
        return self.solve_soft(H, c, 0)


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(OacfwRef)
