"""Independent references for the metrics and the published constants (issue 14 item 12):
every scalar's direction, the tracking error, clearance with several obstacles, the eq. (11)
damping rule and the pose task, each against a hand-computed case or a second library."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
from oac_synthetic import make_trace, run_of
from scipy.spatial.transform import Rotation

from oacfw.controller import desired_task_velocity
from oacfw.distance import DistanceQuery
from oacfw.robot import Q_READY
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.metrics.safety import Safety

DT = 1e-3

#: Which way is better, from what each scalar measures (not from the code): more clearance,
#: manipulability and time before an abort are better, and so are the headline score, its
#: success gate and its factors (fractions of the task done well); everything else counts
#: something bad.
HIGHER = ("min_clearance", "vc_min_distance", "ee_manip_min", "ee_manip_mean",
          "cp_manip_min", "cp_manip_mean", "cmd_time_to_abort", "score", "success",
          "score_task", "score_tracking", "score_path", "score_motion")
LOWER = re.compile(
    r"^(jerk_(peak|rms|limit_ratio)(_q[1-7])?|cmd_(acc|jerk|vel)_limit_ratio|"
    r"cmd_(acc|jerk|vel|position)_violations|cmd_would_abort|manip_jumps|manip_jump_max|"
    r"projection_mean|projection_above_0_9|collision_steps|collision_time|max_penetration|"
    r"self_collision_steps(_capsule)?|plant_self_collision_steps|max_self_penetration|"
    r"path_length(_error)?|time_stopped|joint_limit_hits|qp_fallbacks|cp_switches|cp_chatter|"
    r"ee_error_(rms|max)|vc_magnitude_max|vc_magnitude_rate_max)$")


def test_every_built_in_scalar_points_the_right_way(registry):
    seen = 0
    for spec in registry:
        if spec.kind != "metric" or not spec.cls.__module__.startswith("oacfw_plugins."):
            continue
        for s in spec.cls.scalars:
            want = "higher" if s.name in HIGHER else "lower" if LOWER.match(s.name) else None
            assert want is not None, (f"{spec.name}.{s.name}: add it to HIGHER or LOWER in "
                                      f"{__file__} with the reason")
            assert s.direction == want, f"{spec.name}.{s.name} should be {want}-is-better"
            seen += 1
    assert seen >= 60  # every scalar of the five built-in metrics


def test_tracking_error_rms_and_max_by_hand():
    T = 4
    des = np.zeros((T, 3))
    ee = np.array([[0.0, 0.0, 0.0], [0.003, 0.004, 0.0], [0.0, 0.0, -0.012], [0.0, 0.0, 0.0]])
    s = Safety().compute(run_of(make_trace(T, DT, ee_pos=ee, ee_pos_des=des))).scalars
    # errors 0, 5, 12, 0 mm
    assert s["ee_error_rms"] == pytest.approx(np.sqrt((0.005**2 + 0.012**2) / 4), rel=1e-12)
    assert s["ee_error_max"] == pytest.approx(0.012, rel=1e-12)


def test_min_clearance_is_over_every_obstacle_and_step():
    T = 5
    c = np.array([[0.30, 0.20, 0.50], [0.25, 0.15, 0.40], [0.20, 0.12, 0.35],
                  [0.22, 0.18, -0.01], [0.30, 0.30, 0.30]])
    s = Safety().compute(run_of(make_trace(T, DT, N=3, clearance=c))).scalars
    assert s["min_clearance"] == pytest.approx(-0.01)  # the third obstacle, step 3
    assert s["collision_steps"] == 1 and s["max_penetration"] == pytest.approx(0.01)


def _point_capsule_distance(robot, gd, p) -> float:
    """Distance [m] from point p to the robot's capsule model: segment-point geometry on the
    capsules' axes (placement z, +-halfLength) minus their radii, numpy only."""
    best = np.inf
    for i, g in enumerate(robot.capsules.geometryObjects):
        M, h, r = gd.oMg[i], g.geometry.halfLength, g.geometry.radius
        a, b = M.translation - h * M.rotation[:, 2], M.translation + h * M.rotation[:, 2]
        s = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (a + s * (b - a)))) - r)
    return best


