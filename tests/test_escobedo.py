"""Escobedo (eqs. 14-17): the eq. 15-16 shape, rows, EE slow-down, mid-joint term, decay."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oacfw.controller import desired_task_velocity
from oacfw.distance import DistanceQuery
from oacfw.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.controllers._shapes import escobedo_approach_velocity
from oacfw_plugins.controllers.escobedo import Escobedo, EscobedoParams
from test_ding import approach_run

P = EscobedoParams()
SHAPE = (P.v_max, P.alpha, P.d_crit, P.d_notice, P.d_repulse)


def xa(d):
    return escobedo_approach_velocity(d, *SHAPE)


def xa_ref(d):
    """Eqs. (15)-(16) written out with numpy, independent of the production function, with
    the authors' exponent sign (e^{-alpha(...)}, see the production docstring)."""
    v, a, d_crit, d_notice, d_rep = SHAPE
    if d >= d_notice:
        return math.nan
    if d < d_rep:
        return float(v / (1.0 + np.exp(-a * (2.0 * d / d_crit - 1.0))) - v)
    return float(v / (1.0 + np.exp(-a * (2.0 * (d - d_crit) / (d_notice - d_crit) - 1.0))))


def test_shape_matches_the_independent_reference():
    for d in np.linspace(-0.05, 0.35, 401):
        a, b = xa(d), xa_ref(d)
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-12), d


# --- eqs. (15)-(16) ----------------------------------------------------------------------------
def test_published_defaults():
    assert (P.d_crit, P.d_notice, P.v_max, P.alpha) == (0.12, 0.30, 0.3, 10.0)


def test_eq15_changes_sign_at_d_crit_and_drops_beyond_d_notice():
    assert xa(0.12 - 1e-9) < 0.0 < xa(0.12)
    assert xa(0.12 - 1e-9) == pytest.approx(-0.3 / (1 + math.exp(10)), rel=1e-6)
    assert xa(0.12) == pytest.approx(0.3 / (1 + math.exp(10)), rel=1e-6)
    assert xa(0.0) == pytest.approx(-0.3 + 0.3 / (1 + math.exp(10)), rel=1e-9)  # ~ -V_max
    assert xa(-0.05) < xa(0.0)
    assert xa(0.3 - 1e-9) == pytest.approx(0.3 / (1 + math.exp(-10)))  # ~ +V_max
    assert xa(0.06) == pytest.approx(-0.15)  # V_a = V_max/2 at d_crit/2
    assert xa(0.21) == pytest.approx(0.15)  # V_b = V_max/2 halfway to d_notice
    for d in (0.3, 0.31, 5.0, math.inf, math.nan):
        assert math.isnan(xa(d))
    d = np.linspace(-0.1, 0.2999, 2000)
    v = np.array([xa(x) for x in d])
    assert np.all(np.diff(v) > 0)  # more approach allowed the farther away
    assert np.all(np.abs(v) < 0.3)
    assert np.all(np.sign(v) == np.where(d < 0.12, -1, 1))


@settings(max_examples=40, deadline=None)
@given(d_crit=st.floats(0.02, 0.3), extra=st.floats(0.01, 0.5), frac=st.floats(0.0, 1.0),
       v=st.floats(0.01, 2.0), alpha=st.floats(1.0, 30.0))
def test_eq15_branches_follow_d_repulse(d_crit, extra, frac, v, alpha):
    d_notice = d_crit + extra
    d_rep = frac * d_notice
    for d in np.linspace(0.0, d_notice * 0.999, 50):
        x = escobedo_approach_velocity(d, v, alpha, d_crit, d_notice, d_rep)
        if d < d_rep:
            assert -v <= x <= 0.0  # V_a - V_max
        else:
            assert 0.0 <= x <= v  # V_b
    assert math.isnan(escobedo_approach_velocity(d_notice, v, alpha, d_crit, d_notice, d_rep))


def test_params_reject_d_crit_beyond_d_notice():
    with pytest.raises(ValueError, match="d_crit < d_notice"):
        EscobedoParams(d_crit=0.4)


