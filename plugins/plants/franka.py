"""The Franka plant: the same runs on a real Panda through the official ``pylibfranka``.

Select it with ``oacfw +controller=... +scenario=... plant=franka plant.robot_ip=<address>``.
``pylibfranka`` is an optional dependency (``pip install 'oacfw[franka]'``), imported only
when the plant is built.  Nothing moves without an explicit ``plant.robot_ip``.  The
hardware guide is ``docs/franka.md``; the command filter is
:mod:`oacfw_plugins.plants._franka_filter`.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import os
import re
import time
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

import oacfw
from oacfw.errors import ConfigError, ParameterError, RobotError, RunError
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.types import Obstacles, RobotState
from oacfw_plugins.plants._franka_filter import DT, CommandFilter, JointLimits
from oacfw_plugins.plants._robot_lock import RobotLock

log = logging.getLogger(__name__)

_HOST = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                   r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")
#: stream phases recorded in the trace's ``stream_phase`` column
MOVE_TO_START, EPISODE, RAMP_DOWN = 0, 1, 2
_MOVE_FLOOR = 0.03  # [rad/s] the move to start's slowest approach speed
_MAX_RAMP_CYCLES = 5000  # a ramp-down from full speed takes < 0.4 s; this is a safety cap
_INSTALL = ("the Franka plant needs pylibfranka: pip install 'oacfw[franka]' "
            "(and 'oacfw[franka-sim]' for the simulator franky-sim)")


def _seven(n: int):
    return Field(min_length=n, max_length=n)


class FrankaParams(PluginParams):
    """Parameters of the Franka plant (see :class:`FrankaPlant`)."""

    robot_ip: str | None = Field(
        None, description="the robot's (or franky-sim's) IP address or host name; "
        "required: nothing moves without it")
    realtime: Literal["enforce", "ignore"] = Field(
        "enforce", description="libfranka RealtimeConfig: 'enforce' needs a real-time "
        "kernel (a real robot); 'ignore' for the simulator or a test without one")
    collision_torque_thresholds: list[float] = Field(
        [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0], min_length=7, max_length=7,
        description="joint torque collision thresholds, lower = upper [Nm], 7 values "
        "(libfranka's examples' defaults)")
    collision_force_thresholds: list[float] = Field(
        [20.0, 20.0, 20.0, 25.0, 25.0, 25.0], min_length=6, max_length=6,
        description="Cartesian force/torque collision thresholds [N, Nm], 6 values")
    joint_impedance: list[float] = Field(
        [3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0], min_length=7,
        max_length=7, description="stiffness of the robot's joint impedance controller "
        "[Nm/rad], 7 values")
    speed_scale: float = Field(1.0, gt=0.0, le=1.0, description="scales the filter's "
                               "velocity, acceleration and jerk limits (0.1 for a first run) [1]")
    position_margin: float = Field(0.01, ge=0.0, le=0.1,
                                   description="kept from the joint position limits [rad]")
    ramp_in_s: float = Field(0.1, ge=0.0, le=5.0,
                             description="smooth ramp-in of the commands at the start [s]")
    step_budget_us: float = Field(
        4000.0, gt=0.0, le=1e6, description="watchdog: a control step (controller and "
        "bookkeeping) longer than this ends the episode with a ramp-down [us]")
    move_speed_scale: float = Field(0.2, gt=0.0, le=1.0, description="limit scale of the "
                                    "move to the scenario's initial configuration [1]")
    move_gain: float = Field(4.0, gt=0.0, le=20.0,
                             description="move to start: velocity per rad of error [1/s]")
    start_tolerance: float = Field(2e-3, gt=0.0, le=0.1, description="the episode starts "
                                   "when every measured joint is this close to the start [rad]")
    move_timeout_s: float = Field(60.0, gt=0.0, le=600.0,
                                  description="give up the move to start after this [s]")

    @field_validator("robot_ip")
    @classmethod
    def _address(cls, v: str | None) -> str | None:
        if v is None:
            return v
        v = str(v).strip()
        try:
            ipaddress.ip_address(v)
        except ValueError:
            if not _HOST.match(v):
                raise ValueError("expected an IP address or a host name") from None
        return v

    @field_validator("collision_torque_thresholds", "collision_force_thresholds",
                     "joint_impedance")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if not all(math.isfinite(x) and x > 0 for x in v):
            raise ValueError("every value must be finite and > 0")
        return v


class FrankaPlant(Plant):
    """A Franka Panda (or a libfranka-protocol simulator) in joint-velocity control.

    * :meth:`reset` connects (``Robot(robot_ip, realtime)``), sets the collision behaviour
      and the joint impedance, and moves the arm from wherever it is to ``q0`` in one
      joint-velocity motion (``start_joint_velocity_control(JointImpedance)``) through the
      command filter at ``move_speed_scale``, the target velocity being
      ``move_gain (q0 - q_c)`` capped by a braking curve; it returns the measured state once
      every joint is within ``start_tolerance`` of ``q0`` at rest, else raises.
    * :meth:`step` writes the controller's command through the command filter for
      ``dt / 1 ms`` robot cycles (a controller slower than 1 kHz, e.g. ``control_rate_hz=100``:
      the target is interpolated linearly from the previous command, so continuously), and
      returns the measured ``q``/``dq`` of the robot state that follows; ``t`` is the
      robot's clock since the episode started.  The episode's motion starts on the first
      step.
    * The filter (:mod:`oacfw_plugins.plants._franka_filter`) enforces the Panda's joint
      position, velocity, acceleration and jerk limits on every command written,
      ramps in, and ramps down to rest at the end (:meth:`close`), on a controller
      exception (the runner closes the plant), on a NaN/inf command and when a step
      exceeds ``step_budget_us``; the last two then raise :class:`~oacfw.errors.RunError`.
    * libfranka errors (connection refused, reflex/``ControlException``, lost connection)
      become one :class:`~oacfw.errors.RobotError` naming the robot and libfranka's reason
      (with the robot's mode and last motion errors when it can still be read).  After a
      reflex or a lost connection the robot has stopped itself; nothing more is sent.
    * One robot, one episode: :meth:`reset` first takes the robot's lock
      (:mod:`oacfw_plugins.plants._robot_lock`), held until :meth:`close` has ramped down
      and disconnected; another episode holding it refuses this run
      (:class:`~oacfw_plugins.plants._robot_lock.RobotInUseError` naming that run).
    * Trace columns added (see :mod:`oacfw.trace`): per step ``qd_sent``, ``tau_j``,
      ``control_success_rate``, ``robot_mode``; per robot cycle ``stream_qd`` and
      ``stream_phase`` (every command written, move to start and ramp-down included);
      ``robot_held_ns`` (2,): when the robot's lock was taken and released [ns since the
      epoch, wall clock].
    """

    name = "franka"
    Params = FrankaParams
    exclusive_hardware = True  # one robot, one episode: a sweep runs its jobs in turn

    def __init__(self, params: FrankaParams, robot, dt: float):
        super().__init__(params, robot, dt)
        if params.robot_ip is None:
            raise ParameterError("plant franka", [(
                "plant.robot_ip", None, "required: the address of the robot (or of "
                "franky-sim); nothing moves without it")])
        cycles = dt / DT
        if abs(cycles - round(cycles)) > 1e-9 or round(cycles) < 1:
            raise ConfigError(f"the Franka plant runs the robot at 1 kHz: control_rate_hz="
                              f"{1 / dt:g} must divide 1000 (e.g. 1000, 500, 100)")
        try:
            import pylibfranka
        except ImportError:
            raise ConfigError(_INSTALL) from None
        self._fr = pylibfranka
        self._cycles = int(round(cycles))
        self._franka_errors = (pylibfranka.FrankaException, pylibfranka.NetworkException,
                               pylibfranka.ControlException,
                               pylibfranka.CommandException, pylibfranka.RealtimeException,
                               pylibfranka.InvalidOperationException, RuntimeError)
        q_min, q_max = robot.q_lower.tolist(), robot.q_upper.tolist()
        self.filter = CommandFilter(JointLimits.panda(q_min, q_max, params.speed_scale),
                                    params.position_margin, params.ramp_in_s)
        self._move_filter = CommandFilter(
            JointLimits.panda(q_min, q_max, params.move_speed_scale), params.position_margin,
            ramp_in_s=0.0)
        self._robot = None
        self._ctl = None
        self._stream: list[list[float]] = []  # [phase, 7 velocities] per robot cycle
        self._rows: list[list[float]] = []  # per step: 7 sent, 7 tau_J, rate, mode
        self._extras: list[float] = [0.0] * 9  # tau_J, rate, mode of the current state
        self._prev = [0.0] * 7
        self._t_ready = 0
        self._t0: float | None = None
        self._lock: RobotLock | None = None
        self._held_ns = [0, 0]  # wall clock [ns since the epoch]: lock taken, released

    # --- robot I/O --------------------------------------------------------------------
    def _error(self, what: str, exc: BaseException) -> RobotError:
        """One paragraph: the robot, what was being done, libfranka's reason, its state."""
        ip = self.params.robot_ip
        detail = ""
        if self._robot is not None and not isinstance(exc, self._fr.NetworkException):
            try:
                st = self._robot.read_once()
                errs = str(st.last_motion_errors) if st.last_motion_errors else "none"
                detail = f" Robot mode {st.robot_mode.name}; last motion errors: {errs}."
            except Exception:
                pass
        if isinstance(exc, self._fr.NetworkException):
            detail += " The connection is lost; the robot stops by itself when commands stop."
        if isinstance(exc, self._fr.RealtimeException):
            detail += (" A real robot needs a PREEMPT_RT kernel (docs/franka.md); for the "
                       "simulator use plant.realtime=ignore.")
        reason = str(exc).strip().rstrip(".")
        return RobotError(f"Franka robot at {ip}: {what} failed: {reason}.{detail}")

    def _connect(self) -> None:
        fr, p = self._fr, self.params
        rt = fr.RealtimeConfig.kEnforce if p.realtime == "enforce" else fr.RealtimeConfig.kIgnore
        try:
            self._robot = fr.Robot(p.robot_ip, rt)
            self._robot.set_collision_behavior(
                p.collision_torque_thresholds, p.collision_torque_thresholds,
                p.collision_force_thresholds, p.collision_force_thresholds)
            self._robot.set_joint_impedance(p.joint_impedance)
        except self._franka_errors as exc:
            raise self._error("connecting", exc) from None

    def _start_motion(self):
        try:
            self._ctl = self._robot.start_joint_velocity_control(
                self._fr.ControllerMode.JointImpedance)
            return self._read()
        except self._franka_errors as exc:
            self._ctl = None
            raise self._error("starting joint-velocity control", exc) from None

    def _read(self):
        t0 = time.perf_counter_ns()
        state, _ = self._ctl.readOnce()
        self._t_ready = t = time.perf_counter_ns()
        self.wait_ns += t - t0
        return state

    def _write(self, v: list[float], phase: int, finished: bool = False) -> None:
        cmd = self._fr.JointVelocities(v)
        if finished:
            cmd.motion_finished = True
        self._ctl.writeOnce(cmd)
        self._stream.append([phase, *v])

    def _ramp_down(self, f: CommandFilter) -> None:
        """Ramp the active motion down to rest within the limits and finish it."""
        f.stop()
        zero = [0.0] * 7
        for _ in range(_MAX_RAMP_CYCLES):
            if f.at_rest:
                break
            self._write(f(zero), RAMP_DOWN)
            f.sync_position(self._read().q_d)
        self._write(zero, RAMP_DOWN, finished=True)
        self._ctl = None

    # --- Plant interface --------------------------------------------------------------
    def _take_robot(self) -> None:
        """Take the robot's lock (before anything is sent to it)."""
        if self._lock is None:
            self._lock = RobotLock(self.params.robot_ip,
                                   self.run_label or f"of process {os.getpid()}")
        if not self._lock.held:
            self._lock.acquire()
            self._held_ns[:] = [time.time_ns(), 0]
        if self._lock.stale is not None:
            log.warning("Franka robot at %s: the lock of %s was left by a process that "
                        "ended without releasing it; taken over", self.params.robot_ip,
                        self._lock.stale.describe())

    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        self._take_robot()
        if self._robot is None:
            self._connect()
        self._rows.clear()
        self._stream.clear()
        q0 = [float(x) for x in q0]
        state = self._move_to(q0)
        self._stash(state)
        self._prev = [0.0] * 7
        self._t0 = None
        return RobotState(0.0, np.array(state.q), np.array(state.dq))

    def _move_to(self, q0: list[float]):
        """Move to ``q0`` [rad] (see the class docstring); the measured state there."""
        p, f = self.params, self._move_filter
        state = self._start_motion()
        f.start(state.q_d)
        k, amax = p.move_gain, [0.25 * a for a in f.limits.a_max]
        n_max = int(p.move_timeout_s / DT)
        try:
            near = 0.5 * p.start_tolerance
            for _ in range(n_max):
                f.sync_position(state.q_d)  # the loop closes on the robot's q_d
                err = [g - q for g, q in zip(q0, f.q)]
                if max(map(abs, err)) < near:
                    break
                # P law capped by a braking curve sqrt(2 A |e|) (no overshoot at the goal),
                # with a floor that overcomes static friction; a joint within half the
                # tolerance is held
                u = [0.0 if abs(e) < near else math.copysign(
                     max(_MOVE_FLOOR, min(k * abs(e), math.sqrt(2.0 * a * abs(e)))), e)
                     for e, a in zip(err, amax)]
                self._write(f(u), MOVE_TO_START)
                state = self._read()
            self._ramp_down(f)
            state = self._robot.read_once()
        except self._franka_errors as exc:
            self._ctl = None
            raise self._error("the move to the start configuration", exc) from None
        worst = max(abs(g - q) for g, q in zip(q0, state.q))
        if worst > p.start_tolerance:
            raise RobotError(
                f"Franka robot at {p.robot_ip}: the move to the start configuration ended "
                f"{worst:.4g} rad from it (plant.start_tolerance={p.start_tolerance}); the "
                f"episode was not started")
        return state

    def _stash(self, state) -> None:
        """Keep the robot-state fields recorded with the row of ``state``."""
        self._extras = [*state.tau_J, state.control_command_success_rate,
                        float(int(state.robot_mode))]

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        entered = time.perf_counter_ns()
        if self._robot is None:
            raise RunError("FrankaPlant.step before reset")
        if self._ctl is None:
            if self._t0 is not None:
                raise RunError("FrankaPlant.step after the motion ended")
            state = self._start_motion()  # the episode's motion starts with the first step
            self.filter.start(state.q_d)
            self._t0 = state.time.to_sec()
        elif (busy := (entered - self._t_ready) * 1e-3) > self.params.step_budget_us:
            self._abort(f"watchdog: the control step took {busy:.0f} us, over "
                        f"plant.step_budget_us={self.params.step_budget_us:g}")
        cmd = qd_command.tolist()
        if not math.isfinite(sum(cmd)):  # NaN or inf anywhere (inf - inf is NaN too)
            self._abort(f"non-finite joint velocity command {cmd}")
        f, prev, n = self.filter, self._prev, self._cycles
        row = None
        try:
            for i in range(1, n + 1):
                target = cmd if i == n else [a + i / n * (b - a) for a, b in zip(prev, cmd)]
                sent = f(target)
                self._write(sent, EPISODE)
                if row is None:
                    row = [*sent, *self._extras]
                state = self._read()
                f.sync_position(state.q_d)
        except self._franka_errors as exc:
            self._ctl = None
            if row is not None:
                self._rows.append(row)
            raise self._error("the episode", exc) from None
        self._rows.append(row)
        self._prev = cmd
        self._stash(state)
        return RobotState(state.time.to_sec() - self._t0, np.array(state.q), np.array(state.dq))

    def _abort(self, reason: str) -> None:
        """Ramp the episode down to rest now, then end it with ``reason``."""
        try:
            self._ramp_down(self.filter)
        except self._franka_errors as exc:
            self._ctl = None
            raise self._error(f"the ramp-down after: {reason}", exc) from None
        raise RunError(f"{reason}; the robot was ramped down to rest within its limits")

    def close(self) -> None:
        """Ramp an active motion down to rest (end of episode, controller exception) and
        disconnect.  Never raises: a failure here is kept in :attr:`close_error`."""
        self.close_error = None
        if self._ctl is not None:
            try:
                self._ramp_down(self.filter)
            except self._franka_errors as exc:
                self._ctl = None
                self.close_error = str(self._error("the final ramp-down", exc))
        self._robot = None  # disconnects
        if self._lock is not None and self._lock.held:
            self._lock.release()
            self._held_ns[1] = time.time_ns()

    def trace_columns(self, n: int) -> dict[str, Any]:
        rows = np.full((n, 16), np.nan)
        got = np.array(self._rows[:n], float).reshape(-1, 16)
        rows[:len(got)] = got
        stream = np.array(self._stream, float).reshape(-1, 8)
        return {"qd_sent": rows[:, :7], "tau_j": rows[:, 7:14],
                "control_success_rate": rows[:, 14],
                "robot_mode": np.nan_to_num(rows[:, 15], nan=-1).astype(np.int64),
                "stream_qd": stream[:, 1:], "stream_phase": stream[:, 0].astype(np.int64),
                "robot_held_ns": np.array(self._held_ns, np.int64)}


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(FrankaPlant)