def test_clearance_with_three_obstacles_matches_point_capsule_geometry(robot, rng):
    query = DistanceQuery(robot, 3, include_base=True)
    radius = [0.0, 0.05, 0.02]
    for _ in range(4):
        q = rng.uniform(robot.q_lower + 0.1, robot.q_upper - 0.1)
        robot.update(q)
        gd = pin.GeometryData(robot.capsules)
        pin.updateGeometryPlacements(robot.model, robot.data, robot.capsules, gd)
        pos = robot.ee_position() + rng.normal(0.0, 0.25, (3, 3))
        dist, link, _ = query.clearance_lists(q, pos, radius)
        ref = [_point_capsule_distance(robot, gd, p) - r for p, r in zip(pos, radius)]
        np.testing.assert_allclose(dist, ref, atol=1e-6)
        assert all(k >= 0 for k in link)


def _baseline(registry, robot, **params):
    cls = registry.get("controller", "baseline").cls
    return cls(cls.Params(**params), robot, DT)


def test_eq11_damping_rule_by_hand(registry, robot):
    c = _baseline(registry, robot, lambda0=0.1, w0=1e-3)
    # mu = lambda0 (1 - w/w0)^2 below w0, 0 above
    for w, mu in ((0.0, 0.1), (2.5e-4, 0.1 * 0.75**2), (5e-4, 0.025), (1e-3, 0.0), (0.07, 0.0)):
        assert c.manipulability_damping(w) == pytest.approx(mu, abs=1e-15)
    fixed = _baseline(registry, robot, mu=0.3)
    assert fixed.manipulability_damping(0.0) == fixed.manipulability_damping(1.0) == 0.3


def test_damped_step_is_the_damped_least_squares_solution(registry, robot):
    # with no bound active the QP of eqs. (1), (3), (11) is unconstrained: its minimiser is
    # (J^T J + (mu + reg) I)^-1 J^T xd, solved here with numpy
    mu = 0.05
    c = _baseline(registry, robot, mu=mu)
    state = RobotState(0.0, Q_READY.copy(), np.zeros(7))
    c.reset(state, Obstacles.empty())
    robot.update(Q_READY)
    p, R = robot.ee_position().copy(), robot.ee_rotation().copy()
    ref = TaskReference(p + [0.01, -0.004, 0.002], R, np.array([0.02, 0.0, 0.0]), np.zeros(3))
    qd = c.step(state, Obstacles.empty(), ref).qd
    J = robot.ee_jacobian(3)
    xd = np.array([0.02, 0.0, 0.0]) + 2.5 * np.array([0.01, -0.004, 0.002])
    reg = c.params.regularization
    want = np.linalg.solve(J.T @ J + (mu + reg) * np.eye(7), J.T @ xd)
    np.testing.assert_allclose(qd, want, atol=1e-7)
    assert np.linalg.norm(J @ qd - xd) > 1e-3  # mu = 0.05 visibly damps the task


def test_pose_task_velocity_against_scipy_rotations(robot, rng):
    robot.update(Q_READY)
    p, R = robot.ee_position().copy(), robot.ee_rotation().copy()
    for _ in range(3):
        delta = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3))
        R_ref = delta.as_matrix() @ R
        v, w = rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.1, 3)
        ref = TaskReference(p + [0.02, 0.0, -0.01], R_ref, v, w, space="pose",
                            position_gain=2.0, orientation_gain=3.0)
        xd = desired_task_velocity(robot, ref)
        assert xd.shape == (6,)
        np.testing.assert_allclose(xd[:3], v + 2.0 * np.array([0.02, 0.0, -0.01]), atol=1e-12)
        # the world-frame rotation error R_ref R^T is delta itself: its rotation vector
        np.testing.assert_allclose(xd[3:], w + 3.0 * delta.as_rotvec(), atol=1e-9)
        ref.space = "position"
        assert desired_task_velocity(robot, ref).shape == (3,)
