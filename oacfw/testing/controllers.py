"""Conformance checks of a :class:`~oacfw.controller.Controller` plugin.

Every check is driven by the contracts of :mod:`oacfw.controller` and :mod:`oacfw.types`
and runs the controller on each probe scene of :mod:`oacfw.testing.scenes` as a closed-loop
episode (``duration`` seconds at the rate ``1/dt``, 1 s = 1000 steps by default); the
per-step checks hold on every step of every episode:

* ``shape``: ``step`` returns a :class:`~oacfw.types.ControlOutput` whose ``qd`` is a finite
  (7,) float array and whose diagnostics have the declared K control-point slots.
* ``eq2_bounds``: ``qd`` lies within eq. (2)'s bounds
  (:meth:`oacfw.model.robot.RobotModel.joint_velocity_bounds`), also with joints at a limit.
* ``inputs_untouched``: ``step`` does not modify its inputs (the ownership rule).
* ``diagnostics``: control points are consistent (link and obstacle indices in range,
  unit directions, finite values where active) and record into the trace's columns.
* ``main_task``: with no visible obstacle, the command is the QP main task of eqs. (3),
  (11), (14) in the same state (for a non-QP controller: the same task velocity J qd),
  with no active row or control point.
* ``determinism``: two fresh instances give bit-identical commands (the first
  ``COMPARE_S`` = 0.2 s of every episode).
* ``reset``: a used instance (after all episodes), reset, gives the commands of a fresh one
  (the first 0.2 s of every episode).
* ``fallbacks``: a warning when most steps with obstacles needed the fallback.
* ``step_time``: the step time of the checked episodes against the control period
  (reported; a warning when the median exceeds it, never a failure: timing depends on the
  machine and its load).
"""

from __future__ import annotations

import functools
import time
from typing import Any

import numpy as np

from oacfw.controller import Controller, QPController, desired_task_velocity
from oacfw.params import PluginParams
from oacfw.model.qp import QP
from oacfw.model.robot import RobotModel, manipulability
from oacfw.testing.params import construct_failure, start
from oacfw.testing.report import Report
from oacfw.testing.scenes import EPISODE_S, Scene, controller_scenes
from oacfw.run.trace import TraceRecorder
from oacfw.types import (FALLBACK_STATUSES, ControlOutput, Diagnostics, RobotState,
                         SolveStatus)

COMPARE_S = 0.2  # [s] of each episode that the determinism and reset runs repeat
BOUND_TOL = 1e-9  # [rad/s] on eq. (2)
TASK_TOL = 1e-6  # [m/s] task velocity of a QP controller vs the main task
NULL_TOL = 1e-4  # [rad/s] joint velocity (the solver tolerance shows in the null space)


_fallbacks = [0, 0]  # (fallback steps, steps with a visible obstacle) of the current check


class _Stop(Exception):
    """A check failed in a way that makes the following steps meaningless."""


def _run_scene(ctrl: Controller, scene: Scene, robot: RobotModel, dt: float, n_steps: int,
               report: Report | None, main_task: bool = False,
               step_ns: list[int] | None = None) -> list[np.ndarray]:
    """Run ``scene`` as a closed-loop episode of ``n_steps``; check every step when
    ``report`` is given; append each ``step`` call's time [ns] to ``step_ns``.

    Returns:
        The commands, one (7,) copy per step.
    """
    q = scene.q0.copy()
    obs = scene.obstacles(0, 0.0)
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    K, N = ctrl.max_control_points, obs.count
    recorder = TraceRecorder(n_steps, N, K) if report is not None else None
    commands = []
    clock = time.perf_counter_ns
    for k in range(n_steps):
        t = k * dt
        obs, ref = scene.obstacles(k, t), scene.reference(t)
        before = (state.q.copy(), obs.position.copy(), ref.position.copy())
        try:
            t0 = clock()
            out = ctrl.step(state, obs, ref)
            if step_ns is not None:
                step_ns.append(clock() - t0)
        except Exception as exc:
            if report is not None:
                report.fail("step", f"step() raised {type(exc).__name__}: {exc} (scene "
                            f"'{scene.name}', step {k}, t = {t:.3f} s); a controller must "
                            "answer every state, with a documented fallback where its law "
                            "has none")
            raise _Stop from exc
        if report is not None:
            _check_step(report, ctrl, scene, k, t, state, obs, ref, out, robot, dt, before,
                        K, N)
            if main_task:
                _check_main_task(report, ctrl, scene, k, t, state, ref, out, robot, dt)
            try:
                recorder.record(state, obs, ref, out, 0.0)
            except Exception as exc:
                report.fail("diagnostics", f"the diagnostics do not fit the trace's columns "
                            f"for K={K} control points, N={N} obstacles ({exc}); keep "
                            "Diagnostics.control_points at max_control_points slots")
                raise _Stop from exc
        qd = np.array(out.qd, float).reshape(-1).copy()
        commands.append(qd)
        qn = robot.clip_velocity(q.tolist(), qd.tolist(), dt)
        q = np.clip(q + dt * np.asarray(qn), robot.q_lower, robot.q_upper)
        state = RobotState((k + 1) * dt, q.copy(), np.asarray(qn, float))
    return commands


