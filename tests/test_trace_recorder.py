"""The fused trace recorder, its after-the-loop ground truth and the kinematic plant's step
give exactly what straightforward per-column code gives."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from oacfw.distance import DistanceQuery, SelfDistance, _hull_objects, _srdf_filtered
from oacfw.robot import Q_READY, RobotModel
from oacfw.trace import TraceRecorder
from oacfw.trace_storage import ground_truth
from oacfw.types import (ControlOutput, ControlPoints, Diagnostics, Obstacles, PlantEvents,
                         RobotState, SolveStatus, TaskReference)


def _step_inputs(rng, k, n_obs, n_cp, buffers):
    """Random inputs of step ``k``, written into the same ``buffers`` every step (as a
    producer reusing its buffers would), plus a fresh reference copy of every value."""
    st, ob, rf, cp = buffers
    st.t = k * 1e-3
    st.q[:] = Q_READY + rng.uniform(-0.3, 0.3, 7)
    st.qd[:] = rng.normal(size=7)
    ob.position[:] = rng.uniform(-1, 1, (n_obs, 3))
    ob.velocity[:] = rng.normal(size=(n_obs, 3))
    ob.visible[:] = rng.random(n_obs) < 0.7
    rf.position[:] = rng.normal(size=3)
    rf.rotation[:] = pin.exp3(rng.normal(size=3))
    cp.link[:] = rng.integers(-1, 8, n_cp)
    cp.position[:] = rng.normal(size=(n_cp, 3))
    cp.direction[:] = rng.normal(size=(n_cp, 3))
    cp.magnitude[:] = rng.normal(size=n_cp)
    cp.distance[:] = np.where(rng.random(n_cp) < 0.2, np.inf, rng.normal(size=n_cp))
    cp.obstacle[:] = rng.integers(-1, n_obs, n_cp)
    cp.active[:] = rng.random(n_cp) < 0.5
    diag = Diagnostics(cp, n_rows=int(rng.integers(0, 9)), n_rows_active=int(rng.integers(0, 3)),
                       bounds_active=rng.random(7) < 0.3,
                       status=SolveStatus(int(rng.integers(0, 6))),
                       iterations=int(rng.integers(0, 40)))
    qd_cmd = rng.normal(size=7)
    qd_cmd[k % 7] = np.nan if k == 5 else qd_cmd[k % 7]  # a NaN command is recorded as is
    out = ControlOutput(qd_cmd, diag)
    expect = {
        "t": st.t, "q": st.q.copy(), "qd": st.qd.copy(), "qd_cmd": qd_cmd.copy(),
        "ee_pos_des": rf.position.copy(), "ee_rot_des": rf.rotation.copy(),
        "obs_pos": ob.position.copy(), "obs_vel": ob.velocity.copy(),
        "obs_visible": ob.visible.copy(), "cp_link": cp.link.copy(), "cp_pos": cp.position.copy(),
        "cp_dir": cp.direction.copy(), "cp_mag": cp.magnitude.copy(),
        "cp_dist": cp.distance.copy(), "cp_obs": cp.obstacle.copy(), "cp_active": cp.active.copy(),
        "n_rows": diag.n_rows, "n_rows_active": diag.n_rows_active,
        "bounds_active": diag.bounds_active.copy(), "status": int(diag.status),
        "iterations": diag.iterations, "compute_us": float(rng.uniform(1, 500)),
    }
    return out, expect


@pytest.mark.parametrize("n_obs, n_cp", [(2, 3), (1, 0), (0, 0)])
def test_fused_rows_split_into_the_columns_a_per_column_recorder_writes(rng, n_obs, n_cp):
    n_steps = 40
    buffers = (RobotState(0.0, np.zeros(7), np.zeros(7)),
               Obstacles(np.zeros((n_obs, 3)), np.zeros((n_obs, 3)), np.zeros(n_obs),
                         np.zeros(n_obs, bool)),
               TaskReference(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)),
               ControlPoints.allocate(n_cp))
    rec = TraceRecorder(n_steps, n_obs, n_cp)
    expected = []
    for k in range(n_steps - 5):  # an episode that ended early: only the recorded rows
        out, expect = _step_inputs(rng, k, n_obs, n_cp, buffers)
        rec.record(buffers[0], buffers[1], buffers[2], out, expect["compute_us"])
        events = PlantEvents((("panda_link3", "obstacle:0"),), False) if k == 7 else (
            PlantEvents((("panda_link2", "panda_link5"),), True) if k == 9 else PlantEvents())
        rec.record_events(events)
        expected.append(expect)
    cols = rec.columns()
    n = n_steps - 5
    for key, first in expected[0].items():
        want = np.array([e[key] for e in expected])
        got = cols[key]
        assert got.shape == (n, *np.shape(first)), key
        assert got.dtype == want.dtype or (got.dtype == np.int64 and want.dtype.kind == "i"), key
        np.testing.assert_array_equal(got, want, err_msg=key)
        assert got.flags.c_contiguous, key
    assert cols["in_contact"].tolist() == [k == 7 for k in range(n)]
    assert cols["self_collision"].tolist() == [k == 9 for k in range(n)]
    assert rec.contacts == [(7, "panda_link3", "obstacle:0"), (9, "panda_link2", "panda_link5")]


def test_ground_truth_after_the_loop_equals_the_robot_model_and_distance_query(rng):
    """EE pose and clearance columns equal RobotModel.update + DistanceQuery.compute at each
    recorded step, including an obstacle whose position is not finite."""
    n_steps, n_obs = 30, 2
    buffers = (RobotState(0.0, np.zeros(7), np.zeros(7)),
               Obstacles(np.zeros((n_obs, 3)), np.zeros((n_obs, 3)), np.zeros(n_obs),
                         np.zeros(n_obs, bool)),
               TaskReference(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)),
               ControlPoints.allocate(0))
    radius = np.array([0.0, 0.07])
    rec = TraceRecorder(n_steps, n_obs, 0)
    qs, ps = [], []
    for k in range(n_steps):
        out, _ = _step_inputs(rng, k, n_obs, 0, buffers)
        if k in (4, 5, 11):
            buffers[1].position[1] = np.nan
        qs.append(buffers[0].q.copy())
        ps.append(buffers[1].position.copy())
        rec.record(buffers[0], buffers[1], buffers[2], out, 1.0)
    robot = RobotModel()
    rec.add_ground_truth(robot, DistanceQuery(robot, n_obs, include_base=True), radius.tolist())
    cols = rec.columns()
    ref_robot = RobotModel()
    ref_query = DistanceQuery(ref_robot, n_obs, include_base=True)
    for k in range(n_steps):
        ref_robot.update(qs[k])
        c = ref_query.compute(ps[k], radius)
        np.testing.assert_array_equal(cols["ee_pos"][k], ref_robot.ee_position())
        np.testing.assert_array_equal(cols["ee_rot"][k], ref_robot.ee_rotation())
        np.testing.assert_array_equal(cols["clearance"][k], c.distance)
        np.testing.assert_array_equal(cols["closest_link"][k], c.link)
        np.testing.assert_array_equal(cols["closest_point"][k], c.point)  # (stale if NaN)
    assert np.isinf(cols["clearance"][[4, 5, 11], 1]).all()
    assert cols["closest_link"].dtype == np.int64 and cols["closest_point"].shape == (30, 2, 3)


#: hand folded onto link 2 (tests/test_self_collision.py): capsules and meshes overlap
Q_SELF_COLLISION = np.array([0.044, 0.034, 0.851, -2.73, 0.581, 0.538, -0.078])


class _SelfReference:
    """Self-distance the way it was computed per step before the shared pass: forward
    kinematics, placements and distances in one Pinocchio call per geometry (capsules;
    the mesh hulls where they overlap), with geometry data kept from step to step (coal's
    hull queries start from the previous step's result)."""

    def __init__(self, robot):
        self.model, self.data = robot.model, robot.model.createData()
        self.caps = _srdf_filtered(self.model, list(robot.capsules.geometryObjects))
        self.hulls = _srdf_filtered(self.model, list(_hull_objects(robot.meshes)))
        self.cd, self.hd = pin.GeometryData(self.caps), pin.GeometryData(self.hulls)

    def __call__(self, q):
        c = pin.computeDistances(self.model, self.data, self.caps, self.cd, q)
        d_caps = self.cd.distanceResults[c].min_distance
        if d_caps >= 0.0:
            return d_caps, d_caps
        h = pin.computeDistances(self.model, self.data, self.hulls, self.hd, q)
        return self.hd.distanceResults[h].min_distance, d_caps


def test_shared_fk_ground_truth_equals_separate_queries_to_the_bit(rng):
    """One forward kinematics per step for the EE pose, the clearance and the
    self-distance gives the numbers of separate from-scratch queries, bit for bit, also
    where the capsules overlap and the hulls decide."""
    n, n_obs = 40, 2
    qs = np.where(np.arange(n)[:, None] % 2, Q_READY, Q_SELF_COLLISION) + rng.uniform(
        -0.05, 0.05, (n, 7))
    ps = rng.uniform([-0.2, -0.6, 0.0], [0.8, 0.6, 1.0], (n, n_obs, 3))
    ps[3, 1] = np.nan
    radius = [0.0, 0.07]
    robot = RobotModel()
    sd = SelfDistance(robot)
    got = ground_truth(robot, DistanceQuery(robot, n_obs), qs, ps, radius, sd)
    ref_robot, ref_sd = RobotModel(), SelfDistance(RobotModel())
    ref_query, ref_self = DistanceQuery(ref_robot, n_obs), _SelfReference(ref_robot)
    for k in range(n):
        ref_robot.update(qs[k])
        c = ref_query.compute(ps[k], np.array(radius))
        assert got["ee_pos"][k].tobytes() == ref_robot.ee_position().tobytes()
        assert got["ee_rot"][k].tobytes() == np.ascontiguousarray(ref_robot.ee_rotation()).tobytes()
        assert got["clearance"][k].tobytes() == c.distance.tobytes()
        assert got["closest_point"][k].tobytes() == c.point.tobytes()
        np.testing.assert_array_equal(got["closest_link"][k], c.link)
        dist, caps = ref_self(qs[k])
        assert (got["self_clearance"][k], got["self_clearance_capsule"][k]) == (dist, caps)
        found = ref_sd.closest(qs[k])  # the plant's per-step query, same sequence
        assert (found.distance, found.capsule_distance) == (dist, caps)
        assert sd.pair_names[got["self_pair"][k]] == ref_sd.pair_names[found.pair]
    hulls = got["self_clearance"] != got["self_clearance_capsule"]
    assert 0 < hulls.sum() < n and (got["self_clearance"][hulls] < 0).any()


def test_ground_truth_without_obstacles_has_the_ee_pose_and_empty_clearance(rng):
    rec = TraceRecorder(3, 0, 0)
    buffers = (RobotState(0.0, np.zeros(7), np.zeros(7)), Obstacles.empty(),
               TaskReference(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3)),
               ControlPoints.allocate(0))
    for k in range(3):
        out, _ = _step_inputs(rng, k, 0, 0, buffers)
        rec.record(*buffers[:3], out, 1.0)
    robot = RobotModel()
    rec.add_ground_truth(robot, DistanceQuery(robot, 0), [])
    cols = rec.columns()
    robot.update(buffers[0].q)
    np.testing.assert_array_equal(cols["ee_pos"][2], robot.ee_position())
    assert cols["clearance"].shape == (3, 0) and cols["closest_point"].shape == (3, 0, 3)


