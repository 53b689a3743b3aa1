"""The embedded default plant: exact integration of joint velocity commands."""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

import oacfw
from oacfw.errors import RunError
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.types import NO_EVENTS, Obstacles, PlantEvents, RobotState


class KinematicParams(PluginParams):
    """Parameters of the kinematic plant."""

    terminate_on_self_collision: bool = Field(
        False, description="end the episode (status 'terminated') at the first step whose "
        "configuration has a self-collision (SRDF-filtered pairs whose link-mesh hulls are "
        "closer than 2 mm: oacfw.distance.SelfDistance and SELF_CONTACT_TOLERANCE, the ground truth "
        "recorded for every plant), as plant=pybullet's parameter of the same name does; off by default: an ideal plant has no reflex, and the ground-truth "
        "self-clearance is recorded either way")


class KinematicPlant(Plant):
    """An ideal velocity-controlled Panda (no dynamics), deterministic.

    Each period the command is clipped to the eq. (2) bounds at the current q (the
    same bounds the controllers use), then integrated exactly:
    ``q <- q + dt * qd`` (the velocity is constant over the period, so explicit Euler is
    exact).  The measured velocity is the applied one.  A non-finite command is a
    controller bug and ends the run with an error, never a silent zero.

    It has no contact model.  With ``terminate_on_self_collision`` it tests the
    configuration at the start of every step (the trace row of that step) with the
    self-distance the runner records as ground truth for every plant (``self_clearance``,
    :class:`oacfw.distance.SelfDistance`), and a distance below
    :data:`oacfw.distance.SELF_CONTACT_TOLERANCE` (2 mm) ends the episode with
    ``terminated = "self_collision: panda_link2-panda_link6 at t=... s"``, as the PyBullet
    plant reports its contacts.  Cost: about 2 us per step (30 us where the capsules overlap), only when enabled.
    """

    name = "kinematic"
    Params = KinematicParams

    def __init__(self, params: KinematicParams, robot, dt: float):
        super().__init__(params, robot, dt)
        self._self = None
        if params.terminate_on_self_collision:
            from oacfw.distance import SELF_CONTACT_TOLERANCE, SelfDistance

            self._self, self._tol = SelfDistance(robot), SELF_CONTACT_TOLERANCE

    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        self.events = NO_EVENTS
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
        if self._self is not None:
            self.events = self._self_collision(self._k * dt)
        qd = self.robot.clip_velocity(self._q, cmd, dt)
        # the bounds leave no overshoot; the clamp only removes floating-point round-off
        # (conditional expressions: min()/max() calls cost ~0.3 us each here)
        self._q = q = [lo if (y := x + dt * v) < lo else hi if y > hi else y
                       for x, v, lo, hi in zip(self._q, qd, self._lo, self._hi)]
        self._k += 1
        # an unclipped command is the measured velocity: copy it rather than rebuild it
        qd_out = np.array(qd_command, float) if qd is cmd else np.array(qd)
        return RobotState(self._k * dt, np.array(q), qd_out)

    def _self_collision(self, t: float) -> PlantEvents:
        """Events of the configuration at the start of this step (time ``t`` [s])."""
        found = self._self.closest(np.array(self._q))
        d = found.distance
        if d >= self._tol:
            return NO_EVENTS
        name = self._self.pair_names[found.pair]
        a, b = name.split("-", 1)
        return PlantEvents(contacts=((a, b),), self_collision=True,
                           terminated=f"self_collision: {name} at t={t:.3f} s "
                           f"(hulls {d * 1e3:.2f} mm apart)")


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(KinematicPlant)
