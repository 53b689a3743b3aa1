"""A session's messages through shared memory, each end busy-polling for the other's.

After the handshake on the socket (HELLO offers the region, the client's WELCOME lists the
feature ``"shared_memory"``), every message of the session -- RESET, READY, STEP, COMMAND,
BYE, ERROR, byte for byte as on the socket -- goes through a file in ``/dev/shm`` that
both processes map: no system call on a message's way, and neither process's CPU halts
while it waits (both spin).  The socket stays open and silent: its hang-up is how either
end learns that the other is gone.

Region layout (native byte order, which the feature requires to be little-endian)::

    offset 0     u64 seq, u64 length      oacfw -> client: messages published, the last's size
    offset 64    u64 seq, u64 length      client -> oacfw
    offset 128   capacity bytes           the message oacfw -> client
    offset 128 + capacity                 the message client -> oacfw

A writer copies the message, then stores its length, then the incremented sequence
number; a reader waits for the sequence number to change, then reads the length and the
message.  The protocol alternates (one message, one answer), so one slot per direction
suffices: the writer only writes again after it has read the answer, i.e. after the
reader has read its slot.  Each counter is one aligned 8-byte store and load, and the
x86-64 memory model keeps stores in program order and loads in program order, which is
all the handshake needs from Python (which has no memory fences); other architectures
are refused (:func:`supported`).  The C++ SDK uses release stores and acquire loads.
"""

from __future__ import annotations

import mmap
import os
import platform
import select
import socket
import sys
import threading
import time
from pathlib import Path

from oacfw.remote.errors import PeerClosedError

#: the feature a client lists in WELCOME when it maps the region HELLO offered
SHARED_MEMORY = "shared_memory"
#: bytes per direction: a STEP with kinematics for N obstacles is ~(37 + 27 N + 42) x 8 + 16
#: bytes, so this holds N ~ 4800; a longer message is refused with its size
CAPACITY = 1 << 20
HEAD = 128
#: [ns] while it spins, an end checks every this long whether the other hung up or the
#: wait timed out (a zero-timeout poll of the socket, which also lets other threads run)
CHECK_NS = 100_000
#: [s] a wait that has spun this long without a message (a quiet session: between
#: episodes, a second controller the conformance checker holds) goes on sleeping
#: :data:`IDLE_SLEEP_S` between its checks instead of holding a core; far above a 1 kHz
#: period, so an episode's steps never wait like that
IDLE_S = 0.02
IDLE_NS = int(IDLE_S * 1e9)
IDLE_SLEEP_S = 1e-4
#: where the regions are created (a RAM file system: no write-back touches the pages)
DIRECTORY = Path("/dev/shm")


