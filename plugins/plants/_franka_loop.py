"""The Franka plant's 1 kHz loop, in a process of its own (``python -m`` this module).

The loop owns the robot connection (``pylibfranka``): it connects, moves to the start, and
then, every robot cycle, only reads the state, filters (and interpolates) the latest
command, and writes it.  The controller runs in the plant's process, at its own rate, on
the latest state; neither shares a GIL with the other, so a slow or late controller step
never makes the loop miss a cycle: the loop keeps ramping through the filter towards the
last command it got (:class:`oacfw_plugins.plants.franka.FrankaPlant` has the semantics).

**Channel** (:class:`Channel`): one shared page of float64 slots (an unlinked file mapped
by both processes, its descriptor passed at spawn).  The plant writes a command (7
velocities [rad/s], the tick it answers, its step) and then bumps ``CMD_SEQ``; the loop
picks it up in the next cycle.  Every ``n`` cycles (one controller period, a *tick*) the
loop publishes the state under a sequence lock (``ST_SEQ`` odd while writing) and writes
one byte to the tick pipe, on which the plant blocks.  Setup and the end travel as pickled
frames (:func:`send`, :func:`recv`) on the loop's stdin/stdout.

Everything recorded per cycle (the written stream, its phase, the time from the state read
to the write) and per command (when it was picked up, its latency) is sent to the plant in
the final frame, with the loop's status and, on a libfranka error, one paragraph naming
the robot and libfranka's reason.
"""

from __future__ import annotations

import math
import mmap
import os
import pickle
import select
import signal
import struct
import sys
import time
from array import array
from dataclasses import dataclass, field

from oacfw_plugins.plants._franka_filter import DT, CommandFilter, JointLimits

# --- the shared page (float64 slot indices) ---------------------------------------------
CMD_SEQ, CMD_TICK, CMD_STEP, CMD_STOP, CMD_QD = 0, 1, 2, 3, 4  # CMD_QD..+7
#: the loop's count of libfranka reads that returned (move, episode, ramp-down): the plant
#: tells from it a loop stuck inside a libfranka call that does not return
LOOP_BEAT = 11
ST_SEQ, ST_TICK, ST_TIME, ST_STATUS = 16, 17, 18, 19
ST_Q, ST_DQ, ST_TAU, ST_RATE, ST_MODE = 20, 27, 34, 41, 42
N_SLOTS = 48
#: ST_STATUS values
RUNNING, DONE, FAILED, WATCHDOG, ABANDONED = 0.0, 1.0, 2.0, 3.0, 4.0
#: stream phases (the trace's ``stream_phase``)
MOVE_TO_START, EPISODE, RAMP_DOWN, HOLD = 0, 1, 2, 3
_MOVE_FLOOR = 0.03  # [rad/s] the move to start's slowest approach speed
_MAX_RAMP_CYCLES = 5000  # a ramp-down from full speed takes < 0.4 s; a safety cap
_HOLD_TIMEOUT_S = 120.0  # no first command this long after the start: ramp down, end


class Channel:
    """The shared page as float64 slots (see the module docstring)."""

    def __init__(self, fd: int):
        self.map = mmap.mmap(fd, N_SLOTS * 8)
        self.v = memoryview(self.map).cast("d")

    @classmethod
    def create(cls, directory: str) -> tuple[Channel, int]:
        """A new zeroed page in ``directory`` (the file unlinked at once) and its fd."""
        import tempfile

        fd, path = tempfile.mkstemp(dir=directory, prefix="franka-loop-")
        os.unlink(path)
        os.ftruncate(fd, N_SLOTS * 8)
        return cls(fd), fd

    def state(self) -> list[float]:
        """A consistent copy of the state slots ``ST_TICK .. N_SLOTS`` (sequence lock)."""
        v = self.v
        while True:
            s = v[ST_SEQ]
            if s % 2 == 0:
                out = v[ST_TICK:N_SLOTS].tolist()
                if v[ST_SEQ] == s:
                    return out
            time.sleep(0)

    def close(self) -> None:
        self.v.release()
        self.map.close()


def send(stream, obj) -> None:
    """One frame: 8-byte length, then the pickle."""
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(blob)) + blob)
    stream.flush()


