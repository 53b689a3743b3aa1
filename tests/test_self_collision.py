"""Self-collision as a ground-truth measurement (issue 14 item 4): oacfw.distance.SelfDistance,
the trace's ``self_*`` columns on every plant, and the kinematic plant's optional stop."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from oacfw.distance import SELF_CONTACT_TOLERANCE, SelfDistance
from oacfw.robot import Q_READY
from oacfw.runner import run
from oacfw.trace import RunData
from oacfw.types import Obstacles
from oacfw_plugins.plants.kinematic import KinematicParams, KinematicPlant

#: hand folded onto link 2: PyBullet's meshes collide here (tests/test_plant_pybullet.py)
Q_SELF_COLLISION = np.array([0.044, 0.034, 0.851, -2.73, 0.581, 0.538, -0.078])


def _segment_distance(a0, a1, b0, b1) -> float:
    """Distance between two segments by bounded minimisation over (s, t) in [0, 1]^2
    (scipy; an independent reference for coal's capsule-capsule distance)."""
    f = lambda x: float(np.sum((a0 + x[0] * (a1 - a0) - b0 - x[1] * (b1 - b0)) ** 2))  # noqa
    best = min((minimize(f, x0, bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                         options={"ftol": 1e-15, "gtol": 1e-12}) for x0 in
                ([0.5, 0.5], [0, 0], [0, 1], [1, 0], [1, 1])), key=lambda r: r.fun)
    return float(np.sqrt(max(best.fun, 0.0)))


def _capsule_reference(robot, q, pairs) -> float:
    """Smallest capsule-capsule distance over ``pairs`` of link names, from the capsules'
    axes (placement z axis, +-halfLength) and radii, without coal."""
    robot.update(q)
    gm = robot.capsules
    gd = pin.GeometryData(gm)
    pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
    axes = []
    for i, g in enumerate(gm.geometryObjects):
        M, h = gd.oMg[i], g.geometry.halfLength
        z = M.rotation[:, 2]
        axes.append((robot.model.frames[g.parentFrame].name, M.translation - h * z,
                     M.translation + h * z, g.geometry.radius))
    best = np.inf
    for la, a0, a1, ra in axes:
        for lb, b0, b1, rb in axes:
            if f"{la}-{lb}" in pairs:
                best = min(best, _segment_distance(a0, a1, b0, b1) - ra - rb)
    return best


def test_capsule_distance_matches_a_segment_reference_and_srdf_filtering(robot, rng):
    sd = SelfDistance(robot)
    pairs = set(sd.pair_names)
    # the SRDF disables adjacent links and pairs that can never touch; these must go
    for never in ("panda_link1-panda_link2", "panda_link5-panda_link6", "panda_link3-panda_link7",
                  "panda_hand-panda_link7", "panda_link6-panda_link7"):
        assert never not in pairs and "-".join(never.split("-")[::-1]) not in pairs
    for kept in ("panda_link2-panda_link6", "panda_link1-panda_link5", "panda_link2-panda_hand"):
        assert kept in pairs or "-".join(kept.split("-")[::-1]) in pairs
    lo, hi = robot.q_lower + 0.05, robot.q_upper - 0.05
    for q in [Q_READY, Q_SELF_COLLISION, *rng.uniform(lo, hi, (4, 7))]:
        got = sd.closest(q)
        ref = _capsule_reference(robot, q, pairs)
        assert got.capsule_distance == pytest.approx(ref, abs=2e-6)
        # the capsules enclose the meshes: the verdict is never closer than the capsules
        assert got.distance >= got.capsule_distance - 1e-9


def test_folded_hand_is_a_self_collision_and_the_ready_pose_is_not(robot):
    sd = SelfDistance(robot)
    ready = sd.closest(Q_READY)
    assert ready.distance > 0.1  # 0.13 m: link 5 to a finger
    hit = sd.closest(Q_SELF_COLLISION)
    assert hit.distance < 0.0
    assert set(sd.pair_names[hit.pair].split("-")) == {"panda_hand", "panda_link2"}


def _kinematic(robot, stop: bool) -> KinematicPlant:
    return KinematicPlant(KinematicParams(terminate_on_self_collision=stop), robot, 1e-3)


def test_kinematic_plant_stops_on_a_self_collision_only_when_asked(robot):
    stopping = _kinematic(robot, True)
    stopping.reset(Q_READY, Obstacles.empty())
    stopping.step(np.zeros(7), Obstacles.empty())
    assert stopping.events.terminated is None and not stopping.events.self_collision
    stopping.reset(Q_SELF_COLLISION, Obstacles.empty())
    stopping.step(np.zeros(7), Obstacles.empty())
    ev = stopping.events
    assert ev.self_collision and ev.terminated.startswith("self_collision: panda_")
    assert "panda_hand" in ev.terminated and "panda_link2" in ev.terminated
    assert "at t=0.000 s" in ev.terminated
    plain = _kinematic(robot, False)
    plain.reset(Q_SELF_COLLISION, Obstacles.empty())
    plain.step(np.zeros(7), Obstacles.empty())
    assert plain.events.terminated is None and not plain.events.self_collision


def test_ding_drdo_kinematic_self_collides_link2_link6_from_8_97_s(tmp_path):
    """The paper: Ding "ran for 8 seconds until ... the robot entered a self-collision state".

    On the kinematic plant, with the stop enabled and the memoryless nearest-part rule
    (``switch_hysteresis=0``: the self-collision rides on its chatter, docs/fidelity.md
    item 3), the run ends at the first step in self-collision (link hulls closer than
    ``SELF_CONTACT_TOLERANCE``); the ground-truth column agrees: no self-collision before,
    one at it.  (The capsules alone overlap from 4.73 s, link 2 - link 5: too fat to judge.)
    """
    res = run({"controller": {"name": "ding", "params": {"switch_hysteresis": 0.0}},
               "scenario": {"name": "drdo"},
               "plant": {"name": "kinematic", "params": {"terminate_on_self_collision": True}}},
              tmp_path)
    assert res.status == "terminated"
    assert res.termination.startswith("self_collision: panda_link2-panda_link6 at t=8.97")
    tr = RunData.load(tmp_path).trace
    sc = tr.self_clearance
    assert (sc[:-1] >= SELF_CONTACT_TOLERANCE).all() and sc[-1] < SELF_CONTACT_TOLERANCE
    assert 8.96 < tr.t[-1] < 8.98
    assert tr.self_pair_names[tr.self_pair[-1]] == "panda_link2-panda_link6"
    assert (tr.self_clearance_capsule[tr.t < 4.7] > 0).all()
    assert (tr.self_clearance_capsule[tr.t > 4.75] < 0).any()
    m = res.metrics
    assert m["self_collision_steps"] == 1 and m["plant_self_collision_steps"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("hysteresis, pair, t0", [
    (0.01, "panda_link2-panda_link6", 9.079),  # the default switch rule
    # the memoryless rule rides on its chatter, so where it ends moves with the CPU's last-bit
    # rounding (docs/reproducibility.md): link 1 - link 5 at 8.725 s on an AVX2 machine,
    # link 2 - link 6 at 8.904 s on an AVX-512 one; asked: a self-collision within the window
    (0.0, None, (8.6, 9.1)),
])
def test_ding_drdo_pybullet_ends_in_a_self_collision_by_the_one_definition(
        tmp_path, hysteresis, pair, t0):
    """The paper's "ran for 8 seconds until ... a self-collision state" on the physics plant
    (docs/fidelity.md item 4): the plant stops at the first step whose configuration has
    link hulls closer than SELF_CONTACT_TOLERANCE, and that step is the metric's
    self-collision step (one definition); PyBullet's own contact test, reported beside it,
    fires at no step the ground truth does not count.  A PyBullet episode of ~9 s."""
    pytest.importorskip("pybullet")
    res = run({"controller": {"name": "ding", "params": {"switch_hysteresis": hysteresis}},
               "scenario": {"name": "drdo"}, "plant": {"name": "pybullet"},
               "metrics": ["safety"]}, tmp_path)
    assert res.status == "terminated"
    if pair is not None:
        assert res.termination.startswith(f"self_collision: {pair} at t={t0:.3f} s"), \
            res.termination
    tr = RunData.load(tmp_path).trace
    assert res.termination.startswith("self_collision: "), res.termination
    if pair is None:
        assert t0[0] < tr.t[-1] < t0[1], res.termination
    sc = tr.self_clearance
    assert (sc[:-1] >= SELF_CONTACT_TOLERANCE).all() and sc[-1] < SELF_CONTACT_TOLERANCE
    assert res.metrics["self_collision_steps"] == 1
    assert (sc[tr.self_collision] < SELF_CONTACT_TOLERANCE).all()
