"""DRDO: Dynamic Robot, Dynamic Obstacle (paper section IV-B.2)."""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

import oacfw
from oacfw_plugins.scenarios._linear import LinearObstacleParams, LinearObstacleScenario, Vec3
from oacfw_plugins.scenarios._paths import smooth_phase


class DRDOParams(LinearObstacleParams):
    circle_center: Vec3 = Field((0.5, 0.0, 0.25), description="circle centre [m]")
    circle_radius: float = Field(0.25, gt=0.0, le=0.6, description="circle radius [m]")
    speed: float = Field(0.3, gt=0.0, le=2.0, description="EE speed on the circle [m/s]")
    start_angle: float = Field(
        -math.pi / 2, description="phase at t=0 [rad], 0 = +x from the centre")
    ramp_time: float = Field(
        1.0, ge=0.0, description="time to reach `speed` with a smoothstep profile [s]")
    clockwise: bool = Field(False, description="the paper's circle is counter-clockwise")
    obstacle_start: Vec3 = Field((0.45, -0.5, 0.45), description="obstacle start [m]")
    obstacle_end: Vec3 = Field((0.45, 0.1, 0.45), description="obstacle end [m]")


class DRDO(LinearObstacleScenario):
    """Track a circle in the x-y plane while an obstacle approaches the EE.

    Paper: circle of radius 0.25 m centred at (0.5, 0, 0.25) m, counter-clockwise, at up
    to 0.3 m/s; obstacle from (0.45, -0.5, 0.45) to (0.45, 0.1, 0.45) m at 0.15 m/s.
    Choices the paper leaves open, all parameters: the EE starts at phase -pi/2, i.e.
    (0.5, -0.25, 0.25), and accelerates along the circle with a smoothstep speed profile
    over ``ramp_time = 1 s`` (a step to 0.3 m/s would be an infinite acceleration); the
    obstacle waits 1 s, is a point, and holds at its end; the episode lasts 10 s.

    Phase: ``theta(t) = theta0 + s * omega * T * (u^3 - u^4/2)`` for ``u = t/T < 1``, then
    linear, with ``omega = speed / radius`` and ``s = +1`` (ccw) or ``-1``.
    """

    name = "drdo"
    Params = DRDOParams

    def __init__(self, params: DRDOParams):
        super().__init__(params)
        p = params
        self._c = np.array(p.circle_center, float)
        self._omega = p.speed / p.circle_radius
        self._sign = -1.0 if p.clockwise else 1.0
        self._c_l = self._c.tolist()

    def reference(self, t: float):
        """The circle point at ``t`` [s]; the returned object is reused by the next call."""
        p = self.params
        theta, rate = smooth_phase(t, self._omega, p.ramp_time)
        theta = p.start_angle + self._sign * theta
        rate *= self._sign
        c, s, r = math.cos(theta), math.sin(theta), p.circle_radius
        cx, cy, cz = self._c_l
        # floats, not numpy (1 kHz); the same operations as c + [r c, r s, 0] elementwise
        return self._reference([cx + r * c, cy + r * s, cz + 0.0],
                               [-r * s * rate, r * c * rate, 0.0])


@oacfw.hookimpl
def oacfw_register_scenarios(register):
    register(DRDO)