def recv(stream, timeout: float | None = None):
    """One frame from ``stream`` (a binary pipe); ``None`` when it ended or timed out."""
    fd = stream.fileno()
    if timeout is not None and not select.select([fd], [], [], timeout)[0]:
        return None
    head = _read_exactly(fd, 8)
    if head is None:
        return None
    return pickle.loads(_read_exactly(fd, struct.unpack("<Q", head)[0]) or b"")


def _read_exactly(fd: int, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


@dataclass
class Record:
    """What the loop recorded (sent to the plant at the end).

    Attributes:
        stream: per cycle, phase then the 7 velocities written [rad/s].
        busy_ns: per cycle, from ``readOnce`` returning to ``writeOnce`` returning [ns]
            (the deadline path: the robot clock's period, the tick's record and its
            state's publication come after the write).
        write_ns: per cycle, the part of ``busy_ns`` inside libfranka's ``writeOnce``
            (its checks and the UDP send) [ns].
        period_ms: per cycle, the robot clock's advance since the previous state [ms]
            (1 = no cycle missed).
        pickups: per command, ``(step, tick, cycle, latency_ns, *sent)``: the step that
            sent it, the tick it answers, the loop cycle (since the episode's first
            command) it was picked up in, the time from that tick's state read to its
            first write [ns] (-1 for the first command, which answers the state read
            before the start), and the velocity then written.
        status: ``DONE``, ``FAILED``, ``WATCHDOG`` or ``ABANDONED``; message: why.
        priority: the loop's SCHED_FIFO priority (0: the normal scheduler);
        priority_refused: why the priority asked for was not taken ("" when it was).
        nice: the loop's nice value under the normal scheduler (unchanged under
            SCHED_FIFO, where it does not apply);
        nice_refused: why the nice value asked for was not taken ("" when it was, or when
            none was asked for).
    """

    stream: list = field(default_factory=list)
    busy_ns: array = field(default_factory=lambda: array("q"))
    write_ns: array = field(default_factory=lambda: array("q"))
    period_ms: array = field(default_factory=lambda: array("h"))
    pickups: list = field(default_factory=list)
    status: float = DONE
    message: str = ""
    phase: str = "episode"
    priority: int = 0
    priority_refused: str = ""
    nice: int = 0
    nice_refused: str = ""


class Loop:
    """The loop process's robot side (see the module docstring).

    Args:
        cfg: the plant's settings (a dict: ``robot_ip``, ``realtime``, thresholds,
            impedance, limits' scales, ``cycles`` per controller period,
            ``step_budget_us``, the move to start's parameters).
        channel: the shared page; tick_fd: the tick pipe's writing end.
    """

    def __init__(self, cfg: dict, channel: Channel, tick_fd: int):
        import pylibfranka

        self.fr, self.cfg, self.ch, self.tick_fd = pylibfranka, cfg, channel, tick_fd
        self.errors = (pylibfranka.FrankaException, pylibfranka.NetworkException,
                       pylibfranka.ControlException, pylibfranka.CommandException,
                       pylibfranka.RealtimeException, pylibfranka.InvalidOperationException,
                       RuntimeError)
        q_min, q_max = cfg["q_min"], cfg["q_max"]
        self.filter = CommandFilter(JointLimits.panda(q_min, q_max, cfg["speed_scale"]),
                                    cfg["position_margin"], cfg["ramp_in_s"])
        self.move_filter = CommandFilter(
            JointLimits.panda(q_min, q_max, cfg["move_speed_scale"]), cfg["position_margin"],
            ramp_in_s=0.0)
        self.robot = self.ctl = None
        self.rec = Record()
        self.ppid = os.getppid()

    # --- robot I/O --------------------------------------------------------------------
    def error(self, what: str, exc: BaseException) -> str:
        """One paragraph: the robot, what was being done, libfranka's reason, its state."""
        ip = self.cfg["robot_ip"]
        detail = ""
        if self.robot is not None and not isinstance(exc, self.fr.NetworkException):
            try:
                st = self.robot.read_once()
                errs = str(st.last_motion_errors) if st.last_motion_errors else "none"
                detail = f" Robot mode {st.robot_mode.name}; last motion errors: {errs}."
            except Exception:
                pass
        if isinstance(exc, self.fr.NetworkException):
            detail += " The connection is lost; the robot stops by itself when commands stop."
        if isinstance(exc, self.fr.RealtimeException):
            detail += (" A real robot needs a PREEMPT_RT kernel (docs/franka.md); for the "
                       "simulator use plant.realtime=ignore.")
        reason = " ".join(str(exc).split()).rstrip(".")
        return f"Franka robot at {ip}: {what} failed: {reason}.{detail}"

    def connect(self) -> None:
        fr, c = self.fr, self.cfg
        rt = fr.RealtimeConfig.kEnforce if c["realtime"] == "enforce" else fr.RealtimeConfig.kIgnore
        self.robot = fr.Robot(c["robot_ip"], rt)
        self.robot.set_collision_behavior(
            c["collision_torque_thresholds"], c["collision_torque_thresholds"],
            c["collision_force_thresholds"], c["collision_force_thresholds"])
        self.robot.set_joint_impedance(c["joint_impedance"])

    def read(self):
        state = self.ctl.readOnce()[0]
        self.ch.v[LOOP_BEAT] += 1.0
        return state

    def write(self, v: list[float], phase: int, finished: bool = False) -> None:
        cmd = self.fr.JointVelocities(v)
        if finished:
            cmd.motion_finished = True
        self.ctl.writeOnce(cmd)
        self.rec.stream.append([phase, *v])

    def ramp_down(self, f: CommandFilter) -> None:
        """Ramp the active motion down to rest within the limits and finish it."""
        f.stop()
        zero = [0.0] * 7
        for _ in range(_MAX_RAMP_CYCLES):
            if f.at_rest:
                break
            self.write(f(zero), RAMP_DOWN)
            f.sync_position(self.read().q_d)
        self.write(zero, RAMP_DOWN, finished=True)
        self.ctl = None

    def move_to(self, q0: list[float]):
        """Move to ``q0`` [rad] in one joint-velocity motion through the move filter, the
        target velocity ``move_gain (q0 - q_c)`` capped by a braking curve; the measured
        state there, or ``None`` with the reason in the record."""
        c, f = self.cfg, self.move_filter
        self.ctl = self.robot.start_joint_velocity_control(
            self.fr.ControllerMode.JointImpedance)
        state = self.read()
        f.start(state.q_d)
        k, amax = c["move_gain"], [0.25 * a for a in f.limits.a_max]
        near = 0.5 * c["start_tolerance"]
        for _ in range(int(c["move_timeout_s"] / DT)):
            f.sync_position(state.q_d)  # the loop closes on the robot's q_d
            err = [g - q for g, q in zip(q0, f.q)]
            if max(map(abs, err)) < near:
                break
            # P law capped by a braking curve sqrt(2 A |e|) (no overshoot at the goal), with
            # a floor that overcomes static friction; a joint within half the tolerance is held
            u = [0.0 if abs(e) < near else math.copysign(
                 max(_MOVE_FLOOR, min(k * abs(e), math.sqrt(2.0 * a * abs(e)))), e)
                 for e, a in zip(err, amax)]
            self.write(f(u), MOVE_TO_START)
            state = self.read()
        self.ramp_down(f)
        state = self.robot.read_once()
        worst = max(abs(g - q) for g, q in zip(q0, state.q))
        if worst > c["start_tolerance"]:
            self.rec.status, self.rec.phase = FAILED, "setup"
            self.rec.message = (
                f"Franka robot at {c['robot_ip']}: the move to the start configuration ended "
                f"{worst:.4g} rad from it (plant.start_tolerance={c['start_tolerance']}); the "
                f"episode was not started")
            return None
        return state

    def publish(self, tick: int, t: float, state, status: float = RUNNING) -> None:
        """The state of ``tick`` into the shared page (sequence lock), then one byte."""
        v = self.ch.v
        v[ST_SEQ] += 1.0
        v[ST_TICK], v[ST_TIME], v[ST_STATUS] = float(tick), t, status
        v[ST_Q:ST_Q + 7] = array("d", state.q)
        v[ST_DQ:ST_DQ + 7] = array("d", state.dq)
        v[ST_TAU:ST_TAU + 7] = array("d", state.tau_J)
        v[ST_RATE], v[ST_MODE] = state.control_command_success_rate, float(int(state.robot_mode))
        v[ST_SEQ] += 1.0
        try:
            os.write(self.tick_fd, b"t")
        except OSError:  # the plant's process is gone: the next cycle sees it and stops
            pass

    def end(self, status: float, message: str = "") -> None:
        """Say the loop ended (status in the page, one byte on the tick pipe)."""
        v = self.ch.v
        self.rec.status, self.rec.message = status, message
        v[ST_SEQ] += 1.0
        v[ST_STATUS] = status
        v[ST_SEQ] += 1.0
        try:
            os.write(self.tick_fd, b"e")
        except OSError:
            pass

    # --- the episode ------------------------------------------------------------------
    def episode(self, out) -> None:
        """Start the episode's motion, tell the plant (frame ``ready``), then run the
        1 kHz loop until a stop, the watchdog, the plant's end or a libfranka error."""
        c, v, f, rec = self.cfg, self.ch.v, self.filter, self.rec
        n, budget = int(c["cycles"]), c["step_budget_us"] * 1e3  # [ns]
        self.ctl = self.robot.start_joint_velocity_control(self.fr.ControllerMode.JointImpedance)
        state = self.read()
        clock = time.perf_counter_ns
        t_read = clock()
        self.publish(0, 0.0, state)
        send(out, {"kind": "ready"})
        zero = [0.0] * 7
        tick_read = {0: t_read}  # tick -> its state's read [ns], until answered
        last_seq, cyc, t_origin = 0.0, -1, 0.0
        frm, to, ramp_i, answered = zero, zero, n, 0
        prev_time, stop, why = round(state.time.to_sec() * 1e3), None, ""
        busy, write, period = rec.busy_ns, rec.write_ns, rec.period_ms
        stream, pickups = rec.stream, rec.pickups
        fresh, new_tick = False, 0  # a state read since the first; a tick it starts
        hold_until = time.monotonic() + _HOLD_TIMEOUT_S
        while True:
            # --- the deadline path: from the state read to the write ---------------------
            if cyc >= 0:
                f.sync_position(state.q_d)  # the filter closes on the robot's q_d
            seq, picked = v[CMD_SEQ], None
            if seq != last_seq and stop is None:  # a new command: ramp to it over n cycles
                last_seq = seq
                if cyc < 0:  # the episode's first command starts the motion's clock
                    cyc, t_origin = 0, state.time.to_sec()
                    f.start(state.q_d)
                cur = to if ramp_i >= n else [a + ramp_i / n * (b - a) for a, b in zip(frm, to)]
                frm, to, ramp_i = cur, v[CMD_QD:CMD_QD + 7].tolist(), 0
                picked = (int(v[CMD_STEP]), int(v[CMD_TICK]), cyc)
                answered = picked[1]
            if stop is None and v[CMD_STOP]:
                stop = DONE
                f.stop()
            if stop is not None and (cyc < 0 or f.at_rest):
                self.write(zero, RAMP_DOWN, finished=True)
                self.ctl = None
                if fresh:
                    period.append(int(round(state.time.to_sec() * 1e3) - prev_time))
                self.end(stop, why)
                return
            if cyc < 0:
                sent, phase = zero, HOLD
            else:
                ramp_i += 1
                sent = f(to if ramp_i >= n else
                         [a + ramp_i / n * (b - a) for a, b in zip(frm, to)])
                phase = RAMP_DOWN if stop is not None else EPISODE
            cmd = self.fr.JointVelocities(sent)
            t_write = clock()
            self.ctl.writeOnce(cmd)
            t_done = clock()
            busy.append(t_done - t_read)
            write.append(t_done - t_write)
            # --- off the deadline path: the records, the checks, the tick's publication ----
            if fresh:  # the robot clock's advance to the state read this cycle
                now = round(state.time.to_sec() * 1e3)
                period.append(int(now - prev_time))
                prev_time = now
            if new_tick:  # the tick that state read starts (published below)
                tick_read[new_tick] = t_read
            stream.append([phase, *sent])
            if picked is not None:
                step, tick, at = picked
                t_ans = tick_read.pop(tick, None) if tick else None
                tick_read = {k: t for k, t in tick_read.items() if k > tick}
                if stop is None:  # written in this cycle, its ramp's first
                    pickups.append([step, tick, at, -1 if t_ans is None else t_write - t_ans,
                                    *sent])
                else:
                    pickups.append([step, tick, at, -1, 0.0])
            if stop is None:
                if cyc >= 0 and (due := tick_read.get(answered + 1)) is not None and \
                        t_read - due > budget:
                    stop, why = WATCHDOG, (
                        f"watchdog: the control step took over {c['step_budget_us']:.0f} us "
                        f"(plant.step_budget_us={c['step_budget_us']:g}): no command "
                        f"answered the state read {(t_read - due) * 1e-3:.0f} us before")
                elif os.getppid() != self.ppid:
                    stop, why = ABANDONED, "the plant's process ended"
                elif cyc < 0 and time.monotonic() > hold_until:
                    stop, why = ABANDONED, "no first command from the plant"
                if stop is not None:
                    f.stop()
            if new_tick:
                self.publish(new_tick, state.time.to_sec() - t_origin, state)
                new_tick = 0
            state = self.read()
            t_read, fresh = clock(), True
            if cyc >= 0:
                cyc += 1
                if cyc % n == 0 and stop is None:
                    new_tick = cyc // n  # recorded and published after this cycle's write


def take_priority(priority: int) -> tuple[int, str]:
    """Run this process under SCHED_FIFO at ``priority`` (1-99; 0 leaves the normal
    scheduler), as real-time robot software runs its 1 kHz loop: the loop then preempts
    the controller and everything else on its core, and blocks in ``readOnce`` between
    cycles, so it never holds a core.  The priority taken and, when refused, why."""
    if priority <= 0:
        return 0, ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:  # no SCHED_FIFO here, or not permitted
        return 0, f"{type(exc).__name__}: {exc}"
    return priority, ""


def take_nice(nice: int) -> tuple[int, str]:
    """Set this process's nice value to ``nice`` (-20..19) for the normal scheduler: below
    0 the kernel's fair scheduler weighs the loop above the controller's process and the
    rest of the machine (nice -10: about 9x the weight of nice 0), so when the state packet
    wakes it, it preempts them sooner and is preempted less inside its cycle.  Lowering
    the value needs the right to (``CAP_SYS_NICE`` or an ``RLIMIT_NICE`` limit).  The nice
    value in force afterwards and, when refused, why."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:  # not permitted
        return os.getpriority(os.PRIO_PROCESS, 0), f"{type(exc).__name__}: {exc}"
    return os.getpriority(os.PRIO_PROCESS, 0), ""


def refused_priority(cfg: dict, why: str) -> str:
    """The paragraph of a real-robot run whose loop may not take its priority."""
    return (f"Franka robot at {cfg['robot_ip']}: the 1 kHz loop could not take SCHED_FIFO "
            f"priority {cfg['loop_priority']} ({why}); plant.realtime=enforce needs "
            f"real-time scheduling rights (rtprio in /etc/security/limits.conf, "
            f"docs/franka.md), or set plant.loop_priority=0 to run it under the normal "
            f"scheduler; nothing was sent to the robot")


def main() -> int:
    """The loop process: ``python -m oacfw_plugins.plants._franka_loop <page fd> <tick fd>``
    with the settings and ``q0`` as the first frame on stdin."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the plant ends it, after a ramp-down
    page_fd, tick_fd = int(sys.argv[1]), int(sys.argv[2])
    out = os.fdopen(os.dup(1), "wb")  # the frames; anything libfranka prints goes to stderr
    os.dup2(2, 1)
    cfg = recv(sys.stdin.buffer)
    loop = Loop(cfg, Channel(page_fd), tick_fd)
    rec, what = loop.rec, "connecting"
    rec.priority, rec.priority_refused = take_priority(int(cfg.get("loop_priority", 0)))
    rec.nice = os.getpriority(os.PRIO_PROCESS, 0)
    if rec.priority == 0 and cfg.get("loop_nice") is not None:  # the normal scheduler
        rec.nice, rec.nice_refused = take_nice(int(cfg["loop_nice"]))
    if rec.priority_refused and cfg["realtime"] == "enforce":
        loop.end(FAILED, refused_priority(cfg, rec.priority_refused))
        rec.phase = "setup"
        send(out, {"kind": "end", "record": vars(rec)})
        return 0
    try:
        loop.connect()
        what = "the move to the start configuration"
        if loop.move_to(cfg["q0"]) is None:
            loop.end(FAILED, rec.message)
        else:
            what, rec.phase = "the episode", "episode"
            loop.episode(out)
    except loop.errors as exc:
        loop.ctl = None
        rec.phase = "episode" if what == "the episode" else "setup"
        loop.end(FAILED, loop.error(what, exc))
    loop.robot = None  # disconnects
    send(out, {"kind": "end", "record": vars(rec)})  # plain data: this module is __main__ here
    return 0


if __name__ == "__main__":
    sys.exit(main())
