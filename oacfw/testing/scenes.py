"""Deterministic probe situations for controller checks.

Each :class:`Scene` is a start configuration, a reference and an obstacle set as a
function of the step; the checker runs the controller on it in closed loop (the command is
integrated as the kinematic plant does), so every run of a scene sees the same inputs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from oacfw.model.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, TaskReference

N_STEPS = 25


@dataclass
class Scene:
    """One probe situation.

    Attributes:
        name: what it probes.
        q0: start configuration, shape (7,) [rad].
        reference: the (constant) task reference.
        obstacles: step -> obstacle set (N fixed per scene).
        obstacle_free: no obstacle is visible at any step (the main-task check applies).
    """

    name: str
    q0: np.ndarray
    reference: TaskReference
    obstacles: Callable[[int], Obstacles]
    obstacle_free: bool = False


def _obs(pos, vel=None, radius=None, visible=None) -> Obstacles:
    pos = np.asarray(pos, float).reshape(-1, 3).copy()
    n = len(pos)
    vel = np.zeros((n, 3)) if vel is None else np.asarray(vel, float).reshape(n, 3).copy()
    vis = np.ones(n, bool) if visible is None else np.asarray(visible, bool)
    pos[~vis] = np.nan  # what the runner gives a controller for an unseen obstacle
    vel[~vis] = np.nan
    rad = np.zeros(n) if radius is None else np.asarray(radius, float)
    return Obstacles(pos, vel, rad, vis)


def _reference(robot: RobotModel, q: np.ndarray, offset, velocity, space="position"):
    robot.update(q)
    return TaskReference(robot.ee_position() + np.asarray(offset, float),
                         robot.ee_rotation().copy(), np.asarray(velocity, float), np.zeros(3),
                         space)


def controller_scenes(robot: RobotModel) -> list[Scene]:
    """The probe scenes: free space (no obstacle, an unseen one), obstacles near the hand
    and the arm (some unseen, one with unknown velocity), joints at their limits, an
    obstacle inside a link, and a full-pose task."""
    rng = np.random.default_rng(20261215)
    lo, hi = robot.q_lower, robot.q_upper
    scenes = []
    for i in range(2):  # free space, away from the limits and singularities
        q = rng.uniform(lo + 0.4, hi - 0.4)
        q[3] = min(q[3], -0.6)  # keep the elbow bent
        ref = _reference(robot, q, rng.normal(0, 0.03, 3), rng.normal(0, 0.05, 3))
        empty = Obstacles.empty() if i == 0 else _obs([[0.3, 0.2, 0.5]], visible=[False])
        scenes.append(Scene(f"free space #{i + 1}", q, ref, lambda k, o=empty: o, True))
    robot.update(Q_READY)
    hand = robot.ee_position().copy()
    ref = _reference(robot, Q_READY, [0.0, 0.1, 0.0], [0.0, 0.1, 0.0])
    scenes.append(Scene("an obstacle approaching the hand", Q_READY.copy(), ref,
                        lambda k: _obs([hand + [0.25 - 0.01 * k, 0.0, 0.0]],
                                       [[-10.0, 0.0, 0.0]], [0.05])))
    arm = [robot.joint_origin(j).copy() for j in (3, 5, 7)]
    offsets = [np.array([0.12, 0.05, 0.0]), np.array([-0.05, 0.15, 0.05]),
               np.array([0.0, -0.1, 0.1])]
    scenes.append(Scene(
        "three obstacles around the arm, one unseen every other step, one of unknown velocity",
        Q_READY.copy(), ref,
        lambda k: _obs([a + o for a, o in zip(arm, offsets)],
                       [[0.0, 0.0, -0.2], [np.nan] * 3, [0.1, 0.0, 0.0]], [0.02, 0.0, 0.1],
                       [True, k % 2 == 0, True])))
    q = Q_READY.copy()
    q[[0, 3, 5]] = lo[0], hi[3], lo[5]  # three joints exactly at a limit
    ref = _reference(robot, q, [0.3, -0.3, -0.2], [0.5, 0.0, 0.0])
    robot.update(q)
    near = robot.joint_origin(4).copy() + [0.1, 0.0, 0.0]
    scenes.append(Scene("joints at their limits, the task pulling past them", q, ref,
                        lambda k: _obs([near], radius=[0.03])))
    inside = robot.joint_origin(4).copy()
    ref = _reference(robot, Q_READY, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    scenes.append(Scene("an obstacle inside a link", Q_READY.copy(), ref,
                        lambda k: _obs([inside], radius=[0.1])))
    ref = _reference(robot, Q_READY, [0.05, 0.0, -0.05], [0.0, 0.0, 0.0], "pose")
    scenes.append(Scene("full-pose task (m = 6), no obstacle", Q_READY.copy(), ref,
                        lambda k: Obstacles.empty(), True))
    return scenes
