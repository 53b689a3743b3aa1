"""The Controller interface, and the QP controller base class shared by eqs. (1)-(17).

A third-party controller subclasses :class:`Controller` (any control law) or, for the
QP family of the paper, :class:`QPController`, which implements the shared main task of
eq. (3) (+ eq. (11) damping, + eq. (14)'s mid-joint term), the eq. (2) bounds, the solve,
the fallback and the diagnostics once; a subclass only writes its avoidance terms in
:meth:`QPController.avoid`.  Besides hard rows (``G qd <= h``) a subclass may add *soft*
rows, each with its own slack variable and weight (:meth:`QPContext.add_soft_row`).
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from pydantic import Field

from oacfw._lazy import lazy_import
from oacfw.params import PluginParams, check_constructor
from oacfw.model.qp import QP, QPSolution
from oacfw.model.robot import RobotModel, manipulability
from oacfw.types import (ControlOutput, ControlPoints, Diagnostics, Obstacles, RobotState,
                         SolveStatus, TaskReference)

pin = lazy_import("pinocchio")


#: duality-gap tolerances (absolute, relative) of the QP with slacks: its objective carries
#: the soft rows' weights (up to ~1e4 x the task's, R2 gone soft), so the task QP's 1e-14
#: absolute alone is below round-off there (PIQP hit its iteration cap on such problems);
#: with a relative 1e-14 as well, recorded oacfw_ref problems of DRDO, pick_place and
#: crossing (and the same with the slack weights x100 and x1e4) solve in 10 iterations
#: (p50; at most 15, 23, 33) to 1.6e-5 rad/s of a 1e-15-gap reference at the worst
SOFT_EPS_GAP = (1e-14, 1e-14)


class Controller(ABC):
    """An object-aware controller: state + obstacles + task -> joint velocity command.

    Subclasses set the class attributes ``name`` (the registry name, ``+controller=<name>``)
    and ``Params`` (a :class:`~oacfw.params.PluginParams` model), and implement
    :meth:`step`.  The constructor receives validated parameters.

    Args:
        params: validated instance of ``Params``.
        robot: a robot model owned by this controller (its ``Data`` is not shared).
        dt: control period [s].
    """

    name: ClassVar[str]
    Params: ClassVar[type[PluginParams]] = PluginParams

    def __init__(self, params: PluginParams, robot: RobotModel, dt: float):
        check_constructor(self, params, dt)
        self.params, self.robot, self.dt = params, robot, float(dt)

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        """Start an episode.  ``obstacles.count`` is fixed for the whole episode."""

    @property
    def max_control_points(self) -> int:
        """Number of control-point slots K in the diagnostics (valid after reset)."""
        return 0

    @property
    def provenance(self) -> dict:
        """What this instance reports about itself for ``result.json`` (JSON values; valid
        after reset), e.g. a remote controller's client name and version; default ``{}``."""
        return {}

    def close(self) -> None:
        """Release what the controller holds beyond memory (a process, a connection); the
        runner calls it once at the end of every episode, failed ones included."""

    @abstractmethod
    def step(self, state: RobotState, obstacles: Obstacles,
             reference: TaskReference) -> ControlOutput:
        """Compute the joint velocity command for this control period."""


class QPControllerParams(PluginParams):
    """Main-task parameters shared by the QP controllers (eqs. 3, 11)."""

    mu: float | None = Field(
        None, ge=0.0, description="constant damping mu of eq. 11 [1]; None = "
        "manipulability-based mu = lambda0 (1 - w/w0)^2 for w < w0, else 0")
    lambda0: float = Field(0.1, ge=0.0, description="maximum manipulability damping [1]")
    w0: float = Field(1e-3, gt=0.0, description="manipulability below which damping starts [1]")
    regularization: float = Field(
        1e-6, ge=0.0, description="Tikhonov term added to H so the QP is strictly convex [1]")


