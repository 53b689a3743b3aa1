"""Speed of the Franka plant's 1 kHz cycle, against franky-sim on loopback.

The number that matters on a robot is the time per cycle spent in oacfw: the controller,
the runner's bookkeeping, the command filter and the write to the socket, without the wait
for the robot's next state.  Every run reports it as ``result.cycle_time`` (the runner
subtracts the plant's ``wait_ns``); here a 2 s DRDO episode per built-in controller runs on
the simulator and the same episode on the kinematic plant (whose whole step is oacfw's), and
``extra_info`` holds p50/p99/max of both, their ratio, the p99 share of the 1 ms cycle
(target: below 30 %), and the CPU.  The filter alone is timed too.
Run with ``pytest benchmarks/test_bench_franka.py --benchmark-enable``.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from franka_sim import HAVE_SIM, SKIP_REASON, start_sim  # noqa: E402

if not HAVE_SIM:
    pytest.skip(SKIP_REASON, allow_module_level=True)

from oacfw.robot import RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw_plugins.plants._franka_filter import CommandFilter, JointLimits  # noqa: E402

OACS = ("baseline", "flacco", "ding", "escobedo")
DURATION_S = 2.0
TARGET_P99_SHARE = 0.30


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except OSError:
        return "unknown"
    return next((ln.split(":", 1)[1].strip() for ln in out.splitlines()
                 if ln.startswith("Model name")), "unknown")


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


@pytest.mark.parametrize("controller", [c for c in OACS])
def test_franka_drdo_cycle_time(benchmark, sim, registry, controller):
    spec = {"controller": {"name": controller},
            "scenario": {"name": "drdo", "params": {"duration": DURATION_S}},
            "plant": {"name": "franka", "params": {
                "robot_ip": sim.host, "realtime": "ignore", "move_speed_scale": 0.5,
                "step_budget_us": 50000.0}},
            "metrics": [], "save_trace": False}
    result = benchmark.pedantic(run, args=(spec,), kwargs={"registry": registry}, rounds=1,
                                iterations=1)
    assert result.status == "completed", result.error
    kin = run({**spec, "plant": {"name": "kinematic"}}, registry=registry)
    ft, kt = result.cycle_time, kin.cycle_time
    info = dict(
        cpu=cpu_model(), steps=result.n_steps,
        franka_cycle_p50_us=ft.p50_us, franka_cycle_p99_us=ft.p99_us,
        franka_cycle_max_us=ft.max_us, controller_p50_us=result.compute_time.p50_us,
        kinematic_cycle_p50_us=kt.p50_us, kinematic_cycle_p99_us=kt.p99_us,
        kinematic_controller_p50_us=kin.compute_time.p50_us,
        ratio_p50=ft.p50_us / kt.p50_us, ratio_p99=ft.p99_us / kt.p99_us,
        p99_share_of_cycle=ft.p99_us / ft.budget_us,
        target_met=bool(ft.p99_us / ft.budget_us < TARGET_P99_SHARE),
    )
    benchmark.extra_info.update(info)
    print(f"\n{controller}: franka cycle p50 {ft.p50_us:.0f} / p99 {ft.p99_us:.0f} / max "
          f"{ft.max_us:.0f} us (p99 {info['p99_share_of_cycle']:.0%} of 1 ms); kinematic "
          f"p50 {kt.p50_us:.0f} / p99 {kt.p99_us:.0f} us; ratio p50 {info['ratio_p50']:.2f}, "
          f"p99 {info['ratio_p99']:.2f}; controller p50 {result.compute_time.p50_us:.0f} us "
          f"(kinematic run: {kin.compute_time.p50_us:.0f} us); "
          f"{info['cpu']}")
    assert np.isfinite([ft.p50_us, kt.p50_us]).all()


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
