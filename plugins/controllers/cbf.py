"""A control-barrier-function safety filter on the main task's QP (Ames et al. 2019)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pydantic import Field

import oacfw
from oacfw_plugins.controllers._pairs import PairBarrierController, PairBarrierParams, PairTerms


class CBFParams(PairBarrierParams):
    """Barrier gain and safety distance; defaults are pink's ``SelfCollisionBarrier``
    (``gain = 1.0``, ``d_min = 0.02``)."""

    gamma: float = Field(1.0, gt=0.0, le=1e4, description="class-K gain gamma of "
                         "h_dot >= -gamma h (pink's barrier gain) [1/s]")
    d_safe: float = Field(0.02, ge=0.0, le=1.0, description="safety distance d_safe, "
                          "h = d - d_safe (pink's d_min) [m]")
    d_detect: float = Field(math.inf, gt=0.0, description="pairs farther than this get no "
                            "barrier row (pink: every pair; mink: 0.01 m) [m]")


class CBF(PairBarrierController):
    r"""Collision barriers ``h_k(q) = d_k(q) - d_safe`` with ``h_dot >= -gamma h`` per pair.

    Control law: the main task's QP (eqs. 1, 2, 11 of the paper) filtered by one barrier
    row per (obstacle, capsule) pair::

        min 1/2 |xd - J qd|^2 + mu/2 |qd|^2
        s.t. -dh_k/dq qd <= gamma h_k + dh_k/dt                                   (B)

    Source: A. D. Ames, S. Coogan, M. Egerstedt, G. Notomista, K. Sreenath, P. Tabuada,
    "Control Barrier Functions: Theory and Applications", ECC 2019, eq. (9) with the linear
    class-K function ``alpha(h) = gamma h``, as in pink's collision barriers
    (``pink.barriers.SelfCollisionBarrier``: ``h = d - d_min``, inequality
    ``-(dh/dq) v <= gain h``; defaults ``gain = 1.0``, ``d_min = 0.02``: ours) and mink's
    ``CollisionAvoidanceLimit`` (the same row in displacement form,
    ``-n^T J dq <= gain (d - d_min)`` per step, defaults ``gain = 0.85`` per step,
    ``minimum_distance_from_collisions = 0.005 m``; at 1 kHz its gain is ``0.85/dt = 850
    1/s``: ``controller.gamma=850 controller.d_safe=0.005`` runs mink's setting).

    **Terms.**  Pairs as the velocity damper's
    (:class:`~oacfw_plugins.controllers.velocity_damper.VelocityDamper`): every capsule but
    the base's against every visible obstacle, closest points from coal.
    ``dh_k/dq = -n_k^T J_k`` (the envelope theorem: the closest point's own motion on the
    capsule does not change ``d`` to first order; ``tests/test_cbf.py`` checks it against
    finite differences of coal's distance).  ``dh_k/dt = n_k . v_o``, the obstacle's
    velocity along the normal, is the time-varying barrier's partial derivative (Ames et
    al., section on time-varying CBFs); pink and mink have static geometry only and no such
    term.  ``obstacle_velocity=False`` drops it (an unknown velocity counts as 0).

    **Interpretations.**  pink evaluates a chosen number of closest pairs and adds a
    "safe displacement" cost; we add a row for every pair within ``d_detect`` (default:
    all) and no extra cost term, so the only change to the main task is the filter.  A
    pair inside ``d_safe`` (``h < 0``) is asked to retreat at ``gamma |h|``.  Feasibility
    guards as the damper's: no row for a point that cannot move along its normal, and the
    relaxed re-solve (retreats to holds, status FALLBACK) when the QP fails.

    **Diagnostics.**  Every pair's slot is filled; ``active``, direction ``-n_k`` and
    magnitude ``-(gamma h_k + dh_k/dt)`` [m/s] for the pairs with a row.
    """

    name = "cbf"
    Params: ClassVar[type[CBFParams]] = CBFParams

    def __init__(self, params: CBFParams, robot, dt: float):
        super().__init__(params, robot, dt)
        self._gamma, self._dsafe = float(params.gamma), float(params.d_safe)
        self._detect = float(params.d_detect)

    def bound(self, t: PairTerms) -> np.ndarray:
        h = t.distance - self._dsafe  # the barrier h_k(q)
        b = self._gamma * h + t.along  # (B): gamma h + dh/dt
        if self._detect < math.inf:
            b[~(t.distance < self._detect)] = np.nan
        return b


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(CBF)
