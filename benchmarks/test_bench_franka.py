"""Speed of the Franka plant's 1 kHz loop, against franky-sim on loopback.

The number that matters on a robot is the time per robot cycle spent in oacfw.  The
controller is off the 1 kHz path (:mod:`oacfw_plugins.plants._franka_loop`), so that is the
loop's own time from the state read to the write (the trace's ``loop_busy_us``), whatever
the controller, and the part of it that is oacfw's own code: that time less libfranka's
``writeOnce`` (``loop_write_us``: its checks and the UDP send, which on loopback includes
the kernel delivering the datagram to the simulator; its floor, one bare loopback UDP
send to a waiting reader, is measured in the same run).  Here ``EPISODES`` DRDO episodes of ``DURATION_S`` per built-in controller
(``oacfw_ref`` included) run on the simulator, and ``extra_info`` holds, over the episodes'
cycles: that time's p50/p99/p99.9 and its p99 share of the 1 ms cycle (target: at most
15 %), the missed robot cycles (``loop_period_ms`` above 1), the late controller steps,
the end-to-end latency from a state read to the command answering it (p50/p99, wall clock
and robot cycles), the controller's step, the CPU and the machine's load average.  The
floor, measured in the same run, is one call of the command filter (the loop's own work
per cycle besides libfranka's read and write).  ``OACFW_BENCH_FRANKA_EPISODES`` and
``OACFW_BENCH_FRANKA_DURATION_S`` shorten the runs on a busy machine;
``OACFW_BENCH_FRANKA_LOOP_NICE`` sets ``plant.loop_nice`` (default: the plant's, -10
where permitted) to compare the loop's weight under the normal scheduler.
Run with ``pytest benchmarks/test_bench_franka.py --benchmark-enable -s``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import cpu_model  # noqa: E402
from franka_sim import HAVE_SIM, SKIP_REASON, start_sim  # noqa: E402

if not HAVE_SIM:
    pytest.skip(SKIP_REASON, allow_module_level=True)

from oacfw.robot import RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw.trace import RunData  # noqa: E402
from oacfw_plugins.plants._franka_filter import CommandFilter, JointLimits  # noqa: E402

OACS = ("baseline", "flacco", "ding", "escobedo", "velocity_damper", "cbf", "oacfw_ref")
EPISODES = int(os.environ.get("OACFW_BENCH_FRANKA_EPISODES", "10"))
DURATION_S = float(os.environ.get("OACFW_BENCH_FRANKA_DURATION_S", "2.0"))
TARGET_P99_SHARE = 0.15
LOOP_NICE = os.environ.get("OACFW_BENCH_FRANKA_LOOP_NICE")
#: the floor's p50, set by test_franka_command_filter_cycle (run first, in file order)
FLOOR: dict[str, float] = {}


@pytest.fixture(scope="module")
def sim():
    s = start_sim()
    yield s
    s.kill()


@pytest.fixture(scope="module")
def registry():
    from oacfw.registry import default_registry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return default_registry()


def test_franka_command_filter_cycle(benchmark):
    """One filter call on 7 joints tracking a target it can follow exactly (the common
    case: a smooth controller far from the joint limits); the commanded position is reset
    to mid-range each round, so the many calls never drive a joint into its limit."""
    m = RobotModel()
    f = CommandFilter(JointLimits.panda(m.q_lower, m.q_upper))
    mid = (0.5 * (m.q_lower + m.q_upper)).tolist()
    f.start(mid)
    target = [0.1, -0.2, 0.3, 0.1, 0.2, -0.1, 0.05]
    for _ in range(200):
        f(target)

    def recentre():
        f.sync_position(mid)
        return (target,), {}

    out = benchmark.pedantic(f, setup=recentre, rounds=20000, iterations=1)
    assert out == target
    import time

    laps = np.empty(20000)
    for i in range(laps.size):
        f.sync_position(mid)
        t0 = time.perf_counter_ns()
        f(target)
        laps[i] = time.perf_counter_ns() - t0
    FLOOR["filter_p50_us"] = float(np.median(laps)) * 1e-3
    benchmark.extra_info["filter_p50_us"] = FLOOR["filter_p50_us"]


_UDP_READER = """
import socket, sys
r = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
r.bind(("127.0.0.1", 0))
print(r.getsockname()[1], flush=True)
while r.recv(2048) != b"x":
    pass
