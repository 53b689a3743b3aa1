"""Robot model: Jacobians against finite differences, distances against brute force."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import random_q

from oacfw.distance import DistanceQuery
from oacfw.robot import JERK_MAX, Q_READY, QDD_MAX, RobotModel, manipulability, panda_files

FD_STEP = 1e-7
FD_TOL = 1e-6  # [m/rad] central differences of FK are accurate to ~1e-9 at this step


def _fd_jacobian(f, q):
    cols = []
    for i in range(7):
        e = np.zeros(7)
        e[i] = FD_STEP
        cols.append((f(q + e) - f(q - e)) / (2 * FD_STEP))
    return np.stack(cols, axis=1)


def test_model_is_the_7dof_panda_with_libfranka_limits(robot):
    assert robot.model.nq == 7 and robot.model.nv == 7
    np.testing.assert_allclose(robot.q_lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973,
                                               -0.0175, -2.8973])
    np.testing.assert_allclose(robot.q_upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973,
                                               3.7525, 2.8973])
    np.testing.assert_allclose(robot.qd_max, [2.175] * 4 + [2.61] * 3)
    assert QDD_MAX.shape == JERK_MAX.shape == (7,)
    assert panda_files().urdf.is_file() and panda_files().collision_urdf.is_file()


def test_ready_posture_ee_is_in_front_of_the_base_pointing_down(robot):
    robot.update(Q_READY)
    np.testing.assert_allclose(robot.ee_position(), [0.3069, 0.0, 0.4869], atol=1e-3)
    np.testing.assert_allclose(robot.ee_rotation()[:, 2], [0, 0, -1], atol=1e-6)


def test_point_jacobian_matches_finite_differences_on_random_links(robot, rng):
    for _ in range(20):
        q = random_q(robot, rng)
        joint = int(rng.integers(1, 8))
        local = rng.uniform(-0.15, 0.15, 3)

        def point(qq):
            robot.update(qq)
            return robot.point_on_link(joint, local).copy()

        fd = _fd_jacobian(point, q)
        p = point(q)
        np.testing.assert_allclose(robot.point_jacobian(joint, p), fd, atol=FD_TOL)


def test_ee_jacobian_matches_finite_differences(robot, rng):
    for _ in range(10):
        q = random_q(robot, rng)

        def pos(qq):
            robot.update(qq)
            return robot.ee_position().copy()

        fd = _fd_jacobian(pos, q)
        robot.update(q)
        np.testing.assert_allclose(robot.ee_jacobian(3), fd, atol=FD_TOL)
        np.testing.assert_allclose(robot.ee_jacobian(6)[:3], fd, atol=FD_TOL)


def test_the_ee_pose_follows_every_update_and_matches_forward_kinematics(robot, rng):
    """``ee_position``/``ee_rotation`` are views kept from construction (no lookup per
    call at 1 kHz): after each update they hold that configuration's pose, computed
    independently with Pinocchio's forward kinematics on a fresh ``Data``."""
    data = robot.model.createData()
    for _ in range(5):
        q = random_q(robot, rng)
        robot.update(q)
        pin.framesForwardKinematics(robot.model, data, q)
        pose = data.oMf[robot.ee_frame]
        np.testing.assert_allclose(robot.ee_position(), pose.translation, atol=1e-12)
        np.testing.assert_allclose(robot.ee_rotation(), pose.rotation, atol=1e-12)


def test_base_point_has_zero_jacobian(robot):
    robot.update(Q_READY)
    assert not robot.point_jacobian(0, np.array([0.1, 0, 0.1])).any()


def test_manipulability_equals_sqrt_det_and_vanishes_at_singularity(robot, rng):
    J = rng.normal(size=(3, 7))
    assert manipulability(J) == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)
    J6 = rng.normal(size=(6, 7))
    assert manipulability(J6) == pytest.approx(np.sqrt(np.linalg.det(J6 @ J6.T)), rel=1e-10)
    J[2] = J[1]  # rank 2
    assert manipulability(J) < 1e-6


def test_joint_velocity_bounds_follow_eq2_and_stop_at_limits(robot):
    dt = 1e-3
    lb, ub = robot.joint_velocity_bounds(Q_READY, dt)
    np.testing.assert_allclose(ub, robot.qd_max)
    np.testing.assert_allclose(lb, -robot.qd_max)
    q = Q_READY.copy()
    q[0] = robot.q_upper[0]  # at the upper limit: no further motion up (eq. 2)
    q[1] = robot.q_lower[1] - 0.01  # past the lower limit: may only come back
    q[2] = robot.q_upper[2] - 1e-4  # 0.1 mrad left: at most that much in one period
    lb, ub = robot.joint_velocity_bounds(q, dt)
    assert ub[0] == 0.0 and lb[0] == -robot.qd_max[0]
    assert lb[1] == 0.0 and ub[1] == robot.qd_max[1]
    assert ub[2] == pytest.approx(1e-4 / dt)