# --- helpers -----------------------------------------------------------------------------------
def _controller(**params) -> Escobedo:
    return Escobedo(EscobedoParams(**params), RobotModel(), 1e-3)


def _obstacles(pos, visible=True) -> Obstacles:
    pos = np.atleast_2d(np.asarray(pos, float)).copy()
    n = len(pos)
    vis = np.full(n, visible)
    pos[~vis] = np.nan
    return Obstacles(pos, np.full((n, 3), np.nan), np.zeros(n), vis)


def _reference(robot, q, velocity=(0.0, 0.0, 0.0), offset=(0.0, 0.0, 0.0)):
    robot.update(q)
    return TaskReference(robot.ee_position() + np.asarray(offset), np.eye(3),
                         np.asarray(velocity, float), np.zeros(3))


# --- rows, eq. (17) -------------------------------------------------------------------------------
def test_rows_appear_only_within_d_notice_and_eq17_scales_the_ee_velocity(robot):
    robot.update(Q_READY)
    query = DistanceQuery(robot, 1, include_base=False)
    ee = robot.ee_position().copy()
    u = np.array([1.0, 0.0, -0.3]) / np.linalg.norm([1.0, 0.0, -0.3])
    ref = _reference(robot, Q_READY, velocity=(0.0, 0.1, 0.05))
    xd0 = desired_task_velocity(robot, ref).copy()
    ctrl = _controller()
    seen = set()
    for s in np.linspace(0.01, 0.7, 70):
        obs = _obstacles(ee + s * u)
        d = float(query.compute(obs.position, obs.radius).distance[0])
        state = RobotState(0.0, Q_READY.copy(), np.zeros(7))
        ctrl.reset(state, obs)
        out = ctrl.step(state, obs, ref)
        assert out.diagnostics.n_rows == int(d < 0.30)
        cp = out.diagnostics.control_points
        assert cp.active[0] == (d < 0.30) and cp.distance[0] == pytest.approx(d)
        if d < 0.30:
            assert ctrl.ctx.h[0] == pytest.approx(xa_ref(d), abs=1e-12)
            assert cp.magnitude[0] == pytest.approx(-xa_ref(d))
        scale = min(s, 0.5) / 0.5  # the EE distance is s (tool point to point obstacle)
        assert ctrl.ee_scale == pytest.approx(scale)
        np.testing.assert_allclose(ctrl.ctx.xd, scale * xd0, atol=1e-12)
        seen.add((d < 0.30, s < 0.5))
    assert seen == {(True, True), (False, True), (False, False)}


def test_ee_approach_velocity_never_exceeds_xdot_a(robot):
    # the nearest point exactly (no switch hysteresis, see tests/test_fidelity_controllers.py)
    rows = approach_run(_controller(switch_hysteresis=0.0), robot, xa_ref, steps=2500)
    d, approach, bound = rows.T
    inside = d < 0.30
    assert inside.sum() > 200
    assert np.all(approach[inside] <= bound[inside] + 1e-6)
    # the closest point alternates between two link-7 capsules step by step, so the one not
    # constrained this step may creep closer (a property of one dynamic point per obstacle,
    # see the docstring), yet the EE slow-down of eq. 17 and the retreat rows keep it off
    assert d.min() > 0.05


# --- eq. (14) ------------------------------------------------------------------------------------
def test_mid_joint_term_moves_the_null_space_towards_the_middle(robot):
    ctrl = _controller()
    q = Q_READY.copy()
    ref = _reference(robot, q)  # hold the EE
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, Obstacles.empty())
    out = ctrl.step(state, Obstacles.empty(), ref)
    mid = 0.5 * (robot.q_lower + robot.q_upper)
    qd_mid = 2.0 * (mid - q)
    np.testing.assert_allclose(ctrl.ctx.qd_mid, qd_mid)
    assert ctrl.ctx.k == 5e-5
    J = robot.ee_jacobian(3)
    assert np.linalg.norm(J @ out.qd) < 1e-3  # the EE stays put (within 1 mm/s) ...
    N = np.eye(7) - np.linalg.pinv(J) @ J
    expected = N @ qd_mid  # ... and the null space follows qd_mid (mu = 0 here)
    assert out.qd @ expected / np.linalg.norm(expected) ** 2 > 0.9
    assert out.qd @ (mid - q) > 0.0
    # k = 0: no null-space motion
    c0 = _controller(k=0.0)
    c0.reset(state, Obstacles.empty())
    assert np.linalg.norm(c0.step(state, Obstacles.empty(), ref).qd) < 1e-3


