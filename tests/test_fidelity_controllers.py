"""Issue 14, the controllers' findings (docs/fidelity.md, items 1-3 and 11), held in place on
the kinematic plant: each test runs the paper's scenario under the reading it is about."""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.distance import DistanceQuery
from oacfw.robot import Q_READY, RobotModel
from oacfw.runner import run
from oacfw.trace import Trace
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.controllers.escobedo import Escobedo, EscobedoParams
from oacfw_plugins.controllers.flacco import AUTHORS_POINTS, Flacco, FlaccoParams


def _run(tmp_path, controller: str, scenario: str, plant: str = "kinematic", **params):
    out = tmp_path / f"{controller}_{scenario}_{len(list(tmp_path.iterdir()))}"
    result = run({"controller": {"name": controller, "params": params},
                  "scenario": {"name": scenario}, "plant": {"name": plant},
                  "metrics": ["safety", "manipulability"]}, out_dir=out)
    assert result.status == "completed"
    return result, Trace.load(out / "trace.npz")


def _link_switches(trace: Trace) -> int:
    """Steps at which obstacle 0's control point moved to another body."""
    link = trace.cp_link[:, 0]
    both = (link[1:] >= 0) & (link[:-1] >= 0)
    return int(np.sum((link[1:] != link[:-1]) & both))


# --- item 1: Flacco "avoids" -----------------------------------------------------------------
def test_flacco_drdo_hits_the_links_while_the_obstacle_stays_clear_of_its_control_points(
        tmp_path):
    """The paper's "Flacco successfully avoids" holds for the distance it plots (obstacle to
    control points, Fig. 10) and not for the link surfaces: eq. (10) only limits motion
    towards an obstacle, and the points between them are not guarded."""
    result, tr = _run(tmp_path, "flacco", "drdo")
    m = result.metrics
    assert m["collision_time"] > 0.8 and m["min_clearance"] < -0.02
    assert np.isin(tr.closest_link[tr.clearance[:, 0] < 0, 0], [5, 7]).all()
    assert np.nanmin(tr.cp_dist) > 0.09  # static points and EE: never within 9 cm


def test_flacco_authors_points_sit_at_their_fractions_of_the_skeleton_segments():
    robot = RobotModel()
    ctrl = Flacco(FlaccoParams(control_points="authors"), RobotModel(), 1e-3)
    q = Q_READY.copy()
    robot.update(q)
    obs = Obstacles(np.array([[0.5, 0.3, 0.5]]), np.zeros((1, 3)), np.zeros(1), np.ones(1, bool))
    state = RobotState(0.0, q, np.zeros(7))
    ctrl.reset(state, obs)
    ref = TaskReference(robot.ee_position().copy(), np.eye(3), np.zeros(3), np.zeros(3))
    cp = ctrl.step(state, obs, ref).diagnostics.control_points
    ends = {j: robot.joint_origin(j + 1) for j in range(1, 7)} | {7: robot.ee_position()}
    for k, (j, t) in enumerate(AUTHORS_POINTS):
        a = robot.joint_origin(j)
        np.testing.assert_allclose(cp.position[k], a + t * (ends[j] - a), atol=1e-12)
        assert cp.link[k] == j


# --- item 2: Escobedo "slowed to a stop" -------------------------------------------------------
def _ee_speed(tr: Trace, t0: float = 4.0) -> np.ndarray:
    v = np.linalg.norm(np.gradient(tr.ee_pos, tr.t, axis=0), axis=1)
    return v[tr.t >= t0]


def test_escobedo_drdo_keeps_moving_with_the_ee_distance_and_slows_with_the_closest_point(
        tmp_path):
    """Eq. (17) from the EE (the authors' code, our default): the obstacle never comes within
    0.22 m of the EE, so the EE keeps >= 0.15 m/s after 4 s; measured from the closest
    robot point instead, the EE crawls (mean < 0.1 m/s)."""
    _, ee = _run(tmp_path, "escobedo", "drdo")
    d_ee = np.linalg.norm(ee.ee_pos - ee.obs_pos[:, 0], axis=1) - ee.obs_radius[0]
    assert d_ee.min() > 0.2
    assert _ee_speed(ee).min() > 0.15
    _, cp = _run(tmp_path, "escobedo", "drdo", ee_scale_distance="closest_point")
    assert _ee_speed(cp).mean() < 0.1


