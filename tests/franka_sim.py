"""The libfranka-protocol simulator for tests: franky-sim in its own process, on loopback.

``franky-sim`` must run in a separate process (``pylibfranka.Robot()`` holds the GIL while
it connects, so a server thread in the test process would never answer).  It listens on
libfranka's fixed port 1337 of one loopback address; :func:`free_loopback` picks an
address 127.0.0.x where nothing listens on that port.
"""

from __future__ import annotations

import importlib.util
import os
import random
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass

import numpy as np

FCI_PORT = 1337  # libfranka's command port (fixed by the protocol)
HAVE_SIM = (importlib.util.find_spec("franky_sim") is not None
            and importlib.util.find_spec("pylibfranka") is not None)
SKIP_REASON = ("franky-sim / pylibfranka are not installed "
               "(pip install -e '.[test]' or '.[franka-sim]' brings them)")


def free_loopback() -> str:
    """A loopback address 127.0.0.x (x in 20..250) with nothing bound to port 1337."""
    for x in random.sample(range(20, 251), 231):
        host = f"127.0.0.{x}"
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((host, FCI_PORT))
            except OSError:
                continue
        return host
    raise RuntimeError("no free loopback address for the simulator")


@dataclass
class Sim:
    """A running franky-sim: its address and process."""

    host: str
    proc: subprocess.Popen

    def kill(self) -> None:
        """End the simulator (by its PID) and reap it."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)


def start_sim(timeout: float = 60.0) -> Sim:
    """Start ``franky-sim --simulator mujoco`` on a free loopback address; wait until it
    says where to connect."""
    host = free_loopback()
    proc = subprocess.Popen(
        [sys.executable, "-m", "franky_sim.run_server", "--simulator", "mujoco",
         "--hostname", host], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    sim = Sim(host, proc)
    seen: list[str] = []
    ready = threading.Event()

    def reader():
        for line in proc.stdout:
            seen.append(line)
            if "Connect to the server" in line:
                ready.set()
        ready.set()  # the process ended

    threading.Thread(target=reader, daemon=True).start()
    if not ready.wait(timeout) or proc.poll() is not None:
        sim.kill()
        raise RuntimeError(f"franky-sim did not start on {host}: {''.join(seen)[-2000:]}")
    return sim


#: the share of robot cycles the loop may miss here, beyond the share of CPU time the
#: hypervisor took from this VM meanwhile (:class:`Steal`).  The simulator and the loop
#: share this 2-core machine with the test run (no real-time kernel), so a cycle is
#: sometimes missed by a scheduling hiccup -- 16 of 935 (1.7 %) in one CI run, in a burst of
#: gaps of 2-3 ms -- while a loop that held the controller in its cycle missed most of them:
#: 5 % keeps the two apart (the benchmark, not this test, measures how many a machine misses)
MAX_MISSED_SHARE = 0.05


class Steal:
    """The share of CPU time the hypervisor took from this machine (``steal`` of
    ``/proc/stat``) between entering and leaving the ``with`` block; 0 where the kernel does
    not count it.  A VM whose virtual CPUs the host deschedules misses robot cycles no loop
    can hold: seen here, 25-39 % of the time stolen while a baseline DRDO run on franky-sim
    missed 33-69 of about 1240 cycles (2.7-5.7 %) in gaps of 2-5 ms."""

    share: float = 0.0

    @staticmethod
    def _read() -> tuple[int, int]:
        try:
            with open("/proc/stat") as f:
                fields = [int(x) for x in f.readline().split()[1:]]
        except (OSError, ValueError):
            return 0, 0
        return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])

    def __enter__(self) -> Steal:
        self._start = self._read()
        return self

    def __exit__(self, *exc) -> None:
        (s0, t0), (s1, t1) = self._start, self._read()
        self.share = (s1 - s0) / (t1 - t0) if t1 > t0 else 0.0


def assert_cycles_held(loop_period_ms: np.ndarray, stolen: float = 0.0) -> None:
    """The loop read the robot every cycle but for rare misses: ``loop_period_ms`` (E,)
    is the robot clock's advance between two reads, 1 when no cycle was missed.  The misses
    allowed are :data:`MAX_MISSED_SHARE` of the cycles plus ``stolen`` (:class:`Steal`'s
    share measured over the episode)."""
    periods = np.asarray(loop_period_ms)
    assert len(periods) and np.all(periods >= 1), periods.min(initial=0)
    missed = int(np.sum(periods - 1))
    assert missed <= (MAX_MISSED_SHARE + stolen) * periods.sum(), (
        f"{missed} of {int(periods.sum())} robot cycles missed; longest gap "
        f"{int(periods.max())} ms; {stolen:.1%} of the CPU time stolen by the hypervisor")


def assert_stream_within_limits(stream_qd: np.ndarray, limits, dt: float = 1e-3) -> None:
    """libfranka's checks on a written joint-velocity stream (S, 7) that starts at rest:
    velocity and its finite differences (acceleration, jerk) at 1 kHz."""
    v = np.vstack([np.zeros((1, 7)), stream_qd])
    a = np.vstack([np.zeros((1, 7)), np.diff(v, axis=0) / dt])
    j = np.diff(a, axis=0) / dt
    assert np.all(np.isfinite(v))
    assert np.all(np.abs(v) <= np.array(limits.v_max) * (1 + 1e-9)), np.abs(v).max(axis=0)
    assert np.all(np.abs(a) <= np.array(limits.a_max) * (1 + 1e-9)), np.abs(a).max(axis=0)
    assert np.all(np.abs(j) <= np.array(limits.j_max) * (1 + 1e-6)), np.abs(j).max(axis=0)
    assert stream_qd[-1].tolist() == [0.0] * 7  # ends at rest

