"""Conformance checks of a :class:`~oacfw.scenario.Scenario` plugin.

* ``shape``: ``n_obstacles`` is a constant N; ``obstacles(t)`` has arrays of shape (N, 3),
  (N, 3), (N,), (N,) at every sampled t (visible positions finite, radii >= 0);
  ``reference(t)`` is a :class:`~oacfw.types.TaskReference` with (3,) vectors, a rotation
  matrix and a known task space; ``initial_configuration`` is a finite (7,) array inside
  the joint limits.
* ``feasibility``: the reference is reachable within the joint limits at every sampled t
  (damped IK from the previous sample), and no visible obstacle starts inside the robot.
* ``determinism``: two instances reset with the same seed give identical references and
  obstacles; a reused instance, reset, repeats them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from oacfw.model.distance import DistanceQuery
from oacfw.errors import OacfwError
from oacfw.params import PluginParams
from oacfw.model.robot import RobotModel
from oacfw.scenario import Scenario
from oacfw.testing.params import construct_failure, start
from oacfw.testing.report import Report
from oacfw.types import Obstacles, TaskReference

N_SAMPLES = 41  # times sampled over the episode (plus the first control steps)
SEEDS = (0, 1)


class _Stop(Exception):
    pass


def _times(duration: float, dt: float) -> list[float]:
    return [0.0, dt, 2 * dt, *np.linspace(0.0, duration, N_SAMPLES)[1:].tolist()]


def _sample(scn: Scenario, seed: int, times: list[float], robot: RobotModel):
    """The reference and obstacles at ``times`` after ``reset(seed)`` (copies)."""
    scn.reset(np.random.default_rng(seed))
    q0 = np.array(scn.initial_configuration(robot), float, copy=True)
    rows = []
    for t in times:
        ref, obs = scn.reference(t), scn.obstacles(t)
        rows.append((np.array(ref.position, copy=True), np.array(ref.rotation, copy=True),
                     np.array(ref.linear_velocity, copy=True),
                     np.array(obs.position, copy=True), np.array(obs.velocity, copy=True),
                     np.array(obs.radius, copy=True), np.array(obs.visible, copy=True)))
    return q0, rows


def _check_reference(report, ref: Any, t: float) -> None:
    where = f"at t = {t:.3g} s"
    if not isinstance(ref, TaskReference):
        report.fail("shape", f"reference({t:.3g}) returned {type(ref).__name__}; return an "
                    "oacfw.types.TaskReference")
        raise _Stop
    for attr, shape in (("position", (3,)), ("rotation", (3, 3)), ("linear_velocity", (3,)),
                        ("angular_velocity", (3,))):
        arr = np.asarray(getattr(ref, attr))
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            report.fail("shape", f"reference.{attr} {where} must be finite with shape "
                        f"{shape} (got shape {arr.shape})")
            raise _Stop
    R = np.asarray(ref.rotation)
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        report.fail("shape", f"reference.rotation {where} is not a rotation matrix "
                    "(orthonormal, det +1)")
    if ref.space not in ("position", "pose"):
        report.fail("shape", f"reference.space {where} is {ref.space!r}; use 'position' "
                    "or 'pose'")


def _check_obstacles(report, obs: Any, n: int, t: float) -> None:
    where = f"at t = {t:.3g} s"
    if not isinstance(obs, Obstacles):
        report.fail("shape", f"obstacles({t:.3g}) returned {type(obs).__name__}; return an "
                    "oacfw.types.Obstacles")
        raise _Stop
    for attr, shape in (("position", (n, 3)), ("velocity", (n, 3)), ("radius", (n,)),
                        ("visible", (n,))):
        arr = getattr(obs, attr)
        if getattr(arr, "shape", None) != shape:
            report.fail("shape", f"obstacles.{attr} {where} has shape "
                        f"{getattr(arr, 'shape', None)}, expected {shape} (N = n_obstacles = "
                        f"{n} slots for the whole episode; an obstacle that leaves keeps its "
                        "slot with visible[i] = False)")
            raise _Stop
    if obs.visible.dtype != bool:
        report.fail("shape", f"obstacles.visible {where} has dtype {obs.visible.dtype}; use bool")
    vis = obs.visible.astype(bool)
    if not np.all(np.isfinite(obs.position[vis])):
        report.fail("shape", f"a visible obstacle has a non-finite position {where}")
    if not (np.all(np.isfinite(obs.radius)) and np.all(obs.radius >= 0)):
        report.fail("shape", f"obstacle radii {obs.radius.tolist()} {where} must be finite "
                    "and >= 0 [m]")


def _check_feasibility(report, scn: Scenario, q0, times, robot: RobotModel) -> None:
    n = scn.n_obstacles
    obs = scn.obstacles(0.0)
    if n:
        query = DistanceQuery(robot, n, include_base=True)
        dist, link, _ = query.clearance_lists(q0, obs.position, obs.radius.tolist())
        for i, (d, vis) in enumerate(zip(dist, obs.visible.tolist())):
            if vis and d < 0:
                report.fail("feasibility", f"obstacle {i} starts inside the robot (clearance "
                            f"{d:.3f} m to {robot.link_name(link[i])}); start it outside, "
                            "the run would begin in collision")
    q = q0
    for t in times[::4]:
        ref = scn.reference(t)
        try:
            q = robot.inverse_kinematics(np.asarray(ref.position),
                                         np.asarray(ref.rotation) if ref.space == "pose"
                                         else None, q)
        except OacfwError as exc:
            report.fail("feasibility", f"the reference at t = {t:.3g} s is not reachable "
                        f"within the joint limits ({exc}); keep it inside the Panda's "
                        "workspace")
            return
    robot.update(q0)
    start = scn.reference(0.0)
    gap = float(np.linalg.norm(robot.ee_position() - np.asarray(start.position)))
    if gap > 0.01:
        report.warn("feasibility", f"the EE starts {gap:.3f} m from the reference at t = 0; "
                    "initial_configuration should put it on the reference (the first "
                    "steps are otherwise a large transient)")


def check_scenario(cls: type, params: PluginParams | dict[str, Any] | None = None, *,
                   dt: float = 1e-3) -> Report:
    """Run every scenario check on ``cls`` and return the report.

    Args:
        cls: the Scenario subclass.
        params: parameters to check with (default: the defaults).
        dt: control period [s] (the first steps are sampled at it).
    """
    report, params = start("scenario", cls, params)
    if params is None:
        return report
    robot = RobotModel()
    try:
        first, second = cls(params), cls(params)
        n = first.n_obstacles
        duration = first.duration
    except Exception as exc:
        report.fail("construct", construct_failure(
            report, f"{cls.__qualname__}(params) or its n_obstacles/duration", exc))
        return report
    if not (isinstance(n, (int, np.integer)) and n >= 0):
        report.fail("shape", f"n_obstacles is {n!r}; return an int >= 0")
        return report
    times = _times(duration, dt)
    try:
        first.reset(np.random.default_rng(SEEDS[0]))
        q0 = np.asarray(first.initial_configuration(robot))
        if q0.shape != (7,) or not np.all(np.isfinite(q0)):
            report.fail("shape", f"initial_configuration returned shape {q0.shape}; return a "
                        "finite (7,) array [rad]")
            return report
        if np.any(q0 < robot.q_lower - 1e-9) or np.any(q0 > robot.q_upper + 1e-9):
            report.fail("feasibility", f"initial_configuration {np.round(q0, 4).tolist()} is "
                        "outside the joint limits (oacfw.model.robot.RobotModel.q_lower/q_upper)")
        for t in times:
            _check_reference(report, first.reference(t), t)
            _check_obstacles(report, first.obstacles(t), n, t)
        report.ok("shape")
        _check_feasibility(report, first, q0.copy(), times, robot)
        report.ok("feasibility")
        runs = [_sample(first, s, times, robot) for s in SEEDS]
        again = [_sample(second, s, times, robot) for s in SEEDS]
        reused = _sample(first, SEEDS[0], times, robot)
    except _Stop:
        return report
    except Exception as exc:
        report.fail("step", f"the scenario raised {type(exc).__name__}: {exc}")
        return report
    _compare(report, "determinism", runs[0], again[0], times,
             "two instances reset with the same seed differ",
             "draw every random choice from the rng passed to reset()")
    _compare(report, "determinism", runs[1], again[1], times,
             "two instances reset with the same seed differ",
             "draw every random choice from the rng passed to reset()")
    _compare(report, "reset", runs[0], reused, times,
             "a reused instance, reset with the same seed, differs from its first episode",
             "reset() must restart every per-episode state")
    return report


_FIELDS = ("reference position", "reference rotation", "reference velocity",
           "obstacle positions", "obstacle velocities", "obstacle radii", "obstacle visibility")


def _compare(report, check, a, b, times, what, fix) -> None:
    (qa, ra), (qb, rb) = a, b
    if not np.array_equal(qa, qb):
        report.fail(check, f"{what}: initial_configuration; {fix}")
        return
    for t, x, y in zip(times, ra, rb):
        for label, u, v in zip(_FIELDS, x, y):
            if not np.array_equal(u, v, equal_nan=True):
                report.fail(check, f"{what}: {label} at t = {t:.3g} s; {fix}")
                return
    report.ok(check)
