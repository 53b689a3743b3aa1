"""Conformance checks of a :class:`~oacfw.plant.Plant` plugin.

* ``shape``: ``reset`` returns a :class:`~oacfw.types.RobotState` at t = 0 with q = q0
  and (7,) arrays; ``step`` advances t by dt, keeps q finite and inside the joint limits,
  sets :attr:`~oacfw.plant.Plant.events` to a :class:`~oacfw.types.PlantEvents`.
* ``tracking``: a constant command moves the joints by about ``qd T`` (within 50 %), a
  zero command holds them.
* ``determinism``/``reset``: two instances, and a reset instance, give equal states.
* ``step_time``: reported against the control period (a warning when the median exceeds it).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from oacfw.params import PluginParams
from oacfw.model.robot import Q_READY, RobotModel
from oacfw.testing.params import construct_failure, start
from oacfw.testing.report import Report
from oacfw.types import Obstacles, PlantEvents, RobotState

N_STEPS = 200
COMMAND = np.array([0.2, -0.2, 0.2, 0.2, -0.2, 0.2, -0.2])  # [rad/s]


class _Stop(Exception):
    pass


def _obstacles() -> Obstacles:
    return Obstacles(np.array([[1.5, 1.5, 1.0]]), np.zeros((1, 3)), np.array([0.05]),
                     np.ones(1, bool))


def _episode(plant, dt: float, robot: RobotModel, report: Report | None,
             times: list[float] | None = None) -> np.ndarray:
    """Reset at Q_READY, hold 20 steps, then COMMAND for N_STEPS; returns q per step (and
    appends each step's wall time [us] to ``times``)."""
    obs = _obstacles()
    state = plant.reset(Q_READY.copy(), obs)
    if report is not None:
        _check_state(report, state, 0.0, robot, "reset()")
        if not np.allclose(state.q, Q_READY, atol=1e-6):
            report.fail("shape", f"reset(q0) returned q = {np.round(state.q, 6).tolist()}; "
                        "the robot must start at q0")
    qs = []
    for k in range(N_STEPS + 20):
        cmd = np.zeros(7) if k < 20 else COMMAND
        cmd = cmd.copy()
        t0 = time.perf_counter_ns()
        try:
            state = plant.step(cmd, obs)
        except Exception as exc:
            if report is not None:
                report.fail("step", f"step() raised {type(exc).__name__}: {exc} (step {k})")
            raise _Stop from exc
        if times is not None:
            times.append((time.perf_counter_ns() - t0) * 1e-3)
        if report is not None:
            _check_state(report, state, (k + 1) * dt, robot, f"step {k}")
            if not isinstance(plant.events, PlantEvents):
                report.fail("shape", f"plant.events is {type(plant.events).__name__} after "
                            "step(); set it to an oacfw.types.PlantEvents every step")
                raise _Stop
            if plant.events.terminated:
                reason = plant.events.terminated
                report.fail("tracking", f"the plant ended the episode ({reason}) near the "
                            "Panda's ready posture, far from any obstacle")
                raise _Stop
        qs.append(np.array(state.q, float, copy=True))
    return np.array(qs)


def _check_state(report, state, t: float, robot, where: str) -> None:
    if not isinstance(state, RobotState):
        report.fail("shape", f"{where} returned {type(state).__name__}; return an "
                    "oacfw.types.RobotState")
        raise _Stop
    for attr in ("q", "qd"):
        arr = getattr(state, attr)
        if getattr(arr, "shape", None) != (7,) or not np.all(np.isfinite(arr)):
            report.fail("shape", f"{where}: RobotState.{attr} must be a finite (7,) array "
                        f"(got {arr!r})")
            raise _Stop
    if abs(state.t - t) > 1e-9:
        report.fail("shape", f"{where}: RobotState.t = {state.t} s, expected {t} s "
                    "(t advances by dt per step, from 0 at reset)")
        raise _Stop
    if np.any(state.q < robot.q_lower - 1e-6) or np.any(state.q > robot.q_upper + 1e-6):
        report.fail("shape", f"{where}: q {np.round(state.q, 4).tolist()} left the joint "
                    "limits; clip the command to eq. (2) (robot.clip_velocity)")
        raise _Stop


def check_plant(cls: type, params: PluginParams | dict[str, Any] | None = None, *,
                dt: float = 1e-3) -> Report:
    """Run every plant check on ``cls`` and return the report.

    Args:
        cls: the Plant subclass.
        params: parameters to check with (e.g. a simulator's address; default: the
            defaults).
        dt: control period [s].
    """
    report, params = start("plant", cls, params)
    if params is None:
        return report
    robot = RobotModel()
    plants = []
    try:
        for _ in range(2):
            try:
                plants.append(cls(params, RobotModel(), dt))
            except Exception as exc:
                report.fail("construct", construct_failure(
                    report, f"{cls.__qualname__}(params, RobotModel(), dt)", exc))
                return report
        times: list[float] = []
        first = _episode(plants[0], dt, robot, report, times)
        report.ok("step")
        report.ok("shape")
        held = np.max(np.abs(first[19] - Q_READY))
        if held > 1e-3:
            report.fail("tracking", f"a zero command for 20 steps moved the joints by "
                        f"{held:.3g} rad; a plant must hold the robot at rest")
        moved = first[-1] - first[19]
        expected = COMMAND * N_STEPS * dt
        ratio = moved / expected
        if np.any(ratio < 0.5) or np.any(ratio > 1.5):
            j = int(np.argmax(np.abs(ratio - 1)))
            report.fail("tracking", f"{N_STEPS} steps of {COMMAND[j]} rad/s moved joint "
                        f"{j + 1} by {moved[j]:.4g} rad, expected about {expected[j]:.4g} "
                        "rad; the plant must execute the joint velocity command")
        report.ok("tracking")
        second = _episode(plants[1], dt, robot, None)
        reused = _episode(plants[0], dt, robot, None)
    except _Stop:
        return report
    finally:
        for p in plants:
            try:
                p.close()
            except Exception as exc:
                report.fail("close", f"close() raised {type(exc).__name__}: {exc}")
    for check, other, what in (("determinism", second, "two instances"),
                               ("reset", reused, "a reused instance after reset()")):
        diff = float(np.max(np.abs(first - other)))
        if diff > 1e-9:
            report.fail(check, f"{what} given equal commands end {diff:.3g} rad apart; "
                        "a plant must be deterministic, and reset() must restart it")
        else:
            report.ok(check)
    budget, p50 = dt * 1e6, float(np.median(times))
    msg = f"step p50 {p50:.0f} us against the {budget:.0f} us budget ({p50 / budget:.0%})"
    (report.warn if p50 > budget else report.info)("step_time", msg)
    return report
