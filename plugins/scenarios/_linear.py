"""Shared parts of the paper's scenarios: one obstacle on a straight line at constant speed."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from oacfw.robot import Q_READY, RobotModel
from oacfw.scenario import Scenario, ScenarioParams
from oacfw.types import Obstacles, TaskReference

Vec3 = tuple[float, float, float]


class LinearObstacleParams(ScenarioParams):
    """One obstacle moving from ``obstacle_start`` to ``obstacle_end`` at constant speed."""

    obstacle_start: Vec3 = Field(description="obstacle start position [m]")
    obstacle_end: Vec3 = Field(description="obstacle end position [m]")
    obstacle_speed: float = Field(0.15, gt=0.0, le=5.0, description="obstacle speed [m/s]")
    obstacle_radius: float = Field(
        0.0, ge=0.0, le=0.5, description="obstacle sphere radius [m]; 0 = the paper's point")
    obstacle_delay: float = Field(
        1.0, ge=0.0, description="time the obstacle waits at its start before moving [s]")
    after_end: Literal["hold", "vanish", "return"] = Field(
        "hold", description="at the end: stay there, disappear from the sensor, or travel back")
    velocity_known: bool = Field(True, description="whether controllers get its velocity")
    obstacle_enabled: bool = Field(
        True, description="false = no obstacle at all (the paper's 'no obstacle' reference)")


class LinearObstacleScenario(Scenario):
    """Base of SRDO and DRDO: the obstacle law and the initial configuration.

    The initial configuration is the IK solution, from the Panda's ready posture
    (:data:`oacfw.robot.Q_READY`), of the reference at t = 0 with the ready posture's EE
    orientation; that orientation is the one held when ``task_space == "pose"``.
    """

    Params = LinearObstacleParams

    def __init__(self, params: LinearObstacleParams):
        super().__init__(params)
        p = params
        self._a = np.array(p.obstacle_start, float)
        self._b = np.array(p.obstacle_end, float)
        length = float(np.linalg.norm(self._b - self._a))
        self._travel = length / p.obstacle_speed
        self._u = (self._b - self._a) / length if length > 0 else np.zeros(3)
        self._radius = np.array([p.obstacle_radius])
        self._forward = self._u * p.obstacle_speed
        self._still, self._unknown = np.zeros(3), np.full(3, np.nan)
        self.rotation = np.eye(3)

    @property
    def n_obstacles(self) -> int:
        return 1 if self.params.obstacle_enabled else 0

    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        robot.update(Q_READY)
        self.rotation = robot.ee_rotation().copy()
        return robot.inverse_kinematics(self.reference(0.0).position, self.rotation, Q_READY)

    def obstacles(self, t: float) -> Obstacles:
        p = self.params
        if not p.obstacle_enabled:
            return Obstacles.empty()
        s = t - p.obstacle_delay
        speed, visible, vel = p.obstacle_speed, True, self._still
        if s <= 0.0:
            pos = self._a
        elif s < self._travel:
            pos, vel = self._a + self._u * (speed * s), self._forward
        elif p.after_end == "return":
            back = min(s - self._travel, self._travel)
            pos = self._b - self._u * (speed * back)
            vel = -self._forward if s - self._travel < self._travel else self._still
        else:
            pos, visible = self._b, p.after_end == "hold"
        if not p.velocity_known:
            vel = self._unknown
        return Obstacles(pos.reshape(1, 3).copy(), vel.reshape(1, 3).copy(),
                         self._radius.copy(), np.array([visible]))

    def _reference(self, position, velocity) -> TaskReference:
        p = self.params
        return TaskReference(position, self.rotation, velocity, np.zeros(3), p.task_space,
                             p.position_gain, p.orientation_gain)
