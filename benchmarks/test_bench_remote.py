"""Speed of the remote-controller protocol (issue 25), as ratios to the floor in one run.

* ``test_remote_round_trip_against_the_floor``: Flacco (and the baseline, whose COMMAND
  carries no control points) served by ``python -m oacfw.remote serve`` in another
  process vs the same controller in-process, on the same DRDO inputs (t = 1.4 s, Flacco's
  avoidance active), interleaved with the floor's step (``test_floor_bare_eq1_eq3_step``:
  Pinocchio + PIQP, nothing else) so that the three see the same machine load.  The round
  trip is ``p50(remote) - p50(in-process)``; target: <= 1x the floor's p50.
  ``extra_info`` holds every number [us], the ratio and the share of the 1 ms control
  period.  Run five ways: both ends blocking at once for the next
  message; the server busy-polling 1 ms for the next STEP first (``--spin-us 1000``);
  oacfw's end busy-polling 1 ms for each COMMAND first (``controller.spin_us=1000``);
  both; and the messages through shared memory, both ends spinning
  (``controller.shared_memory=true``).
* ``test_transport_round_trip``: one STEP out and one COMMAND back (Flacco's sizes, one
  obstacle) through each transport considered, an echo server in another process: the
  Unix-domain SOCK_SEQPACKET socket and loopback TCP oacfw uses, and ZeroMQ REQ/REP over
  ``ipc://`` (pyzmq) which it does not (docs/remote.md says why).

Run: ``python -m pytest benchmarks/test_bench_remote.py --benchmark-enable -q -s``.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import floor_step, make_step

from oacfw.remote.transport import Channel, connect, parse_endpoint
from oacfw.remote.wire import Frame, MsgType, command_fields, step_fields
from oacfw.robot import RobotModel

T = 1.4  # [s] DRDO time of the benchmarked inputs (as benchmarks/test_bench_controllers.py)
N_INTERLEAVED = 3000


def _cpu_s(pid: int) -> float:
    """CPU time [s] the process ``pid`` used so far (user + system, every thread)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.parametrize("spin_us,oacfw_spin_us,shared_memory",
                         [(0, 0, False), (1000, 0, False), (0, 1000, False),
                          (1000, 1000, False), (0, 0, True)],
                         ids=["blocking", "server-spins", "oacfw-spins", "both-spin",
                              "shared-memory"])
@pytest.mark.parametrize("controller", ["flacco", "baseline"])
def test_remote_round_trip_against_the_floor(benchmark, registry, controller, spin_us,
                                             oacfw_spin_us, shared_memory):
    bare, _ = floor_step(registry)
    here, state, obs, ref = make_step(registry, controller, t=T)
    cls = registry.get("controller", "remote").cls
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--controller", controller,
           "--spin-us", str(spin_us)]
    there = cls(cls.Params(command=cmd, spin_us=oacfw_spin_us, shared_memory=shared_memory),
                RobotModel(), 1e-3)
    try:
        there.reset(state, obs)
        a, b = here.step(state, obs, ref), there.step(state, obs, ref)
        assert np.array_equal(a.qd, b.qd)
        # Flacco's avoidance acts at these inputs (its control points travel the wire too)
        assert controller != "flacco" or a.diagnostics.control_points.active.any()
        wall, cpu = time.perf_counter_ns, time.thread_time_ns
        us = np.empty((6, N_INTERLEAVED))  # wall and CPU [ns] of floor, in-process, remote
        pid = there.link.proc.pid
        for i in range(N_INTERLEAVED):
            if i == 200:
                served0 = _cpu_s(pid)
            w0, c0 = wall(), cpu()
            bare()
            w1, c1 = wall(), cpu()
            here.step(state, obs, ref)
            w2, c2 = wall(), cpu()
            there.step(state, obs, ref)
            us[:, i] = w1 - w0, w2 - w1, wall() - w2, c1 - c0, c2 - c1, cpu() - c2
        served_us = (_cpu_s(pid) - served0) / (N_INTERLEAVED - 200) * 1e6
        us = us[:, 200:] * 1e-3
        (f50, l50, r50), (f99, l99, r99) = np.percentile(us[:3], [50, 99], axis=1)
        fc, lc, rc = us[3:].mean(axis=1)
        rt50, rt99 = r50 - l50, r99 - l50
        # CPU the protocol adds per step, both processes: oacfw's remote step + the
        # server's step - the same step in-process (free of waiting for the scheduler)
        rt_cpu = rc + served_us - lc
        info = dict(controller=controller, server_spin_us=spin_us,
                    oacfw_spin_us=oacfw_spin_us, shared_memory=str(shared_memory),
                    floor_p50_us=f50, inprocess_p50_us=l50,
                    remote_p50_us=r50,
                    remote_p99_us=r99, round_trip_p50_us=rt50, round_trip_p99_us=rt99,
                    round_trip_over_floor=rt50 / f50, share_of_1ms_period=rt50 / 1000.0,
                    floor_cpu_us=fc, inprocess_cpu_us=lc, remote_oacfw_cpu_us=rc,
                    remote_server_cpu_us=served_us, round_trip_cpu_us=rt_cpu,
                    round_trip_cpu_over_floor_cpu=rt_cpu / fc,
                    load_average_1min=os.getloadavg()[0])
        benchmark.extra_info.update({k: v if isinstance(v, str) else round(float(v), 3)
                                     for k, v in info.items()})
        print("\n" + ", ".join(f"{k} {v}" if isinstance(v, str) else f"{k} {v:.3g}"
                                for k, v in info.items()))
        benchmark.group = "remote"
        benchmark.pedantic(there.step, args=(state, obs, ref), rounds=500, iterations=1)
    finally:
        there.close()