"""


def test_loopback_udp_send_to_a_waiting_reader(benchmark):
    """The floor of libfranka's ``writeOnce`` here: one UDP datagram of a robot command's
    size sent on loopback to a process blocked on it (on loopback the kernel delivers it,
    and wakes the reader, inside the sender's call), every 0.9 ms as the loop does."""
    import socket
    import time

    reader = subprocess.Popen([sys.executable, "-c", _UDP_READER], stdout=subprocess.PIPE,
                              text=True)
    try:
        addr = ("127.0.0.1", int(reader.stdout.readline()))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            msg = bytes(400)

            def sends():
                out = np.empty(3000)
                for i in range(out.size):
                    t0 = time.perf_counter_ns()
                    s.sendto(msg, addr)
                    out[i] = (time.perf_counter_ns() - t0) * 1e-3
                    time.sleep(0.0009)
                return out[200:]

            laps = benchmark.pedantic(sends, rounds=1, iterations=1)
            s.sendto(b"x", addr)
    finally:
        reader.wait(10)
    FLOOR["udp_send_p50_us"] = float(np.median(laps))
    FLOOR["udp_send_p99_us"] = float(np.percentile(laps, 99))
    benchmark.extra_info.update({k: v for k, v in FLOOR.items() if k.startswith("udp")})
    print(f"\nloopback UDP send to a waiting reader: p50 {FLOOR['udp_send_p50_us']:.0f} / "
          f"p99 {FLOOR['udp_send_p99_us']:.0f} us")


@pytest.mark.parametrize("controller", [c for c in OACS])
def test_franka_drdo_loop_share_of_the_cycle(benchmark, sim, registry, controller, tmp_path):
    spec = {"controller": {"name": controller},
            "scenario": {"name": "drdo", "params": {"duration": DURATION_S}},
            "plant": {"name": "franka", "params": {
                "robot_ip": sim.host, "realtime": "ignore", "move_speed_scale": 0.5,
                "step_budget_us": 200000.0,
                **({} if LOOP_NICE is None else {"loop_nice": int(LOOP_NICE)})}},
            "metrics": []}

    def episodes():
        traces = []
        for i in range(EPISODES):
            result = run(spec, tmp_path / f"ep{i}", registry=registry)
            assert result.status == "completed", result.error
            traces.append(RunData.load(tmp_path / f"ep{i}").trace)
        return traces

    traces = benchmark.pedantic(episodes, rounds=1, iterations=1)
    # loop_busy_us: per cycle of the episode's motion, stream rows S-E-1 .. S-2
    episode = [t.stream_phase[-t.loop_busy_us.size - 1:-1] == 1 for t in traces]
    busy = np.concatenate([t.loop_busy_us[e] for t, e in zip(traces, episode)])
    write = np.concatenate([t.loop_write_us[e] for t, e in zip(traces, episode)])
    own = busy - write  # oacfw's own code on the deadline path, libfranka's write aside
    o50, o99 = np.percentile(own, [50, 99])
    w50, w99 = np.percentile(write, [50, 99])
    missed = int(sum(np.clip(t.loop_period_ms - 1, 0, None).sum() for t in traces))
    lat = np.concatenate([t.command_latency_us[np.isfinite(t.command_latency_us)]
                          for t in traces])
    lat_c = np.concatenate([t.command_latency_cycles[t.command_latency_cycles >= 0]
                            for t in traces])
    step = np.concatenate([t.compute_us for t in traces])
    p50, p99, p999 = np.percentile(busy, [50, 99, 99.9])
    info = dict(
        cpu=cpu_model(), load_average_1min=os.getloadavg()[0], episodes=EPISODES,
        duration_s=DURATION_S, cycles=int(busy.size),
        loop_p50_us=p50, loop_p99_us=p99, loop_p999_us=p999, loop_max_us=float(busy.max()),
        p99_share_of_cycle=p99 / 1000.0, target_met=bool(p99 / 1000.0 <= TARGET_P99_SHARE),
        write_p50_us=w50, write_p99_us=w99, oacfw_own_p50_us=o50, oacfw_own_p99_us=o99,
        oacfw_own_p99_share=o99 / 1000.0,
        own_target_met=bool(o99 / 1000.0 <= TARGET_P99_SHARE),
        floor_udp_send_p50_us=FLOOR.get("udp_send_p50_us"),
        write_p50_over_udp_floor=(w50 / FLOOR["udp_send_p50_us"]
                                  if "udp_send_p50_us" in FLOOR else None),
        loop_priority=int(traces[0].loop_priority[0]), loop_nice=int(traces[0].loop_nice[0]),
        missed_cycles=missed, late_steps=int(sum(t.late.sum() for t in traces)),
        steps=int(sum(len(t) for t in traces)),
        latency_p50_us=float(np.percentile(lat, 50)), latency_p99_us=float(np.percentile(lat, 99)),
        latency_p50_cycles=float(np.percentile(lat_c, 50)),
        latency_p99_cycles=float(np.percentile(lat_c, 99)),
        controller_p50_us=float(np.median(step)), controller_p99_us=float(np.percentile(step, 99)),
        floor_filter_p50_us=FLOOR.get("filter_p50_us"),
        loop_p50_over_floor=p50 / FLOOR["filter_p50_us"] if FLOOR else None)
    benchmark.extra_info.update(info)
    print(f"\n{controller}: loop p50 {p50:.0f} / p99 {p99:.0f} / p99.9 {p999:.0f} us per cycle "
          f"(p99 {info['p99_share_of_cycle']:.1%} of 1 ms; of which libfranka's writeOnce "
          f"p50 {w50:.0f} / p99 {w99:.0f} us, {info['write_p50_over_udp_floor'] or 0:.1f}x "
          f"a bare loopback UDP send; oacfw's own p50 {o50:.0f} / p99 {o99:.0f} us, "
          f"p99 {o99 / 1000:.1%}; SCHED_FIFO {info['loop_priority']}, nice {info['loop_nice']}) over {busy.size} cycles of "
          f"{EPISODES} x {DURATION_S:g} s; missed cycles {missed}; late steps "
          f"{info['late_steps']} of {info['steps']}; latency state -> command p50 "
          f"{info['latency_p50_us']:.0f} / p99 {info['latency_p99_us']:.0f} us "
          f"({info['latency_p50_cycles']:.0f} / {info['latency_p99_cycles']:.0f} cycles); "
          f"controller p50 {info['controller_p50_us']:.0f} / p99 "
          f"{info['controller_p99_us']:.0f} us; floor (filter call) "
          f"{info['floor_filter_p50_us'] or float('nan'):.1f} us; {info['cpu']}, load "
          f"{info['load_average_1min']:.1f}")
    assert np.isfinite([p50, p99]).all()


@pytest.mark.parametrize("controller", [c for c in OACS])
def test_controller_step_after_a_robot_like_pause(benchmark, registry, controller):
    """The floor of the Franka cycle without a robot: the controller's step when the
    process sleeps 0.7 ms between steps (as it waits in ``readOnce``), against the same
    step back to back.  A process that sleeps every cycle runs its next step with cold
    caches (and, on a shared machine, after other processes ran on its core), so the
    ratio says how much of the Franka cycle is that, not oacfw's code."""
    import time

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conftest import make_step

    ctrl, state, obs, ref = make_step(registry, controller)

    def steps(pause: float) -> np.ndarray:
        out = np.empty(1000)
        for i in range(out.size):
            t0 = time.perf_counter_ns()
            ctrl.step(state, obs, ref)
            out[i] = (time.perf_counter_ns() - t0) * 1e-3
            if pause:
                time.sleep(pause)
        return out

    hot = steps(0.0)
    cold = benchmark.pedantic(steps, args=(7e-4,), rounds=1, iterations=1)
    info = dict(cpu=cpu_model(), hot_p50_us=float(np.median(hot)),
                paused_p50_us=float(np.median(cold)),
                paused_p99_us=float(np.percentile(cold, 99)),
                ratio_p50=float(np.median(cold) / np.median(hot)))
    benchmark.extra_info.update(info)
    print(f"\n{controller}: step p50 {info['hot_p50_us']:.0f} us back to back, "
          f"{info['paused_p50_us']:.0f} us (p99 {info['paused_p99_us']:.0f}) after 0.7 ms "
          f"pauses: x{info['ratio_p50']:.1f}; {info['cpu']}")
