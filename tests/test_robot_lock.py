"""One robot, one episode: the per-address robot lock (no robot needed; loopback names only)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from oacfw_plugins.plants._robot_lock import RobotInUseError, RobotLock, lock_path


@pytest.fixture(autouse=True)
def private_runtime_dir(tmp_path, monkeypatch):
    """Every lock of these tests lives in the test's own runtime directory."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    return tmp_path


HOLDER = textwrap.dedent("""
    import sys, time
    from oacfw_plugins.plants._robot_lock import RobotLock
    lock = RobotLock(sys.argv[1], sys.argv[2])
    lock.acquire()
    print("held", flush=True)
    time.sleep(60)
""")


def _hold_in_another_process(address: str, run: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, address, run],
                            stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_episode_on_one_robot_is_refused_naming_the_run_that_holds_it():
    first = RobotLock("127.0.0.9", "run-A in /runs/a")
    first.acquire()
    try:
        with pytest.raises(RobotInUseError) as err:
            RobotLock("127.0.0.9", "run-B in /runs/b").acquire()
        msg = str(err.value)
        assert "Franka robot at 127.0.0.9 is in use by run run-A in /runs/a" in msg
        assert f"pid {os.getpid()}" in msg and "one episode at a time" in msg
        other = RobotLock("127.0.0.10", "run-C")
        other.acquire()  # another robot is free
        other.release()
    finally:
        first.release()
    again = RobotLock("127.0.0.9", "run-B in /runs/b")
    again.acquire()  # released: the next episode takes it, and nothing was stale
    assert again.held and again.stale is None
    again.release()
    assert not again.held


def test_the_lock_of_another_process_refuses_until_it_is_killed_then_it_is_reported_stale():
    holder = _hold_in_another_process("127.0.0.11", "run-K in /runs/k")
    try:
        with pytest.raises(RobotInUseError, match=rf"run run-K in /runs/k \(pid {holder.pid},"):
            RobotLock("127.0.0.11", "run-L").acquire()
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # no release: the kernel drops its flock
        holder.wait(timeout=10)
    lock = RobotLock("127.0.0.11", "run-L")
    lock.acquire()
    try:
        assert lock.stale is not None and lock.stale.pid == holder.pid
        assert lock.stale.run == "run-K in /runs/k"
        now = json.loads(lock_path("127.0.0.11").read_text())
        assert now["pid"] == os.getpid() and now["run"] == "run-L"
    finally:
        lock.release()
    assert lock_path("127.0.0.11").read_text() == ""  # a clean release leaves nothing stale


def test_a_host_name_and_its_address_share_one_lock():
    lock = RobotLock("localhost", "run-N")
    lock.acquire()
    try:
        with pytest.raises(RobotInUseError, match="in use by run run-N"):
            RobotLock("127.0.0.1", "run-M").acquire()
    finally:
        lock.release()


def test_the_lock_directory_must_be_private(private_runtime_dir):
    (private_runtime_dir / "oacfw").mkdir(mode=0o755)
    os.chmod(private_runtime_dir / "oacfw", 0o755)
    from oacfw.errors import RobotError

    with pytest.raises(RobotError, match="not private to this user"):
        RobotLock("127.0.0.12", "run-P")


def test_taking_the_lock_twice_in_one_run_keeps_it_and_releasing_twice_is_harmless():
    lock = RobotLock("127.0.0.13", "run-Q")
    lock.acquire()
    lock.acquire()  # the same holder: still held, not refused by itself
    assert lock.held
    with pytest.raises(RobotInUseError):
        RobotLock("127.0.0.13", "run-R").acquire()
    lock.release()
    lock.release()
    nxt = RobotLock("127.0.0.13", "run-R")
    nxt.acquire()
    assert nxt.held and nxt.stale is None
    nxt.release()
