"""Ding (eqs. 11-13): the stepwise approach velocity, its rows, the eq. 13 gradient."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oacfw.distance import DistanceQuery
from oacfw.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.controllers._shapes import ding_approach_velocity, repulsion
from oacfw_plugins.controllers.ding import Ding, DingParams

PUBLISHED = (0.17, 0.22, 0.25, 0.30, -0.2, 0.2)


def xa(d):
    return ding_approach_velocity(d, *PUBLISHED)


def xa_ref(d):
    """The published step shape, independent of the production function: linear
    interpolation (numpy) through (d_r, xdot_r), (d_0l, 0), (d_0u, 0), (d_a, xdot_a), held
    at xdot_r below d_r, no row (NaN) from d_a on."""
    d_r, d_0l, d_0u, d_a, xdot_r, xdot_a = PUBLISHED
    return float(np.interp(d, [d_r, d_0l, d_0u, d_a], [xdot_r, 0.0, 0.0, xdot_a])) \
        if d < d_a else math.nan


def test_shape_matches_the_independent_reference():
    for d in np.linspace(-0.05, 0.35, 401):
        a, b = xa(d), xa_ref(d)
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-12), d


# --- the stepwise approach velocity ------------------------------------------------------------
def test_steps_at_the_published_distances():
    assert DingParams().model_dump(include={"d_r", "d_0l", "d_0u", "d_a", "xdot_r", "xdot_a"}) \
        == dict(zip(("d_r", "d_0l", "d_0u", "d_a", "xdot_r", "xdot_a"), PUBLISHED))
    for d in (-0.1, 0.0, 0.1, 0.1699999):
        assert xa(d) == -0.2
    assert xa(0.17) == pytest.approx(-0.2)
    assert xa(0.195) == pytest.approx(-0.1)
    for d in (0.22, 0.23, 0.2499999):
        assert xa(d) == pytest.approx(0.0, abs=1e-12)
    assert xa(0.275) == pytest.approx(0.1)
    assert xa(0.2999999) == pytest.approx(0.2, abs=1e-5)
    for d in (0.30, 0.31, 10.0, math.inf, math.nan):
        assert math.isnan(xa(d))
    # continuous and non-decreasing up to the last step
    d = np.linspace(0.0, 0.2999, 3000)
    v = np.array([xa(x) for x in d])
    assert np.all(np.diff(v) >= 0) and np.max(np.abs(np.diff(v))) < 0.2 / 0.05 * 1e-4 * 1.01


def test_params_reject_unordered_steps():
    with pytest.raises(ValueError, match="d_r <= d_0l"):
        DingParams(d_0l=0.26)


# --- helpers -----------------------------------------------------------------------------------
def _controller(**params) -> Ding:
    return Ding(DingParams(**params), RobotModel(), 1e-3)


def _obstacles(pos, radius=None) -> Obstacles:
    pos = np.atleast_2d(np.asarray(pos, float))
    n = len(pos)
    return Obstacles(pos, np.full((n, 3), np.nan),
                     np.zeros(n) if radius is None else np.asarray(radius, float),
                     np.ones(n, bool))


def _reference(robot, q, offset=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)):
    robot.update(q)
    return TaskReference(robot.ee_position() + np.asarray(offset), np.eye(3),
                         np.asarray(velocity, float), np.zeros(3))


def _step(ctrl, q, obs, ref):
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    return ctrl.step(state, obs, ref)


# --- rows only within their distances ----------------------------------------------------------
def test_rows_appear_only_within_d_a_and_the_gradient_only_within_grad_rho(robot):
    robot.update(Q_READY)
    query = DistanceQuery(robot, 1, include_base=False)
    ee = robot.ee_position().copy()
    u = np.array([1.0, 0.0, -0.3]) / np.linalg.norm([1.0, 0.0, -0.3])
    ref = _reference(robot, Q_READY)
    seen = set()
    for s in np.linspace(0.02, 0.6, 59):
        obs = _obstacles(ee + s * u)
        d = float(query.compute(obs.position, obs.radius).distance[0])
        for gradient in (False, True):
            ctrl = _controller(gradient=gradient)
            out = _step(ctrl, Q_READY, obs, ref)
            diag = out.diagnostics
            expected = int(d < 0.30) + int(gradient and d < 0.4)
            assert diag.n_rows == expected, (d, gradient)
            cp = diag.control_points
            assert cp.active[0] == (d < 0.30)
            assert cp.distance[0] == pytest.approx(d) and cp.link[0] >= 1
            if d < 0.30:
                assert cp.magnitude[0] == pytest.approx(-xa_ref(d))
                np.testing.assert_allclose(ctrl.ctx.h[0], xa_ref(d), atol=1e-12)
                away = cp.position[0] - obs.position[0]  # from the obstacle to the point
                assert cp.direction[0] @ away == pytest.approx(np.linalg.norm(away))
            seen.add(expected)
    assert seen == {0, 1, 2}


def test_eq13_gradient_matches_finite_differences(robot, rng):
    ctrl = _controller()
    fd_robot = RobotModel()
    n_checked = 0
    for _ in range(12):
        q = rng.uniform(robot.q_lower + 0.2, robot.q_upper - 0.2)
        fd_robot.update(q)
        # obstacles 5-35 cm from random points of links 3..7
        centres = []
        for j in rng.choice(np.arange(3, 8), 3, replace=False):
            v = rng.normal(size=3)
            centres.append(fd_robot.joint_origin(int(j))
                           + rng.uniform(0.15, 0.3) * v / np.linalg.norm(v))
        obs = _obstacles(centres, radius=rng.uniform(0.0, 0.05, 3))
        ref = _reference(fd_robot, q)
        _step(ctrl, q, obs, ref)
        w = ctrl.weights.copy()
        if not np.count_nonzero(w):
            continue
        query = DistanceQuery(fd_robot, 3, include_base=False)

        def weighted(qq):
            fd_robot.update(qq)
            return float(w @ np.nan_to_num(query.compute(obs.position, obs.radius).distance,
                                           posinf=0.0))

        h = 1e-6
        fd = np.array([(weighted(q + h * e) - weighted(q - h * e)) / (2 * h) for e in np.eye(7)])
        np.testing.assert_allclose(ctrl.distance_gradient, fd, atol=2e-6 * max(1, np.abs(fd).max()))
        # the weights are eq. (6) with grad_rho, grad_alpha
        fd_robot.update(q)
        d = query.compute(obs.position, obs.radius).distance
        np.testing.assert_allclose(w, [repulsion(x, 1.0, 0.4, 6.0) for x in d])
        # and the row added is -J_c qd <= 0
        m = ctrl.diagnostics.n_rows
        np.testing.assert_allclose(ctrl.ctx.G[m - 1], -ctrl.distance_gradient)
        assert ctrl.ctx.h[m - 1] == 0.0
        n_checked += 1
    assert n_checked >= 6


# --- closed loop: the EE never approaches faster than xdot_a -------------------------------------
def approach_run(ctrl, robot, shape, steps=1500, dt=1e-3):
    """Drive the EE towards an obstacle 0.35 m in front of it; return (d, approach, bound)."""
    q = Q_READY.copy()
    robot.update(q)
    ee0 = robot.ee_position().copy()
    target = ee0 + np.array([0.5, 0.0, 0.0])
    obs = _obstacles(ee0 + np.array([0.35, 0.0, 0.0]), radius=[0.02])
    query = DistanceQuery(RobotModel(), 1, include_base=False)
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    rows = []
    for k in range(steps):
        ref = TaskReference(target, np.eye(3), np.array([0.3, 0.0, 0.0]), np.zeros(3))
        out = ctrl.step(state, obs, ref)
        qd = out.qd
        query.robot.update(q)
        cl = query.compute(obs.position, obs.radius)
        d, j, p, n = cl.distance[0], int(cl.link[0]), cl.point[0], cl.normal[0]
        approach = n @ query.robot.point_jacobian(j, p) @ qd
        rows.append((d, approach, shape(d)))
        q = q + qd * dt
        state = RobotState((k + 1) * dt, q.copy(), qd.copy())
    return np.array(rows)


@pytest.mark.parametrize("gradient", [False, True])
def test_ee_approach_velocity_never_exceeds_xdot_a(robot, gradient):
    # the nearest point exactly (no switch hysteresis: with it the row may sit on a part up
    # to switch_hysteresis farther than the nearest, see tests/test_fidelity_controllers.py)
    rows = approach_run(_controller(gradient=gradient, switch_hysteresis=0.0), robot, xa_ref)
    d, approach, bound = rows.T
    inside = d < 0.30
    assert inside.sum() > 200  # it did get close, and stayed
    assert np.all(approach[inside] <= bound[inside] + 1e-6)
    if gradient:  # eq. 13 with one obstacle: its distance may not decrease within grad_rho
        assert np.all(approach[d < 0.4] <= 1e-6)
    else:  # the row is binding (the task pulls the EE on): it approaches at xdot_a
        binding = np.isclose(approach[inside], bound[inside], atol=1e-4)
        assert np.any(binding & (bound[inside] > 0.05))
    # the row holds the *current* closest point only; as the hand turns, the closest point
    # moves between capsules and the distance can creep into the retreat band (the
    # control-point discontinuity of section V-A), but it is pushed back from there
    assert d.min() > 0.15 and d[-1] > 0.15


@pytest.mark.parametrize("name", ["ding", "escobedo"])
def test_no_row_for_a_point_that_cannot_move_along_the_normal(registry, name):
    """Obstacle straight above the shoulder, upper arm tilted back: the closest point is the
    top of link 2's capsule, which no joint can move vertically (n^T J_c = 0).  A row
    ``0 qd <= xdot_a < 0`` would be infeasible (Ding in SRDO used to hit the iteration cap
    here); the controllers drop it and solve."""
    robot = RobotModel()
    q = Q_READY.copy()
    q[1] = -1.5
    cls = registry.get("controller", name).cls
    ctrl = cls(cls.Params(), RobotModel(), 1e-3)
    obs = _obstacles([[0.0, 0.0, 0.333 + 0.09 + 0.1]])
    out = _step(ctrl, q, obs, _reference(robot, q))
    cp = out.diagnostics.control_points
    assert cp.link[0] == 2 and cp.distance[0] == pytest.approx(0.1)
    assert np.abs(robot.point_jacobian(2, cp.position[0].copy()).T @ [0, 0, 1]).max() < 1e-12
    assert out.diagnostics.n_rows == 0 and not cp.active[0]
    assert out.diagnostics.status.name == "SOLVED"
