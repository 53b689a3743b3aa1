"""The embedded default plant: exact integration of joint velocity commands."""

from __future__ import annotations

import math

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
        self._q = [float(v) for v in q0]
        self._lo, self._hi = self.robot.q_lower.tolist(), self.robot.q_upper.tolist()
        self._k = 0
        return RobotState(0.0, np.array(self._q), np.zeros(7))

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        # 7 values: plain floats are several times cheaper here than numpy calls
        cmd = qd_command.tolist()
        if not math.isfinite(sum(cmd)):  # NaN or inf anywhere (inf - inf is NaN too)
            raise RunError(f"non-finite joint velocity command {cmd}")
        dt = self.dt
        qd = self.robot.clip_velocity(self._q, cmd, dt)
        # the bounds leave no overshoot; the clamp only removes floating-point round-off
        # (conditional expressions: min()/max() calls cost ~0.3 us each here)
        self._q = q = [lo if (y := x + dt * v) < lo else hi if y > hi else y
                       for x, v, lo, hi in zip(self._q, qd, self._lo, self._hi)]
        self._k += 1
        # an unclipped command is the measured velocity: copy it rather than rebuild it
        qd_out = np.array(qd_command, float) if qd is cmd else np.array(qd)
        return RobotState(self._k * dt, np.array(q), qd_out)


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(KinematicPlant)
