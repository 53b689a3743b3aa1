"""Deterministic probe situations for controller checks.

Each :class:`Scene` is a start configuration, a reference and an obstacle set as functions
of time; the checker runs the controller on it as a closed-loop episode of
:attr:`Scene.duration` seconds at the controller's rate (the command is integrated as the
kinematic plant does), so every run of a scene sees the same inputs.  Moving obstacles move
as their declared velocity says; a moving reference moves as its feed-forward velocity says.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from oacfw.model.robot import Q_READY, RobotModel
from oacfw.types import Obstacles, TaskReference

EPISODE_S = 1.0  # [s] default length of every probe episode (1000 steps at 1 kHz)


@dataclass
class Scene:
    """One probe situation.

    Attributes:
        name: what it probes.
        q0: start configuration, shape (7,) [rad].
        reference: time [s] -> the task reference.
        obstacles: (step, time [s]) -> obstacle set (N fixed per scene).
        obstacle_free: no obstacle is visible at any step (the main-task check applies).
    """

    name: str
    q0: np.ndarray
    reference: Callable[[float], TaskReference]
    obstacles: Callable[[int, float], Obstacles]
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
    """t -> the reference starting at the EE of ``q`` plus ``offset`` [m] and moving at
    ``velocity`` [m/s] (its feed-forward velocity)."""
    robot.update(q)
    p0 = robot.ee_position() + np.asarray(offset, float)
    rot, v = robot.ee_rotation().copy(), np.asarray(velocity, float)
    return lambda t: TaskReference(p0 + v * t, rot, v.copy(), np.zeros(3), space)


def controller_scenes(robot: RobotModel) -> list[Scene]:
    """The probe scenes: free space (no obstacle, an unseen one), an obstacle approaching
    the hand and stopping 3 cm from it, obstacles moving around the arm (one unseen every
    other step, one of unknown velocity), joints at their limits, an obstacle inside a
    link, and a full-pose task."""
    rng = np.random.default_rng(20261215)
    lo, hi = robot.q_lower, robot.q_upper
    scenes = []
    for i in range(2):  # free space, away from the limits and singularities
        q = rng.uniform(lo + 0.4, hi - 0.4)
        q[3] = min(q[3], -0.6)  # keep the elbow bent
        ref = _reference(robot, q, rng.normal(0, 0.03, 3), rng.normal(0, 0.05, 3))
        empty = Obstacles.empty() if i == 0 else _obs([[0.3, 0.2, 0.5]], visible=[False])
        scenes.append(Scene(f"free space #{i + 1}", q, ref, lambda k, t, o=empty: o, True))
    robot.update(Q_READY)
    hand = robot.ee_position().copy()
    ref = _reference(robot, Q_READY, [0.0, 0.0, 0.0], [0.0, 0.1, 0.0])

    def approaching(k: int, t: float, speed: float = 0.4, stop: float = 0.08) -> Obstacles:
        x = max(0.3 - speed * t, stop)  # 0.3 m in front of the hand, then 3 cm from it
        return _obs([hand + [x, 0.0, 0.0]], [[-speed if x > stop else 0.0, 0.0, 0.0]], [0.05])

    scenes.append(Scene("an obstacle approaching the hand at 0.4 m/s, then standing 3 cm "
                        "from it", Q_READY.copy(), ref, approaching))
    arm = [robot.joint_origin(j).copy() for j in (3, 5, 7)]
    start = [a + o for a, o in zip(arm, ([0.12, 0.05, 0.0], [-0.05, 0.15, 0.05],
                                         [0.0, -0.1, 0.1]))]
    vel = np.array([[0.0, 0.0, -0.2], [np.nan] * 3, [0.1, 0.0, 0.0]])
    moved = np.nan_to_num(vel)  # the one of unknown velocity stands still
    scenes.append(Scene(
        "three obstacles moving around the arm, one unseen every other step, one of unknown "
        "velocity", Q_READY.copy(), ref,
        lambda k, t: _obs(np.array(start) + moved * t, vel, [0.02, 0.0, 0.1],
                          [True, k % 2 == 0, True])))
    q = Q_READY.copy()
    q[[0, 3, 5]] = lo[0], hi[3], lo[5]  # three joints exactly at a limit
    ref = _reference(robot, q, [0.3, -0.3, -0.2], [0.5, 0.0, 0.0])
    robot.update(q)
    near = robot.joint_origin(4).copy() + [0.1, 0.0, 0.0]
    scenes.append(Scene("joints at their limits, the task pulling past them", q, ref,
                        lambda k, t: _obs([near], radius=[0.03])))
    inside = robot.joint_origin(4).copy()
    ref = _reference(robot, Q_READY, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    scenes.append(Scene("an obstacle inside a link", Q_READY.copy(), ref,
                        lambda k, t: _obs([inside], radius=[0.1])))
    ref = _reference(robot, Q_READY, [0.05, 0.0, -0.05], [0.0, 0.0, 0.0], "pose")
    scenes.append(Scene("full-pose task (m = 6), no obstacle", Q_READY.copy(), ref,
                        lambda k, t: Obstacles.empty(), True))
    return scenes