def _check_step(report, ctrl, scene, k, t, state, obs, ref, out, robot, dt, before, K,
                N) -> None:
    where = f"(scene '{scene.name}', step {k}, t = {t:.3f} s)"
    if not isinstance(out, ControlOutput):
        report.fail("shape", f"step() returned {type(out).__name__}; return "
                    f"oacfw.types.ControlOutput(qd, diagnostics) {where}")
        raise _Stop
    qd = out.qd
    if not (isinstance(qd, np.ndarray) and qd.shape == (7,) and qd.dtype.kind == "f"):
        shape = getattr(qd, "shape", None)
        report.fail("shape", f"ControlOutput.qd is {type(qd).__name__} of shape {shape}; "
                    f"return a float array of shape (7,) [rad/s] {where}")
        raise _Stop
    if not np.all(np.isfinite(qd)):
        report.fail("shape", f"ControlOutput.qd is not finite: {qd.tolist()} {where}; "
                    "guard divisions and unseen (NaN) obstacles")
        raise _Stop
    lb, ub = robot.joint_velocity_bounds(state.q, dt)
    bad = np.flatnonzero((qd < lb - BOUND_TOL) | (qd > ub + BOUND_TOL))
    if bad.size:
        j = int(bad[0])
        report.fail("eq2_bounds", f"joint {j + 1} command {qd[j]:.6g} rad/s is outside eq. (2)'s "
                    f"bounds [{lb[j]:.6g}, {ub[j]:.6g}] at q{j + 1} = {state.q[j]:.6g} {where}; "
                    "clip to robot.joint_velocity_bounds(q, dt) (QPController does)")
    for label, (was, now) in zip(("state.q", "obstacles.position", "reference.position"),
                                 zip(before, (state.q, obs.position, ref.position))):
        if was.tobytes() != now.tobytes():  # bit for bit, NaNs of unseen obstacles included
            report.fail("inputs_untouched", f"step() modified its input {label} {where}; "
                        "inputs are read-only: copy what you change")
    d = out.diagnostics
    if not isinstance(d, Diagnostics):
        report.fail("diagnostics", f"ControlOutput.diagnostics is {type(d).__name__}; "
                    f"return an oacfw.types.Diagnostics {where}")
        raise _Stop
    _check_diagnostics(report, d, K, N, robot, where)
    if obs.visible.any():
        _fallbacks[1] += 1
        _fallbacks[0] += d.status in FALLBACK_STATUSES