# --- vanishing obstacles ------------------------------------------------------------------------
def test_a_vanished_obstacle_fades_linearly_then_is_forgotten(robot):
    ctrl = _controller()
    q = Q_READY.copy()
    ref = _reference(robot, q, velocity=(0.05, 0.0, 0.0))
    ee = robot.ee_position().copy()
    pos = ee + np.array([0.15, 0.0, 0.0])
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, _obstacles(pos))
    dt, n_steps = 1e-3, 700
    d, rows, scale, link = [], [], [], []
    for k in range(n_steps):
        obs = _obstacles(pos, visible=k < 100)
        state = RobotState(k * dt, q.copy(), np.zeros(7))
        out = ctrl.step(state, obs, ref)
        cp = out.diagnostics.control_points
        d.append(cp.distance[0])
        rows.append(out.diagnostics.n_rows)
        scale.append(ctrl.ee_scale)
        link.append(cp.link[0])
    d, rows, scale, link = map(np.array, (d, rows, scale, link))
    d0 = d[0]
    assert np.all(d[:100] == d0) and np.all(rows[:100] == 1)
    # invisible from step 100 (t = 0.1 s): the distance grows at L / decay_time = 1 m/s
    tau = (np.arange(100, 600) - 100) * dt
    np.testing.assert_allclose(d[100:600], d0 + 0.5 * tau / 0.5, atol=1e-12)
    np.testing.assert_allclose(scale[100:600], np.minimum((0.15 + tau) / 0.5, 1.0), atol=1e-12)
    fading = rows[100:600]
    assert np.all(fading == (d[100:600] < 0.3))  # the row fades out, no jump at the vanishing
    assert fading[0] == 1 and fading[-1] == 0
    # ... and after decay_time it is forgotten
    assert np.all(link[600:] == -1) and np.all(rows[600:] == 0) and np.all(scale[600:] == 1.0)
    # it is used again as soon as it reappears
    obs = _obstacles(pos)
    ctrl.step(RobotState(0.7, q.copy(), np.zeros(7)), obs, ref)
    assert ctrl.diagnostics.n_rows == 1


def test_decay_time_zero_forgets_at_once(robot):
    ctrl = _controller(decay_time=0.0)
    q = Q_READY.copy()
    ref = _reference(robot, q)
    pos = robot.ee_position() + np.array([0.15, 0.0, 0.0])
    ctrl.reset(RobotState(0.0, q, np.zeros(7)), _obstacles(pos))
    ctrl.step(RobotState(0.0, q, np.zeros(7)), _obstacles(pos), ref)
    assert ctrl.diagnostics.n_rows == 1
    ctrl.step(RobotState(0.001, q, np.zeros(7)), _obstacles(pos, visible=False), ref)
    assert ctrl.diagnostics.n_rows == 0 and ctrl.ee_scale == 1.0


def test_an_obstacle_never_seen_is_ignored(robot):
    ctrl = _controller()
    q = Q_READY.copy()
    ref = _reference(robot, q)
    obs = _obstacles([[0.3, 0.0, 0.5]], visible=False)
    ctrl.reset(RobotState(0.0, q, np.zeros(7)), obs)
    out = ctrl.step(RobotState(0.0, q, np.zeros(7)), obs, ref)
    assert out.diagnostics.n_rows == 0 and out.diagnostics.control_points.link[0] == -1
