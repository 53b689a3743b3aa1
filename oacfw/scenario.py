"""The Scenario interface: a task reference and an obstacle set as functions of time."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from pydantic import Field

from oacfw.params import PluginParams, check_constructor
from oacfw.model.robot import RobotModel
from oacfw.types import Obstacles, TaskReference, TaskSpace


class ScenarioParams(PluginParams):
    """Parameters every scenario has."""

    duration: float = Field(10.0, gt=0.0, le=3600.0, description="episode length [s]")
    task_space: TaskSpace = Field(
        "position", description="'position' (m=3, the authors' code) or 'pose' (m=6, the "
        "initial orientation held)")
    position_gain: float = Field(2.5, ge=0.0, description="EE position feedback gain [1/s]")
    orientation_gain: float = Field(2.5, ge=0.0, description="EE orientation gain [1/s]")


class Scenario(ABC):
    """A benchmark scenario.

    Subclasses set ``name`` and ``Params`` and implement :meth:`initial_configuration`,
    :meth:`reference` and :meth:`obstacles`.  ``version`` numbers the scenario's
    definition: a change that would change any score (a default, a sampling law) bumps
    it, and results record :func:`scenario_id` (``drdo-v1``) so that tables never mix
    versions.  ``reference``/``obstacles`` are pure
    functions of time after :meth:`reset`, so a run is reproducible from its seed.  Their
    results may be one reused object, overwritten by the next call (the ownership rule of
    :mod:`oacfw.types`): the built-in scenarios do so, since they run at 1 kHz.

    Args:
        params: validated instance of ``Params``.
    """

    name: ClassVar[str]
    version: ClassVar[int] = 1
    Params: ClassVar[type[PluginParams]] = ScenarioParams

    def __init__(self, params: PluginParams):
        check_constructor(self, params)
        self.params = params

    @property
    def duration(self) -> float:
        """Episode length [s]."""
        return float(self.params.duration)

    @property
    @abstractmethod
    def n_obstacles(self) -> int:
        """Number of obstacle slots N (constant over the episode)."""

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode; seeded scenario families draw their variation from ``rng``."""

    @abstractmethod
    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        """Joint configuration at t = 0, shape (7,) [rad]."""

    @abstractmethod
    def reference(self, t: float) -> TaskReference:
        """Main-task reference at time ``t`` [s]."""

    @abstractmethod
    def obstacles(self, t: float) -> Obstacles:
        """Ground-truth obstacles at time ``t`` [s] (``visible`` = seen by the sensor)."""

    def perceive(self, t: float, truth: Obstacles) -> Obstacles:
        """What the sensor reports of ``truth`` (this step's :meth:`obstacles`) at ``t``
        [s]: the controller gets this, the metrics keep the ground truth.  The default is
        a perfect sensor (``truth`` itself); families with perception faults add noise.
        Invisible rows are blanked to NaN by the runner afterwards."""
        return truth


def scenario_id(cls: type[Scenario]) -> str:
    """Versioned scenario ID, ``<name>-v<version>`` (e.g. ``drdo-v1``)."""
    return f"{cls.name}-v{int(cls.version)}"
