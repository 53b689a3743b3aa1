"""The newer controllers' terms that act only with a moving obstacle or an engaged soft row,
against independent references: the barrier property ``d_dot >= -alpha(d)`` by a finite
difference of coal's distance in time (the robot moved by the command, the obstacle by its
velocity), and oacfw_ref's rows by hand from its documented formulas (R2, R3)."""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.distance import DistanceQuery, pair_points
from oacfw.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.controllers.cbf import CBF, CBFParams
from oacfw_plugins.controllers.oacfw_ref import OacfwRef, OacfwRefParams, smoothstep
from oacfw_plugins.controllers.velocity_damper import VelocityDamper, VelocityDamperParams

DT = 1e-3
RADIUS = 0.03  # [m] of the obstacle


def _scene(speed: float, gap: float = 0.12):
    """The ready posture, a sphere ``gap`` [m] in front of the hand (+x) moving along x at
    ``speed`` [m/s] (> 0: away from the hand), and a reference pulling the hand into it."""
    robot = RobotModel()
    robot.update(Q_READY)
    ee = robot.ee_position().copy()
    obs = Obstacles(np.array([ee + [gap, 0.0, 0.0]]), np.array([[speed, 0.0, 0.0]]),
                    np.array([RADIUS]), np.array([True]))
    ref = TaskReference(ee + [0.5, 0.0, 0.0], robot.ee_rotation().copy(),
                        np.array([0.5, 0.0, 0.0]), np.zeros(3))
    return RobotState(0.0, Q_READY.copy(), np.zeros(7)), obs, ref


def _distances(robot, query, q, centre) -> np.ndarray:
    robot.update(q)
    return pair_points(query, centre[None, :], [RADIUS], [0]).distance.reshape(-1)


@pytest.mark.parametrize("cls, params, alpha", [
    (CBF, CBFParams(gamma=5.0), lambda d: 5.0 * (d - 0.02)),
    (VelocityDamper, VelocityDamperParams(), lambda d: 1.0 * (d - 0.05) / (0.3 - 0.05)),
], ids=["cbf", "velocity_damper"])
@pytest.mark.parametrize("speed", [-0.3, 0.3], ids=["approaching", "receding"])
def test_the_barrier_holds_and_binds_with_the_obstacles_own_motion(cls, params, alpha, speed):
    """d_dot = dd/dq qd + dd/dc v_o by a forward difference in time: every pair keeps
    d_dot >= -alpha(d), and one pair sits on it (an approaching obstacle makes the
    hand retreat faster, a receding one lets it approach faster: the sign of n . v_o)."""
    state, obs, ref = _scene(speed)
    ctrl = cls(params, RobotModel(), DT)
    ctrl.reset(state, obs)
    qd = ctrl.step(state, obs, ref).qd
    robot = RobotModel()
    query = DistanceQuery(robot, 1, include_base=False)
    eps = 1e-7
    d0 = _distances(robot, query, state.q, obs.position[0])
    d1 = _distances(robot, query, state.q + eps * qd, obs.position[0] + eps * obs.velocity[0])
    d_dot = (d1 - d0) / eps
    within = d0 < getattr(params, "d_i", np.inf)
    margin = (d_dot + alpha(d0))[within]  # [m/s], >= 0 where the barrier holds
    assert within.sum() >= 3
    assert margin.min() > -1e-4, margin.min()
    assert margin.min() < 1e-4, margin.min()  # binding: the task pulls into the obstacle


@pytest.mark.parametrize("prune", [False, True])
def test_oacfw_refs_rows_are_its_formulas_by_hand_with_a_moving_obstacle(prune, monkeypatch):
    """R2 ``n^T J qd <= gamma (d - d_safe) + n . v_o`` and R3 ``n^T J qd <= n . v_o - v_k
    + s`` with ``v_k = c_k v_retreat min(1, (d_hold - d)/(d_hold - d_full))`` (a retreat
    below d_hold), weight ``W S(beta) S(chi)``: from coal's distances and Pinocchio's point
    Jacobians, for an obstacle near the hand's capsules moving towards it (slowly enough
    that R2 can be met within R4's acceleration box from rest, so it stays hard).  Every
    row, with the controller's leaving out of rows that cannot act switched off; with it
    on, exactly the rows whose largest value over the step's box reaches their bound to
    within 1e-9."""
    if not prune:
        monkeypatch.setattr(OacfwRef, "prune", False)
    p = OacfwRefParams(self_collision=False)
    state, obs, ref = _scene(-0.05, gap=0.12)
    ctrl = OacfwRef(p, RobotModel(), DT)
    ctrl.reset(state, obs)
    ctrl.step(state, obs, ref)
    robot = RobotModel()
    robot.update(state.q)
    pp = pair_points(DistanceQuery(robot, 1, include_base=False), obs.position, [RADIUS], [0])
    d, point, normal = pp.distance[0], pp.point[0], pp.normal[0]
    rows = np.array([n @ robot.point_jacobian(int(j), x) for j, x, n in
                     zip(pp.link, point, normal)])
    reach = np.linalg.norm(rows, axis=1)
    along = normal @ obs.velocity[0]  # n . v_o < 0: the obstacle comes closer
    hard = (d < p.d_hard) & (reach >= p.reach_min)
    S = np.vectorize(smoothstep)
    weight = (p.weight * S((p.d_avoid - d) / (p.d_avoid - p.d_full))
              * S((reach - p.reach_min) / (p.reach_full - p.reach_min)))
    soft = weight > 0
    retreat = (np.minimum(1.0, p.qd_budget * reach / p.v_retreat) * p.v_retreat
               * np.minimum(1.0, (p.d_hold - d) / (p.d_hold - p.d_full)))
    assert (along[hard] < 0).all() and along[hard].min() < -0.04 and (d[soft] < p.d_hold).any()
    ctx = ctrl.ctx
    assert ctrl.diagnostics.status.name == "SOLVED"
    if prune:  # left out: every command in the box R4 meets the row
        top = np.maximum(rows * ctx.lb, rows * ctx.ub).sum(axis=1)
        hard &= ~(top <= p.gamma * (d - p.d_safe) + along - 1e-9)
        soft &= ~(top <= along - retreat - 1e-9)
        # from rest R4 is 2 A dt wide: the retreat rows act, the barrier rows cannot
        assert soft.any() and not hard.any()
    np.testing.assert_allclose(ctx.G[:ctx.n_rows], rows[hard], atol=1e-9)
    np.testing.assert_allclose(ctx.h[:ctx.n_rows], p.gamma * (d - p.d_safe)[hard]
                               + along[hard], atol=1e-9)
    np.testing.assert_allclose(ctx.Gs[:ctx.n_soft], rows[soft], atol=1e-9)
    np.testing.assert_allclose(ctx.hs[:ctx.n_soft], (along - retreat)[soft], atol=1e-9)
    np.testing.assert_allclose(ctx.ws[:ctx.n_soft], weight[soft], rtol=1e-9)
    # below d_hold the soft row asks the point to move away faster than the obstacle comes
    assert (ctx.hs[:ctx.n_soft][d[soft] < p.d_hold] < along[soft][d[soft] < p.d_hold]).all()
