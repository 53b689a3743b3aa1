"""One robot, one episode: an exclusive lock per robot address on this machine.

A plant that drives hardware takes :class:`RobotLock` before it connects and keeps it
until it has disconnected (move to start, episode and ramp-down included).  The lock is
``flock(2)`` on a file per robot address in the user's runtime directory
(``$XDG_RUNTIME_DIR/oacfw``, else ``/tmp/oacfw-<uid>``, mode 700).  The kernel releases a
``flock`` when the last descriptor of it is closed, so a process that dies in any way
(exception, ``SIGKILL``, power-off of the shell) never leaves the robot locked; the file's
content (who took it) then names a dead process, and the next episode reports that stale
lock and takes it.  A second episode while the lock is held is refused at once with
:class:`RobotInUseError` naming the run that holds the robot.

The lock is per user and per machine: two users, or two control PCs, pointed at one robot
are not seen by it (a Franka control unit accepts one FCI client at a time).  A host name
is resolved to its address first, so ``plant.robot_ip=<name>`` and ``=<its address>``
share one lock.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import ipaddress
import json
import os
import socket
import stat
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from oacfw.errors import RobotError


class RobotInUseError(RobotError):
    """Another episode (another run, in this or another process) holds the robot."""


@dataclass(frozen=True)
class LockHolder:
    """Who holds (or last held) a robot's lock.

    Attributes:
        pid: the holding process.
        run: the run that holds it (its id and directory, or the command line).
        since: when it was taken (ISO 8601, UTC).
        command: the holding process's command line.
    """

    pid: int
    run: str
    since: str
    command: str

    def describe(self) -> str:
        """One line: the run, its process and since when."""
        return f"run {self.run} (pid {self.pid}, since {self.since})"


def runtime_dir() -> Path:
    """The user's private directory for the locks (created mode 700; refused when it is
    a symbolic link or not the user's own)."""
    base = os.environ.get("XDG_RUNTIME_DIR")
    root = (Path(base) / "oacfw") if base and os.path.isdir(base) else Path(
        f"/tmp/oacfw-{os.getuid()}")
    root.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.lstat(root)
    if stat.S_ISLNK(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise RobotError(f"the robot lock directory {root} is not private to this user "
                         f"(owner uid {st.st_uid}, mode {oct(st.st_mode & 0o777)}); "
                         f"remove it or set XDG_RUNTIME_DIR")
    return root


def lock_key(address: str) -> str:
    """The lock's key for a robot address: the IP address (a host name resolved; the name
    itself when it does not resolve: connecting then fails anyway)."""
    try:
        return str(ipaddress.ip_address(address))
    except ValueError:
        pass
    try:
        return str(ipaddress.ip_address(socket.getaddrinfo(address, None)[0][4][0]))
    except (OSError, ValueError, IndexError):
        return address.lower()


def lock_path(address: str) -> Path:
    """The lock file of the robot at ``address``."""
    key = lock_key(address).replace(":", "_")
    return runtime_dir() / f"robot-{key}.lock"


def _read_holder(fd: int) -> LockHolder | None:
    try:
        raw = os.pread(fd, 65536, 0)
        return LockHolder(**json.loads(raw)) if raw else None
    except (OSError, ValueError, TypeError):
        return None


class RobotLock:
    """The exclusive lock of the robot at ``address`` (see the module docstring).

    Args:
        address: the robot's IP address or host name.
        run: what names the run taking it in a refusal (its id and directory).

    Attributes:
        fd: the locked file's descriptor while held, else ``None`` (a child process that
            must keep the robot locked after this process ends inherits it).
        stale: the holder recorded in the file when it was taken although nobody held it
            (a process that ended without releasing it), else ``None``.
    """

    def __init__(self, address: str, run: str):
        self.address, self.run = address, run
        self.path = lock_path(address)
        self.fd: int | None = None
        self.stale: LockHolder | None = None

    @property
    def held(self) -> bool:
        return self.fd is not None

    def acquire(self) -> None:
        """Take the lock now or raise :class:`RobotInUseError` naming its holder."""
        if self.fd is not None:
            return
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            who = holder.describe() if holder else "a process that is just taking it"
            raise RobotInUseError(
                f"Franka robot at {self.address} is in use by {who}: one robot runs one "
                f"episode at a time, so this run was not started (lock {self.path})"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        # a holder that released it emptied the file: what is left names a process that
        # ended without releasing it (the kernel dropped its flock)
        self.stale = _read_holder(fd)
        me = LockHolder(pid=os.getpid(), run=self.run,
                        since=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                        command=" ".join(sys.argv)[:2000])
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(asdict(me)).encode(), 0)
        self.fd = fd

    def release(self) -> None:
        """Give the lock up (its file is emptied, not removed: a waiting process may hold
        it open).  Idempotent."""
        fd, self.fd = self.fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)
        finally:
            os.close(fd)  # closing the last descriptor releases the flock
