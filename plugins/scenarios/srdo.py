"""SRDO: Static Robot, Dynamic Obstacle (paper section IV-B.1)."""

from __future__ import annotations

from pydantic import Field

import oacfw
from oacfw_plugins.scenarios._linear import LinearObstacleParams, LinearObstacleScenario, Vec3


class SRDOParams(LinearObstacleParams):
    ee_position: Vec3 = Field((0.4, 0.0, 0.45), description="EE position held [m]")
    obstacle_start: Vec3 = Field((0.0, -0.5, 0.6), description="obstacle start [m]")
    obstacle_end: Vec3 = Field((0.0, 0.1, 0.6), description="obstacle end [m]")


class SRDO(LinearObstacleScenario):
    """Hold the EE at (0.4, 0, 0.45) m while an obstacle crosses towards the body.

    Paper: EE held at ``p_EE = (0.4, 0.0, 0.45)`` m from the base; obstacle from
    (0, -0.5, 0.6) to (0, 0.1, 0.6) m at 0.15 m/s (4 s of travel).  Choices the paper
    leaves open, all parameters: the obstacle waits ``obstacle_delay = 1 s`` (so the robot
    starts at rest and every controller sees the same lead time), is a point
    (``obstacle_radius = 0``), holds at its end, and the episode lasts 10 s.  The EE is the
    ``panda_hand_tcp`` frame.
    """

    name = "srdo"
    Params = SRDOParams

    def __init__(self, params: SRDOParams):
        super().__init__(params)
        self._p = [float(v) for v in params.ee_position]

    def reference(self, t: float):
        """The held EE position; the returned object is reused by the next call."""
        return self._reference(self._p, None)


@oacfw.hookimpl
def oacfw_register_scenarios(register):
    register(SRDO)
