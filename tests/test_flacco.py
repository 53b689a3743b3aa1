"""Flacco (eqs. 5-10): the eq. 6 shape, the EE repulsion, the pivot, the eq. 10 bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oacfw.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.controllers._shapes import repulsion
from oacfw_plugins.controllers.flacco import Flacco, FlaccoParams

V, RHO, ALPHA = 0.4, 0.4, 6.0


# --- eq. (6) ------------------------------------------------------------------------------
def test_eq6_is_half_of_vmax_at_half_rho():
    assert repulsion(RHO / 2, V, RHO, ALPHA) == pytest.approx(V / 2, rel=1e-12)


def test_eq6_tends_to_vmax_near_zero_and_to_zero_beyond_rho():
    assert repulsion(1e-9, V, RHO, ALPHA) == pytest.approx(V / (1 + math.exp(-ALPHA)))
    assert repulsion(1e-9, V, RHO, ALPHA) > 0.99 * V
    assert repulsion(-0.05, V, RHO, ALPHA) > repulsion(0.0, V, RHO, ALPHA)  # penetration
    assert repulsion(-100.0, V, RHO, ALPHA) == pytest.approx(V)
    assert repulsion(RHO * (1 - 1e-9), V, RHO, ALPHA) == pytest.approx(V / (1 + math.exp(ALPHA)))
    for d in (RHO, RHO + 1e-9, 1.0, 1e6, math.inf, math.nan):
        assert repulsion(d, V, RHO, ALPHA) == 0.0


@settings(max_examples=50, deadline=None)
@given(v=st.floats(0.01, 5.0), rho=st.floats(0.01, 5.0), alpha=st.floats(0.1, 50.0))
def test_eq6_is_decreasing_and_bounded_for_any_shape(v, rho, alpha):
    d = np.linspace(-rho, rho, 401)
    vals = np.array([repulsion(x, v, rho, alpha) for x in d])
    assert np.all(np.diff(vals) <= 0.0)
    assert np.all((vals >= 0.0) & (vals <= v))
    assert repulsion(rho / 2, v, rho, alpha) == pytest.approx(v / 2)


# --- helpers ------------------------------------------------------------------------------
def _controller(**params) -> Flacco:
    return Flacco(FlaccoParams(**params), RobotModel(), 1e-3)


def _hold(robot: RobotModel, q: np.ndarray) -> TaskReference:
    robot.update(q)
    return TaskReference(robot.ee_position().copy(), np.eye(3), np.zeros(3), np.zeros(3))


def _obstacles(pos, vel=None, radius=None) -> Obstacles:
    pos = np.atleast_2d(np.asarray(pos, float))
    n = len(pos)
    vel = np.full((n, 3), np.nan) if vel is None else np.atleast_2d(np.asarray(vel, float))
    radius = np.zeros(n) if radius is None else np.asarray(radius, float)
    return Obstacles(pos, vel, radius, np.ones(n, bool))


def _step(ctrl, q, obs, ref):
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    return ctrl.step(state, obs, ref)


# --- eqs. (5)-(7) at the EE -----------------------------------------------------------------
def test_ee_repulsion_points_away_with_the_eq6_magnitude(robot):
    ctrl = _controller(pivot=False, body_limits=False)
    ref = _hold(robot, Q_READY)
    ee = robot.ee_position().copy()
    u = np.array([1.0, 0.5, 0.2]) / np.linalg.norm([1.0, 0.5, 0.2])
    for d in (0.05, 0.15, 0.3):
        out = _step(ctrl, Q_READY, _obstacles(ee + d * u, radius=[0.01]), ref)
        V_ = ctrl.repulsive_velocity
        expected = repulsion(d - 0.01, V, RHO, ALPHA)
        assert np.linalg.norm(V_) == pytest.approx(expected, rel=1e-9)
        assert V_ @ u == pytest.approx(-expected, rel=1e-9)  # away from the obstacle
        # V is added to the task velocity of eq. (3): the EE moves away
        assert (robot.ee_jacobian(3) @ out.qd) @ u < 0
        cp = out.diagnostics.control_points
        assert cp.active[-1] and cp.magnitude[-1] == pytest.approx(expected)
        assert cp.direction[-1] @ u == pytest.approx(-1.0)
    out = _step(ctrl, Q_READY, _obstacles(ee + 0.41 * u), ref)
    assert np.all(ctrl.repulsive_velocity == 0.0) and not out.diagnostics.control_points.active[-1]


def test_eq7_direction_sums_all_obstacles_and_magnitude_uses_the_closest(robot):
    ctrl = _controller(pivot=False, body_limits=False)
    ref = _hold(robot, Q_READY)
    ee = robot.ee_position().copy()
    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    _step(ctrl, Q_READY, _obstacles([ee + 0.1 * a, ee + 0.2 * b]), ref)
    va, vb = repulsion(0.1, V, RHO, ALPHA), repulsion(0.2, V, RHO, ALPHA)
    direction = -(va * a + vb * b) / np.hypot(va, vb)
    np.testing.assert_allclose(ctrl.repulsive_velocity, va * direction, atol=1e-12)


def test_pivot_turns_the_repulsion_normal_to_an_approaching_obstacle(robot):
    ref = _hold(robot, Q_READY)
    ee = robot.ee_position().copy()
    away = np.array([0.0, -1.0, 0.0])  # obstacle at +y of the EE, so "away" is -y ...
    pos = ee + 0.15 * np.array([0.6, 0.8, 0.0])  # ... and +x-ish
    vel = [[0.0, -0.15, 0.0]]  # moving towards -y: approaching the EE
    on, off = _controller(body_limits=False), _controller(body_limits=False, pivot=False)
    _step(on, Q_READY, _obstacles(pos, vel), ref)
    _step(off, Q_READY, _obstacles(pos, vel), ref)
    assert on.repulsive_velocity @ np.array(vel[0]) == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(on.repulsive_velocity) == pytest.approx(
        np.linalg.norm(off.repulsive_velocity))
    assert off.repulsive_velocity @ away > 0.1  # without the pivot it flees along -y too
    # a receding obstacle is not pivoted
    _step(on, Q_READY, _obstacles(pos, [[0.0, 0.15, 0.0]]), ref)
    np.testing.assert_allclose(on.repulsive_velocity, off.repulsive_velocity, atol=1e-12)


# --- eqs. (8)-(10) at the static points -------------------------------------------------------
def _isolated_point(ctrl, robot):
    """A control point and a rho so that no other point or the EE is within rho of an
    obstacle closer than rho to that point (triangle inequality)."""
    robot.update(Q_READY)
    ctrl.reset(RobotState(0.0, Q_READY.copy(), np.zeros(7)), Obstacles.empty())
    pts = [robot.point_on_link(j, loc) for j, loc in ctrl._points] + [robot.ee_position()]
    P = np.array(pts)
    gaps = [np.delete(np.linalg.norm(P - P[k], axis=1), k).min() for k in range(len(P) - 1)]
    k = int(np.argmax(gaps))
    return k, P[k], 0.45 * gaps[k]


def test_eq10_bounds_shrink_monotonically_and_vanish_towards_the_obstacle(robot):
    k, p, rho = _isolated_point(_controller(), robot)
    ctrl = _controller(rho=rho)
    ref = _hold(robot, Q_READY)
    j = ctrl._points[k][0]
    Jp = robot.point_jacobian(j, p)
    u = np.cross(Jp[:, 0] + 1e-3, [0.3, 0.2, 1.0])  # some direction from the point
    u /= np.linalg.norm(u)
    lbs, ubs = [], []
    ds = np.concatenate([np.linspace(0.999 * rho, 1e-3, 40), [1e-5, 1e-7]])
    for d in ds:
        out = _step(ctrl, Q_READY, _obstacles(p + d * u), ref)
        lbs.append(ctrl.ctx.lb.copy())
        ubs.append(ctrl.ctx.ub.copy())
        cp = out.diagnostics.control_points
        assert cp.active[k] and cp.distance[k] == pytest.approx(d, abs=1e-12)
        assert cp.direction[k] @ u == pytest.approx(-1.0)  # away from the obstacle
        assert np.sum(cp.active[:-1]) == 1  # only this point is within rho
    lbs, ubs = np.array(lbs), np.array(ubs)
    assert np.all(np.diff(ubs, axis=0) <= 1e-15) and np.all(np.diff(lbs, axis=0) >= -1e-15)
    s = Jp.T @ u  # eq. (9) up to r > 0: joint i moves p towards the obstacle if s_i > 0
    qmax = robot.qd_max
    tail = qmax * (1 - repulsion(ds[-1], V, rho, ALPHA) / V)  # V_max,i (1 - r), eq. (10)
    assert np.all(tail < 0.0025 * qmax)  # -> V_max,i e^-alpha / (1 + e^-alpha) at d = 0
    moving = np.abs(s) > 1e-12
    assert moving.sum() >= 2
    np.testing.assert_allclose(ubs[-1][s > 1e-12], tail[s > 1e-12], rtol=1e-6)
    np.testing.assert_allclose(lbs[-1][s < -1e-12], -tail[s < -1e-12], rtol=1e-6)
    # the other side of each joint stays free, and joints that do not move p are untouched
    np.testing.assert_array_equal(lbs[-1][s > 1e-12], -qmax[s > 1e-12])
    np.testing.assert_array_equal(ubs[-1][~moving], qmax[~moving])
    np.testing.assert_array_equal(lbs[-1][~moving], -qmax[~moving])
    # the fastest approach of p the bounds allow tends to zero with the distance
    fastest = np.array([np.maximum(s * lb, s * ub).sum() for lb, ub in zip(lbs, ubs)])
    assert np.all(np.diff(fastest) <= 1e-12)
    assert fastest[0] > 0.5 * np.maximum(s * -qmax, s * qmax).sum()
    assert fastest[-1] < 0.003 * np.abs(s) @ qmax


def test_obstacle_at_a_control_point_caps_both_sides_without_nan(robot):
    ctrl = _controller()
    ref = _hold(robot, Q_READY)
    k = 1
    p = robot.point_on_link(*ctrl._points[k]).copy()
    out = _step(ctrl, Q_READY, _obstacles(p), ref)
    assert np.all(np.isfinite(out.qd))
    cp = out.diagnostics.control_points
    assert cp.distance[k] == 0.0 and cp.active[k]
    assert np.all(np.isfinite(cp.direction)) and np.all(cp.direction[k] == 0.0)
    lim = robot.qd_max * math.exp(-ALPHA) / (1 + math.exp(-ALPHA))
    np.testing.assert_allclose(ctrl.ctx.ub, lim, rtol=1e-9)
    np.testing.assert_allclose(ctrl.ctx.lb, -lim, rtol=1e-9)
    assert np.all(np.abs(out.qd) <= lim + 1e-12)


def test_diagnostics_report_the_five_static_points_and_the_ee(robot):
    ctrl = _controller()
    ref = _hold(robot, Q_READY)
    out = _step(ctrl, Q_READY, Obstacles.empty(), ref)
    cp = out.diagnostics.control_points
    assert cp.size == 6 and list(cp.link) == [3, 4, 5, 6, 7, 7]
    for k, (j, loc) in enumerate(ctrl._points):
        np.testing.assert_allclose(cp.position[k], robot.point_on_link(j, loc))
    np.testing.assert_allclose(cp.position[5], robot.ee_position())
    assert not cp.active.any()
    # every static point lies inside the robot's capsule model (on a capsule axis)
    from oacfw.distance import DistanceQuery
    q = DistanceQuery(robot, 5, include_base=False)
    d = q.compute(cp.position[:5], np.zeros(5)).distance
    assert np.all(d < -0.04)


# --- the float helpers of eqs. (5)-(10) against numpy --------------------------------------
def test_nearest_and_repulsion_sum_equal_their_numpy_formulas(rng):
    from oacfw_plugins.controllers.flacco import nearest, repulsion_sum

    for _ in range(50):
        p = rng.uniform(-0.5, 0.5, 3)
        c = rng.uniform(-0.5, 0.5, (4, 3))
        radius = rng.uniform(0.0, 0.05, 4)
        seen = [(tuple(ci), ri, i, None) for i, (ci, ri) in enumerate(zip(c, radius))]
        d = np.linalg.norm(c - p, axis=1) - radius
        dist, index, d_hat = nearest(tuple(p), seen)
        i = int(np.argmin(d))
        assert (dist, index) == (pytest.approx(d[i], abs=1e-15), i)
        np.testing.assert_allclose(d_hat, (c[i] - p) / np.linalg.norm(c[i] - p), atol=1e-15)
        e = (p - c) / np.linalg.norm(p - c, axis=1)[:, None]
        v = np.array([repulsion(x, V, RHO, ALPHA) for x in d])
        np.testing.assert_allclose(repulsion_sum(tuple(p), seen, V, RHO, ALPHA, 1e-3), v @ e,
                                   atol=1e-15)


def test_pivot_turns_an_approaching_obstacles_direction_normal_to_its_path(rng):
    from oacfw_plugins.controllers.flacco import pivot

    for _ in range(50):
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        u = rng.normal(size=3) * 0.2
        out = np.array(pivot(tuple(e), tuple(u), 1e-3))
        u_hat = u / np.linalg.norm(u)
        if e @ u_hat > 0:  # approaching: normal to the path, in the plane of e and u
            assert abs(out @ u_hat) < 1e-12 and np.linalg.norm(out) == pytest.approx(1.0)
            assert out @ e > 0 and abs(np.cross(e, u_hat) @ out) < 1e-12
        else:
            np.testing.assert_array_equal(out, e)
    assert pivot((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 1e-3) == (1.0, 0.0, 0.0)  # head-on
    assert pivot((1.0, 0.0, 0.0), (-1e-4, 1e-4, 0.0), 1e-3) == (1.0, 0.0, 0.0)  # too slow


def test_eq10_caps_only_the_bound_towards_the_obstacle():
    from oacfw_plugins.controllers.flacco import limit_towards

    lb, ub = [-2.0] * 4, [2.0] * 4
    limit_towards(lb, ub, [0.3, -0.2, 0.0, 1e-13], [0.5, 0.6, 0.7, 0.8])
    assert (lb, ub) == ([-2.0, -0.6, -2.0, -2.0], [0.5, 2.0, 2.0, 2.0])
