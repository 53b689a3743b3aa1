"""Commanded-motion limit checks (issue 14 items 5 and 12): libfranka's limit tables
against the source, and hand-computed command streams."""

from __future__ import annotations

import numpy as np
import pytest
from oac_synthetic import make_trace, run_of

from oacfw.robot import JERK_MAX, Q_READY, QDD_MAX, RobotModel
from oacfw_plugins.metrics._commanded import check_commands
from oacfw_plugins.metrics.jerk import Jerk

DT = 1e-3

# libfranka (frankaemika/libfranka, include/franka/rate_limiting.h, the Panda's releases up to
# 0.9): kMaxJointAcceleration {15, 7.5, 10, 12.5, 15, 20, 20} and kMaxJointJerk {7500, 3750,
# 5000, 6250, 7500, 10000, 10000}, each "- kLimitEps" (1e-3); kMaxJointVelocity 2.175 (joints
# 1-4) and 2.61 (5-7) less margins; Franka's FCI documentation, "Limits for Panda", gives the
# same numbers and the joint position limits below.
SOURCE_ACC = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
SOURCE_JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
SOURCE_VEL = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
SOURCE_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
SOURCE_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]


def test_limit_tables_are_libfrankas(robot):
    np.testing.assert_allclose(QDD_MAX, SOURCE_ACC, atol=1e-3)
    np.testing.assert_allclose(JERK_MAX, SOURCE_JERK, atol=1e-3)
    np.testing.assert_allclose(robot.qd_max, SOURCE_VEL, atol=1e-9)
    np.testing.assert_allclose(robot.q_lower, SOURCE_Q_MIN, atol=1e-9)
    np.testing.assert_allclose(robot.q_upper, SOURCE_Q_MAX, atol=1e-9)
    np.testing.assert_allclose(robot.qdd_max, SOURCE_ACC, atol=1e-3)
    np.testing.assert_allclose(robot.jerk_max, SOURCE_JERK, atol=1e-3)


def _check(qd_cmd, q=None, robot=None):
    robot = robot or RobotModel()
    q = np.tile(Q_READY, (len(qd_cmd), 1)) if q is None else q
    return check_commands(qd_cmd, q, DT, robot.qd_max, robot.q_lower, robot.q_upper)


def test_a_ramp_is_checked_per_joint_against_its_own_limits():
    # 7 rad/s^2 for 100 ms from rest: below joint 2's 7.5 rad/s^2, but its start and end are
    # jerks of +-7000 rad/s^3, over joint 2's 3750 and under joint 6's 10000
    T = 300
    ramp = np.zeros(T)
    ramp[50:150] = 7.0 * DT * np.arange(1, 101)
    ramp[150:] = ramp[149]
    for j, jerk_over in ((1, True), (5, False)):
        qd = np.zeros((T, 7))
        qd[:, j] = ramp
        c = _check(qd)
        assert c.acc[50, j] == pytest.approx(7.0) and c.acc[150, j] == pytest.approx(0.0)
        assert c.jerk[50, j] == pytest.approx(7000.0) and c.jerk[150, j] == pytest.approx(-7000.0)
        assert c.acc_ratio == pytest.approx(7.0 / SOURCE_ACC[j])
        assert c.jerk_ratio == pytest.approx(7000.0 / SOURCE_JERK[j])
        assert c.acc_violations == 0 and c.vel_violations == 0
        assert c.jerk_violations == (2 if jerk_over else 0)
        assert c.first_violation == (50 if jerk_over else -1)
        assert c.violating.sum() == c.jerk_violations


def test_a_first_command_from_rest_is_a_jump_the_robot_rejects():
    qd = np.zeros((10, 7))
    qd[:, 0] = 0.01  # 10 mrad/s at once: 10 rad/s^2 (< 15) but 1e4 rad/s^3 (> 7500)
    c = _check(qd)
    assert c.acc[0, 0] == pytest.approx(10.0) and c.jerk[0, 0] == pytest.approx(1e4)
    assert c.jerk[1, 0] == pytest.approx(-1e4)  # and the acceleration stops as suddenly
    assert c.first_violation == 0 and c.jerk_violations == 2 and c.acc_violations == 0


def test_velocity_at_the_limit_passes_and_above_it_fails(robot):
    qd = np.vstack([np.zeros((5, 7)), robot.qd_max])  # rest, then every joint at its limit
    assert _check(qd, robot=robot).vel_violations == 0
    qd[-1, 4] *= 1.001
    c = _check(qd, robot=robot)
    assert c.vel_violations == 1 and c.vel_ratio == pytest.approx(1.001)


def test_a_command_crossing_a_position_limit_is_counted(robot):
    q = np.tile(Q_READY, (3, 1))
    q[:, 3] = robot.q_upper[3] - 1e-4
    qd = np.zeros((3, 7))
    assert _check(qd, q, robot).position_violations == 0
    qd[1:, 3] = 0.2  # would move 2e-4 rad in one step: past the limit
    assert _check(qd, q, robot).position_violations == 2


def test_jerk_metric_reports_the_checks_and_the_time_to_abort():
    T = 2000
    qd = np.zeros((T, 7))
    qd[1200:, 2] = 0.05  # a 50 mrad/s step of joint 3 at t = 1.2 s
    s = Jerk().compute(run_of(make_trace(T, DT, qd_cmd=qd, qd=qd))).scalars
    assert s["cmd_would_abort"] == 1 and s["cmd_time_to_abort"] == pytest.approx(1.2)
    assert s["cmd_acc_limit_ratio"] == pytest.approx(50.0 / SOURCE_ACC[2])
    assert s["cmd_jerk_limit_ratio"] == pytest.approx(5e4 / SOURCE_JERK[2])
    assert s["cmd_acc_violations"] == 1 and s["cmd_jerk_violations"] == 2
    smooth = Jerk().compute(run_of(make_trace(T, DT))).scalars
    assert smooth["cmd_would_abort"] == 0 and smooth["cmd_time_to_abort"] == pytest.approx(2.0)
    for k in ("cmd_acc_limit_ratio", "cmd_jerk_limit_ratio", "cmd_would_abort"):
        assert next(x for x in Jerk.scalars if x.name == k).direction == "lower"
    assert next(x for x in Jerk.scalars if x.name == "cmd_time_to_abort").direction == "higher"
