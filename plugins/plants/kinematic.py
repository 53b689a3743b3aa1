"""The embedded default plant: exact integration of joint velocity commands."""

from __future__ import annotations

import numpy as np

import oacfw
from oacfw.errors import RunError
from oacfw.plant import Plant
from oacfw.types import Obstacles, RobotState


class KinematicPlant(Plant):
    """An ideal velocity-controlled Panda (no dynamics), deterministic.

    Each period the command is clipped to the eq. (2) bounds at the current q (the
    same bounds the controllers use), then integrated exactly:
    ``q <- q + dt * qd`` (the velocity is constant over the period, so explicit Euler is
    exact).  The measured velocity is the applied one.  A non-finite command is a
    controller bug and ends the run with an error, never a silent zero.
    """

    name = "kinematic"

    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        self.q = np.array(q0, float)
        self.t = 0.0
        self._k = 0
        self._bounds = np.zeros((2, 7))
        return RobotState(0.0, self.q.copy(), np.zeros(7))

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        if not np.all(np.isfinite(qd_command)):
            raise RunError(f"non-finite joint velocity command {qd_command.tolist()}")
        lb, ub = self.robot.joint_velocity_bounds(self.q, self.dt, self._bounds)
        qd = np.minimum(np.maximum(qd_command, lb), ub)
        self.q += self.dt * qd
        # the bounds leave no overshoot; this only removes floating-point round-off
        np.minimum(np.maximum(self.q, self.robot.q_lower, out=self.q), self.robot.q_upper, out=self.q)
        self._k += 1
        return RobotState(self._k * self.dt, self.q.copy(), qd)


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(KinematicPlant)