class QPContext:
    """Per-step workspace handed to :meth:`QPController.avoid`.

    Everything is preallocated at reset.  ``avoid`` may change ``xd``, ``mu``, ``k``,
    ``qd_mid``, tighten ``lb``/``ub``, add rows with :meth:`add_row`, and fill
    ``control_points``.

    Attributes:
        state, obstacles, reference: this step's inputs.
        robot: the controller's model, already updated at ``state.q``.
        J: EE task Jacobian, shape (m, 7) (m = 3 or 6, from ``reference.space``).
        xd: desired task velocity of eq. (3), shape (m,) [m/s, rad/s].
        mu: damping of eq. (11) [1], from the manipulability rule unless set.
        w: EE manipulability sqrt(det(J J^T)) at this step [1].
        k: mid-joint gain of eq. (14) [1]; 0 unless the controller sets it.
        qd_mid: desired mid-joint velocity of eq. (14), shape (7,) [rad/s]; only read
            when ``k`` is non-zero (set both together).
        lb, ub: joint velocity bounds, initialised to eq. (2), shape (7,) [rad/s]; views of
            ``bounds`` (2, 7): modify them in place (``ctx.ub[i] = ...``), never rebind.
        G, h: inequality rows ``G[:n_rows] qd <= h[:n_rows]``.
        Gs, hs, ws: soft rows ``Gs[j] qd <= hs[j] + s_j``, ``s_j >= 0``, each adding
            ``ws[j]/2 s_j^2`` to the objective (``j < n_soft``; see :meth:`add_soft_row`).
        control_points: diagnostics buffers (cleared every step).
        dt: control period [s].
    """

    def __init__(self, robot: RobotModel, qp: QP, n_points: int, dt: float,
                 max_soft: int = 0):
        self.robot, self.dt = robot, dt
        self.Gs, self.hs, self.ws = np.zeros((max_soft, 7)), np.zeros(max_soft), np.ones(max_soft)
        self.max_soft, self.n_soft = max_soft, 0
        self.bounds = np.zeros((2, 7))
        self.lb, self.ub = self.bounds[0], self.bounds[1]  # views: tighten them in place
        self.G, self.h = qp.G, qp.h  # rows are written straight into the solver's buffers
        self.max_rows = qp.max_rows
        self.n_rows = 0
        self.qd_mid = np.zeros(7)
        self.control_points = ControlPoints.allocate(n_points)
        self.mu = self.k = self.w = 0.0

    def add_row(self, g: np.ndarray, h: float) -> None:
        """Add the row ``g . qd <= h`` (g shape (7,), h [m/s])."""
        if self.n_rows >= self.max_rows:
            raise IndexError(f"more than max_rows={self.max_rows} rows added; "
                             "raise the controller's max_rows()")
        self.G[self.n_rows] = g
        self.h[self.n_rows] = h
        self.n_rows += 1

    def add_rows(self, G: np.ndarray, h: np.ndarray) -> None:
        """Add the rows ``G[i] . qd <= h[i]`` (G shape (r, 7), h (r,)) in one write."""
        r, n = G.shape[0], self.n_rows
        if n + r > self.max_rows:
            raise IndexError(f"more than max_rows={self.max_rows} rows added; "
                             "raise the controller's max_rows()")
        self.G[n:n + r], self.h[n:n + r] = G, h
        self.n_rows += r

    def add_soft_rows(self, G: np.ndarray, h: np.ndarray, weight: np.ndarray | float) -> None:
        """:meth:`add_soft_row` for the rows of ``G`` (r, 7), ``h`` (r,), ``weight``."""
        r, n = G.shape[0], self.n_soft
        if n + r > self.max_soft:
            raise IndexError(f"more than max_soft={self.max_soft} soft rows added; "
                             "raise the controller's max_soft_rows()")
        self.Gs[n:n + r], self.hs[n:n + r], self.ws[n:n + r] = G, h, weight
        self.n_soft += r

    def add_soft_row(self, g: np.ndarray, h: float, weight: float) -> None:
        """Add the soft row ``g . qd <= h + s``, ``s >= 0``, costing ``weight/2 s^2``.

        Args:
            g: shape (7,) [m/s per rad/s]; h: [m/s]; weight: > 0 [1/(m/s)^2 relative to
                the task's 1/2 |xd - J qd|^2].
        """
        if self.n_soft >= self.max_soft:
            raise IndexError(f"more than max_soft={self.max_soft} soft rows added; "
                             "raise the controller's max_soft_rows()")
        j = self.n_soft
        self.Gs[j], self.hs[j], self.ws[j] = g, h, weight
        self.n_soft += 1


