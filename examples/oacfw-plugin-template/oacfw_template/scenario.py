"""A crossing scenario: the EE holds still while a sphere crosses in front of it at a
seeded random height."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.robot import Q_READY, RobotModel
from oacfw.scenario import Scenario, ScenarioParams
from oacfw.types import Obstacles, TaskReference


class TemplateCrossingParams(ScenarioParams):
    """The crossing; ``duration``, ``task_space`` and the gains come from ScenarioParams."""

    duration: float = Field(4.0, gt=0.0, le=3600.0, description="episode length [s]")
    hold: tuple[float, float, float] = Field((0.45, 0.0, 0.4), description="EE position "
                                             "held [m], base frame")
    ahead: float = Field(0.03, ge=0.0, le=1.0, description="the obstacle's path passes "
                         "this far in front of the held EE position (+x) [m]")
    speed: float = Field(0.25, gt=0.0, le=5.0, description="obstacle speed along y [m/s]")
    radius: float = Field(0.04, ge=0.0, le=0.3, description="obstacle radius [m]")
    height_jitter: float = Field(0.05, ge=0.0, le=0.3, description="the path's height is "
                                 "drawn uniformly within +/- this of the EE's, per seed [m]")


class TemplateCrossing(Scenario):
    """Hold the EE at ``hold`` while a sphere crosses along y from -0.6 m to +0.6 m of it.

    Seeded: the path's height offset is drawn from the ``rng`` given to :meth:`reset`, so
    ``seed=<n>`` varies it reproducibly.  The initial configuration is the IK solution of
    ``hold`` from the Panda's ready posture (orientation free).  ``reference`` and
    ``obstacles`` return new objects (simple; a 1 kHz-minded scenario reuses buffers).
    """

    name = "template_crossing"
    Params = TemplateCrossingParams

    def __init__(self, params: TemplateCrossingParams):
        super().__init__(params)
        self.hold = np.array(params.hold, float)
        self.rotation = np.eye(3)
        self.height = 0.0

    @property
    def n_obstacles(self) -> int:
        return 1

    def reset(self, rng: np.random.Generator) -> None:
        jitter = self.params.height_jitter
        self.height = float(rng.uniform(-jitter, jitter))

    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        q = robot.inverse_kinematics(self.hold, None, Q_READY)
        self.rotation = robot.ee_rotation().copy()
        return q

    def reference(self, t: float) -> TaskReference:
        p = self.params
        return TaskReference(self.hold.copy(), self.rotation, np.zeros(3), np.zeros(3),
                             p.task_space, p.position_gain, p.orientation_gain)

    def obstacles(self, t: float) -> Obstacles:
        p = self.params
        y = min(-0.6 + p.speed * t, 0.6)
        moving = y < 0.6
        pos = self.hold + [p.ahead, y, self.height]
        vel = [0.0, p.speed if moving else 0.0, 0.0]
        return Obstacles(np.array([pos]), np.array([vel]), np.array([p.radius]),
                         np.ones(1, bool))


@oacfw.hookimpl
def oacfw_register_scenarios(register):
    register(TemplateCrossing)
