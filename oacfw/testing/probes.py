"""Two recorded runs every metric is checked on, made with the runner and private plugins.

:class:`ProbeScenario` holds the EE while a sphere crosses the hand (the robot touches it:
negative clearance, collision steps) and a second obstacle that vanishes halfway.
:class:`ProbeObserver` is the main task of eq. (3) that *reports* a control point at the
closest robot point of each visible obstacle within 0.3 m (no avoidance row): its trace
has K > 0 control points; the other run has the plain main task (K = 0) and no obstacle.
A metric must give its declared scalars (NaN where undefined) on both.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
from pydantic import Field

from oacfw.controller import QPContext, QPController
from oacfw.model.distance import DistanceQuery
from oacfw.registry import Registry
from oacfw.model.robot import Q_READY, RobotModel
from oacfw.scenario import Scenario, ScenarioParams
from oacfw.run.trace import RunData
from oacfw.types import Obstacles, TaskReference

REACH = 0.3  # [m] distance within which the observer reports a control point


class ProbeScenarioParams(ScenarioParams):
    duration: float = Field(0.6, gt=0.0, le=10.0, description="episode length [s]")
    obstacles_enabled: bool = Field(True, description="false = no obstacle")


class ProbeScenario(Scenario):
    """Hold the ready posture's EE; a 5 cm sphere crosses the hand at 1 m/s along -x from
    0.3 m in front of it, and a point obstacle 0.25 m beside the hand vanishes at 0.3 s."""

    name = "oacfw_probe"
    Params = ProbeScenarioParams

    def __init__(self, params: ProbeScenarioParams):
        super().__init__(params)
        robot = RobotModel()
        robot.update(Q_READY)
        self._hand, self._rot = robot.ee_position().copy(), robot.ee_rotation().copy()
        self._ref = TaskReference(self._hand.copy(), self._rot, np.zeros(3), np.zeros(3))

    @property
    def n_obstacles(self) -> int:
        return 2 if self.params.obstacles_enabled else 0

    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        return Q_READY.copy()

    def reference(self, t: float) -> TaskReference:
        return self._ref

    def obstacles(self, t: float) -> Obstacles:
        if not self.params.obstacles_enabled:
            return Obstacles.empty()
        crossing = self._hand + [0.3 - 1.0 * t, 0.0, 0.0]
        beside = self._hand + [0.0, 0.25, 0.0]
        return Obstacles(np.array([crossing, beside]), np.array([[-1.0, 0.0, 0.0], [0.0] * 3]),
                         np.array([0.05, 0.0]), np.array([True, t < 0.3]))


class ProbeMainTask(QPController):
    """The main task of eqs. (3), (11) alone (no avoidance, no control points)."""

    name = "oacfw_probe_main_task"


class ProbeObserver(QPController):
    """The main task, reporting (not acting on) a control point per visible obstacle within
    REACH: the closest robot point, direction away from the obstacle, magnitude 0."""

    name = "oacfw_probe_observer"

    def n_control_points(self, n_obstacles: int) -> int:
        return n_obstacles

    def reset(self, state, obstacles) -> None:
        super().reset(state, obstacles)
        self._query = DistanceQuery(self.robot, obstacles.count, include_base=False)

    def avoid(self, ctx: QPContext) -> None:
        obs, cp = ctx.obstacles, ctx.control_points
        near = self._query.compute(obs.position, obs.radius, obs.visible)
        for i in range(obs.count):
            if near.distance[i] < REACH:
                cp.link[i], cp.obstacle[i], cp.active[i] = near.link[i], i, True
                cp.position[i], cp.distance[i] = near.point[i], near.distance[i]
                cp.direction[i] = -near.normal[i] / np.linalg.norm(near.normal[i])


@functools.cache
def probe_runs() -> tuple[RunData, RunData]:
    """The two probe runs (computed once per process), loaded back from disk."""
    from oacfw.registry import default_registry
    from oacfw.run.runner import RunSpec, run

    reg = Registry()
    for kind, cls in (("scenario", ProbeScenario), ("controller", ProbeMainTask),
                      ("controller", ProbeObserver)):
        reg.register(kind, cls)
    plant = RunSpec.model_fields["plant"].default.name  # the core's default plant
    reg.register("plant", default_registry().get("plant", plant).cls)
    out = Path(tempfile.mkdtemp(prefix="oacfw-probe-"))
    runs = []
    for ctrl, with_obstacles in ((ProbeObserver.name, True), (ProbeMainTask.name, False)):
        spec = {"controller": {"name": ctrl}, "metrics": [],
                "scenario": {"name": ProbeScenario.name,
                             "params": {"obstacles_enabled": with_obstacles}}}
        result = run(spec, out / ctrl, registry=reg)
        if result.status != "completed":
            raise RuntimeError(f"probe run {ctrl} {result.status}: {result.error}")
        runs.append(RunData.load(out / ctrl))
    return runs[0], runs[1]
