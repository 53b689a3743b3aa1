"""The baseline (eq. 3 + eq. 11 damping, eq. 2 bounds) tracks the paper's tasks."""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.runner import run
from oacfw.trace import Trace


def _episode(tmp_path_factory, scenario, **params):
    out = tmp_path_factory.mktemp(f"{scenario}")
    result = run({"controller": {"name": "baseline"},
                  "scenario": {"name": scenario, "params": {"obstacle_enabled": False, **params}}},
                 out)
    return result, Trace.load(out / "trace.npz")


@pytest.fixture(scope="module")
def drdo(tmp_path_factory):
    return _episode(tmp_path_factory, "drdo", duration=6.0)


@pytest.fixture(scope="module")
def srdo(tmp_path_factory):
    return _episode(tmp_path_factory, "srdo", duration=3.0)


def test_baseline_tracks_the_drdo_circle_within_5mm_after_half_a_second(drdo):
    result, tr = drdo
    assert result.status == "completed" and result.qp_fallbacks == 0
    err = np.linalg.norm(tr.ee_pos - tr.ee_pos_des, axis=1)
    assert err[tr.t >= 0.5].max() < 5e-3
    # and it really went round: the EE covered most of a lap in 6 s at 0.3 m/s
    path = np.linalg.norm(np.diff(tr.ee_pos, axis=0), axis=1).sum()
    assert path == pytest.approx(0.3 * 5.5, rel=0.02)


def test_baseline_holds_the_srdo_point_within_1mm(srdo):
    result, tr = srdo
    err = np.linalg.norm(tr.ee_pos - np.array([0.4, 0.0, 0.45]), axis=1)
    assert err.max() < 1e-3


def test_commands_never_leave_the_eq2_bounds(drdo, srdo, robot):
    for _, tr in (drdo, srdo):
        assert np.all(np.abs(tr.qd_cmd) <= robot.qd_max + 1e-12)
        assert np.all(tr.q >= robot.q_lower) and np.all(tr.q <= robot.q_upper)
        at_upper = tr.q >= robot.q_upper
        at_lower = tr.q <= robot.q_lower
        assert np.all(tr.qd_cmd[at_upper] <= 0) and np.all(tr.qd_cmd[at_lower] >= 0)


def test_pose_task_also_holds_the_orientation(tmp_path_factory):
    _, tr = _episode(tmp_path_factory, "drdo", duration=2.0, task_space="pose")
    err = np.linalg.norm(tr.ee_pos - tr.ee_pos_des, axis=1)
    assert err[tr.t >= 0.5].max() < 5e-3
    rot_err = np.einsum("tij,tij->t", tr.ee_rot, tr.ee_rot_des)  # trace(R^T R_des)
    assert np.all(rot_err > 3 - 1e-4)  # within ~0.5 deg


def test_joint_limits_are_respected_when_the_task_pulls_past_them(registry, robot):
    """Start with the base joint near its upper limit (2.8973 rad) and ask for an EE
    position further round: joint 1 is driven into its limit; eq. 2 must stop it there."""
    from oacfw.robot import Q_READY, RobotModel
    from oacfw.types import Obstacles, TaskReference

    dt = 1e-3
    ctrl_cls = registry.get("controller", "baseline").cls
    ctrl = ctrl_cls(ctrl_cls.Params(), RobotModel(), dt)
    plant_cls = registry.get("plant", "kinematic").cls
    plant = plant_cls(plant_cls.Params(), RobotModel(), dt)
    none = Obstacles.empty()
    q0 = Q_READY.copy()
    q0[0] = 2.8
    state = plant.reset(q0, none)
    ctrl.reset(state, none)
    robot.update(q0)
    r, z = np.hypot(*robot.ee_position()[:2]), robot.ee_position()[2]
    target = np.array([r * np.cos(3.5), r * np.sin(3.5), z])
    ref = TaskReference(target, np.eye(3), np.zeros(3), np.zeros(3))
    q1, binding = [], False
    for _ in range(3000):
        out = ctrl.step(state, none, ref)
        assert out.qd[0] <= max((robot.q_upper[0] - state.q[0]) / dt, 0.0) + 1e-12
        binding |= bool(out.diagnostics.bounds_active[0])
        state = plant.step(out.qd, none)
        q1.append(state.q[0])
    # an interior-point solution stays ~1e-6 inside its bounds, hence 1e-5 rad
    assert max(q1) == pytest.approx(robot.q_upper[0], abs=1e-5)  # reached the limit...
    assert max(q1) <= robot.q_upper[0]  # ...and never passed it
    assert binding  # the diagnostics saw the bound bind
