"""A fault injector on loopback: a libfranka proxy between the plant and franky-sim that
drops, delays or reorders the 1 kHz UDP state packets.

libfranka talks to the robot on TCP port 1337 (commands; the client's ``Connect`` request
names the UDP port it listens on) and over UDP (the robot's state every millisecond to that
port, the client's command back to the address the state came from).  The proxy listens on
TCP 1337 of its own loopback address, connects to the simulator from that address, and
rewrites the ``Connect`` request's UDP port to one of its own, so the simulator sends the
state to the proxy; the proxy forwards it to the client (through the faults) and the
client's commands back to the simulator.

Run it as its own process (:func:`start_proxy`; stopped by its PID, :meth:`Proxy.stop`);
its loop is bounded by ``--lifetime`` seconds.  Faults (on the state packets, counted from
the first one):

* ``--drop-from S --drop-for D``: drop every packet between ``S`` and ``S + D`` seconds;
* ``--delay-ms M --jitter-ms J``: delay every packet by ``M`` plus a uniform ``[0, J)`` ms
  (so later packets may overtake earlier ones: reordering);
* ``--lose-every K``: drop one packet in every ``K``;
* ``--drop-on-signal D``: on ``SIGUSR1`` (sent by PID, :meth:`Proxy.signal`), drop
  every packet for ``D`` seconds from then, or until the client's connection ends when
  ``D < 0`` (a loss at a chosen step of an episode; the next connection is clean);
* ``--delay-on-signal``: the delay and jitter start on ``SIGUSR1`` (at a chosen step of an
  episode, after the move to the start configuration), not with the first packet.
"""

from __future__ import annotations

import argparse
import heapq
import os
import random
import select
import signal
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass

FCI_PORT = 1337
_CONNECT = 0  # libfranka's Command::kConnect
_HEADER = struct.Struct("<III")  # command, command_id, size (franky-sim's "I" headers)


@dataclass
class Proxy:
    """A running proxy process: its address (what the plant connects to) and process."""

    host: str
    proc: subprocess.Popen

    def signal(self) -> None:
        """Start the signalled faults now (``--drop-on-signal``, ``--delay-on-signal``)."""
        os.kill(self.proc.pid, signal.SIGUSR1)

    def stop(self) -> str:
        """End the proxy (by its PID) and return what it printed (its counts)."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=10)
        return out


def start_proxy(sim_host: str, host: str, *faults: str, lifetime: float = 300.0) -> Proxy:
    """Start the proxy on ``host`` (a free loopback address) in front of ``sim_host``."""
    proc = subprocess.Popen(
        [sys.executable, __file__, "--listen", host, "--sim", sim_host,
         "--lifetime", str(lifetime), *faults],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    line = proc.stdout.readline()
    if not line.startswith("listening"):
        proc.kill()
        raise RuntimeError(f"the fault proxy did not start: {line}{proc.stdout.read()}")
    return Proxy(host, proc)


def serve(a) -> None:
    """The proxy's loop (see the module docstring), at most ``a.lifetime`` seconds."""
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    window = [0.0, 0.0]  # the signalled loss: [from, until] (monotonic clock)
    delaying = [not a.delay_on_signal]  # whether the delay and jitter apply yet

    def on_signal(*_):
        now = time.monotonic()
        if a.drop_on_signal:
            window[:] = [now, now + a.drop_on_signal if a.drop_on_signal >= 0 else float("inf")]
        delaying[0] = True

    signal.signal(signal.SIGUSR1, on_signal)
    lsn = socket.create_server((a.listen, FCI_PORT))
    to_sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_sim.bind((a.listen, 0))
    to_client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_client.bind((a.listen, 0))
    print("listening", flush=True)
    rng = random.Random(0)
    end = time.monotonic() + a.lifetime
    client = upstream = None
    client_udp = sim_udp = None
    first_tcp = True
    t_first = None
    pending: list[tuple[float, int, bytes]] = []  # (due, order, packet) for the client
    n = {"states": 0, "dropped": 0, "delayed": 0, "commands": 0}
    order = 0
    while not stop and time.monotonic() < end:
        socks = [lsn, to_sim, to_client] + [s for s in (client, upstream) if s is not None]
        wait = 0.05 if not pending else max(0.0, pending[0][0] - time.monotonic())
        ready = select.select(socks, [], [], min(wait, 0.05))[0]
        now = time.monotonic()
        for s in ready:
            if s is lsn:
                client, peer = lsn.accept()
                upstream = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                upstream.bind((a.listen, 0))
                upstream.connect((a.sim, FCI_PORT))
                for c in (client, upstream):
                    c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                client_ip, first_tcp = peer[0], True
            elif s is client:
                data = client.recv(65536)
                if not data:
                    client.close(), upstream.close()
                    client = upstream = None
                    window[:] = [0.0, 0.0]
                    continue
                if first_tcp and len(data) >= _HEADER.size + 4:
                    cmd, _, _ = _HEADER.unpack_from(data)
                    if cmd == _CONNECT:  # the Connect request: the UDP port becomes ours
                        client_udp = (client_ip, struct.unpack_from("<H", data, 14)[0])
                        data = data[:14] + struct.pack("<H", to_sim.getsockname()[1]) + data[16:]
                    first_tcp = False
                upstream.sendall(data)
            elif s is upstream:
                data = upstream.recv(65536)
                if not data:
                    client.close(), upstream.close()
                    client = upstream = None
                    continue
                client.sendall(data)
            elif s is to_sim:  # a state packet from the simulator
                pkt, sim_udp = to_sim.recvfrom(65536)
                n["states"] += 1
                t_first = now if t_first is None else t_first
                since = now - t_first
                if (a.drop_for > 0 and a.drop_from <= since < a.drop_from + a.drop_for) or (
                        a.lose_every and n["states"] % a.lose_every == 0) or (
                        window[0] <= now < window[1]):
                    n["dropped"] += 1
                    continue
                delay = (a.delay_ms + rng.random() * a.jitter_ms) * 1e-3 if delaying[0] else 0.0
                if delay > 0:
                    n["delayed"] += 1
                order += 1
                heapq.heappush(pending, (now + delay, order, pkt))
            elif s is to_client:  # a command from the client
                pkt, _ = to_client.recvfrom(65536)
                n["commands"] += 1
                if sim_udp is not None:
                    to_sim.sendto(pkt, sim_udp)
        while pending and pending[0][0] <= time.monotonic():
            _, _, pkt = heapq.heappop(pending)
            if client_udp is not None:
                to_client.sendto(pkt, client_udp)
    print(" ".join(f"{k}={v}" for k, v in n.items()), flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--listen", required=True)
    p.add_argument("--sim", required=True)
    p.add_argument("--lifetime", type=float, default=300.0)
    p.add_argument("--drop-from", type=float, default=0.0)
    p.add_argument("--drop-for", type=float, default=0.0)
    p.add_argument("--delay-ms", type=float, default=0.0)
    p.add_argument("--jitter-ms", type=float, default=0.0)
    p.add_argument("--lose-every", type=int, default=0)
    p.add_argument("--drop-on-signal", type=float, default=0.0)
    p.add_argument("--delay-on-signal", action="store_true")
    a = p.parse_args(argv)
    for h in (a.listen, a.sim):
        if not h.startswith("127."):
            p.error(f"loopback addresses only (127.x.y.z), got {h}")
    serve(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
