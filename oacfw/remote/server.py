"""The Python SDK: write a controller as a :class:`Session` and :func:`serve` it.

A session is one controller instance, for one connection of oacfw (``+controller=remote``)::

    from oacfw.remote import Command, Session, StepInput, serve

    class Hold(Session):
        name, version = "hold", "1.0"

        def step(self, inp: StepInput, out: Command) -> None:
            out.qd[:] = 0.0                      # [rad/s]

    serve(Hold, "unix:///tmp/hold.sock")

Sessions need numpy only (no Pinocchio), so a controller can run in its own venv.
:mod:`oacfw.remote.served` wraps any installed oacfw controller as a session
(``python -m oacfw.remote serve --controller flacco --endpoint ...``).
"""

from __future__ import annotations

import json
import logging
import signal
import socket
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from oacfw.remote.errors import PeerClosedError
from oacfw.remote.shm import SHARED_MEMORY, ShmChannel, supported
from oacfw.remote.transport import Channel, Endpoint, listen, parse_endpoint
from oacfw.remote.wire import (HEADER, HEADER_SIZE, MAGIC, PROTOCOL_VERSION, Frame, MsgType,
                               body_size, command_fields, field_views, message, ready_fields,
                               reset_fields, step_fields, type_name)
from oacfw.types import Obstacles, RobotState, TaskReference

log = logging.getLogger("oacfw.remote")


@dataclass(slots=True)
class Kinematics:
    """What oacfw computed at this step's ``q`` (feature ``"kinematics"``); views.

    Attributes:
        ee_position: (3,) [m]; ee_rotation: (3, 3); ee_jacobian: (6, 7) [m/rad; 1],
            LOCAL_WORLD_ALIGNED, linear rows first.
        qd_lower, qd_upper: eq. (2) bounds, (7,) [rad/s].
        closest_distance: (N,) [m], inf when not visible; closest_point: (N, 3) [m];
        closest_normal: (N, 3) unit, towards the obstacle; closest_link: (N,) float
            (integer-valued joint index, -1 when not visible); closest_jacobian: (N, 3, 7).
    """

    ee_position: np.ndarray
    ee_rotation: np.ndarray
    ee_jacobian: np.ndarray
    qd_lower: np.ndarray
    qd_upper: np.ndarray
    closest_distance: np.ndarray
    closest_point: np.ndarray
    closest_normal: np.ndarray
    closest_link: np.ndarray
    closest_jacobian: np.ndarray


@dataclass(slots=True)
class StepInput:
    """One STEP, decoded (arrays are views of the receive buffer: copy what you keep).

    Attributes:
        step: control step index; dt: control period [s].
        state, obstacles, reference: as an in-process controller gets them.
        kinematics: present when the session's ``features`` include ``"kinematics"``.
    """

    step: int
    dt: float
    state: RobotState
    obstacles: Obstacles
    reference: TaskReference
    kinematics: Kinematics | None


class Command:
    """A COMMAND being filled: ``qd`` (7,) [rad/s] and the diagnostics' fields (views of
    the send buffer; reset before each step to 0, status NOT_APPLICABLE = 5, unused
    control points).  Scalars are 0-d arrays: ``out.status[...] = 0``.

    Attributes:
        qd, status, iterations, n_rows, n_rows_active, bounds_active, cp_link,
        cp_position, cp_direction, cp_magnitude, cp_distance, cp_obstacle, cp_active: the
            fields of :func:`oacfw.remote.wire.command_fields`.
    """

    def __init__(self, n_points: int):
        self.frame = Frame(MsgType.COMMAND, command_fields(n_points))
        for name, view in self.frame.v.items():
            setattr(self, name, view)
        self._body = np.frombuffer(self.frame.buf, "<f8", offset=HEADER_SIZE)
        self._scalars = self._body[7:11]  # status, iterations, n_rows, n_rows_active
        self.status[...] = 5
        self.cp_link[:] = self.cp_obstacle[:] = -1
        self.cp_distance[:] = np.inf
        self._blank = self._body.copy()

    def clear(self) -> None:
        """The defaults: zeros, status NOT_APPLICABLE, every control-point slot unused."""
        np.copyto(self._body, self._blank)

    def put(self, out) -> None:
        """Copy an oacfw :class:`~oacfw.types.ControlOutput` into this COMMAND."""
        d, cp = out.diagnostics, out.diagnostics.control_points
        self.qd[:] = out.qd
        self._scalars[:] = (d.status, d.iterations, d.n_rows, d.n_rows_active)
        self.bounds_active[:] = d.bounds_active
        self.cp_link[:], self.cp_position[:], self.cp_direction[:] = (cp.link, cp.position,
                                                                       cp.direction)
        self.cp_magnitude[:], self.cp_distance[:] = cp.magnitude, cp.distance
        self.cp_obstacle[:], self.cp_active[:] = cp.obstacle, cp.active


