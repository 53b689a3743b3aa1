"""Planted controllers for the headline score's test (tests only, never on a board).

Each is the shared QP main task (eq. 3 with eq. 2 bounds) with one behaviour planted:

* ``planted_freeze``: tracks until an obstacle is first visible, then commands 0 for good;
* ``planted_flee``: from the first sight of an obstacle on, drives the EE straight away
  from the nearest visible obstacle at ``speed`` (the task abandoned, clearance maximal);
* ``planted_avoid``: the velocity damper (Faverjon & Tournassoud, as in NEO) on every
  link, i.e. avoids and tracks (``oacfw_plugins.controllers.velocity_damper``).

The baseline (ignores obstacles) is the built-in ``baseline``.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from oacfw.controller import QPContext, QPController, QPControllerParams
from oacfw_plugins.controllers.velocity_damper import VelocityDamper, VelocityDamperParams


class Freeze(QPController):
    """Eq. 3 until the first visible obstacle, then ``lb = ub = 0`` (a stop) to the end."""

    name = "planted_freeze"
    Params = QPControllerParams

    def reset(self, state, obstacles):
        super().reset(state, obstacles)
        self.frozen = False

    def avoid(self, ctx: QPContext) -> None:
        self.frozen |= bool(np.any(ctx.obstacles.visible))
        if self.frozen:
            ctx.lb[:] = 0.0
            ctx.ub[:] = 0.0


class FleeParams(VelocityDamperParams):
    speed: float = Field(0.5, gt=0.0, description="EE speed away from the obstacle [m/s]")


class Flee(VelocityDamper):
    """From the first visible obstacle on, ``xd = speed (p - o) / |p - o|`` with ``o`` the
    nearest visible obstacle (the last one seen while none is visible), under the velocity
    damper's rows (so no link runs into it either)."""

    name = "planted_flee"
    Params = FleeParams

    def reset(self, state, obstacles):
        super().reset(state, obstacles)
        self.away = None

    def avoid(self, ctx: QPContext) -> None:
        obs = ctx.obstacles
        p = ctx.robot.ee_position()
        if np.any(obs.visible):
            o = obs.position[obs.visible]
            d = p - o[np.argmin(np.linalg.norm(p - o, axis=1))]
            self.away = d / max(np.linalg.norm(d), 1e-9)
        if self.away is not None:
            xd = np.zeros_like(ctx.xd)
            xd[:3] = self.params.speed * self.away
            ctx.xd = xd
        super().avoid(ctx)


class AvoidParams(VelocityDamperParams):
    pass


class Avoid(VelocityDamper):
    """The velocity damper on every link: avoids while it tracks."""

    name = "planted_avoid"
    Params = AvoidParams


PLANTED = (Freeze, Flee, Avoid)