def test_clearance_lists_update_fk_and_match_compute(rng):
    robot, ref = RobotModel(), RobotModel()
    query, ref_query = DistanceQuery(robot, 3), DistanceQuery(ref, 3)
    radius = [0.0, 0.05, 0.1]
    for _ in range(20):
        q = Q_READY + rng.uniform(-0.5, 0.5, 7)
        pos = rng.uniform([-0.2, -0.6, 0.0], [0.8, 0.6, 1.0], (3, 3))
        dist, link, point = query.clearance_lists(q, pos, radius)
        ref.update(q)
        c = ref_query.compute(pos, np.array(radius))
        assert dist == c.distance.tolist() and link == c.link.tolist()
        assert point == c.point.ravel().tolist()
        for j in range(1, 8):  # the FK of `robot` was updated to q
            np.testing.assert_array_equal(robot.data.oMi[j].translation, ref.joint_origin(j))


def test_kinematic_plant_integrates_the_eq2_clipped_command(registry, rng):
    """The float step equals the numpy formula: clip to eq. (2) bounds, q + dt qd, clamp."""
    cls = registry.get("plant", "kinematic").cls
    dt, robot = 1e-3, RobotModel()
    plant = cls(cls.Params(), RobotModel(), dt)
    q = robot.q_upper - np.array([1e-4, 0.5, 0.0, 0.3, 2e-3, 0.5, 0.5])  # some at the limit
    state = plant.reset(q, Obstacles.empty())
    for k in range(300):
        cmd = rng.normal(scale=2.0, size=7) * (1.0 if k % 3 else 0.1)
        if k % 50 == 0:
            cmd = rng.uniform(-1, 1, 7) * robot.qd_max * 1.5  # beyond the velocity limits
        bounds = robot.joint_velocity_bounds(state.q, dt)
        qd = np.clip(cmd, bounds[0], bounds[1])
        want_q = np.clip(state.q + dt * qd, robot.q_lower, robot.q_upper)
        q_before = state.q.copy()
        new = plant.step(cmd, Obstacles.empty())
        np.testing.assert_array_equal(new.qd, qd)
        np.testing.assert_array_equal(new.q, want_q)
        assert new.t == (k + 1) * dt and new.qd.dtype == new.q.dtype == np.float64
        assert new.qd is not cmd and new.q is not state.q  # fresh arrays
        np.testing.assert_array_equal(state.q, q_before)  # the previous state is untouched
        state = new