def test_inverse_kinematics_reaches_the_target_pose(robot):
    robot.update(Q_READY)
    rot = robot.ee_rotation().copy()
    target = np.array([0.5, -0.25, 0.25])
    q = robot.inverse_kinematics(target, rot)
    robot.update(q)
    np.testing.assert_allclose(robot.ee_position(), target, atol=1e-7)
    np.testing.assert_allclose(robot.ee_rotation(), rot, atol=1e-6)
    assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)


# --- distances ------------------------------------------------------------------------

def _capsule_surface_samples(robot: RobotModel, n_axis=40, n_ring=72, n_cap=600):
    """Dense points on every capsule's surface (side + two hemispheres), world frame."""
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(n_cap, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    phi = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    pts, owner = [], []
    for g in robot.capsules.geometryObjects:
        cap = g.geometry
        assert isinstance(cap, coal.Capsule)
        M = robot.data.oMi[g.parentJoint] * g.placement
        R, c, hl, r = M.rotation, M.translation, cap.halfLength, cap.radius
        s = np.linspace(-hl, hl, n_axis)
        ring = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1) * r
        side = (s[:, None, None] * np.array([0, 0, 1.0]) + ring[None]).reshape(-1, 3)
        top = dirs[dirs[:, 2] >= 0] * r + [0, 0, hl]
        bottom = dirs[dirs[:, 2] <= 0] * r - [0, 0, hl]
        local = np.concatenate([side, top, bottom])
        pts.append(local @ R.T + c)
        owner.append(np.full(len(local), g.parentJoint))
    return np.concatenate(pts), np.concatenate(owner)


def test_closest_point_distance_matches_brute_force_sampling(robot, rng):
    query = DistanceQuery(robot, 1, include_base=True)
    for _ in range(8):
        q = random_q(robot, rng, margin=0.2)
        robot.update(q)
        pts, owner = _capsule_surface_samples(robot)
        for _ in range(5):
            p = rng.uniform([-0.5, -0.5, 0.05], [0.8, 0.5, 1.0])
            radius = float(rng.uniform(0.0, 0.05))
            out = query.compute(p[None], np.array([radius]))
            brute = np.linalg.norm(pts - p, axis=1)
            i = int(np.argmin(brute))
            if brute[i] < 0.1 and out.distance[0] < 0:  # point inside: sampling can't tell
                continue
            # the sampled surface is within ~3 mm of the true one at this density
            assert out.distance[0] == pytest.approx(brute[i] - radius, abs=3e-3)
            # the reported point is on the robot and at the reported distance
            assert np.linalg.norm(p - out.point[0]) - radius == pytest.approx(out.distance[0], abs=1e-9)
            assert brute[owner == out.link[0]].min() - brute[i] < 3e-3  # on the right body
            np.testing.assert_allclose(out.normal[0], (p - out.point[0]) / np.linalg.norm(p - out.point[0]), atol=1e-9)


def test_distance_is_signed_and_normal_points_outwards(robot):
    robot.update(Q_READY)
    query = DistanceQuery(robot, 1)
    outside = query.compute(np.array([[0.45, -0.2, 0.45]]), np.zeros(1))
    p1, n = outside.point[0].copy(), outside.normal[0].copy()
    assert outside.distance[0] > 0.1
    inside = query.compute((p1 - 0.005 * n)[None], np.zeros(1))  # 5 mm into the body
    assert inside.distance[0] == pytest.approx(-0.005, abs=1e-6)
    np.testing.assert_allclose(inside.normal[0], n, atol=1e-6)
    sphere = query.compute((p1 + 0.02 * n)[None], np.array([0.03]))  # a sphere overlapping 1 cm
    assert sphere.distance[0] == pytest.approx(-0.01, abs=1e-6)


def test_distance_gradient_wrt_robot_point_is_minus_normal(robot, rng):
    """d distance / dq = -normal^T J_point, checked by finite differences of q."""
    query = DistanceQuery(robot, 1, include_base=False)
    p = np.array([0.45, -0.2, 0.45])
    for _ in range(5):
        q = random_q(robot, rng, margin=0.3)
        robot.update(q)
        out = query.compute(p[None], np.zeros(1))
        if out.distance[0] < 0.02:
            continue
        grad = -out.normal[0] @ robot.point_jacobian(int(out.link[0]), out.point[0])

        def dist(qq):
            robot.update(qq)
            return np.array([query.compute(p[None], np.zeros(1)).distance[0]])

        fd = _fd_jacobian(dist, q)[0]
        np.testing.assert_allclose(grad, fd, atol=1e-5)


