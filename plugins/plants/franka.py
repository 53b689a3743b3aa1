"""The Franka plant: the same runs on a real Panda through the official ``pylibfranka``.

Select it with ``oacfw +controller=... +scenario=... plant=franka plant.robot_ip=<address>``.
``pylibfranka`` is an optional dependency (``pip install 'oacfw[franka]'``), imported only
when the plant is built.  Nothing moves without an explicit ``plant.robot_ip``.  The
hardware guide is ``docs/franka.md``; the command filter is
:mod:`oacfw_plugins.plants._franka_filter`, the 1 kHz loop (a process of its own)
:mod:`oacfw_plugins.plants._franka_loop`, the robot's lock
:mod:`oacfw_plugins.plants._robot_lock`.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import logging
import math
import os
import re
import select
import subprocess
import sys
import time
from array import array
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

import oacfw
from oacfw.errors import ConfigError, ParameterError, RobotError, RunError
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.types import Obstacles, RobotState
from oacfw_plugins.plants import _franka_loop as L
from oacfw_plugins.plants._franka_filter import DT, CommandFilter, JointLimits
from oacfw_plugins.plants._robot_lock import RobotLock, runtime_dir

log = logging.getLogger(__name__)

_HOST = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                   r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")
#: stream phases recorded in the trace's ``stream_phase`` column (3: the loop holds the
#: robot at rest between the move to start and the controller's first command)
MOVE_TO_START, EPISODE, RAMP_DOWN, HOLD = L.MOVE_TO_START, L.EPISODE, L.RAMP_DOWN, L.HOLD
#: the loop's SCHED_FIFO priority on a real robot (``realtime=enforce``) when not given
DEFAULT_LOOP_PRIORITY = 80
#: the loop's nice value under the normal scheduler unless ``plant.loop_nice`` is given
#: (tried; left at the process's own when not permitted, without a warning)
DEFAULT_LOOP_NICE = -10
_LOOP_SILENT_S = 2.0  # no tick from the loop process this long: it is gone or stuck
_END_TIMEOUT_S = 30.0  # the loop's final ramp-down and report take well under a second
#: [s] no libfranka read returning this long once they have begun (in the move to start or
#: the episode): the loop is inside a libfranka call that does not return (seen: franky-sim
#: ending a motion with an error in the state, and libfranka waiting for its Move answer
#: without a timeout)
_LOOP_STALL_S = 5.0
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
        4000.0, gt=0.0, le=1e6, description="watchdog: when no command answers a state "
        "this long after the 1 kHz loop read it, the loop ramps down and ends the episode "
        "[us, wall clock]")
    move_speed_scale: float = Field(0.2, gt=0.0, le=1.0, description="limit scale of the "
                                    "move to the scenario's initial configuration [1]")
    move_gain: float = Field(4.0, gt=0.0, le=20.0,
                             description="move to start: velocity per rad of error [1/s]")
    start_tolerance: float = Field(2e-3, gt=0.0, le=0.1, description="the episode starts "
                                   "when every measured joint is this close to the start [rad]")
    move_timeout_s: float = Field(60.0, gt=0.0, le=600.0,
                                  description="give up the move to start after this [s]")
    loop_priority: int | None = Field(
        None, ge=0, le=99, description="SCHED_FIFO priority of the 1 kHz loop process "
        "(Linux; 0: the normal scheduler); None: 80 with realtime=enforce (a real robot: "
        "libfranka's readOnce/writeOnce interface, unlike its callback one, leaves the "
        "thread's priority as it is; refused rights then fail the run), 0 with "
        "realtime=ignore (a simulator on the same machine, which a real-time loop was "
        "measured to delay into missed cycles; refused rights then only warn) [1]")
    loop_nice: int | None = Field(
        None, ge=-20, le=19, description="nice value of the 1 kHz loop process when it runs "
        "under the normal scheduler (loop_priority 0; Linux): below 0 it outweighs the "
        "controller's process when both want a core (docs/franka.md); None: -10 if the "
        "process may raise its weight (CAP_SYS_NICE or an RLIMIT_NICE limit), else left "
        "as it is; a value given and refused warns [1]")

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
    """A Franka Panda (or a libfranka-protocol simulator) in joint-velocity control, the
    1 kHz loop in a process of its own (:mod:`oacfw_plugins.plants._franka_loop`).

    * :meth:`reset` takes the robot's lock, starts the loop process, which connects
      (``Robot(robot_ip, realtime)``), sets the collision behaviour and the joint
      impedance, and moves the arm from wherever it is to ``q0`` in one joint-velocity
      motion through the command filter at ``move_speed_scale`` (target velocity
      ``move_gain (q0 - q_c)`` capped by a braking curve); once every joint is within
      ``start_tolerance`` of ``q0`` at rest it starts the episode's motion and holds the
      robot at rest until the first command; :meth:`reset` returns that state, else raises.
    * **The controller is off the 1 kHz path.**  Every robot cycle the loop only reads the
      state, filters the latest command and writes it.  Every ``n = dt / 1 ms`` cycles (a
      *tick*, one controller period) it publishes the state.  :meth:`step` hands the
      controller's command to the loop and blocks until the next tick; the loop picks the
      command up in the next cycle and ramps the filter's target linearly from where it
      was to the command over ``n`` cycles (at 1 kHz: at once).  This adds one controller
      period of latency at most when the controller keeps its period: a command answers the
      state of tick ``k``, read at cycle ``k n``, and is first written by cycle ``(k + 1) n``.
      A *late* command (the controller took longer than its period) never makes the loop
      miss a cycle: the loop keeps ramping towards the last command, and :meth:`step`
      returns the latest state (``t`` then jumps by more than ``dt``).  Late steps are
      counted (the trace's ``late``, a warning at the end); the latency of every command
      is in the trace (``command_latency_us``).  ``t`` is the robot's clock since the
      cycle that picked up the first command.
    * The filter (:mod:`oacfw_plugins.plants._franka_filter`) enforces the Panda's joint
      position, velocity, acceleration and jerk limits on every command written, ramps in,
      and ramps down to rest at the end (:meth:`close`), on a controller exception (the
      runner closes the plant), on a NaN/inf command and, in the loop itself, when no
      command answers a tick within ``step_budget_us`` of its state (the watchdog; also
      when this process ends); the last two then raise :class:`~oacfw.errors.RunError`.
    * libfranka errors (connection refused, reflex/``ControlException``, lost connection)
      become one :class:`~oacfw.errors.RobotError` naming the robot and libfranka's reason
      (with the robot's mode and last motion errors when it can still be read).  After a
      reflex or a lost connection the robot has stopped itself; nothing more is sent.
    * One robot, one episode: :meth:`reset` first takes the robot's lock
      (:mod:`oacfw_plugins.plants._robot_lock`), held (by this process and the loop's)
      until the loop has ramped down and disconnected; another episode holding it refuses
      this run (:class:`~oacfw_plugins.plants._robot_lock.RobotInUseError` naming that run).
    * Trace columns added (see :mod:`oacfw.trace`): per step ``qd_sent``, ``tau_j``,
      ``control_success_rate``, ``robot_mode``, ``command_latency_us``,
      ``command_latency_cycles``, ``command_cycle``, ``late``; per
      robot cycle ``stream_qd``, ``stream_phase``; per cycle of the episode's motion
      ``loop_busy_us`` (the loop's time from the state read to the write),
      ``loop_write_us`` (the part of it in libfranka's ``writeOnce``) and
      ``loop_period_ms``; ``robot_held_ns`` (2,): when the
      robot's lock was taken and released [ns since the epoch, wall clock];
      ``loop_priority`` (1,): the loop's SCHED_FIFO priority (0: the normal scheduler);
      ``loop_nice`` (1,): its nice value under the normal scheduler.
    * The loop process asks for SCHED_FIFO at ``loop_priority`` (as real-time robot
      software runs its 1 kHz loop; by default on a real robot only, see the parameter).
      Refused, it fails the run with ``realtime=enforce`` and falls back to the normal
      scheduler with a warning with ``ignore``.  Under the normal scheduler it asks for
      the nice value ``loop_nice`` (by default -10, where permitted).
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
        if importlib.util.find_spec("pylibfranka") is None:
            raise ConfigError(_INSTALL)
        self._cycles = int(round(cycles))
        # the loop process builds the filter from these; a bad margin is refused here
        CommandFilter(JointLimits.panda(robot.q_lower.tolist(), robot.q_upper.tolist(),
                                        params.speed_scale), params.position_margin)
        self._proc: subprocess.Popen | None = None
        self._ch: L.Channel | None = None
        self._tick_r: int | None = None
        self._record: L.Record | None = None
        self._beat = (0.0, 0.0)  # (the loop's LOOP_BEAT, when it last moved [monotonic s])
        self._rows: list[list[float]] = []  # per step: 7 tau_J, rate, mode of its state
        self._tick = 0  # the tick of the state the controller answers next
        self._seq = 0.0
        self._lock: RobotLock | None = None
        self._held_ns = [0, 0]  # wall clock [ns since the epoch]: lock taken, released

    @property
    def loop_priority(self) -> int:
        """The SCHED_FIFO priority the loop process asks for (``plant.loop_priority``
        resolved: 80 with ``realtime=enforce``, 0 with ``ignore``, when not given)."""
        p = self.params
        if p.loop_priority is not None:
            return p.loop_priority
        return DEFAULT_LOOP_PRIORITY if p.realtime == "enforce" else 0

    @property
    def loop_nice(self) -> int:
        """The nice value the loop process asks for under the normal scheduler
        (``plant.loop_nice`` resolved: :data:`DEFAULT_LOOP_NICE` when not given)."""
        p = self.params
        return DEFAULT_LOOP_NICE if p.loop_nice is None else p.loop_nice

    # --- the loop process -------------------------------------------------------------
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

    def _spawn(self, q0: list[float]) -> None:
        p = self.params
        self._ch, page_fd = L.Channel.create(str(runtime_dir()))
        tick_r, tick_w = os.pipe()
        fds = (page_fd, tick_w, self._lock.fd)  # the loop keeps the robot locked too
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "oacfw_plugins.plants._franka_loop", str(page_fd),
                 str(tick_w)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0,
                pass_fds=fds)
        finally:
            os.close(page_fd)
            os.close(tick_w)
        os.set_blocking(tick_r, False)
        self._tick_r = tick_r
        cfg = p.model_dump()
        cfg["loop_priority"], cfg["loop_nice"] = self.loop_priority, self.loop_nice
        cfg.update(q0=q0, q_min=self.robot.q_lower.tolist(), q_max=self.robot.q_upper.tolist(),
                   cycles=self._cycles)
        L.send(self._proc.stdin, cfg)

    def _collect(self, timeout: float = _END_TIMEOUT_S) -> L.Record:
        """The loop's final frame (its record), the process reaped; killed by its PID if it
        does not end (the robot then stops by itself, its commands having stopped)."""
        if self._record is not None:
            return self._record
        msg = None
        while True:
            msg = L.recv(self._proc.stdout, timeout)
            if msg is None or msg.get("kind") == "end":
                break
        try:
            self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        if msg is None:
            rec = L.Record(status=L.FAILED, message=(
                f"Franka robot at {self.params.robot_ip}: the 1 kHz loop process "
                f"(pid {self._proc.pid}) ended without its report (exit code "
                f"{self._proc.returncode}); the robot stops by itself when commands stop"))
        else:
            rec = L.Record(**msg["record"])
        self._record = rec
        if self._tick_r is not None:
            os.close(self._tick_r)
            self._tick_r = None
        return rec

    def _ended(self) -> None:
        """The loop ended the motion by itself: raise why."""
        rec = self._collect()
        if rec.status == L.WATCHDOG or rec.status == L.ABANDONED:
            raise RunError(f"{rec.message}; the robot was ramped down to rest within its limits")
        if rec.status == L.FAILED:
            raise RobotError(rec.message)
        raise RunError("FrankaPlant.step after the motion ended")

    def _stop(self) -> L.Record:
        """Ask the loop to ramp down to rest and end; its record."""
        if self._record is None and self._ch is not None:
            self._ch.v[L.CMD_STOP] = 1.0
        return self._collect()

    # --- Plant interface --------------------------------------------------------------
    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        if self._proc is not None:
            raise RunError("FrankaPlant.reset: one episode per plant")
        self._take_robot()
        self._rows.clear()
        self._beat = (0.0, time.monotonic())
        self._spawn([float(x) for x in q0])
        msg = self._await_ready()
        if msg is None or msg.get("kind") != "ready":
            if msg is not None and msg.get("kind") == "end":
                self._record = L.Record(**msg["record"])
            rec = self._collect()
            raise RobotError(rec.message)
        st = self._ch.state()
        self._stash(st)
        self._tick = 0
        return RobotState(0.0, np.array(st[3:10]), np.array(st[10:17]))

    def _await_ready(self) -> dict | None:
        """The loop's first frame after the move to start (``ready``, or ``end`` with its
        record); ``None`` after ``move_timeout_s + 60`` s, or at once when the loop has been
        stuck in libfranka for :data:`_LOOP_STALL_S` (then killed, its record saying so)."""
        deadline = time.monotonic() + self.params.move_timeout_s + 60.0
        while (left := deadline - time.monotonic()) > 0:
            msg = L.recv(self._proc.stdout, min(left, 0.25))
            if msg is not None or self._proc.poll() is not None:
                return msg
            if self._stalled("the move to the start configuration"):
                return None
        return None

    def _stalled(self, where: str) -> bool:
        """Whether the loop's reads (``LOOP_BEAT``) have not moved for :data:`_LOOP_STALL_S`
        since they began; it is then killed by its PID and its record says so."""
        now, beat = time.monotonic(), self._ch.v[L.LOOP_BEAT]
        if beat != self._beat[0]:
            self._beat = (beat, now)
            return False
        if not beat or now - self._beat[1] <= _LOOP_STALL_S:
            return False
        rec = self._collect(timeout=0.0)  # killed by its PID and reaped
        rec.message = (
            f"Franka robot at {self.params.robot_ip}: the 1 kHz loop process (pid "
            f"{self._proc.pid}) read no robot state for {now - self._beat[1]:.1f} s in {where} "
            f"(it was inside a libfranka call that did not return: a motion the robot "
            f"ended, whose answer never came?) and was stopped; the robot stops by itself "
            f"when commands stop")
        return True

    def _stash(self, st: list[float]) -> None:
        """Keep the robot-state fields recorded with the row of ``st`` (a state copy)."""
        self._rows.append(st[L.ST_TAU - L.ST_TICK:L.ST_MODE - L.ST_TICK + 1])

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        if self._proc is None:
            raise RunError("FrankaPlant.step before reset")
        if self._record is not None or self._ch.v[L.ST_STATUS] != L.RUNNING:
            self._ended()
        cmd = qd_command.tolist()
        if not math.isfinite(sum(cmd)):  # NaN or inf anywhere (inf - inf is NaN too)
            self._stop()
            raise RunError(f"non-finite joint velocity command {cmd}; the robot was ramped "
                           f"down to rest within its limits")
        fd, v = self._tick_r, self._ch.v
        try:  # ticks published while the controller ran: the command answers its own state
            if b"e" in os.read(fd, 65536):
                self._ended()
        except BlockingIOError:
            pass
        v[L.CMD_QD:L.CMD_QD + 7] = array("d", cmd)
        v[L.CMD_TICK], v[L.CMD_STEP] = float(self._tick), float(len(self._rows) - 1)
        self._seq += 1.0
        v[L.CMD_SEQ] = self._seq
        t0 = time.perf_counter_ns()
        while True:  # the first tick after the command was posted (then picked up)
            if not select.select([fd], [], [], _LOOP_SILENT_S)[0]:
                if self._proc.poll() is not None or self._stalled("the episode"):
                    self._ended()
                continue
            try:
                got = os.read(fd, 65536)
            except BlockingIOError:
                continue
            if not got or b"e" in got:
                self.wait_ns += time.perf_counter_ns() - t0
                self._ended()
            st = self._ch.state()
            if st[0] > self._tick:
                break
        self.wait_ns += time.perf_counter_ns() - t0
        self._tick = int(st[0])
        self._stash(st)
        return RobotState(st[1], np.array(st[3:10]), np.array(st[10:17]))

    def close(self) -> None:
        """Ramp an active motion down to rest (end of episode, controller exception),
        disconnect and release the robot.  Never raises: a failure here is kept in
        :attr:`close_error`."""
        self.close_error = None
        try:
            if self._proc is not None:
                ended_before = self._record is not None
                rec = self._stop()
                if not ended_before and rec.status == L.FAILED:
                    self.close_error = rec.message
                if rec.priority_refused:
                    log.warning("Franka robot at %s: the 1 kHz loop ran under the normal "
                                "scheduler (plant.loop_priority=%d refused: %s); on a real "
                                "robot allow it (docs/franka.md)", self.params.robot_ip,
                                self.loop_priority, rec.priority_refused)
                if rec.nice_refused and self.params.loop_nice is not None:
                    log.warning("Franka robot at %s: the 1 kHz loop ran at nice %d "
                                "(plant.loop_nice=%d refused: %s; docs/franka.md)",
                                self.params.robot_ip, rec.nice, self.loop_nice,
                                rec.nice_refused)
                steps = len(self._rows) - 1
                late = int(_late_steps(rec.pickups, steps, self._cycles).sum())
                if late:
                    log.warning("Franka robot at %s: %d of %d controller steps were late (their "
                                "command reached the robot more than one control period after "
                                "the state it answers, or never; the loop kept ramping towards "
                                "the last command)", self.params.robot_ip, late, steps)
        except Exception as exc:  # never raises; the robot stops by itself without commands
            self.close_error = (f"Franka robot at {self.params.robot_ip}: ending the 1 kHz "
                                f"loop failed: {type(exc).__name__}: {exc}")
        finally:
            if self._ch is not None:
                self._ch.close()
                self._ch = None
            if self._lock is not None and self._lock.held:
                self._lock.release()
                self._held_ns[1] = time.time_ns()

    def trace_columns(self, n: int) -> dict[str, Any]:
        rec = self._record or L.Record()
        rows = np.full((n, 9), np.nan)
        got = np.array(self._rows[:n], float).reshape(-1, 9)
        rows[:len(got)] = got
        sent = np.full((n, 7), np.nan)
        latency, cycles = np.full(n, np.nan), np.full(n, -1, np.int64)
        at = np.full(n, -1, np.int64)
        for p in rec.pickups:
            k = int(p[0])
            if 0 <= k < n and len(p) == 11:
                sent[k], at[k] = p[4:], p[2]
                if p[1] > 0:  # the first command answers the start, not a tick
                    latency[k] = p[3] * 1e-3
                    cycles[k] = p[2] - p[1] * self._cycles
        stream = np.array(rec.stream, float).reshape(-1, 8)
        return {"qd_sent": sent, "tau_j": rows[:, :7], "control_success_rate": rows[:, 7],
                "robot_mode": np.nan_to_num(rows[:, 8], nan=-1).astype(np.int64),
                "command_latency_us": latency, "command_latency_cycles": cycles,
                "command_cycle": at,
                "late": _late_steps(rec.pickups, n, self._cycles),
                "stream_qd": stream[:, 1:], "stream_phase": stream[:, 0].astype(np.int64),
                "loop_busy_us": np.frombuffer(rec.busy_ns, np.int64) * 1e-3,
                "loop_write_us": np.frombuffer(rec.write_ns, np.int64) * 1e-3,
                "loop_period_ms": np.frombuffer(rec.period_ms, np.int16).astype(np.int64),
                "robot_held_ns": np.array(self._held_ns, np.int64),
                "loop_priority": np.array([rec.priority], np.int64),
                "loop_nice": np.array([rec.nice], np.int64)}


def _late_steps(pickups: list, n: int, cycles: int) -> np.ndarray:
    """(n,) bool: step ``k``'s command was not written within one controller period of the
    state it answers (``pickup = (step, tick, cycle, latency, *sent)``, cycle ``tick *
    cycles`` being that state's read), or never (a later command replaced it first).  The
    first command answers the start and is late only when never written."""
    late = np.ones(n, bool)
    for p in pickups:
        k = int(p[0])
        if 0 <= k < n and len(p) == 11:
            late[k] = p[1] > 0 and p[2] > (p[1] + 1) * cycles
    return late


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(FrankaPlant)
