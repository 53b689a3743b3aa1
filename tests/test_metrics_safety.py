"""Safety & task metric and the virtual-constraint metric on synthetic traces."""

from __future__ import annotations

import numpy as np
import pytest
from oac_synthetic import make_trace, run_of

from oacfw.robot import Q_READY, RobotModel
from oacfw.types import SolveStatus
from oacfw_plugins.metrics.safety import Safety
from oacfw_plugins.metrics.virtual_constraints import VirtualConstraints

DT = 1e-3


def test_collision_path_stop_limits_fallbacks_switches():
    T = 1000
    t = np.arange(T) * DT
    # EE moves along x at 0.1 m/s for 0.5 s, then stands still; the reference keeps going
    x = np.minimum(t, 0.5) * 0.1
    ee = np.stack([x, 0 * t, 0 * t], axis=1)
    des = np.stack([t * 0.1, 0 * t, 0 * t], axis=1)
    clearance = np.ones((T, 1))
    clearance[100:150, 0] = -0.002
    clearance[120, 0] = -0.01
    in_contact = np.zeros(T, bool)
    in_contact[300:310] = True  # plant contact without negative clearance still counts
    robot = RobotModel()
    q = np.tile(Q_READY, (T, 1))
    q[200:220, 3] = robot.q_upper[3]  # one arrival at a limit
    q[400:410, 0] = robot.q_lower[0] + 1e-4  # a second arrival, another joint
    status = np.zeros(T, np.int64)
    status[[5, 6, 7]] = int(SolveStatus.INFEASIBLE)
    status[8] = int(SolveStatus.FALLBACK)
    status[9] = int(SolveStatus.NOT_APPLICABLE)
    cp_link = np.full((T, 1), 7)
    cp_pos = np.zeros((T, 1, 3))
    cp_pos[600:, 0, 2] = 0.3  # a jump of 0.3 m in one step: a switch
    cp_link[800:, 0] = 5  # another body: a switch
    selfc = np.zeros(T, bool)
    selfc[900:903] = True  # the plant's own report
    self_caps = np.ones(T)
    self_caps[890:910] = -0.02  # the capsules overlap longer than the meshes
    self_clear = np.ones(T)
    self_clear[895:905] = -0.004
    self_clear[897] = -0.007
    tr = make_trace(T, DT, K=1, ee_pos=ee, ee_pos_des=des, clearance=clearance,
                    in_contact=in_contact, q=q, status=status, cp_link=cp_link,
                    cp_pos=cp_pos, self_collision=selfc, self_clearance=self_clear,
                    self_clearance_capsule=self_caps)
    s = Safety().compute(run_of(tr)).scalars
    assert s["collision_time"] == pytest.approx(60 * DT)
    assert s["max_penetration"] == pytest.approx(0.01)
    assert s["plant_self_collision_steps"] == 3
    assert s["self_collision_steps"] == 10
    assert s["self_collision_steps_capsule"] == 20
    assert s["max_self_penetration"] == pytest.approx(0.007)
    assert s["path_length"] == pytest.approx(0.05, abs=1e-9)
    assert s["path_length_error"] == pytest.approx(0.0999 - 0.05, abs=1e-9)
    # stopped from t = 0.5 s (the speed sample of the step that reaches 0.05 is still 0.1)
    assert s["time_stopped"] == pytest.approx(0.499, abs=1.5 * DT)
    assert s["joint_limit_hits"] == 2
    assert s["qp_fallbacks"] == 4
    # the jump of 0.3 m at 600 is genuine (held 200 steps); the change of body at 800 leaves
    # the point where it was: a hop, counted as chatter
    assert s["cp_switches"] == 1 and s["cp_chatter"] == 1


def test_static_reference_holding_still_is_not_stopped():
    T = 200
    tr = make_trace(T, DT, ee_pos=np.full((T, 3), 0.4), ee_pos_des=np.full((T, 3), 0.4))
    s = Safety().compute(run_of(tr)).scalars
    assert s["time_stopped"] == 0.0 and s["path_length"] == 0.0
    assert s["collision_time"] == 0.0 and s["max_penetration"] == 0.0


def test_no_obstacles_gives_nan_penetration():
    s = Safety().compute(run_of(make_trace(10, N=0))).scalars
    assert np.isnan(s["max_penetration"]) and s["collision_time"] == 0.0


def test_virtual_constraints_follow_the_closest_control_point():
    T = 6
    link = np.array([[7, 5], [7, 5], [7, 5], [7, -1], [-1, -1], [7, 5]])
    dist = np.array([[0.3, 0.2], [0.25, 0.3], [0.2, 0.1], [0.15, 0.0], [0.0, 0.0],
                     [0.4, 0.5]])
    mag = np.array([[0.1, 0.2], [0.3, 0.1], [0.4, 0.6], [0.5, 9.0], [9.0, 9.0], [0.0, 0.0]])
    active = np.array([[1, 1], [1, 0], [1, 1], [1, 1], [0, 0], [0, 0]], bool)
    tr = make_trace(T, 0.01, K=2, cp_link=link, cp_dist=dist, cp_mag=mag, cp_active=active)
    out = VirtualConstraints().compute(run_of(tr))
    m, d = out.series["vc_magnitude"], out.series["vc_distance"]
    np.testing.assert_allclose(m[:4], [0.2, 0.3, 0.6, 0.5])
    np.testing.assert_allclose(d[:4], [0.2, 0.25, 0.1, 0.15])
    assert np.isnan(m[4]) and np.isnan(d[4])  # no control point used
    assert m[5] == 0.0 and d[5] == 0.4  # used but inactive
    np.testing.assert_array_equal(out.series["vc_active"], [1, 1, 1, 1, 0, 0])
    s = out.scalars
    assert s["vc_magnitude_max"] == pytest.approx(0.6)  # slot 1 of step 3 is unused
    # slot 1: 0.2 -> 0 (inactive) -> 0.6 -> 0 (unused): fastest change 0.6 per 0.01 s
    assert s["vc_magnitude_rate_max"] == pytest.approx(60.0)
    assert s["vc_min_distance"] == pytest.approx(0.1)


def test_virtual_constraints_without_control_points():
    out = VirtualConstraints().compute(run_of(make_trace(5)))
    assert all(np.isnan(v) for v in out.scalars.values())
    assert np.isnan(out.series["vc_magnitude"]).all()