_ECHO = textwrap.dedent("""
    import sys
    from oacfw.remote.wire import Frame, MsgType, command_fields
    kind, ep, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
    reply = bytes(Frame(MsgType.COMMAND, command_fields(k)).buf)
    if kind == "zmq":
        import zmq
        s = zmq.Context().socket(zmq.REP)
        s.bind(ep)
        print("ready", flush=True)
        while s.recv() != b"stop":
            s.send(reply)
        s.send(b"")
    else:
        from oacfw.remote.transport import Channel, listen, parse_endpoint
        e = parse_endpoint(ep)
        srv = listen(e)
        print("ready", flush=True)
        conn, _ = srv.accept()
        ch, buf = Channel(conn, e.stream), bytearray(1 << 16)
        while True:
            buf, k = ch.recv(buf, None)
            if buf[8:12] == b"\\xff\\xff\\xff\\xff":
                break
            ch.send(reply)
""")


@pytest.mark.parametrize("kind", ["unix", "tcp", "zmq"])
def test_transport_round_trip(benchmark, registry, kind, tmp_path):
    step = Frame(MsgType.STEP, step_fields(1, kinematics=False))
    k = make_step(registry, "flacco", t=T)[0].max_control_points
    reply = Frame(MsgType.COMMAND, command_fields(k)).size  # Flacco's, one obstacle
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    ep = {"unix": f"unix://{tmp_path / 'echo.sock'}", "tcp": f"tcp://127.0.0.1:{port}",
          "zmq": f"ipc://{tmp_path / 'echo.ipc'}"}[kind]
    if kind == "zmq":
        zmq = pytest.importorskip("zmq")
    server = subprocess.Popen([sys.executable, "-c", _ECHO, kind, ep, str(k)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout.readline().strip() == "ready"
        if kind == "zmq":
            sock = zmq.Context.instance().socket(zmq.REQ)
            sock.connect(ep)

            def round_trip():
                sock.send(step.buf)
                return sock.recv()

            stop = lambda: (sock.send(b"stop"), sock.recv())  # noqa: E731
        else:
            e = parse_endpoint(ep)
            ch, buf = Channel(connect(e, 5.0), e.stream), bytearray(1 << 16)

            def round_trip():
                ch.send(step.buf)
                return ch.recv(buf, 5.0)

            def stop():
                step.set_step(0xFFFFFFFF)
                ch.send(step.buf)
        for _ in range(200):
            round_trip()
        benchmark.group = "remote transport: one STEP + COMMAND"
        benchmark.extra_info["bytes_out_back"] = [step.size, reply]
        benchmark.pedantic(round_trip, rounds=2000, iterations=1)
        stop()
        server.wait(10)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