class QPController(Controller):
    """Base of the paper's QP controllers: eq. (1) with eq. (2) bounds and eq. (3) task.

    Objective assembled after :meth:`avoid` (eqs. 3, 11, 14)::

        H = J^T J + (mu + k + regularization) I,   c = -J^T xd - k qd_mid

    If the solve fails (infeasible, iteration cap, numerical trouble) :meth:`recover` may
    supply another solution (reported as FALLBACK); otherwise the command is the documented
    fallback, a safe stop ``qd = 0`` (always inside eq. 2), and the step's diagnostics carry
    the failing status.  The runner counts both as ``qp_fallbacks``.  The solution is clipped
    to ``[lb, ub]`` to remove the interior-point tolerance, so eq. (2) holds exactly.
    """

    Params: ClassVar[type[PluginParams]] = QPControllerParams
    #: True if :meth:`avoid` tightens ``lb``/``ub`` also without obstacles (e.g. limits on
    #: the command's acceleration and jerk); without obstacles the command is then the main
    #: task within those bounds, which is what ``oacfw.testing`` compares it with
    motion_limited: ClassVar[bool] = False

    def max_rows(self, n_obstacles: int) -> int:
        """Largest number of inequality rows for ``n_obstacles`` obstacles."""
        return 0

    def n_control_points(self, n_obstacles: int) -> int:
        """Number of control-point slots K for ``n_obstacles`` obstacles."""
        return 0

    def max_soft_rows(self, n_obstacles: int) -> int:
        """Largest number of soft rows (each with a slack variable) for ``n_obstacles``."""
        return 0

    def avoid(self, ctx: QPContext) -> None:
        """Write the avoidance terms of this step into ``ctx`` (default: none)."""

    def recover(self, ctx: QPContext, H: np.ndarray, c: np.ndarray) -> QPSolution | None:
        """Called when this step's QP was not solved; default ``None``: the safe stop.

        A controller with its own fallback (e.g. relaxing its rows) changes ``ctx`` and
        returns ``self.qp.solve(H, c, ctx.lb, ctx.ub, ctx.n_rows)``.  If that solution is
        SOLVED it is used and the step reports :attr:`SolveStatus.FALLBACK` (counted).

        Args:
            ctx: this step's workspace, as the failed solve saw it.
            H: (7, 7) objective matrix of this step.
            c: (7,) linear term of this step.
        """
        return None

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        n = obstacles.count
        rows = self.max_rows(n)
        self.qp = QP(7, rows)
        soft = self.max_soft_rows(n)
        self.qp_soft = soft > 0  # QPs with slacks: one per soft-row count (solve_soft)
        self._soft: dict = {}
        self.ctx = QPContext(self.robot, self.qp, self.n_control_points(n), self.dt, soft)
        self.diagnostics = Diagnostics(self.ctx.control_points)
        self._diag, self._diag_eye = 0.0, np.zeros((7, 7))

    @property
    def max_control_points(self) -> int:
        return self.ctx.control_points.size

    def manipulability_damping(self, w: float) -> float:
        """mu of eq. (11): ``params.mu`` if set, else lambda0 (1 - w/w0)^2 for w < w0."""
        p = self.params
        if p.mu is not None:
            return p.mu
        return p.lambda0 * (1.0 - w / p.w0) ** 2 if w < p.w0 else 0.0

    def step(self, state: RobotState, obstacles: Obstacles,
             reference: TaskReference) -> ControlOutput:
        # This runs at 1 kHz: every numpy call costs ~1 us here, so keep them few.
        ctx, robot, p = self.ctx, self.robot, self.params
        robot.update(state.q)
        ctx.state, ctx.obstacles, ctx.reference = state, obstacles, reference
        ctx.J = J = robot.ee_jacobian(reference.dim)
        ctx.xd = desired_task_velocity(robot, reference)
        ctx.w = w = manipulability(J)
        ctx.mu = self.manipulability_damping(w)
        ctx.k = 0.0
        robot.joint_velocity_bounds(state.q, self.dt, ctx.bounds)
        ctx.n_rows = ctx.n_soft = 0
        if ctx.control_points.size:
            ctx.control_points.clear()

        self.avoid(ctx)

        lb, ub, m = ctx.lb, ctx.ub, ctx.n_rows
        np.minimum(lb, ub, out=lb)  # a bound tightened past the other one: that joint stops
        H = J.T @ J
        diag = ctx.mu + ctx.k + p.regularization
        if diag != self._diag:  # mu changes only near singularities: rebuild rarely
            self._diag, self._diag_eye = diag, diag * np.eye(7)
        H += self._diag_eye
        c = ctx.xd @ J
        if ctx.k:
            c += ctx.k * ctx.qd_mid
        np.negative(c, out=c)
        sol = self.solve_soft(H, c, m) if ctx.n_soft else self.qp.solve(H, c, lb, ub, m)
        d = self.diagnostics
        d.n_rows, d.iterations, d.status = m + ctx.n_soft, sol.iterations, sol.status
        ok = sol.status is SolveStatus.SOLVED
        if not ok:
            alt = self.recover(ctx, H, c)
            if alt is not None:
                d.iterations += alt.iterations
                if alt.status is SolveStatus.SOLVED:
                    sol, ok, d.status = alt, True, SolveStatus.FALLBACK
        if ok:
            qd = np.maximum(sol.x, lb)  # sol.x is the solver's read-only buffer: copy
            np.minimum(qd, ub, out=qd)
            d.bounds_active = sol.active_bounds()
            d.n_rows_active = sol.active_rows(m)
        else:
            qd = np.zeros(7)  # fallback: safe stop, inside eq. (2) whatever q is
            d.bounds_active = np.zeros(7, bool)
            d.n_rows_active = 0
        return ControlOutput(qd, d)


    def solve_soft(self, H: np.ndarray, c: np.ndarray, m: int) -> QPSolution:
        """Solve this step's QP with its ``k = ctx.n_soft`` soft rows, over ``x = (qd, s)``::

            min 1/2 qd^T H qd + c^T qd + sum_j ws_j/2 s_j^2
            s.t. G qd <= h (the m hard rows),  Gs_j qd - s_j <= hs_j,  s_j >= 0,
                 lb <= qd <= ub

        One QP (and buffers) per ``k`` in use, so a step solves for exactly ``7 + k``
        variables.  The returned solution's ``x``, ``z_lower``, ``z_upper`` are those of
        ``qd`` (7,), ``z_rows`` those of the hard rows.

        The slacks have no upper bound.  PIQP fixes at setup which bounds are infinite, and
        in each ``k``'s workspace the slacks are always its last ``k`` variables, so that
        pattern never changes; a finite bound far away (1e3 m/s, before) only added a
        barrier term the interior point had to converge on: 19-22 iterations against 8-13,
        at the same duality gap, on 1500 recorded problems of oacfw_ref's DRDO, pick_place
        and crossing runs (10-15 at :data:`SOFT_EPS_GAP`; ``tests/test_oacfw_ref.py`` checks
        the iterations and the exact minimiser).
        """
        ctx = self.ctx
        k = ctx.n_soft
        got = self._soft.get(k)
        if got is None:  # (QP, H, c, lower, upper) of (qd, s)
            n = 7 + k
            got = self._soft[k] = (
                QP(n, self.qp.max_rows + k, eps_gap=SOFT_EPS_GAP[0],
                   eps_gap_rel=SOFT_EPS_GAP[1], max_iter=100),
                np.zeros((n, n)), np.zeros(n), np.zeros(n),
                np.r_[np.zeros(7), np.full(k, np.inf)])  # slacks: no upper bound
        qp, Ha, ca, lo, hi = got
        Ha[:7, :7] = H
        Ha.reshape(-1)[7 * (8 + k)::8 + k] = ctx.ws[:k]  # the slacks' diagonal
        ca[:7] = c
        lo[:7], hi[:7] = ctx.lb, ctx.ub
        G, h = qp.G, qp.h
        G[:m, :7], G[:m, 7:], h[:m] = ctx.G[:m], 0.0, ctx.h[:m]
        G[m:m + k, :7], h[m:m + k] = ctx.Gs[:k], ctx.hs[:k]
        G[m:m + k, 7:] = self._minus_eye(k)
        sol = qp.solve(Ha, ca, lo, hi, m + k)
        return QPSolution(sol.x[:7], sol.status, sol.iterations, sol.z_lower[:7],
                          sol.z_upper[:7], sol.z_rows[:m])

    @staticmethod
    @functools.cache
    def _minus_eye(k: int) -> np.ndarray:
        return -np.eye(k)


def desired_task_velocity(robot: RobotModel, ref: TaskReference) -> np.ndarray:
    """xd of eq. (3): feed-forward plus proportional feedback on the EE error.

    ``xd = [v_ref + Kp (p_ref - p) ; w_ref + Ko log3(R_ref R^T)]`` (world frame), truncated
    to the first 3 rows for ``space == "position"``.  Shape (m,), a new array.
    """
    # three-vector arithmetic in floats: half the cost of four numpy calls at 1 kHz
    (px, py, pz), (rx, ry, rz) = robot.ee_position().tolist(), ref.position.tolist()
    (vx, vy, vz), g = ref.linear_velocity.tolist(), ref.position_gain
    v = [vx + g * (rx - px), vy + g * (ry - py), vz + g * (rz - pz)]
    if ref.space == "position":
        return np.array(v)
    rot_err = pin.log3(ref.rotation @ robot.ee_rotation().T)
    return np.concatenate([v, ref.angular_velocity + ref.orientation_gain * rot_err])
