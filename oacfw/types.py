"""The typed data exchanged at every control step.

All quantities are SI: positions [m], angles [rad], velocities [m/s] or [rad/s], time [s].
Arrays are ``float64`` numpy arrays; shapes are given as ``(n,)``/``(N, 3)`` where ``n = 7``
joints, ``N`` obstacles and ``K`` control points.  These classes are plain slotted
dataclasses (no validation) because they are built and read 1000 times per second;
validation happens once, on the parameters, before a run starts.

Ownership rule: a receiver may read an object during the call it was passed to, and must
copy what it wants to keep.  Producers may reuse their buffers on the next step.

Non-finite values (NaN, +-inf): the contract, applied at every step in one place,
:class:`oacfw.run.guard.InputGuard`, by the runner:

- **Obstacles** (from the scenario): a row whose ``position`` (any of x, y, z) or ``radius``
  is not finite is *not visible at that step*: the controller sees it as a hidden obstacle
  (NaN row, ``visible`` false), the trace records ``obs_visible`` false with the values the
  scenario gave, the ground-truth clearance of that obstacle is ``inf`` at that step (so
  clearance metrics cover the steps with data), and the run counts the steps in
  ``RunResult.hidden_obstacle_steps`` and adds a warning naming the first step.  A
  ``velocity`` row with any non-finite component means *velocity unknown*: the whole row is
  passed as NaN (the obstacle stays visible).
- **Task reference** (from the scenario): any non-finite field is a scenario fault: the run
  ends ``failed`` with a :class:`~oacfw.errors.NonFiniteError` naming the field and step.
- **Commands** (from the controller): ``qd`` must be a finite array of shape (7,); anything
  else is a controller fault, contained: the run ends ``failed`` naming the controller, the
  step and the shape or values (the trace and metrics so far are kept).
- **Robot state** (from the plant): a non-finite ``t``, ``q`` or ``qd`` is a plant fault:
  the run ends ``failed`` naming the plant and the step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal

import numpy as np

TaskSpace = Literal["position", "pose"]


@dataclass(slots=True)
class RobotState:
    """Measured robot state at time ``t``.

    Attributes:
        t: time since the start of the episode [s].
        q: joint positions, shape (n,) [rad].
        qd: measured joint velocities, shape (n,) [rad/s].
    """

    t: float
    q: np.ndarray
    qd: np.ndarray


@dataclass(slots=True)
class Obstacles:
    """The obstacle set as the controller perceives it at one step.

    Obstacle ``i`` keeps index ``i`` for the whole episode, so a controller can remember it
    between steps.  A row with ``visible[i] == False`` has no reading this step (the
    obstacle vanished from the sensor); its position and velocity are NaN for the controller.

    Attributes:
        position: centres, shape (N, 3) [m], world frame.
        velocity: velocities, shape (N, 3) [m/s]; NaN rows where not known.
        radius: sphere radii, shape (N,) [m]; 0 for a point obstacle.
        visible: shape (N,) bool.
    """

    position: np.ndarray
    velocity: np.ndarray
    radius: np.ndarray
    visible: np.ndarray

    @property
    def count(self) -> int:
        """Number of obstacle slots N (visible or not)."""
        return self.position.shape[0]

    @staticmethod
    def empty() -> Obstacles:
        """An obstacle set with no obstacle."""
        return Obstacles(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool))


@dataclass(slots=True)
class TaskReference:
    """The main task at one step: desired end-effector pose and velocity.

    The QP controllers turn it into the desired task velocity of eq. (3) with
    :func:`oacfw.controller.desired_task_velocity`, so they all track with the same law
    and gains.

    Attributes:
        position: desired EE position, shape (3,) [m].
        rotation: desired EE orientation, shape (3, 3), world frame.
        linear_velocity: feed-forward EE velocity, shape (3,) [m/s].
        angular_velocity: feed-forward EE angular velocity, shape (3,) [rad/s].
        space: ``"position"`` (m = 3, orientation free) or ``"pose"`` (m = 6).
        position_gain: proportional gain on the position error [1/s].
        orientation_gain: proportional gain on the orientation error [1/s].
    """

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    space: TaskSpace = "position"
    position_gain: float = 2.5
    orientation_gain: float = 2.5

    @property
    def dim(self) -> int:
        """Task dimension m: 3 for ``position``, 6 for ``pose``."""
        return 3 if self.space == "position" else 6


class SolveStatus(IntEnum):
    """Outcome of a controller step's optimisation (stored as int in traces)."""

    SOLVED = 0
    MAX_ITER = 1
    INFEASIBLE = 2
    NUMERICS = 3
    FALLBACK = 4  # the solver failed and the controller's documented fallback was used
    NOT_APPLICABLE = 5  # the controller does not solve an optimisation