class Session(ABC):
    """A controller served over the remote protocol (one per connection).

    Set ``name`` and ``version`` (recorded in oacfw's ``result.json``) and ``features``
    (``("kinematics",)`` to receive oacfw's Jacobians and closest points every step).

    Args:
        params: the parameters oacfw sent (``controller.params``), a JSON object.
        dt: control period [s].
    """

    name: ClassVar[str] = "python-session"
    version: ClassVar[str] = "0"
    features: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: dict[str, Any], dt: float):
        self.params, self.dt = params, dt

    def reset(self, state: RobotState, obstacles: Obstacles) -> int:
        """Start an episode; return K, the number of control-point slots (default 0)."""
        return 0

    @abstractmethod
    def step(self, inp: StepInput, out: Command) -> None:
        """Fill ``out`` (at least ``out.qd``) for this step."""

    def describe(self) -> tuple[str, str]:
        """(name, version) for WELCOME."""
        return self.name, self.version


class _Reply(Exception):
    """Answer with an ERROR and end the session."""


def _decode_state(v: dict[str, np.ndarray]) -> tuple[RobotState, Obstacles]:
    state = RobotState(float(v["t"]), v["q"], v["qd"])
    obs = Obstacles(v["obs_position"], v["obs_velocity"], v["obs_radius"],
                    v["obs_visible"] != 0.0)
    return state, obs


class _Connection:
    """One session's message loop."""

    def __init__(self, channel: Channel, factory: Callable[[dict, float], Session]):
        self.ch, self.factory = channel, factory
        self.buf = bytearray(1 << 16)
        self.session: Session | None = None

    def _recv(self) -> tuple[int, int, int]:
        self.buf, n = self.ch.recv(self.buf, None)
        if n < HEADER_SIZE:
            raise _Reply(f"a message of {n} bytes is shorter than the header")
        magic, version, mtype, step, length = HEADER.unpack_from(self.buf)
        if magic != MAGIC:
            raise _Reply(f"a message that does not start with {MAGIC!r}")
        if version != PROTOCOL_VERSION:
            raise _Reply(f"this client speaks protocol version {PROTOCOL_VERSION}; oacfw sent "
                         f"version {version}")
        if n - HEADER_SIZE != length:
            raise _Reply(f"a {type_name(mtype)} of {n - HEADER_SIZE} body bytes announced "
                         f"{length}")
        return mtype, step, n

    def run(self) -> None:
        try:
            self._loop()
        except _Reply as exc:
            try:
                self.ch.send(message(MsgType.ERROR, 0, str(exc).encode()))
            except OSError:
                pass
        except (PeerClosedError, OSError):  # oacfw ended the session (closed, timed out)
            pass
        finally:
            self.ch.close()

    def _loop(self) -> None:
        mtype, _, n = self._recv()
        if mtype != MsgType.HELLO:
            raise _Reply(f"expected HELLO first, got {type_name(mtype)}")
        hello = json.loads(bytes(self.buf[HEADER_SIZE:n]))
        try:
            self.session = s = self.factory(hello.get("params") or {}, float(hello["dt"]))
            name, version = s.describe()
        except Exception as exc:
            raise _Reply(f"the session could not start: {type(exc).__name__}: {exc}") from exc
        features, shm = list(s.features), hello.get("shm")
        if shm is not None:  # oacfw offers shared memory: map it, say so, and use it
            why = supported()
            try:
                if why:
                    raise ValueError(why)
                shm = ShmChannel.attach(shm["path"], shm["capacity"], self.ch.sock)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise _Reply(f"the shared memory HELLO offers ({hello['shm']!r}) cannot be "
                             f"mapped: {exc}") from exc
            features.append(SHARED_MEMORY)
        self.ch.send(message(MsgType.WELCOME, 0, json.dumps(
            {"name": name, "version": version, "features": features}).encode()))
        if shm is not None:
            self.ch = shm
        step_v = out = None
        step_body = 0
        while True:
            mtype, k, n = self._recv()
            if mtype == MsgType.BYE:
                self.ch.send(message(MsgType.BYE))
                return
            if mtype == MsgType.RESET:
                nobs = int(np.frombuffer(self.buf, "<f8", 1, HEADER_SIZE)[0])
                fields = reset_fields(nobs)
                if n - HEADER_SIZE != body_size(fields):
                    raise _Reply(f"RESET for N={nobs} needs {body_size(fields)} body bytes, "
                                 f"got {n - HEADER_SIZE}")
                state, obs = _decode_state(field_views(self.buf, fields))
                try:
                    npoints = int(s.reset(state, obs))
                except Exception as exc:
                    raise _Reply(f"reset failed: {type(exc).__name__}: {exc}") from exc
                ready = Frame(MsgType.READY, ready_fields())
                ready.v["n_points"][...] = npoints
                self.kin = "kinematics" in s.features
                step_body = body_size(step_fields(nobs, self.kin))
                self.buf = bytearray(max(1 << 16, HEADER_SIZE + step_body + 1))
                step_v, out = step_views(self.buf, nobs, self.kin), Command(npoints)
                self.ch.send(ready.buf)
            elif mtype == MsgType.STEP and step_v is not None:
                if n - HEADER_SIZE != step_body:
                    raise _Reply(f"STEP {k} has {n - HEADER_SIZE} body bytes, expected "
                                 f"{step_body}")
                inp = _step_input(step_v, k, self.kin)
                out.clear()
                try:
                    s.step(inp, out)
                except Exception as exc:
                    raise _Reply(f"step {k} failed: {type(exc).__name__}: {exc}") from exc
                out.frame.set_step(k)
                self.ch.send(out.frame.buf)
            else:
                raise _Reply(f"unexpected {type_name(mtype)} (step {k})")