def _check_diagnostics(report, d: Diagnostics, K: int, N: int, robot, where: str) -> None:
    cp = d.control_points
    shapes = {"link": (K,), "position": (K, 3), "direction": (K, 3), "magnitude": (K,),
              "distance": (K,), "obstacle": (K,), "active": (K,)}
    for attr, shape in shapes.items():
        arr = getattr(cp, attr, None)
        if getattr(arr, "shape", None) != shape:
            report.fail("diagnostics", f"control_points.{attr} has shape "
                        f"{getattr(arr, 'shape', None)}, but max_control_points = {K} "
                        f"means {shape} {where}; allocate with ControlPoints.allocate(K) "
                        "and return K from max_control_points (QPController: "
                        "n_control_points)")
            raise _Stop
    if not (isinstance(d.status, SolveStatus) or d.status in {int(s) for s in SolveStatus}):
        report.fail("diagnostics", f"Diagnostics.status is {d.status!r}; use an "
                    f"oacfw.types.SolveStatus {where}")
    if getattr(d.bounds_active, "shape", None) != (7,):
        report.fail("diagnostics", f"Diagnostics.bounds_active has shape "
                    f"{getattr(d.bounds_active, 'shape', None)}; it is (7,) bool {where}")
    if not (0 <= d.n_rows_active <= d.n_rows):
        report.fail("diagnostics", f"Diagnostics n_rows_active={d.n_rows_active} must be "
                    f"within [0, n_rows={d.n_rows}] {where}")
    if not K:
        return
    used = cp.link >= 0
    njoints = robot.model.njoints
    if np.any(cp.link >= njoints) or np.any(cp.link < -1):
        report.fail("diagnostics", f"control_points.link {cp.link.tolist()} out of range: a "
                    f"Pinocchio joint index in [0, {njoints - 1}] (the body the point is on; "
                    f"the EE's body is joint {njoints - 1}), -1 for an unused slot {where}")
    if np.any(cp.obstacle >= N) or np.any(cp.obstacle < -1):
        report.fail("diagnostics", f"control_points.obstacle {cp.obstacle.tolist()} out of "
                    f"range: an obstacle index in [0, {N - 1}] or -1 {where}")
    if np.any(cp.active & ~used):
        report.fail("diagnostics", f"a control point is active in an unused slot (link "
                    f"-1) {where}; set link for every active point")
    act = cp.active
    for attr in ("position", "direction", "magnitude"):
        if not np.all(np.isfinite(getattr(cp, attr)[act])):
            report.fail("diagnostics", f"control_points.{attr} is not finite at an active "
                        f"point {where}")
    norms = np.linalg.norm(cp.direction[act], axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        report.fail("diagnostics", f"control_points.direction of active points must be unit "
                    f"vectors (norms {np.round(norms, 6).tolist()}) {where}")


def _check_main_task(report, ctrl, scene, k, t, state, ref, out, robot, dt) -> None:
    """Compare with the main-task QP of eqs. (3), (11), (14) in the same state."""
    where = f"(scene '{scene.name}', step {k}, t = {t:.3f} s)"
    d = out.diagnostics
    if d.control_points.active.any():
        report.fail("main_task", f"a control point is active with no visible obstacle "
                    f"{where}; react only to visible obstacles (visible[i] is False and "
                    "the row is NaN for an unseen one)")
    robot.update(state.q)
    J = robot.ee_jacobian(ref.dim)
    xd = desired_task_velocity(robot, ref)
    bounds = robot.joint_velocity_bounds(state.q, dt)
    if isinstance(ctrl, QPController):
        if d.n_rows_active:
            report.fail("main_task", f"{d.n_rows_active} QP rows bind with no visible "
                        f"obstacle {where}; add no avoidance row for unseen obstacles")
        ctx, p = ctrl.ctx, ctrl.params
        mu, kk = ctx.mu, ctx.k
        reg = getattr(p, "regularization", 1e-6)
        qd_mid = ctx.qd_mid
        if ctrl.motion_limited:  # its own command-rate bounds apply without obstacles too
            bounds = np.stack([ctx.lb, ctx.ub])
    else:
        mu, kk, reg, qd_mid = _default_damping(manipulability(J)), 0.0, 1e-6, np.zeros(7)
    H = J.T @ J + (mu + kk + reg) * np.eye(7)
    c = -(J.T @ xd + kk * qd_mid)
    sol = _main_task_qp().solve(H, c, bounds[0], bounds[1], 0)
    if sol.status is not SolveStatus.SOLVED:
        return
    main = np.clip(sol.x, bounds[0], bounds[1])
    if sol.active_bounds().any():  # at a bound only the QP form is comparable
        return
    qd = out.qd
    task_err = float(np.max(np.abs(J @ qd - J @ main)))
    tol = TASK_TOL if isinstance(ctrl, QPController) else 1e-4 + 1e-3 * float(np.max(np.abs(xd)))
    if task_err > tol:
        report.fail("main_task", f"with no visible obstacle the task velocity J qd differs "
                    f"from the main task's (eq. 3 with eq. 11 damping) by {task_err:.3g} "
                    f"[m/s, rad/s] > {tol:.1g} {where}; without obstacles an OAC must track "
                    f"xd exactly as the main task does (J qd = {np.round(J @ qd, 6).tolist()}, "
                    f"main task {np.round(J @ main, 6).tolist()})")
    if isinstance(ctrl, QPController):
        joint_err = float(np.max(np.abs(qd - main)))
        if joint_err > NULL_TOL:
            report.fail("main_task", f"with no visible obstacle qd differs from the main-task "
                        f"QP by {joint_err:.3g} rad/s {where}; change only the terms of eqs. "
                        "(3), (11), (14) (xd, mu, k, qd_mid) when no obstacle is seen")


@functools.cache
def _main_task_qp() -> QP:
    """The checker's own main-task QP (7 variables, no rows; its workspace reused)."""
    return QP(7, 0)


def _default_damping(w: float) -> float:
    from oacfw.controller import QPControllerParams

    p = QPControllerParams()
    return p.lambda0 * (1.0 - w / p.w0) ** 2 if w < p.w0 else 0.0


def _make(cls: type, params: PluginParams, dt: float, report: Report) -> Controller | None:
    try:
        return cls(params, RobotModel(), dt)
    except Exception as exc:
        report.fail("construct", construct_failure(
            report, f"{cls.__qualname__}(params, RobotModel(), dt={dt})", exc))
        return None


def _timing(report: Report, step_ns: list[list[int]], scenes: list[Scene], dt: float) -> None:
    """The step times of the checked episodes with obstacles (each episode's first 20
    steps left out: warm-up)."""
    us = np.concatenate([np.asarray(ns[20:], float) * 1e-3 for ns, s in zip(step_ns, scenes)
                         if not s.obstacle_free] or [np.zeros(0)])
    if us.size == 0:
        return
    p50, p99 = np.percentile(us, [50, 99])
    budget = dt * 1e6
    msg = (f"step p50 {p50:.0f} us, p99 {p99:.0f} us against the {budget:.0f} us budget of "
           f"{1 / dt:.0f} Hz ({p50 / budget:.0%} / {p99 / budget:.0%}; {us.size} steps of the "
           "episodes with obstacles)")
    if p50 > budget:  # the median: a busy machine's outliers are not the controller's
        report.warn("step_time", msg + "; the median step misses the real-time deadline "
                    "(measured on this machine; profile the step)")
    else:
        report.info("step_time", msg)


def check_controller(cls: type, params: PluginParams | dict[str, Any] | None = None, *,
                     dt: float = 1e-3, timing: bool = True,
                     duration: float = EPISODE_S) -> Report:
    """Run every controller check on ``cls`` and return the report (never raises for a
    non-conforming plugin; see :func:`oacfw.testing.check_controller` for that).

    Args:
        cls: the Controller subclass.
        params: parameters to check with (default: the defaults).
        dt: control period [s].
        timing: also report the step time.
        duration: length of each probe episode [s] (``round(duration / dt)`` steps).
    """
    report, params = start("controller", cls, params)
    if params is None:
        return report
    robot = RobotModel()
    scenes = controller_scenes(robot)
    first, second = _make(cls, params, dt, report), _make(cls, params, dt, report)
    if first is None or second is None:
        return report
    _fallbacks[:] = [0, 0]
    n = max(1, round(duration / dt))
    step_ns: list[list[int]] = [[] for _ in scenes]
    try:
        runs = [_run_scene(first, s, robot, dt, n, report, s.obstacle_free, ns)
                for s, ns in zip(scenes, step_ns)]
    except _Stop:
        return report
    for check in ("step", "shape", "eq2_bounds", "inputs_untouched", "diagnostics", "main_task"):
        report.ok(check)
    if _fallbacks[0] > 0.5 * _fallbacks[1]:
        report.warn("fallbacks", f"{_fallbacks[0]} of {_fallbacks[1]} steps with obstacles "
                    "used the fallback (the optimisation failed); check the rows for "
                    "infeasibility or non-finite values")
    try:
        m = min(n, max(1, round(COMPARE_S / dt)))
        again = [_run_scene(second, s, robot, dt, m, None) for s in scenes]
        reused = [_run_scene(first, s, robot, dt, m, None) for s in scenes]
    except _Stop:
        report.fail("determinism", "a second run of the same scenes raised; see above")
        return report
    _compare(report, "determinism", scenes, runs, again,
             "two fresh instances with equal inputs give different commands",
             "draw randomness from a seeded generator created in reset(), never from global "
             "state or the clock")
    _compare(report, "reset", scenes, runs, reused,
             "after reset() a used instance gives other commands than a fresh one",
             "reset() must clear every per-episode state (filters, previous control points, "
             "warm starts)")
    if timing:
        _timing(report, step_ns, scenes, dt)
    return report


def _compare(report, check, scenes, a, b, what, fix) -> None:
    for scene, ra, rb in zip(scenes, a, b):
        for k, (x, y) in enumerate(zip(ra, rb)):
            if not np.array_equal(x, y):
                report.fail(check, f"{what} (scene '{scene.name}', step {k}: max difference "
                            f"{np.max(np.abs(x - y)):.3g} rad/s); {fix}")
                return
    report.ok(check)