#: outcomes whose command came from a controller's fallback (counted as ``qp_fallbacks``)
FALLBACK_STATUSES = (SolveStatus.MAX_ITER, SolveStatus.INFEASIBLE, SolveStatus.NUMERICS,
                     SolveStatus.FALLBACK)


@dataclass(slots=True)
class ControlPoints:
    """Where a controller applied its virtual constraints this step.

    ``K`` is fixed for a controller instance after :meth:`Controller.reset`; unused slots have
    ``link == -1``.  ``direction`` is the unit vector along which the repulsion or restriction
    acts, pointing away from the obstacle; for a restriction row ``d^T J qd <= xdot_a`` it is
    ``-d``.  ``magnitude`` is the virtual constraint's speed along ``direction`` [m/s]: the
    repulsive velocity's norm (Flacco), or ``-xdot_a`` for an approach-velocity row (Ding,
    Escobedo), i.e. positive when the point is required to move away.

    Attributes:
        link: Pinocchio joint index of the body the point is on, shape (K,) int; 0 = base.
        position: point positions, shape (K, 3) [m], world frame.
        direction: shape (K, 3), unit (or zero when inactive).
        magnitude: shape (K,) [m/s].
        distance: distance from the point to the obstacle surface, shape (K,) [m].
        obstacle: index of the obstacle the point reacts to, shape (K,) int; -1 if none.
        active: whether the constraint acts this step, shape (K,) bool.
    """

    link: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    magnitude: np.ndarray
    distance: np.ndarray
    obstacle: np.ndarray
    active: np.ndarray

    @staticmethod
    def allocate(k: int) -> ControlPoints:
        """Zeroed buffers for ``k`` control points (all slots unused)."""
        return ControlPoints(
            np.full(k, -1, np.int64), np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k),
            np.full(k, np.inf), np.full(k, -1, np.int64), np.zeros(k, bool),
        )

    @property
    def size(self) -> int:
        """Number of slots K."""
        return self.link.shape[0]

    def clear(self) -> None:
        """Mark every slot unused (called at the start of each step)."""
        self.link.fill(-1)
        self.position.fill(0.0)
        self.direction.fill(0.0)
        self.magnitude.fill(0.0)
        self.distance.fill(np.inf)
        self.obstacle.fill(-1)
        self.active.fill(False)


@dataclass(slots=True)
class Diagnostics:
    """What a controller reports about one step, for the trace and the metrics.

    Attributes:
        control_points: the points where virtual constraints act.
        n_rows: number of inequality rows ``A qd <= b`` in this step's QP.
        n_rows_active: rows at their bound in the solution (|slack| < 1e-6).
        bounds_active: shape (n,) bool, joints whose velocity bound is binding.
        status: outcome of the optimisation.
        iterations: solver iterations (0 when not applicable).
    """

    control_points: ControlPoints
    n_rows: int = 0
    n_rows_active: int = 0
    bounds_active: np.ndarray = field(default_factory=lambda: np.zeros(7, bool))
    status: SolveStatus = SolveStatus.NOT_APPLICABLE
    iterations: int = 0


@dataclass(slots=True)
class ControlOutput:
    """A controller's answer for one step.

    Attributes:
        qd: joint velocity command, shape (n,) [rad/s].
        diagnostics: what the metrics need to know about the step.
    """

    qd: np.ndarray
    diagnostics: Diagnostics


@dataclass(slots=True)
class PlantEvents:
    """What a plant observed during one step besides the state.

    Attributes:
        contacts: ``(robot_link, other)`` name pairs in contact this step; ``other`` is
            ``"obstacle:<i>"`` or another robot link for a self-collision.
        self_collision: whether any robot link touched another.
        terminated: reason the plant ended the episode this step, else ``None``.
    """

    contacts: tuple[tuple[str, str], ...] = ()
    self_collision: bool = False
    terminated: str | None = None


NO_EVENTS = PlantEvents()