def test_many_obstacles_and_the_list_interface_match_single_queries(robot, rng):
    """One GeometryData serves every obstacle in turn: results equal one query per
    obstacle, and ``closest_lists`` (the controllers' float interface) equals ``compute``."""
    n = 4
    many = DistanceQuery(robot, n, include_base=False)
    singles = [DistanceQuery(robot, 1, include_base=False) for _ in range(n)]
    for _ in range(100):
        robot.update(random_q(robot, rng, margin=0.0))
        pos = rng.normal([0.3, 0.0, 0.5], 0.3, size=(n, 3))
        rad = rng.uniform(0.0, 0.1, n) * (rng.random(n) < 0.5)
        ref = many.compute(pos, rad)
        for i, q1 in enumerate(singles):
            one = q1.compute(pos[i:i + 1], rad[i:i + 1])
            assert one.distance[0] == ref.distance[i] and one.link[0] == ref.link[i]
            np.testing.assert_array_equal(one.point[0], ref.point[i])
        dist, pts, nrm, link, seen = many.closest_lists(pos, rad.tolist(), list(range(n)))
        assert dist == ref.distance.tolist() and pts == ref.point.tolist()
        assert nrm == ref.normal.tolist() and link == ref.link.tolist() and seen == list(range(n))
        far = many.closest_lists(pos, rad.tolist(), [1, 3], reach=0.2)  # normals below reach
        assert far[0] == [dist[1], dist[3]]
        assert far[2] == [nrm[i] if dist[i] < 0.2 + 1e-9 else None for i in (1, 3)]


def test_invisible_obstacle_has_infinite_distance(robot):
    robot.update(Q_READY)
    query = DistanceQuery(robot, 2)
    out = query.compute(np.array([[0.3, 0, 0.6], [np.nan] * 3]), np.zeros(2),
                        np.array([False, True]))
    assert np.isinf(out.distance).all() and (out.link == -1).all()


def test_capsules_are_a_conservative_envelope_of_the_meshes(robot, rng):
    """The capsule model never reports more clearance than the STL collision meshes,
    and is at most a few centimetres more conservative (validates the geometry)."""
    gm = pin.GeometryModel()
    for g in robot.meshes.geometryObjects:
        gm.addGeometryObject(g)
    oid = gm.addGeometryObject(pin.GeometryObject("o", 0, pin.SE3.Identity(), coal.Sphere(1e-9)))
    for i in range(oid):
        gm.addCollisionPair(pin.CollisionPair(i, oid))
    gd = pin.GeometryData(gm)
    query = DistanceQuery(robot, 1)
    diffs = []
    for _ in range(60):
        q = random_q(robot, rng)
        robot.update(q)
        p = rng.uniform([-0.6, -0.6, 0.0], [0.8, 0.6, 1.1])
        cap = query.compute(p[None], np.zeros(1)).distance[0]
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        M = pin.SE3.Identity()
        M.translation = p
        gd.oMg[oid] = M
        k = pin.computeDistances(gm, gd)
        mesh = gd.distanceResults[k].min_distance
        if mesh > 0:
            diffs.append(mesh - cap)
    diffs = np.array(diffs)
    assert len(diffs) > 30
    assert diffs.min() > -1e-3  # capsules enclose the meshes
    assert diffs.max() < 0.07  # and are at most 7 cm fatter


def test_eq2_bounds_and_float_clip_agree_with_the_formula_near_and_far_from_limits(robot, rng):
    dt = 1e-3
    for _ in range(200):
        q = rng.uniform(robot.q_lower - 0.01, robot.q_upper + 0.01)
        near = rng.random(7) < 0.5  # half the joints within a few steps of a limit
        q[near] = np.where(rng.random(near.sum()) < 0.5, robot.q_lower[near],
                           robot.q_upper[near]) + rng.uniform(-3e-3, 3e-3, near.sum())
        cmd = rng.uniform(-3.0, 3.0, 7)
        lb, ub = robot.joint_velocity_bounds(q, dt)
        np.testing.assert_allclose(lb, np.clip((robot.q_lower - q) / dt, -robot.qd_max, 0),
                                   atol=1e-12)
        np.testing.assert_allclose(ub, np.clip((robot.q_upper - q) / dt, 0, robot.qd_max),
                                   atol=1e-12)
        clipped = robot.clip_velocity(q.tolist(), cmd.tolist(), dt)
        np.testing.assert_allclose(clipped, np.minimum(np.maximum(cmd, lb), ub), atol=1e-12)
    small = [0.1] * 7
    assert robot.clip_velocity(Q_READY.tolist(), small, dt) is small  # fast path: untouched


def test_closest_lists_normals_follow_each_query(robot, rng):
    """DistanceQuery keeps coal's normal views; every call must see fresh values."""
    query = DistanceQuery(robot, 3, include_base=False)
    for _ in range(5):
        robot.update(rng.uniform(robot.q_lower, robot.q_upper))
        pos = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 1.0], (3, 3))
        dist, pts, nrm, link, seen = query.closest_lists(pos, [0.0] * 3, [0, 1, 2])
        ref = query.compute(pos, np.zeros(3))  # reads coal's results afresh
        for k in seen:
            assert dist[k] == pytest.approx(ref.distance[k], abs=1e-12)
            np.testing.assert_allclose(nrm[k], ref.normal[k], atol=1e-12)
            np.testing.assert_allclose(pts[k], ref.point[k], atol=1e-12)