@pytest.mark.parametrize("d,scale", [(0.3, 0.3 / 0.8), (0.05, 0.0)])
def test_escobedo_authors_eq17_scales_by_distance_over_0_8_and_repels(d, scale):
    robot = RobotModel()
    q = Q_READY.copy()
    robot.update(q)
    ee = robot.ee_position().copy()
    e = np.array([0.0, 0.6, 0.8])  # obstacle -> EE direction
    obs = Obstacles((ee - d * e)[None], np.zeros((1, 3)), np.zeros(1), np.ones(1, bool))
    ctrl = Escobedo(EscobedoParams(ee_scale_law="authors", k=0.0), RobotModel(), 1e-3)
    state = RobotState(0.0, q, np.zeros(7))
    ctrl.reset(state, obs)
    v = np.array([0.1, -0.2, 0.05])
    ctrl.step(state, obs, TaskReference(ee, np.eye(3), v, np.zeros(3), "position", 0.0, 0.0))
    expected = v * scale + np.array([1.5, 1.5, 0.2]) * (0.5 - d) * e
    np.testing.assert_allclose(ctrl.ctx.xd, expected, atol=1e-12)
    assert ctrl.ee_scale == pytest.approx(scale)


# --- item 3: Escobedo SRDO chatter -----------------------------------------------------------
def test_escobedo_srdo_switches_every_step_without_hysteresis_and_rarely_with_it(tmp_path):
    """Links 4 and 5 are nearly equidistant from the obstacle; the one not constrained in a
    step approaches and is the closest in the next: with no memory (the published rule,
    ``switch_hysteresis=0``) the control point (and q6) alternates every step.  The default
    1 cm switch hysteresis removes that."""
    _, raw = _run(tmp_path, "escobedo", "srdo", switch_hysteresis=0.0)
    _, held = _run(tmp_path, "escobedo", "srdo")
    assert _link_switches(raw) > 3000
    q6 = raw.qd_cmd[:, 5]
    assert np.sum(np.abs(np.diff(q6)) > 1.0) > 3000  # q6 flips by ~2 rad/s every step
    assert _link_switches(held) < 200
    assert np.nanmin(held.clearance[:, 0]) > 0.02  # still clear of the body


def test_escobedo_srdo_chatter_lets_the_ee_drift_on_pybullet_and_hysteresis_holds_it(tmp_path):
    """Only the physics plant shows what the chatter does to the task: the EE drifts
    0.135 m; with the 1 cm hysteresis it stays within 4 mm."""
    raw, _ = _run(tmp_path, "escobedo", "srdo", "pybullet", switch_hysteresis=0.0)
    held, _ = _run(tmp_path, "escobedo", "srdo", "pybullet")
    assert raw.metrics["ee_error_max"] > 0.1
    assert held.metrics["ee_error_max"] < 0.01


def test_skeleton_distances_are_to_the_segments_between_joint_origins(rng):
    robot = RobotModel()
    query = DistanceQuery(robot, 1, include_base=False, geometry="skeleton")
    ends = lambda j: robot.joint_origin(j + 1) if j < 7 else robot.ee_position()  # noqa: E731
    for _ in range(20):
        q = rng.uniform(robot.q_lower + 0.1, robot.q_upper - 0.1)
        robot.update(q)
        o = np.array([0.3, 0.0, 0.5]) + rng.uniform(-0.3, 0.3, 3)
        best = (np.inf, -1)
        for j in range(1, 8):
            a, b = robot.joint_origin(j), ends(j)
            if np.linalg.norm(b - a) < 1e-6:
                continue  # joints 1-2 and 5-6 share their origins
            t = np.clip((o - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            best = min(best, (float(np.linalg.norm(o - a - t * (b - a))), j))
        dist, pts, nrm, link, seen = query.closest_lists(o[None], [0.02], [0])
        assert dist[0] == pytest.approx(best[0] - 0.02, abs=1e-8)
        assert link[0] == best[1]
