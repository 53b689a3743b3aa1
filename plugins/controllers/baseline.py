"""The no-avoidance baseline: the reference row of every leaderboard (paper Fig. 9a)."""

from __future__ import annotations

import oacfw
from oacfw.controller import QPController, QPControllerParams


class BaselineParams(QPControllerParams):
    """Eq. (3) + eq. (11) damping; see :class:`~oacfw.controller.QPControllerParams`."""


class Baseline(QPController):
    """Main task only: eq. (1) with the eq. (2) bounds, objective eq. (11).

    ``min 1/2 |xd - J qd|^2 + mu/2 |qd|^2`` s.t. eq. (2), no inequality rows, no reaction
    to obstacles.  ``mu`` follows the manipulability rule of
    :meth:`~oacfw.controller.QPController.manipulability_damping` (``mu = 0`` with
    ``controller.lambda0=0`` gives pure eq. (3)).  The obstacle set is ignored; the
    diagnostics report no control point.
    """

    name = "baseline"
    Params = BaselineParams


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Baseline)
