"""The Plant interface: what executes joint velocity commands (simulator or robot)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from oacfw.params import PluginParams, check_constructor
from oacfw.model.robot import RobotModel
from oacfw.types import NO_EVENTS, Obstacles, PlantEvents, RobotState


class Plant(ABC):
    """Executes one control period per :meth:`step` and reports the measured state.

    Subclasses set ``name`` and ``Params`` and implement :meth:`reset` and :meth:`step`.
    A real-time plant blocks in ``step`` until the next control cycle.

    Args:
        params: validated instance of ``Params``.
        robot: a robot model the plant may use (limits, FK).
        dt: control period [s].
    """

    name: ClassVar[str]
    Params: ClassVar[type[PluginParams]] = PluginParams
    #: the plant drives hardware that runs one episode at a time (a real robot): a sweep
    #: of it runs its jobs one after the other whatever the launcher
    #: (``hydra/sweeper=oacfw``, :mod:`oacfw.sweep.exclusive`)
    exclusive_hardware: ClassVar[bool] = False

    def __init__(self, params: PluginParams, robot: RobotModel, dt: float):
        check_constructor(self, params, dt)
        self.params, self.robot, self.dt = params, robot, float(dt)
        self.events: PlantEvents = NO_EVENTS
        #: total time [ns] spent blocked waiting on a robot's or simulator's clock; the
        #: runner excludes it from the ``cycle_time`` it reports (0 for simulated plants)
        self.wait_ns: int = 0
        #: why :meth:`close` could not release the plant cleanly (it never raises)
        self.close_error: str | None = None
        #: the run this plant steps (its id and directory), set by the runner before
        #: :meth:`reset`: what a plant names, e.g. when it holds a robot another run wants
        self.run_label: str | None = None

    @abstractmethod
    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        """Put the robot at ``q0`` (7,) [rad] at rest, obstacles at their t=0 state."""

    @abstractmethod
    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        """Apply ``qd_command`` (7,) [rad/s] for one period; ``obstacles`` is their state at
        the end of the period.  Sets :attr:`events` for this step and returns the state."""

    def close(self) -> None:
        """Release the simulator or robot connection."""

    def trace_columns(self, n: int) -> dict[str, np.ndarray]:
        """Extra trace columns of this plant, called after :meth:`close`.

        Per-step columns have ``n`` rows (the recorded steps, in order); other arrays are
        stored as they are.  Keys must not collide with :mod:`oacfw.run.trace`'s columns.
        """
        return {}
