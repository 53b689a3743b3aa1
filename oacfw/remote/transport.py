"""Endpoints and message channels of the remote protocol (plain sockets).

Two transports, chosen on measured round trips (docs/remote.md, ``benchmarks/
test_bench_remote.py``): ``unix:///path/to.sock``, a Unix-domain ``SOCK_SEQPACKET``
socket (message boundaries kept by the kernel, one system call per message each way; the
default), and ``tcp://127.0.0.1:PORT``, loopback TCP with ``TCP_NODELAY`` (the header's
body length delimits messages).  ZeroMQ's REQ/REP over ``ipc://`` took several times as
long per round trip on the same machine (its I/O thread adds two thread hand-offs per
message each way).  TCP is accepted on loopback addresses (127.x.y.z) only.

The controller process (the client of the benchmark) *listens*; oacfw connects.  One
connection is one session (a controller instance): a server serves several episodes at
once on several connections.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from oacfw.remote.errors import EndpointError, PeerClosedError
from oacfw.remote.wire import HEADER_SIZE, MAX_BODY, parse_header

SCHEMES = ("unix", "tcp")


@dataclass(frozen=True)
class Endpoint:
    """A parsed endpoint.

    Attributes:
        text: as given (``unix:///tmp/c.sock``, ``tcp://127.0.0.1:5555``).
        scheme: ``unix`` or ``tcp``.
        path: the socket file (unix).
        host, port: the loopback address (tcp).
    """

    text: str
    scheme: str
    path: str = ""
    host: str = ""
    port: int = 0

    @property
    def stream(self) -> bool:
        """Whether messages are delimited by the header's length (TCP) rather than the
        socket (SOCK_SEQPACKET)."""
        return self.scheme == "tcp"

    def address(self):
        return self.path if self.scheme == "unix" else (self.host, self.port)

    def new_socket(self) -> socket.socket:
        if self.scheme == "unix":
            return socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock


def parse_endpoint(text: str, field: str = "endpoint") -> Endpoint:
    """``text`` as an :class:`Endpoint`.

    Raises:
        EndpointError: naming ``field``, the value and the forms allowed.
    """
    allowed = ("unix:///absolute/path.sock or tcp://127.0.0.1:PORT (a loopback address, "
               "port 1-65535)")
    scheme, sep, rest = str(text).partition("://")
    if not sep or scheme not in SCHEMES:
        raise EndpointError(f"{field}={text!r} is not an endpoint: expected {allowed}")
    if scheme == "unix":
        if not rest.startswith("/"):
            raise EndpointError(f"{field}={text!r}: the socket path must be absolute; "
                                f"expected {allowed}")
        if len(rest.encode()) > 107:
            raise EndpointError(f"{field}={text!r}: a Unix socket path has at most 107 bytes "
                                f"(this one {len(rest.encode())})")
        return Endpoint(text, scheme, path=rest)
    host, sep, port = rest.rpartition(":")
    try:
        loopback = ipaddress.ip_address(host).is_loopback
        port_n = int(port)
    except ValueError:
        loopback, port_n = False, -1
    if not sep or not loopback or not 0 < port_n < 65536:
        raise EndpointError(f"{field}={text!r}: expected {allowed}")
    return Endpoint(text, scheme, host=host, port=port_n)


def listen(ep: Endpoint) -> socket.socket:
    """A listening socket at ``ep`` (for a controller process).

    A Unix socket file nobody listens on (left by a killed server) is replaced.

    Raises:
        EndpointError: the endpoint is taken by another process, or cannot be bound.
    """
    if ep.scheme == "unix" and os.path.exists(ep.path):
        if _answers(ep):
            raise EndpointError(f"endpoint {ep.text} is taken: another process listens "
                                "there; choose another path")
        Path(ep.path).unlink()
    sock = ep.new_socket()
    if ep.scheme == "tcp":
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(ep.address())
    except OSError as exc:
        sock.close()
        raise EndpointError(f"endpoint {ep.text} is taken or cannot be bound: {exc}") from exc
    sock.listen(16)
    return sock


def _answers(ep: Endpoint) -> bool:
    """Whether a process accepts connections at ``ep``."""
    sock = ep.new_socket()
    sock.settimeout(1.0)
    try:
        sock.connect(ep.address())
        return True
    except OSError:
        return False
    finally:
        sock.close()


def taken(ep: Endpoint) -> bool:
    """Whether another process already listens at ``ep``."""
    return _answers(ep)


def connect(ep: Endpoint, timeout: float, alive=lambda: True) -> socket.socket:
    """Connect to ``ep``, retrying until ``timeout`` [s] while ``alive()`` holds (a
    client process starting up); with ``timeout=0`` one attempt.

    Raises:
        EndpointError: nobody listens there (after the retries).
    """
    deadline = time.monotonic() + timeout
    while True:
        sock = ep.new_socket()
        try:
            sock.connect(ep.address())
            return sock
        except OSError as exc:
            sock.close()
            if time.monotonic() >= deadline or not alive():
                raise EndpointError(f"no controller listens at {ep.text} ({exc.strerror or exc})"
                                    ) from exc
            time.sleep(0.01)


class Channel:
    """Whole messages over a connected socket.

    Args:
        sock: connected socket.
        stream: TCP (messages delimited by the header's body length) or SOCK_SEQPACKET.
    """

    def __init__(self, sock: socket.socket, stream: bool, spin_s: float = 0.0):
        self.sock, self.stream = sock, stream
        self._timeout: float | None = -1.0
        self.spin_ns = int(spin_s * 1e9)

    def poll(self, buf: bytearray) -> int | None:
        """Busy-poll for a message for up to ``spin_s`` (a non-blocking receive in a loop,
        keeping this core awake: a halted virtual CPU takes tens of microseconds to wake);
        its length [bytes], or ``None`` when none came (then block as usual)."""
        if not self.spin_ns:
            return None
        clock, sock, flag = time.perf_counter_ns, self.sock, socket.MSG_DONTWAIT
        deadline = clock() + self.spin_ns
        while True:
            try:
                return sock.recv_into(buf, len(buf), flag)
            except (BlockingIOError, InterruptedError):
                if clock() > deadline:
                    return None

    def send(self, data: bytes | bytearray) -> None:
        self.sock.sendall(data)

    def recv(self, buf: bytearray, timeout: float | None) -> tuple[bytearray, int]:
        """Receive one message into ``buf`` (a larger one into a new buffer).

        Returns:
            (the buffer holding it, its length [bytes]).

        Raises:
            TimeoutError: nothing within ``timeout`` [s] (``None``: wait for ever).
            PeerClosedError: the other end closed the connection.
        """
        if timeout != self._timeout:
            self.sock.settimeout(timeout)
            self._timeout = timeout
        if not self.stream:
            n = self.poll(buf)
            if n is None:
                n = self.sock.recv_into(buf, len(buf))
            if n == 0:
                raise PeerClosedError("the connection was closed")
            return buf, n  # n == len(buf): the message may be longer (the kernel cut it)
        self._read(buf, 0, HEADER_SIZE)
        length = parse_header(buf).length
        if length > MAX_BODY:
            raise ValueError(f"a message announcing a body of {length} bytes (more than "
                             f"{MAX_BODY})")
        if HEADER_SIZE + length > len(buf):
            big = bytearray(HEADER_SIZE + length)
            big[:HEADER_SIZE] = buf[:HEADER_SIZE]
            buf = big
        self._read(buf, HEADER_SIZE, HEADER_SIZE + length)
        return buf, HEADER_SIZE + length

    def _read(self, buf: bytearray, start: int, end: int) -> None:
        view = memoryview(buf)
        while start < end:
            n = self.sock.recv_into(view[start:end], end - start)
            if n == 0:
                raise PeerClosedError("the connection was closed")
            start += n

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
