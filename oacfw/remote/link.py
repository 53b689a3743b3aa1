"""oacfw's end of a remote-controller session: start or reach the client, handshake, reset,
steps, and every fault turned into a :class:`~oacfw.remote.errors.RemoteControllerError`
naming the client and the step."""

from __future__ import annotations

import json
import select
import time
import struct
import os
import shlex
import shutil
import signal
import subprocess
import tempfile
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import oacfw
from oacfw.remote.errors import (EndpointError, PeerClosedError, ProtocolError,
                                 RemoteControllerError)
from oacfw.remote.shm import SHARED_MEMORY, ShmChannel, supported
from oacfw.remote.transport import Channel, Endpoint, connect, parse_endpoint, taken
from oacfw.remote.wire import (HEADER, HEADER_SIZE, KINEMATICS, MAGIC, PROTOCOL_VERSION,
                               Frame, MsgType, command_fields, field_views, message,
                               parse_header, reset_fields, step_fields, type_name)

#: environment variable holding the endpoint a started client must listen on
ENDPOINT_ENV = "OACFW_REMOTE_ENDPOINT"
#: the features a client may ask for in WELCOME (shared memory only when HELLO offered it)
FEATURES = (KINEMATICS, SHARED_MEMORY)
#: largest control-point count K a client may announce
MAX_POINTS = 10_000
_STEP_INDEX = struct.Struct("<I")
#: seconds a stopped client gets between SIGTERM and SIGKILL
STOP_GRACE_S = 2.0


@dataclass(frozen=True)
class ClientInfo:
    """Who answered the handshake (recorded in ``result.json`` for provenance).

    Attributes:
        name, version: from the client's WELCOME.
        features: the optional parts of STEP it asked for.
        protocol: the protocol version spoken.
        endpoint: where it was reached.
        command: the command oacfw started it with (empty when it was already running).
    """

    name: str
    version: str
    features: tuple[str, ...]
    protocol: int
    endpoint: str
    command: tuple[str, ...] = field(default_factory=tuple)

    def provenance(self) -> dict[str, object]:
        return {"client_name": self.name, "client_version": self.version,
                "protocol_version": self.protocol, "features": list(self.features),
                "endpoint": self.endpoint, "command": list(self.command)}