def supported() -> str | None:
    """``None`` where a shared-memory session can run, else why not."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return (f"the shared-memory channel relies on x86-64's ordered stores; this machine "
                f"is {platform.machine()}")
    if sys.byteorder != "little":
        return "the shared-memory channel's counters are little-endian"
    if not DIRECTORY.is_dir():
        return f"{DIRECTORY} (a RAM file system for the region) does not exist"
    return None


class ShmChannel:
    """One end of a shared-memory session (the interface of :class:`~oacfw.remote.
    transport.Channel`: ``send``, ``recv``, ``close``; ``stream`` False).

    Use :meth:`create` (oacfw's end) or :meth:`attach` (the client's).

    Args:
        path: the region's file.
        capacity: bytes per direction.
        sock: the session's connected socket, watched for the other end's hang-up; closed
            by :meth:`close`.
        oacfw: which end this is (oacfw writes the first slot, the client the second).
    """

    stream = False
    shm = True
    _open = {True: 0, False: 0}  # channels open in this process: oacfw's ends, clients'
    _lock = threading.Lock()

    def __init__(self, path: Path, capacity: int, sock: socket.socket, oacfw: bool,
                 fd: int | None = None):
        self._claim(oacfw)
        self._oacfw = oacfw
        try:
            self._map(path, capacity, sock, oacfw, fd)
        except BaseException:
            self._release(oacfw)
            raise

    @classmethod
    def _claim(cls, oacfw: bool) -> None:
        """Two threads of one process that spin against each other take turns holding
        Python's GIL, each spinning while the message the other should read waits (a step
        took seconds).  So a client's end is refused in a process that has another channel
        open (a client's served by another thread, or oacfw's own), and oacfw's end in one
        that serves a client's; oacfw's ends are driven by one thread, one at a time."""
        with cls._lock:
            if cls._open[False] or (not oacfw and cls._open[True]):
                raise ValueError(f"a shared-memory session is already open in this process "
                                 f"(pid {os.getpid()}), at the other end or served by "
                                 "another thread: two spinning threads would take turns "
                                 "holding Python's GIL; serve each session from a process "
                                 "of its own")
            cls._open[oacfw] += 1

    @classmethod
    def _release(cls, oacfw: bool) -> None:
        with cls._lock:
            cls._open[oacfw] -= 1

    def _map(self, path, capacity, sock, oacfw, fd) -> None:
        self.path, self.capacity, self.sock = Path(path), int(capacity), sock
        size = HEAD + 2 * self.capacity
        own = fd is None
        if own:
            fd = os.open(self.path, os.O_RDWR)
        try:
            if os.fstat(fd).st_size != size:
                raise ValueError(f"{self.path} holds {os.fstat(fd).st_size} bytes, not the "
                                 f"{size} of a region with capacity {self.capacity}")
            self._mm = mmap.mmap(fd, size)
        finally:
            if own:
                os.close(fd)
        self._mv = memoryview(self._mm)
        self._ctr = self._mv[:HEAD].cast("Q")  # [0] seq, [1] length out of oacfw; [8], [9] in
        lo, hi = self._mv[HEAD:HEAD + self.capacity], self._mv[HEAD + self.capacity:]
        self._out, self._in = (lo, hi) if oacfw else (hi, lo)
        self._o, self._i = (0, 8) if oacfw else (8, 0)
        self._sent = self._ctr[self._o]
        self._seen = self._ctr[self._i]
        self._poller = select.poll()
        self._poller.register(sock, select.POLLIN)

    @classmethod
    def create(cls, sock: socket.socket, capacity: int = CAPACITY,
               directory: Path = DIRECTORY) -> ShmChannel:
        """A new zeroed region (mode 0600) for oacfw's end of the session on ``sock``."""
        name = f"oacfw-remote-{os.getpid()}-{os.urandom(6).hex()}"
        path = Path(directory) / name
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.ftruncate(fd, HEAD + 2 * capacity)
            return cls(path, capacity, sock, oacfw=True, fd=fd)
        except BaseException:
            path.unlink(missing_ok=True)
            raise
        finally:
            os.close(fd)

    @classmethod
    def attach(cls, path: str, capacity: int, sock: socket.socket) -> ShmChannel:
        """The client's end of the region oacfw offered (HELLO's ``shm``)."""
        return cls(Path(path), capacity, sock, oacfw=False)

    def offer(self) -> dict[str, object]:
        """HELLO's ``shm`` field: where the region is and its capacity [bytes]."""
        return {"path": str(self.path), "capacity": self.capacity}

    def unlink(self) -> None:
        """Remove the region's file (both ends keep their mapping); idempotent."""
        self.path.unlink(missing_ok=True)

    def send(self, data: bytes | bytearray | memoryview) -> None:
        """Publish one message (the other end reads it in its next :meth:`recv`).

        Raises:
            ValueError: longer than :attr:`capacity`.
        """
        n = len(data)
        if n > self.capacity:
            raise ValueError(f"a message of {n} bytes is longer than the shared-memory "
                             f"channel's {self.capacity} (use the socket: no "
                             "controller.shared_memory)")
        self._out[:n] = data
        ctr, o = self._ctr, self._o
        ctr[o + 1] = n
        self._sent += 1
        ctr[o] = self._sent

    def recv(self, buf: bytearray, timeout: float | None) -> tuple[bytearray, int]:
        """Wait (spinning) for the other end's next message and copy it into ``buf``, at
        most ``len(buf)`` bytes: like a SOCK_SEQPACKET receive, a returned length equal to
        ``len(buf)`` may be a longer message cut.

        Raises:
            TimeoutError: nothing within ``timeout`` [s] (``None``: wait for ever).
            PeerClosedError: the other end hung up (its socket closed).
        """
        ctr, i, seen = self._ctr, self._i, self._seen
        if ctr[i] == seen:
            clock = time.perf_counter_ns
            now = clock()
            deadline = None if timeout is None else now + int(timeout * 1e9)
            check, idle = now + CHECK_NS, now + IDLE_NS
            while ctr[i] == seen:
                now = clock()
                if now >= check:
                    if ctr[i] != seen:
                        break
                    if self._poller.poll(0):  # the socket carries nothing now: a hang-up
                        raise PeerClosedError("the connection was closed")
                    if deadline is not None and now >= deadline:
                        raise TimeoutError
                    if now < idle:
                        check = now + CHECK_NS
                    else:  # a quiet session: stop holding a core
                        time.sleep(IDLE_SLEEP_S)
        self._seen = ctr[i]
        n = min(ctr[i + 1], len(buf), self.capacity)
        buf[:n] = self._in[:n]
        return buf, n

    def close(self) -> None:
        """Unmap the region and close the socket (the other end sees the hang-up)."""
        for v in ("_ctr", "_out", "_in", "_mv"):
            view = self.__dict__.pop(v, None)
            if view is not None:
                view.release()
        mm = self.__dict__.pop("_mm", None)
        if mm is not None:
            mm.close()
            self._release(self._oacfw)
        try:
            self.sock.close()
        except OSError:
            pass
