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
        self._forward = self._u * p.obstacle_speed
        self.rotation = np.eye(3)
        # 1 kHz: the law is evaluated in Python floats (a numpy call costs ~1 us here) and
        # written into one reused Obstacles (the ownership rule of oacfw.types allows it)
        self._a_l, self._b_l, self._u_l = self._a.tolist(), self._b.tolist(), self._u.tolist()
        self._fwd_l = self._forward.tolist()
        self._back_l = (-self._forward).tolist()
        self._obs = Obstacles(np.zeros((1, 3)), np.zeros((1, 3)),
                              np.array([p.obstacle_radius]), np.ones(1, bool))
        self._pos, self._vel = self._obs.position[0], self._obs.velocity[0]  # row views
        self._vis = self._obs.visible
        self._empty = Obstacles.empty()
        if not p.velocity_known:
            self._vel[:] = np.nan
        # constant part of the reference; subclasses write into its position/velocity
        self._ref = TaskReference(np.zeros(3), self.rotation, np.zeros(3), np.zeros(3),
                                  p.task_space, p.position_gain, p.orientation_gain)

    @property
    def n_obstacles(self) -> int:
        return 1 if self.params.obstacle_enabled else 0

    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        robot.update(Q_READY)
        self.rotation = robot.ee_rotation().copy()
        return robot.inverse_kinematics(self.reference(0.0).position, self.rotation, Q_READY)

    def obstacles(self, t: float) -> Obstacles:
        """The obstacle at ``t`` [s]; the returned object is reused by the next call."""
        p = self.params
        if not p.obstacle_enabled:
            return self._empty
        s = t - p.obstacle_delay
        speed, visible, vel = p.obstacle_speed, True, None
        if s <= 0.0:
            pos = self._a_l
        elif s < self._travel:
            d = speed * s
            (ax, ay, az), (ux, uy, uz) = self._a_l, self._u_l
            pos, vel = [ax + ux * d, ay + uy * d, az + uz * d], self._fwd_l
        elif p.after_end == "return":
            back = min(s - self._travel, self._travel)
            d = speed * back
            (bx, by, bz), (ux, uy, uz) = self._b_l, self._u_l
            pos = [bx - ux * d, by - uy * d, bz - uz * d]
            vel = self._back_l if s - self._travel < self._travel else None
        else:
            pos, visible = self._b_l, p.after_end == "hold"
        out = self._pos
        out[0], out[1], out[2] = pos
        if p.velocity_known:  # else the NaN row written once at construction
            v = self._vel
            if vel is None:
                v[0] = v[1] = v[2] = 0.0
            else:
                v[0], v[1], v[2] = vel
        self._vis[0] = visible
        return self._obs

    def _reference(self, position: list[float], velocity: list[float] | None) -> TaskReference:
        """The reused reference with ``position`` [m] and ``velocity`` [m/s] (3 floats each,
        ``None`` = zero) written in; the orientation is :attr:`rotation`."""
        ref = self._ref
        ref.rotation = self.rotation  # rebound by initial_configuration
        pos, vel = ref.position, ref.linear_velocity
        pos[0], pos[1], pos[2] = position
        if velocity is None:
            vel[0] = vel[1] = vel[2] = 0.0
        else:
            vel[0], vel[1], vel[2] = velocity
        return ref