class RemoteLink:
    """One session with a controller in another process.

    Either ``command`` is given (oacfw starts the client with it, ``{endpoint}`` in an
    argument replaced by the endpoint, which is also in ``$OACFW_REMOTE_ENDPOINT``; it is
    stopped by its PID in :meth:`close`), or ``endpoint`` names a client already listening.

    Args:
        endpoint: ``unix:///path`` or ``tcp://127.0.0.1:PORT``; ``None`` with a command:
            a new Unix socket in a private temporary directory.
        command: the client's command line (a list, or a string split like a shell).
        params: the client's parameters, sent in HELLO (JSON).
        dt: control period [s].
        handshake_timeout: [s] for the client to listen and answer HELLO, and RESET.
        step_timeout: [s] for each COMMAND.
        spin_s: [s] after each STEP, busy-poll this long for its COMMAND before blocking
            (Unix-socket endpoints; 0: block at once).  With the client spinning too
            (``serve --spin-us``) neither process's CPU halts between the two messages;
            spinning on this end alone was mostly slower than blocking
            (``benchmarks/test_bench_remote.py``, docs/remote.md).  The step timeout
            counts from the end of the spin.
        shared_memory: after the handshake, exchange every message through shared memory
            (:mod:`oacfw.remote.shm`: both ends spin; Unix-socket endpoints; the client
            must list the feature in WELCOME, or the session fails).
    """

    def __init__(self, endpoint: str | None, command: list[str] | str | None, params: dict,
                 dt: float, handshake_timeout: float, step_timeout: float,
                 spin_s: float = 0.0, shared_memory: bool = False):
        self.step_timeout, self.handshake_timeout = step_timeout, handshake_timeout
        self.spin_ns = int(spin_s * 1e9)
        self.proc: subprocess.Popen | None = None
        self.tmp: Path | None = None
        self.channel: Channel | None = None
        self.info: ClientInfo | None = None
        cmd = shlex.split(command) if isinstance(command, str) else list(command or [])
        self.label = repr(shlex.join(cmd)) if cmd else str(endpoint)
        self._state: dict = {}
        self._finalizer = weakref.finalize(self, _shutdown, self._state)
        if cmd:
            self.tmp = Path(tempfile.mkdtemp(prefix="oacfw-remote-"))
            self._state["tmp"] = self.tmp
            ep = parse_endpoint(endpoint) if endpoint else parse_endpoint(
                f"unix://{self.tmp / 'controller.sock'}")
            if endpoint and taken(ep):
                raise EndpointError(f"controller.endpoint={ep.text} is taken: another process "
                                    "listens there; choose a free one, or leave "
                                    "controller.endpoint unset and oacfw picks one")
            self.ep = ep
            args = [a.replace("{endpoint}", ep.text) for a in cmd]
            env = {**os.environ, ENDPOINT_ENV: ep.text}
            self.log_path = self.tmp / "client.log"
            with open(self.log_path, "wb") as log:
                try:
                    self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log,
                                                 stderr=subprocess.STDOUT, env=env,
                                                 start_new_session=True)
                except OSError as exc:
                    raise RemoteControllerError(self.label, None, f"cannot start it: {exc}")
            self._state["proc"] = self.proc
            try:
                sock = connect(ep, handshake_timeout, alive=lambda: self.proc.poll() is None)
            except EndpointError:
                self._fail(None, f"it exited before listening at {ep.text}"
                           if self.proc.poll() is not None else f"it did not listen at "
                           f"{ep.text} within controller.handshake_timeout_s="
                           f"{handshake_timeout:g} s")
        else:
            self.ep = ep = parse_endpoint(str(endpoint))
            try:
                sock = connect(ep, 0.0)
            except EndpointError as exc:
                raise EndpointError(f"{exc}: start the controller first (e.g. `python -m "
                                    f"oacfw.remote serve --controller NAME --endpoint "
                                    f"{ep.text}`), or give controller.command to let oacfw "
                                    "start it") from None
        self.channel = Channel(sock, ep.stream)
        self._state["channel"] = self.channel
        self._poller = select.poll()
        self._poller.register(sock, select.POLLIN)
        self.rbuf = bytearray(1 << 16)
        self.shm: ShmChannel | None = None
        if shared_memory:
            why = supported() or (None if ep.scheme == "unix" else
                                  f"controller.endpoint={ep.text} is not a Unix socket "
                                  "(the client must run on this machine)")
            if why:
                self._fail(None, f"controller.shared_memory=true cannot be used: {why}")
            try:
                self.shm = self._state["shm"] = ShmChannel.create(sock)
            except OSError as exc:
                self._fail(None, f"the shared-memory region could not be made: {exc}")
        self._hello(params, dt, cmd)

    # --- faults -----------------------------------------------------------------------
    def _fail(self, step: int | None, reason: str, cls: type = RemoteControllerError):
        """Close the session and raise ``cls`` naming the client, the step and ``reason``
        (with the client's exit code and its last output when oacfw started it)."""
        proc = self.proc
        if proc is not None:
            try:
                code = proc.wait(0.5)
            except subprocess.TimeoutExpired:
                code = None
            if code is not None:
                reason += f"; its process (pid {proc.pid}) exited with code {code}"
            tail = self._log_tail()
            if tail:
                reason += f"; its output ends with:\n{tail}"
        name = f"{self.info.name} {self.info.version}" if self.info else self.label
        self.close()
        raise cls(repr(name) if self.info else name, step, reason)

    def _log_tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except (OSError, AttributeError):
            return ""
        return "\n".join(text.rstrip().splitlines()[-lines:])

    def _recv(self, expect: MsgType, step: int | None, timeout: float,
              body: int | None, what: str = "") -> tuple[bytearray, int]:
        """The next message, checked: version, type, length (``body`` [bytes] if known)."""
        k = 0 if step is None else step
        try:
            buf, n = self.channel.recv(self.rbuf, timeout)
        except TimeoutError:
            which = ("controller.step_timeout_s" if expect is MsgType.COMMAND
                     else "controller.handshake_timeout_s")
            self._fail(step, f"no {expect.name} within {which}={timeout:g} s (the client hangs "
                       "or is too slow)")
        except PeerClosedError:
            self._fail(step, f"it closed the connection where a {expect.name} was due "
                       "(did it crash?)")
        except (OSError, ValueError) as exc:
            self._fail(step, f"receiving its {expect.name} failed: {exc}", ProtocolError)
        try:
            h = parse_header(memoryview(buf)[:n])
        except ValueError as exc:
            self._fail(step, str(exc), ProtocolError)
        if h.version != PROTOCOL_VERSION:
            self._fail(step, f"it speaks protocol version {h.version}; this oacfw speaks "
                       f"version {PROTOCOL_VERSION} (update the client or oacfw)", ProtocolError)
        if h.mtype == MsgType.ERROR:
            text = bytes(buf[HEADER_SIZE:n]).decode("utf-8", "replace")
            self._fail(step, f"it reported an error: {text}")
        if h.mtype != expect:
            self._fail(step, f"it sent a {type_name(h.mtype)} message where a {expect.name} "
                       "was due", ProtocolError)
        got = n - HEADER_SIZE
        if not self.channel.stream and n == len(buf):  # cut by the kernel: longer than due
            got = max(got, h.length)
        if got != h.length or (body is not None and got != body):
            want = body if body is not None else h.length
            self._fail(step, f"its {expect.name} has a body of {got} bytes (header says "
                       f"{h.length}); expected {want}{what}", ProtocolError)
        if step is not None and h.step != step:
            self._fail(step, f"its {expect.name} answers step {h.step}", ProtocolError)
        return buf, n

    def _send(self, data, step: int | None) -> None:
        try:
            self.channel.send(data)
        except OSError as exc:
            self._fail(step, f"sending to it failed ({exc}; did it crash?)")

    # --- the session ------------------------------------------------------------------
    def _hello(self, params: dict, dt: float, cmd: list[str]) -> None:
        hello = {"protocol": PROTOCOL_VERSION, "oacfw_version": oacfw.__version__, "dt": dt,
                 "params": params}
        if self.shm is not None:
            hello["shm"] = self.shm.offer()
        self._send(message(MsgType.HELLO, 0, json.dumps(hello).encode()), None)
        buf, n = self._recv(MsgType.WELCOME, None, self.handshake_timeout, None)
        if self.shm is not None:
            self.shm.unlink()  # mapped by both ends now (or never by the client)
        try:
            doc = json.loads(bytes(buf[HEADER_SIZE:n]).decode())
            name, version = doc["name"], doc["version"]
            features = doc.get("features", [])
            if not (isinstance(name, str) and isinstance(version, str) and name
                    and isinstance(features, list)):
                raise ValueError("name and version must be non-empty strings, features a list")
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            self._fail(None, f"its WELCOME is not JSON {{\"name\": str, \"version\": str, "
                       f"\"features\": [str]}}: {exc}", ProtocolError)
        unknown = sorted(set(features) - set(FEATURES))
        if unknown:
            self._fail(None, f"it asks for unknown feature(s) {unknown}; known: "
                       f"{list(FEATURES)}", ProtocolError)
        if (SHARED_MEMORY in features) != (self.shm is not None):
            self._fail(None, f"it lists {SHARED_MEMORY!r} in WELCOME, which HELLO did not "
                       "offer" if self.shm is None else "it does not map the shared memory "
                       f"HELLO offered (no {SHARED_MEMORY!r} in its WELCOME features "
                       f"{features}): a client of an SDK without it, or run without "
                       "controller.shared_memory", ProtocolError)
        self.info = ClientInfo(name, version, tuple(features), PROTOCOL_VERSION, self.ep.text,
                               tuple(cmd))
        if self.shm is not None:  # the session's messages go through the region from here
            self.channel = self._state["channel"] = self.shm

    @property
    def kinematics(self) -> bool:
        return KINEMATICS in self.info.features

    def reset(self, t: float, q: np.ndarray, qd: np.ndarray, obstacles) -> int:
        """RESET with the episode's first state and obstacles; returns K from READY."""
        n = obstacles.count
        frame = Frame(MsgType.RESET, reset_fields(n))
        v = frame.v
        v["n_obstacles"][...], v["t"][...], v["q"][:], v["qd"][:] = n, t, q, qd
        _put_obstacles(v, obstacles)
        self._send(frame.buf, None)
        buf, nb = self._recv(MsgType.READY, None, self.handshake_timeout, 8, " (K as float64)")
        k = float(np.frombuffer(buf, "<f8", 1, HEADER_SIZE)[0])
        if not (np.isfinite(k) and k == int(k) and 0 <= k <= MAX_POINTS):
            self._fail(None, f"its READY announces K={k} control points; expected an integer "
                       f"in [0, {MAX_POINTS}]", ProtocolError)
        self.n_points = int(k)
        self.step_frame = Frame(MsgType.STEP, step_fields(n, self.kinematics))
        cmd = command_fields(self.n_points)
        self.command_body = 8 * sum(f.size for f in cmd)
        # COMMANDs land in this buffer; one spare byte tells a longer one apart
        self.rbuf = bytearray(HEADER_SIZE + self.command_body + 1)
        self._command_size = HEADER_SIZE + self.command_body
        self.command = field_views(self.rbuf, cmd)
        self._what = (f" (8 x {self.command_body // 8} float64: qd (7), diagnostics (11), "
                      f"{self.n_points} control points x 11)")
        return self.n_points

    def exchange(self, step: int) -> dict[str, np.ndarray]:
        """Send :attr:`step_frame` (filled by the caller) for ``step``; the COMMAND's
        field views (valid until the next exchange)."""
        buf = self.step_frame.buf
        _STEP_INDEX.pack_into(buf, 8, step)
        ch = self.channel
        if ch is self.shm:  # (always spinning; a hang-up of the silent socket ends the wait)
            ch.send(buf)
            try:
                n = ch.recv(self.rbuf, self.step_timeout)[1]
            except TimeoutError:
                n = None
            except PeerClosedError:
                n = 0
            return self._answer(step, n)
        try:
            ch.sock.sendall(buf)
        except OSError as exc:
            self._fail(step, f"sending to it failed ({exc}; did it crash?)")
        if ch.stream:
            self._recv(MsgType.COMMAND, step, self.step_timeout, self.command_body,
                       self._what)
            return self.command
        if ch._timeout != self.step_timeout:  # SOCK_SEQPACKET, the common case (1 kHz)
            ch.sock.settimeout(self.step_timeout)
            ch._timeout = self.step_timeout
        if self.spin_ns:  # until the COMMAND (or a hang-up) is there, or the spin is over
            poll, clock = self._poller.poll, time.perf_counter_ns
            deadline = clock() + self.spin_ns
            while not poll(0) and clock() < deadline:
                pass
        try:
            n = ch.sock.recv_into(self.rbuf)
        except TimeoutError:
            n = None
        except OSError:
            n = 0
        return self._answer(step, n)

    def _answer(self, step: int, n: int | None) -> dict[str, np.ndarray]:
        """The COMMAND's field views when the ``n`` bytes in :attr:`rbuf` are ``step``'s
        COMMAND; else :meth:`_diagnose` raises, saying what is wrong with them."""
        if n == self._command_size and HEADER.unpack_from(self.rbuf) == (
                MAGIC, PROTOCOL_VERSION, MsgType.COMMAND, step, self.command_body):
            return self.command
        self._diagnose(step, n)
        return self.command

    def _diagnose(self, step: int, n: int | None) -> None:
        """Raise the fault of a COMMAND of ``n`` bytes already in :attr:`rbuf` (``n`` 0:
        the connection closed; ``None``: the step timed out)."""
        held = self.channel
        self.channel = _Received(self.rbuf, n, held)
        try:
            self._recv(MsgType.COMMAND, step, self.step_timeout, self.command_body,
                       self._what)
        finally:
            self.channel = held

    def fail(self, step: int | None, reason: str) -> None:
        """Raise the client's fault ``reason`` at ``step`` (closing the session)."""
        self._fail(step, reason)

    def close(self) -> None:
        """End the session (BYE) and stop a client oacfw started (SIGTERM by its PID,
        SIGKILL after 2 s).  Idempotent."""
        self._finalizer()