def _step_input(v: dict[str, np.ndarray], k: int, kin: bool) -> StepInput:
    t, dt = v["_head"].tolist()
    dim, kp, ko = v["_gains"].tolist()
    state = RobotState(t, v["q"], v["qd"])
    obs = Obstacles(v["obs_position"], v["obs_velocity"], v["obs_radius"],
                    v["obs_visible"] != 0.0)
    ref = TaskReference(v["ref_position"], v["ref_rotation"], v["ref_linear_velocity"],
                        v["ref_angular_velocity"], "position" if dim == 3.0 else "pose",
                        kp, ko)
    kinematics = Kinematics(v["ee_position"], v["ee_rotation"], v["ee_jacobian"],
                            v["qd_lower"], v["qd_upper"], v["closest_distance"],
                            v["closest_point"], v["closest_normal"], v["closest_link"],
                            v["closest_jacobian"]) if kin else None
    return StepInput(k, dt, state, obs, ref, kinematics)


def step_views(buf: bytearray, n_obstacles: int, kinematics: bool) -> dict[str, np.ndarray]:
    """The STEP field views over ``buf`` (:func:`field_views`), plus ``_head`` (t, dt) and
    ``_gains`` (task_dim, position_gain, orientation_gain), two contiguous runs."""
    v = field_views(buf, step_fields(n_obstacles, kinematics))
    body = np.frombuffer(buf, "<f8", 37, HEADER_SIZE)
    v["_head"], v["_gains"] = body[0:2], body[34:37]
    return v


def serve(factory: Callable[[dict, float], Session], endpoint: str | Endpoint, *,
          max_sessions: int | None = None, on_ready: Callable[[Endpoint], None] | None = None,
          spin_s: float = 0.0) -> None:
    """Listen at ``endpoint`` and serve one :class:`Session` per connection (each in its
    own thread) until SIGTERM/SIGINT, or ``max_sessions`` sessions have ended.

    Args:
        factory: ``(params, dt) -> Session`` (a Session subclass is one).
        endpoint: ``unix:///path`` or ``tcp://127.0.0.1:PORT``.
        on_ready: called once listening (e.g. to print the endpoint).
        spin_s: after each reply, busy-poll this long [s] for the next message before
            blocking (0: block at once).  It halves the wake-up part of the round trip on
            a virtual machine (benchmarks/test_bench_remote.py) at the price of a core kept
            busy through an episode; for a machine with a core to spare.  Unix-socket
            endpoints only (a TCP session blocks at once).

    Raises:
        EndpointError: the endpoint is malformed or taken.
    """
    ep = endpoint if isinstance(endpoint, Endpoint) else parse_endpoint(endpoint)
    sock = listen(ep)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(SystemExit(0)))
    if on_ready:
        on_ready(ep)
    threads: list[threading.Thread] = []
    try:
        while not stop.is_set():
            conn, _ = sock.accept()
            if ep.scheme == "tcp":
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            th = threading.Thread(target=_Connection(Channel(conn, ep.stream, spin_s),
                                                     factory).run,
                                  daemon=True)
            th.start()
            threads.append(th)
            if max_sessions is not None and len(threads) >= max_sessions:
                break
        for th in threads:
            th.join()
    finally:
        sock.close()
        if ep.scheme == "unix":
            Path(ep.path).unlink(missing_ok=True)
