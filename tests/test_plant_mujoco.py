"""The MuJoCo plant: its kinematics against Pinocchio, limits against libfranka, tracking,
contacts and self-collisions against the ground truth, whole runs read by every metric.

Skipped as a whole when MuJoCo is not installed.  About 20 s on a 2-core VM (most of it the two 2 s runs).
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

if importlib.util.find_spec("mujoco") is None:
    pytest.skip("mujoco is not installed (pip install 'oacfw[mujoco]')",
                allow_module_level=True)

from oacfw.distance import SelfDistance  # noqa: E402
from oacfw.errors import OacfwError, ParameterError  # noqa: E402
from oacfw.params import validate_params  # noqa: E402
from oacfw.robot import Q_READY, RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw.testing.plants import check_plant  # noqa: E402
from oacfw.trace import RunData  # noqa: E402
from oacfw.types import Obstacles  # noqa: E402
from oacfw_plugins.plants._mujoco_model import build_panda  # noqa: E402
from oacfw_plugins.plants.mujoco import MuJoCoParams, MuJoCoPlant  # noqa: E402

DT = 1e-3
#: libfranka's joint position limits [rad] (Franka's "Robot and interface specifications").
LIBFRANKA_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
LIBFRANKA_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
#: The Panda's joint torque limits [Nm] (same document).
LIBFRANKA_TAU_MAX = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
#: Kinematics tolerance against Pinocchio: both in double precision on the same URDF.
FK_TOL = 1e-9


def _obstacle(pos, radius=0.0) -> Obstacles:
    return Obstacles(np.array([pos], float), np.zeros((1, 3)), np.array([radius]),
                     np.array([True]))


FAR = _obstacle((3.0, 3.0, 3.0), 0.05)


def _plant(**kw) -> MuJoCoPlant:
    return MuJoCoPlant(MuJoCoParams(**kw), RobotModel(), DT)


@pytest.fixture(scope="module")
def panda():
    return build_panda((0.05,), DT / 3, tuple(MuJoCoParams().kp), tuple(MuJoCoParams().kv))


def test_every_link_pose_equals_pinocchio_over_random_configurations(panda):
    import mujoco

    m, d = panda.model, mujoco.MjData(panda.model)
    robot = RobotModel()
    frames = {name: robot.model.getFrameId(name) for name in panda.robot_body.values()}
    assert {"panda_link7", "panda_hand", "panda_hand_tcp", "panda_leftfinger"} <= set(frames)
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        d.qpos[panda.qpos] = q
        mujoco.mj_kinematics(m, d)
        robot.update(q)
        for body, name in panda.robot_body.items():
            pose = robot.data.oMf[frames[name]]
            np.testing.assert_allclose(d.xpos[body], pose.translation, atol=FK_TOL,
                                       err_msg=name)
            np.testing.assert_allclose(d.xmat[body].reshape(3, 3), pose.rotation,
                                       atol=FK_TOL, err_msg=name)


def test_joint_and_torque_limits_are_libfrankas(panda):
    m = panda.model
    jid = [m.joint(f"panda_joint{i}").id for i in range(1, 8)]
    np.testing.assert_array_equal(m.jnt_range[jid, 0], LIBFRANKA_Q_MIN)
    np.testing.assert_array_equal(m.jnt_range[jid, 1], LIBFRANKA_Q_MAX)
    np.testing.assert_array_equal(m.jnt_actfrcrange[jid, 1], LIBFRANKA_TAU_MAX)
    np.testing.assert_array_equal(m.jnt_actfrcrange[jid, 0], -np.array(LIBFRANKA_TAU_MAX))
    assert m.jnt_actfrclimited[jid].all() and m.jnt_actgravcomp[jid].all()
    robot = RobotModel()
    np.testing.assert_array_equal(robot.q_lower, LIBFRANKA_Q_MIN)
    np.testing.assert_array_equal(robot.q_upper, LIBFRANKA_Q_MAX)


def test_conforms_to_the_plant_checks():
    report = check_plant(MuJoCoPlant)
    assert not report.failures, report.failures


def test_params_name_the_field_and_what_is_allowed():
    with pytest.raises(ParameterError, match=r"plant\.kp.*7 finite values"):
        validate_params(MuJoCoParams, {"kp": [1.0] * 6}, "plant", "plant mujoco")
    with pytest.raises(ParameterError, match=r"plant\.substeps"):
        validate_params(MuJoCoParams, {"substeps": 0}, "plant", "plant mujoco")


def test_gui_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    plant = _plant(gui=True)
    with pytest.raises(OacfwError, match="display"):
        plant.reset(Q_READY, FAR)
    plant.close()


def test_smooth_command_is_tracked_and_gravity_held():
    """A 0.6 rad/s, 0.5 Hz sine on every joint: measured velocity within 1e-2 rad/s and q
    within 2e-3 rad of the integrated command (the default gains); zero holds the arm."""
    plant = _plant()
    try:
        plant.reset(Q_READY, FAR)
        for _ in range(200):
            state = plant.step(np.zeros(7), FAR)
        assert np.abs(state.q - Q_READY).max() < 1e-6
        amp = np.array([0.6, -0.6, 0.6, 0.6, -0.6, 0.6, -0.6])
        q_int, v_err, q_err = state.q.copy(), 0.0, 0.0
        for k in range(1000):
            cmd = amp * np.sin(np.pi * k * DT)
            state = plant.step(cmd, FAR)
            q_int += cmd * DT
            v_err = max(v_err, np.abs(state.qd - cmd).max())
            q_err = max(q_err, np.abs(state.q - q_int).max())
        assert v_err < 1e-2 and q_err < 2e-3, (v_err, q_err)
    finally:
        plant.close()


def test_command_is_clipped_to_eq2_bounds_at_a_limit():
    q0 = Q_READY.copy()
    q0[3] = -3.0718 + 1e-4  # joint 4 at its lower limit
    plant = _plant()
    try:
        plant.reset(q0, FAR)
        cmd = np.zeros(7)
        cmd[3] = -1.0
        for _ in range(100):
            state = plant.step(cmd, FAR)
        assert state.q[3] >= -3.0718 - 1e-3
    finally:
        plant.close()


# --- contacts ------------------------------------------------------------------------
def test_obstacle_in_the_arm_is_a_contact_and_is_not_pushed():
    plant = _plant()
    try:
        plant.reset(Q_READY, FAR)
        target = (0.25, 0.0, 0.6)  # inside the upper arm at the ready posture
        seen = set()
        for _ in range(50):
            state = plant.step(np.zeros(7), _obstacle(target, 0.05))
            seen.update(plant.events.contacts)
        np.testing.assert_array_equal(plant.data.mocap_pos[0], target)
        assert seen and all(o == "obstacle:0" for _, o in seen)
        assert np.abs(state.q - Q_READY).max() > 1e-3  # the arm was pushed, not the sphere
        assert plant.events.terminated is None  # contacts do not end a run by default
        plant.step(np.zeros(7), _obstacle((0.0, 0.0, 1.5), 0.0))  # 0.4 m above the arm
        assert plant.events.contacts == ()
    finally:
        plant.close()


def test_base_link_contact_is_detected():
    plant = _plant()
    try:
        plant.reset(Q_READY, FAR)
        plant.step(np.zeros(7), _obstacle((0.1, 0.0, 0.05), 0.05))
        assert ("panda_link0", "obstacle:0") in plant.events.contacts
    finally:
        plant.close()


def test_an_obstacle_contact_implies_a_negative_capsule_clearance():
    """The ground truth's clearance is to the capsules, which enclose the link meshes: a
    MuJoCo contact of a sphere with a mesh hull means the capsule clearance is <= 0 (1 mm
    for two collision libraries); spheres placed at random around the arm at random
    configurations touch it often enough to tell."""
    from oacfw.distance import DistanceQuery

    robot = RobotModel()
    query = DistanceQuery(robot, 1)
    plant = _plant(gravity=False, self_collision=False)
    rng = np.random.default_rng(2)
    touched = 0
    try:
        for _ in range(200):
            q = rng.uniform(robot.q_lower, robot.q_upper)
            robot.update(q)
            link = rng.integers(1, 8)
            centre = robot.joint_origin(int(link)) + rng.normal(0.0, 0.08, 3)
            obs = _obstacle(centre, 0.03)
            plant.reset(q, obs)
            plant.step(np.zeros(7), obs)
            if any(o == "obstacle:0" for _, o in plant.events.contacts):
                touched += 1
                (d,), _, _ = query.clearance_lists(q, obs.position, [0.03])
                assert d < 1e-3, (q, centre, d)
    finally:
        plant.close()
    assert touched > 30


def test_terminate_on_contact_option():
    plant = _plant(terminate_on_contact=True)
    try:
        plant.reset(Q_READY, FAR)
        plant.step(np.zeros(7), _obstacle((0.25, 0.0, 0.6), 0.05))
        reason = plant.events.terminated
        assert reason.startswith("contact: ") and reason.endswith("at t=0.000 s")
    finally:
        plant.close()


def test_self_collisions_agree_with_the_ground_truth_self_distance():
    """Over random configurations MuJoCo reports a self-collision exactly where the
    ground truth the runner records (SelfDistance: SRDF-filtered pairs, convex hulls of the
    link meshes) is negative, and names the same pair; configurations within 1 mm of
    contact are left out (two collision libraries)."""
    robot = RobotModel()
    truth = SelfDistance(robot)
    plant = _plant(gravity=False, terminate_on_self_collision=False)
    rng = np.random.default_rng(11)
    hits = checked = 0
    try:
        for _ in range(300):
            q = rng.uniform(robot.q_lower, robot.q_upper)
            found = truth.closest(q)
            if abs(found.distance) < 1e-3:
                continue
            plant.reset(q, FAR)
            plant.step(np.zeros(7), FAR)
            ev = plant.events
            checked += 1
            assert ev.self_collision == (found.distance < 0.0), (q, found)
            if ev.self_collision:
                hits += 1
                names = {"-".join(sorted(pair)) for pair in ev.contacts}
                assert "-".join(sorted(truth.pair_names[found.pair].split("-"))) in names
                assert ev.terminated is None
    finally:
        plant.close()
    assert checked > 250 and hits > 5


def test_self_collision_ends_the_episode_by_default():
    robot = RobotModel()
    truth = SelfDistance(robot)
    rng = np.random.default_rng(5)
    q = next(q for q in (rng.uniform(robot.q_lower, robot.q_upper) for _ in range(1000))
             if truth.closest(q).distance < -5e-3)
    plant = _plant()
    try:
        plant.reset(q, FAR)
        plant.step(np.zeros(7), FAR)
        assert plant.events.terminated.startswith("self_collision: panda_")
        assert " at t=0.000 s (hulls " in plant.events.terminated  # the ground truth's
        plant.reset(Q_READY, FAR)
        plant.step(np.zeros(7), FAR)
        assert plant.events.contacts == () and plant.events.terminated is None
    finally:
        plant.close()
    off = _plant(self_collision=False)
    try:
        off.reset(q, FAR)
        off.step(np.zeros(7), FAR)
        assert not off.events.self_collision and off.events.terminated is None
    finally:
        off.close()


# --- whole runs ------------------------------------------------------------------------
def _run(tmp, name, plant, seed=0):
    out = tmp / name
    result = run({"controller": {"name": "flacco"}, "seed": seed,
                  "scenario": {"name": "drdo", "params": {"duration": 2.0}},
                  "plant": {"name": plant, "params": {}}}, out)
    return result, RunData.load(out)


def test_a_run_is_read_by_every_metric_and_repeats_exactly(tmp_path):
    runs = {p: _run(tmp_path, p, p) for p in ("kinematic", "mujoco")}
    (rk, dk), (rm, dm) = runs["kinematic"], runs["mujoco"]
    assert rm.status == "completed", rm.error
    assert rm.plant.name == "mujoco"
    # every metric of the kinematic run is there, finite where it is finite there
    assert set(rm.metrics) == set(rk.metrics)
    for key, value in rk.metrics.items():
        assert np.isfinite(rm.metrics[key]) == np.isfinite(value), key
    # the same task before the obstacle moves (t < 0.9 s), within the velocity loop's lag
    n = 900
    diff = np.linalg.norm(dm.trace.ee_pos[:n] - dk.trace.ee_pos[:n], axis=1)
    assert diff.max() < 2e-3, diff.max()
    again, da = _run(tmp_path, "again", "mujoco")
    for key in dm.trace.keys():
        if key != "compute_us":
            np.testing.assert_array_equal(dm.trace[key], da.trace[key], err_msg=key)


@pytest.mark.skipif(not os.environ.get("OACFW_GUI_TESTS"),
                    reason="GUI tests are opt-in: set OACFW_GUI_TESTS=1 and DISPLAY")
def test_gui_run_computes_the_same_trace(tmp_path):
    out = {}
    for gui in (False, True):
        run({"controller": {"name": "baseline"},
             "scenario": {"name": "drdo", "params": {"duration": 1.0}},
             "plant": {"name": "mujoco", "params": {"gui": gui}}}, tmp_path / str(gui))
        out[gui] = RunData.load(tmp_path / str(gui)).trace
    np.testing.assert_array_equal(out[False].q, out[True].q)