class _Received:
    """A channel that hands back one message already received (for :meth:`_diagnose`)."""

    def __init__(self, buf: bytearray, n: int, channel: Channel):
        self.buf, self.n, self.stream = buf, n, channel.stream

    def recv(self, buf, timeout):
        if self.n is None:
            raise TimeoutError
        if self.n == 0:
            raise PeerClosedError("the connection was closed")
        return self.buf, self.n


def _put_obstacles(v: dict[str, np.ndarray], obs) -> None:
    v["obs_position"][:] = obs.position
    v["obs_velocity"][:] = obs.velocity
    v["obs_radius"][:] = obs.radius
    v["obs_visible"][:] = obs.visible


def _shutdown(state: dict) -> None:
    """BYE (best effort), close the socket, stop the process, remove the temporary dir."""
    ch: Channel | None = state.pop("channel", None)
    shm: ShmChannel | None = state.pop("shm", None)
    if shm is not None:
        shm.unlink()
        if shm is not ch:  # the handshake did not get as far as the switch
            shm.close()
    if ch is not None:
        try:
            ch.send(message(MsgType.BYE))
            ch.recv(bytearray(64), 0.5)
        except Exception:  # a dead or hung client: nothing to say goodbye to
            pass
        ch.close()
    proc: subprocess.Popen | None = state.pop("proc", None)
    if proc is not None and proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGTERM)
            proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
    tmp = state.pop("tmp", None)
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
