"""The Franka plant against a real libfranka-protocol server (franky-sim, loopback only).

Every run here talks to 127.0.0.x: the simulator the fixture started, or an address where
nothing listens.  The simulator is an FR3 and does not emulate the robot's reflexes, so
the limits are checked on the commands the plant actually wrote (``stream_qd``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from oacfw.controller import QPController
from oacfw.errors import ConfigError, ParameterError, RobotError
from oacfw.reporting.leaderboard import build
from oacfw.reporting.runs import load_runs
from oacfw.registry import Registry, default_registry
from oacfw.robot import RobotModel
from oacfw.runner import run
from oacfw.trace import RunData
from oacfw_plugins.plants._franka_filter import JointLimits
from franka_faults import start_proxy
from franka_sim import (HAVE_SIM, SKIP_REASON, Steal, assert_cycles_held,
                        assert_stream_within_limits, free_loopback, start_sim)

pytestmark = pytest.mark.skipif(not HAVE_SIM, reason=SKIP_REASON)

OACS = ("baseline", "flacco", "ding", "escobedo")
EPISODE_S = 0.8
#: the tests' plant settings: no real-time kernel here, a quicker move to start, and a
#: watchdog that tolerates this shared 2-core machine's scheduling hiccups (seen: 50 ms)
SIM_PLANT = {"realtime": "ignore", "move_speed_scale": 0.5, "step_budget_us": 200000.0}


@pytest.fixture(scope="module")
def sim():
    s = start_sim()
    yield s
    s.kill()


def _limits(params: dict) -> JointLimits:
    m = RobotModel()
    return JointLimits.panda(m.q_lower, m.q_upper, params.get("speed_scale", 1.0))


def _spec(controller: str, host: str, duration: float = EPISODE_S, **plant):
    return {"controller": {"name": controller},
            "scenario": {"name": "drdo", "params": {"duration": duration}},
            "plant": {"name": "franka", "params": {"robot_ip": host, **SIM_PLANT, **plant}}}


def oacfw(*args, timeout=120):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "oacfw", *args], capture_output=True,
                          text=True, env=env, timeout=timeout)


@pytest.mark.slow
def test_every_builtin_controller_runs_drdo_on_the_simulator_and_the_leaderboard_reads_it(
        sim, tmp_path):
    for oac in OACS:
        with Steal() as stolen:
            proc = oacfw(f"+controller={oac}", "+scenario=drdo", "plant=franka",
                         f"plant.robot_ip={sim.host}", "plant.realtime=ignore",
                         "plant.move_speed_scale=0.5", "plant.step_budget_us=200000",
                         f"scenario.duration={EPISODE_S}", f"hydra.run.dir={tmp_path / oac}")
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert f"{oac} on drdo (franka): completed" in proc.stdout
        data = RunData.load(tmp_path / oac)
        res, tr = data.result, data.trace
        assert res.n_steps == round(EPISODE_S * 1000) and len(tr) == res.n_steps
        assert res.cycle_time is not None and res.cycle_time.p50_us > 0
        assert res.metrics["ee_error_max"] is not None
        # the measured state is the simulator's, not an echo of the command
        assert not np.array_equal(tr.qd, tr.qd_cmd)
        assert np.all(tr.robot_mode[1:] == 2)  # Move during the episode
        assert tr.control_success_rate.min() > 0.0 and np.isfinite(tr.tau_j).all()
        # libfranka's limits on every command written, move to start and ramp-down included
        assert_stream_within_limits(tr.stream_qd, _limits({}))
        m = RobotModel()
        assert np.all(tr.q >= m.q_lower) and np.all(tr.q <= m.q_upper)  # measured
        phases = tr.stream_phase
        assert {0, 1, 2} <= set(np.unique(phases)) <= {0, 1, 2, 3} and phases[-1] == 2
        # the loop wrote every robot cycle of the episode, one controller step or more each
        assert np.count_nonzero(phases == 1) >= res.n_steps
        assert_cycles_held(tr.loop_period_ms, stolen.share)  # it (all but rarely) missed none
        # one robot-clock period per state read, one busy time per write of the loop
        # (recorded after the write, off the deadline path): one each per episode cycle
        assert tr.loop_period_ms.size == tr.loop_busy_us.size > res.n_steps
        # every command answered its state within one controller period or is late; one
        # picked up in the very cycle its state was read (the loop preempted between its
        # read and its write) answered at once
        on_time = tr.command_latency_cycles[1:]
        assert np.all((on_time >= 0) | tr.late[1:])
        assert np.isfinite(tr.command_latency_us[1:][~tr.late[1:]]).all()
    runs, bad = load_runs([tmp_path])
    board = build(runs, bad)
    assert not bad and sorted(r.result.controller.name for r in runs) == sorted(OACS)
    assert {r.result.plant.name for r in runs} == {"franka"}
    assert board.metrics


class Raising(QPController):
    name = "raising"

    def avoid(self, ctx):
        if ctx.state.t >= 0.2:
            raise RuntimeError("controller bug at 0.2 s")


class ReturnsNaN(QPController):
    name = "returns_nan"

    def step(self, state, obstacles, reference):
        out = super().step(state, obstacles, reference)
        if state.t >= 0.2:
            out.qd[3] = np.nan
        return out


class Sleeping(QPController):
    name = "sleeping"

    def step(self, state, obstacles, reference):
        out = super().step(state, obstacles, reference)
        if state.t >= 0.2:
            time.sleep(0.4)
        return out


class KillsTheSimulator(QPController):
    """Ends the simulator's process from inside the episode, at its 200th step (counted,
    not timed: on a loaded machine the simulator's clock runs ahead of the step count)."""

    name = "kills_the_simulator"
    victim = None

    def reset(self, state, obstacles):
        self._steps = 0
        return super().reset(state, obstacles)

    def step(self, state, obstacles, reference):
        self._steps += 1
        if self._steps >= 200 and self.victim is not None:
            self.victim.kill()
            type(self).victim = None
        return super().step(state, obstacles, reference)


class SignalsTheProxy(QPController):
    """Starts the fault proxy's signalled faults (packet loss, delay) at its 100th step
    (counted, not timed)."""

    name = "signals_the_proxy"
    proxy = None

    def reset(self, state, obstacles):
        self._steps = 0
        return super().reset(state, obstacles)

    def step(self, state, obstacles, reference):
        self._steps += 1
        if self._steps == 100 and self.proxy is not None:
            self.proxy.signal()
        return super().step(state, obstacles, reference)


@pytest.fixture(scope="module")
def test_registry():
    reg = Registry()
    for spec in default_registry():
        reg.register(spec.kind, spec.cls, spec.distribution, spec.version)
    for cls in (Raising, ReturnsNaN, Sleeping, KillsTheSimulator, SignalsTheProxy):
        reg.register("controller", cls)
    return reg


def _moving(tr) -> bool:
    """The robot was moving when the episode ended (so the ramp-down had work to do)."""
    return bool(np.abs(tr.qd_sent[-1]).max() > 1e-3)


@pytest.mark.parametrize("controller, why", [
    ("raising", "controller bug at 0.2 s"),
    ("returns_nan", "non-finite joint velocity command"),
    ("sleeping", "watchdog: the control step took"),
])
def test_a_failing_controller_is_ramped_down_within_the_limits_and_the_trace_kept(
        sim, tmp_path, test_registry, controller, why):
    # the watchdog (wall clock) above this loaded machine's scheduling delays, below the
    # sleeping controller's 0.4 s
    spec = _spec(controller, sim.host, duration=1.0, step_budget_us=200000.0)
    result = run(spec, tmp_path, registry=test_registry)
    assert result.status == "failed" and result.error.phase == "episode"
    assert why in result.error.message, result.error.message
    data = RunData.load(tmp_path)
    tr = data.trace
    # it failed at 0.2 s of the robot's clock (fewer steps when some were late)
    assert data.result.status == "failed" and len(tr) == result.n_steps >= 50
    assert 0.15 < tr.t[-1] < 0.3 and result.error.step >= len(tr) - 1
    assert_stream_within_limits(tr.stream_qd, _limits({}))
    ramp = tr.stream_qd[tr.stream_phase == 2]
    assert len(ramp) >= 2 and ramp[-1].tolist() == [0.0] * 7


def test_killing_the_simulator_mid_run_gives_a_clear_error_and_keeps_the_trace(
        tmp_path, test_registry):
    own = start_sim()
    try:
        KillsTheSimulator.victim = own
        t0 = time.perf_counter()
        result = run(_spec("kills_the_simulator", own.host, duration=2.0), tmp_path,
                     registry=test_registry)
        elapsed = time.perf_counter() - t0
    finally:
        KillsTheSimulator.victim = None
        own.kill()
    assert result.status == "failed" and result.error.type == "RobotError"
    msg = result.error.message
    assert f"Franka robot at {own.host}" in msg and "libfranka" in msg, msg
    assert "connection is lost" in msg and "\n" not in msg
    assert result.error.phase == "episode" and result.error.step >= 190
    assert RunData.load(tmp_path).trace.t.shape[0] == result.n_steps >= 190
    assert elapsed < 90  # no long timeout (a loaded 2-core machine runs the sim slowly)


def test_no_robot_at_the_address_is_a_clear_error_within_seconds(tmp_path):
    host = free_loopback()  # a loopback address where nothing listens
    t0 = time.perf_counter()
    proc = oacfw("+controller=baseline", "+scenario=drdo", "plant=franka",
                 f"plant.robot_ip={host}", "plant.realtime=ignore", f"hydra.run.dir={tmp_path}",
                 timeout=60)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 1
    assert f"Franka robot at {host}: connecting failed" in proc.stdout
    assert "Connection to FCI refused" in proc.stdout
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "failed" and result["error"]["phase"] == "setup"
    assert elapsed < 45  # no long timeout (a loaded 2-core machine starts oacfw slowly)


def test_enforcing_real_time_without_a_real_time_kernel_says_what_to_do(sim, tmp_path):
    result = run(_spec("baseline", sim.host, realtime="enforce"), tmp_path)
    if result.status == "completed":  # this machine has a real-time kernel after all
        pytest.skip("the kernel has real-time capabilities")
    msg = result.error.message
    assert result.status == "failed" and result.error.phase == "setup"
    assert f"Franka robot at {sim.host}: connecting failed" in msg
    assert "realtime capabilities" in msg and "plant.realtime=ignore" in msg


def test_without_robot_ip_nothing_moves_and_the_field_is_named():
    with pytest.raises(ParameterError, match=r"plant\.robot_ip=None is invalid: required"):
        run({"controller": {"name": "baseline"}, "scenario": {"name": "drdo"},
             "plant": {"name": "franka"}})


def test_bad_plant_parameters_name_field_value_and_allowed():
    with pytest.raises(ParameterError, match=r"plant\.speed_scale=2"):
        run(_spec("baseline", "127.0.0.1", speed_scale=2))
    with pytest.raises(ParameterError, match=r"plant\.robot_ip='not an address'"):
        run(_spec("baseline", "not an address"))
    with pytest.raises(ConfigError, match="must divide 1000"):
        run({**_spec("baseline", "127.0.0.1"), "control_rate_hz": 300.0})


def test_without_the_extra_selecting_the_plant_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pylibfranka", None)  # import fails as if not installed
    with pytest.raises(ConfigError, match=r"pip install 'oacfw\[franka\]'"):
        run(_spec("baseline", "127.0.0.1"))


def test_the_plant_itself_ramps_down_on_a_nan_command_when_driven_directly(sim):
    """Without the runner's input guard (a plant used on its own) the plant's filter
    still never passes a NaN on: it ramps down and raises."""
    from oacfw.errors import RunError
    from oacfw_plugins.plants.franka import FrankaParams, FrankaPlant
    from oacfw_plugins.scenarios.drdo import DRDO, DRDOParams

    sc = DRDO(DRDOParams())
    q0 = sc.initial_configuration(RobotModel())
    plant = FrankaPlant(FrankaParams(robot_ip=sim.host, **SIM_PLANT), RobotModel(), 1e-3)
    try:
        plant.reset(q0, sc.obstacles(0.0))
        for _ in range(150):
            plant.step(np.full(7, 0.1), sc.obstacles(0.0))
        with pytest.raises(RunError, match="non-finite joint velocity command"):
            plant.step(np.array([0.1] * 6 + [np.inf]), sc.obstacles(0.0))
    finally:
        plant.close()
    cols = plant.trace_columns(151)
    assert_stream_within_limits(cols["stream_qd"], _limits({}))
    # the NaN was never written; every command written before it was finite (a command a
    # later one replaced before the loop picked it up was never written, and is late)
    sent = ~np.isnan(cols["qd_sent"][:150]).all(axis=1)
    assert np.isnan(cols["qd_sent"][150]).all() and np.isfinite(cols["qd_sent"][:150][sent]).all()
    assert np.all(cols["late"][:150][~sent]) and sent.sum() >= 100, sent.sum()
    assert (cols["stream_phase"] == 2).sum() > 10  # it was moving at 0.1 rad/s


def _without_realtime_rights() -> tuple[list[str], object]:
    """A command prefix and a ``preexec_fn`` that start a process with no right to a
    real-time priority: root loses CAP_SYS_NICE (``setpriv``), anyone else gets an rtprio
    limit of 0."""
    import resource
    import shutil

    if os.geteuid() == 0:
        if not shutil.which("setpriv"):
            pytest.skip("root without setpriv: no way to drop CAP_SYS_NICE here")
        return ["setpriv", "--bounding-set=-sys_nice", "--inh-caps=-sys_nice"], None
    return [], lambda: resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))


def _priority_taken(priority: int, unprivileged: bool = False) -> int:
    """The SCHED_FIFO priority a new process here gets when it asks for ``priority``
    (as the loop process does), optionally with no right to one."""
    prefix, pre = _without_realtime_rights() if unprivileged else ([], None)
    code = ("import os\nfrom oacfw_plugins.plants._franka_loop import take_priority\n"
            f"got, why = take_priority({priority})\n"
            "assert os.sched_getscheduler(0) == (os.SCHED_FIFO if got else os.SCHED_OTHER)\n"
            "print(got, why, sep='|')")
    out = subprocess.run([*prefix, sys.executable, "-c", code], capture_output=True,
                         text=True, check=True, timeout=60, preexec_fn=pre).stdout.strip()
    got, why = out.split("|", 1)
    assert (why == "") == (int(got) == priority) and (why == "" or "Permission" in why), out
    return int(got)


def test_the_loop_takes_a_realtime_priority_only_where_allowed_and_says_why_not():
    assert _priority_taken(0) == 0  # the normal scheduler asked for
    assert _priority_taken(30, unprivileged=True) == 0  # refused: no rights, and why


def _nice_taken(nice: int, unprivileged: bool = False) -> tuple[int, str]:
    """The nice value a new process here has after asking for ``nice`` (as the loop
    process does under the normal scheduler), and why not, optionally with no rights."""
    prefix, pre = _without_realtime_rights() if unprivileged else ([], None)
    code = ("import os\nfrom oacfw_plugins.plants._franka_loop import take_nice\n"
            f"got, why = take_nice({nice})\n"
            "assert got == os.getpriority(os.PRIO_PROCESS, 0)\nprint(got, why, sep='|')")
    out = subprocess.run([*prefix, sys.executable, "-c", code], capture_output=True,
                         text=True, check=True, timeout=60, preexec_fn=pre).stdout.strip()
    got, why = out.split("|", 1)
    return int(got), why


def test_the_loop_raises_its_weight_only_where_allowed_and_may_always_lower_it():
    base = os.getpriority(os.PRIO_PROCESS, 0)  # a child starts at its parent's value
    got, why = _nice_taken(-10, unprivileged=True)
    assert got == base and "Permission" in why  # refused: unchanged, and why
    assert _nice_taken(min(base + 5, 19), unprivileged=True) == (min(base + 5, 19), "")
    got, why = _nice_taken(-10)  # root or CAP_SYS_NICE or an RLIMIT_NICE limit: taken
    assert (got, why) == (-10, "") or (got == base and "Permission" in why)


def test_the_loop_nice_defaults_to_minus_ten_and_is_range_checked():
    from oacfw_plugins.plants.franka import DEFAULT_LOOP_NICE, FrankaParams, FrankaPlant

    def nice(**kw):
        return FrankaPlant(FrankaParams(robot_ip="127.0.0.1", **kw), RobotModel(),
                           1e-3).loop_nice

    assert DEFAULT_LOOP_NICE == -10 and nice() == -10 and nice(loop_nice=0) == 0
    for bad in (-21, 20):
        with pytest.raises(ParameterError, match=f"loop_nice={bad}"):
            run(_spec("baseline", "127.0.0.1", loop_nice=bad))


def test_the_loop_priority_defaults_to_realtime_on_a_robot_and_normal_on_a_simulator():
    from oacfw_plugins.plants.franka import DEFAULT_LOOP_PRIORITY, FrankaParams, FrankaPlant

    def prio(**kw):
        return FrankaPlant(FrankaParams(robot_ip="127.0.0.1", **kw), RobotModel(),
                           1e-3).loop_priority

    assert prio() == DEFAULT_LOOP_PRIORITY and prio(realtime="ignore") == 0
    assert prio(realtime="ignore", loop_priority=40) == 40 and prio(loop_priority=0) == 0
    with pytest.raises(ParameterError, match="loop_priority"):
        run(_spec("baseline", "127.0.0.1", loop_priority=100))


def test_a_realtime_loop_runs_where_allowed_and_warns_where_refused_on_a_simulator(
        sim, tmp_path):
    args = [sys.executable, "-m", "oacfw", "+controller=baseline", "+scenario=drdo",
            "plant=franka", f"plant.robot_ip={sim.host}", "plant.realtime=ignore",
            "plant.move_speed_scale=0.5", "plant.step_budget_us=200000",
            "plant.loop_priority=50", "plant.loop_nice=-5", "scenario.duration=0.3"]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    prefix, pre = _without_realtime_rights()
    for where, cmd, want in (("allowed", args, _priority_taken(50)),
                             ("refused", prefix + args, 0)):
        proc = subprocess.run([*cmd, f"hydra.run.dir={tmp_path / where}"], env=env,
                              capture_output=True, text=True, timeout=120,
                              preexec_fn=pre if where == "refused" else None)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        tr = RunData.load(tmp_path / where).trace
        assert tr.loop_priority.tolist() == [want]
        out = proc.stdout + proc.stderr
        warned = "ran under the normal scheduler (plant.loop_priority=50 refused" in out
        assert warned == (want == 0), out
        # the nice value applies under the normal scheduler only; refused, it warns too
        base = os.getpriority(os.PRIO_PROCESS, 0)
        assert tr.loop_nice.tolist() == [base], out
        assert ("plant.loop_nice=-5 refused" in out) == (want == 0), out


def test_a_robot_run_whose_loop_may_not_take_its_priority_fails_before_moving(sim, tmp_path):
    """realtime=enforce (a real robot) without real-time rights: one paragraph saying what
    to do, and nothing sent (the simulator has no kernel check to trip first: the loop
    refuses before it connects)."""
    prefix, pre = _without_realtime_rights()
    proc = subprocess.run(
        [*prefix, sys.executable, "-m", "oacfw", "+controller=baseline", "+scenario=drdo",
         "plant=franka", f"plant.robot_ip={sim.host}", "plant.realtime=enforce",
         f"hydra.run.dir={tmp_path}"], env={**os.environ, "PYTHONWARNINGS": "ignore"},
        capture_output=True, text=True, timeout=120, preexec_fn=pre)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert "could not take SCHED_FIFO priority 80" in out and "rtprio" in out, out
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "failed" and result["n_steps"] == 0, result


def test_a_late_controller_step_never_makes_the_loop_miss_a_cycle(sim):
    """The controller stalls for six robot cycles at steps 100 and 200: the loop keeps
    writing every cycle, ramping through the filter towards the last command, the steps
    are counted late, and the next state is the latest (its clock jumped)."""
    from oacfw_plugins.plants.franka import FrankaParams, FrankaPlant
    from oacfw_plugins.scenarios.drdo import DRDO, DRDOParams

    sc = DRDO(DRDOParams())
    # the watchdog (wall clock) well above six cycles of a simulator on a loaded machine
    params = FrankaParams(robot_ip=sim.host, **{**SIM_PLANT, "step_budget_us": 1e6})
    plant = FrankaPlant(params, RobotModel(), 1e-3)
    cmds, ts = [], []
    with Steal() as stolen:
        try:
            plant.reset(sc.initial_configuration(RobotModel()), sc.obstacles(0.0))
            for k in range(300):
                if k in (100, 200):  # stall until the loop has run six more cycles
                    tick = plant._ch.state()[0]
                    while plant._ch.state()[0] < tick + 6:
                        time.sleep(0.0005)
                cmds.append(np.full(7, 0.05 * np.sin(k / 40)))
                ts.append(plant.step(cmds[-1], sc.obstacles(0.0)).t)
        finally:
            plant.close()
    assert plant.close_error is None
    cols = plant.trace_columns(300)
    late, lat = cols["late"], cols["command_latency_cycles"]
    assert_cycles_held(cols["loop_period_ms"], stolen.share)  # the stalls made it miss none
    assert cols["loop_priority"].tolist() == [0]  # a simulator's default: normal scheduler
    assert cols["loop_nice"].tolist() == [_nice_taken(-10)[0]]  # -10 where permitted
    assert_stream_within_limits(cols["stream_qd"], _limits({}))
    written = cols["command_cycle"] >= 0
    at = np.flatnonzero(cols["stream_phase"] == 1)[0] + cols["command_cycle"]
    for stall in (100, 200):
        # late: written six or more cycles after its state (five when the loop missed one
        # in the stall, as below), or replaced by the next step's command before the loop
        # picked it up (published between a cycle's pickup and its tick), never written
        assert late[stall] and (lat[stall] >= 5 or not written[stall]), (stall, lat[stall])
        # through the stall the loop held the last command it had written
        before = max(j for j in range(stall) if written[j])
        after = min(j for j in range(stall, 300) if written[j])
        held = cols["stream_qd"][at[before] + 1:at[after]]
        # six robot cycles, less one the loop may miss on a loaded VM (a gap of 2-3 ms, as
        # assert_cycles_held allows; seen once in CI: 5 rows); a loop that waited for the
        # plant's command would have written none
        assert len(held) >= 4, len(held)
        np.testing.assert_allclose(held, np.tile(cmds[before], (len(held), 1)), atol=1e-12)
    assert ts[100] - ts[99] >= 0.006 - 1e-9 and ts[200] - ts[199] >= 0.006 - 1e-9


def test_a_100_hz_controller_is_interpolated_continuously_at_1_khz(sim, tmp_path):
    """control_rate_hz=100: the loop ramps the target linearly from where it was to each
    new command over ten robot cycles (no staircase), within the limits."""
    spec = {**_spec("flacco", sim.host, duration=1.0), "control_rate_hz": 100.0}
    result = run(spec, tmp_path)
    assert result.status == "completed", result.error
    tr = RunData.load(tmp_path).trace
    assert result.n_steps == len(tr) == 100
    assert_stream_within_limits(tr.stream_qd, _limits({}))
    # each command's first write is where its ramp starts: after the ramp-in, the ramp
    # reaches the command after ten cycles, passing the midpoint after five
    first = np.flatnonzero(tr.stream_phase == 1)[0]  # the first command's first write
    at = first + tr.command_cycle  # the stream index of each command's first write
    cmd = tr.qd_cmd
    checked = 0
    for k in range(20, 99):
        if at[k] - at[k - 1] < 10 or at[k + 1] - at[k] < 10:
            continue  # a late neighbour cut a ramp short
        seg = tr.stream_qd[at[k]:at[k] + 10]
        np.testing.assert_allclose(seg[9], cmd[k], atol=1e-12)
        np.testing.assert_allclose(seg[4], cmd[k - 1] + 0.5 * (cmd[k] - cmd[k - 1]),
                                   atol=1e-12)
        checked += 1
    assert checked >= 10, checked  # (on a loaded machine many ramps are cut by late steps)
    assert np.abs(np.diff(cmd[20:], axis=0)).max() > 1e-4  # the command did change
    # the robot's clock: ten 1 ms cycles per step, never fewer; more when a step was late
    dt = np.diff(tr.t)
    assert np.all(dt >= 0.01 - 1e-9) and abs(dt.min() - 0.01) < 1e-9, dt
    late = tr.late[1:]
    assert np.all(tr.command_latency_cycles[1:][~late] <= 10)  # one period at most


# --- one robot, one episode -------------------------------------------------------------
def _private_env(tmp_path) -> dict:
    """The environment of these tests' oacfw processes: their own lock directory."""
    rt = tmp_path / "runtime"
    rt.mkdir(mode=0o700, exist_ok=True)
    return {**os.environ, "PYTHONWARNINGS": "ignore", "XDG_RUNTIME_DIR": str(rt)}


@pytest.mark.slow
def test_a_parallel_sweep_on_one_robot_runs_its_episodes_one_after_the_other(sim, tmp_path):
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+controller=baseline,flacco", "+scenario=drdo",
         "plant=franka", f"plant.robot_ip={sim.host}", "plant.realtime=ignore",
         "plant.move_speed_scale=0.5", "plant.step_budget_us=200000", "scenario.duration=0.3",
         "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}"],
        capture_output=True, text=True, env=_private_env(tmp_path), timeout=240)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "Plant franka drives exclusive hardware: the 2 jobs of this batch run one at a " \
           "time" in out
    assert out.count("on drdo (franka): completed") == 2, out
    held = sorted(RunData.load(d).trace.robot_held_ns.tolist()
                  for d in sweep.iterdir() if (d / "result.json").exists())
    assert len(held) == 2 and all(0 < a < b for a, b in held)
    assert held[0][1] <= held[1][0], held  # the second took the robot after the first let go


@pytest.mark.parametrize("launcher", ["joblib", "basic"])
def test_every_launcher_is_handed_one_franka_job_at_a_time(tmp_path, launcher):
    host = free_loopback()  # nothing listens: each job fails at once, after its launch
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+controller=baseline,flacco",
         "+scenario=drdo", "plant=franka", f"plant.robot_ip={host}", "plant.realtime=ignore",
         f"hydra/launcher={launcher}", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        capture_output=True, text=True, env=_private_env(tmp_path), timeout=240)
    out = proc.stdout + proc.stderr
    assert "the 2 jobs of this batch run one at a time" in out, out
    assert out.count("connecting failed: libfranka: Connection to FCI refused") == 2, out
    launches = (out.count("is launching 1 jobs") if launcher == "joblib"
                else out.count("Launching 1 jobs locally"))
    assert launches == 2 and "launching 2 jobs" not in out.lower(), out


def test_a_second_process_on_one_robot_is_refused_naming_the_run_that_holds_it(
        sim, tmp_path, monkeypatch):
    env = _private_env(tmp_path)
    monkeypatch.setenv("XDG_RUNTIME_DIR", env["XDG_RUNTIME_DIR"])
    from oacfw_plugins.plants._robot_lock import lock_path

    first_dir = tmp_path / "first"
    first = subprocess.Popen(
        [sys.executable, "-m", "oacfw", "+controller=baseline", "+scenario=drdo",
         "plant=franka", f"plant.robot_ip={sim.host}", "plant.realtime=ignore",
         "plant.move_speed_scale=0.5", "plant.step_budget_us=200000", "scenario.duration=1.5",
         f"hydra.run.dir={first_dir}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        lock = lock_path(sim.host)
        deadline = time.monotonic() + 90
        while not (lock.exists() and lock.read_text()) and first.poll() is None:
            assert time.monotonic() < deadline, "the first run never took the robot"
            time.sleep(0.05)
        second = run(_spec("flacco", sim.host), tmp_path / "second")
        out, _ = first.communicate(timeout=180)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert second.status == "failed" and second.error.phase == "setup"
    assert second.error.type == "RobotInUseError"
    msg = second.error.message
    assert f"Franka robot at {sim.host} is in use by run " in msg and str(first_dir) in msg, msg
    assert f"pid {first.pid}" in msg and "\n" not in msg
    assert first.returncode == 0 and "baseline on drdo (franka): completed" in out, out
    assert lock.read_text() == ""  # released at the end of the first episode


# --- the faults a real network makes (a UDP proxy between the plant and franky-sim) ------
def test_packet_loss_mid_episode_ends_in_libfrankas_error_and_the_next_run_goes_on(
        sim, tmp_path, test_registry):
    proxy = start_proxy(sim.host, free_loopback(), "--drop-on-signal", "-1")
    try:
        SignalsTheProxy.proxy = proxy
        lost = run(_spec("signals_the_proxy", proxy.host, duration=1.0), tmp_path / "lost",
                   registry=test_registry)
        SignalsTheProxy.proxy = None
        after = run(_spec("baseline", proxy.host, duration=0.3), tmp_path / "next")
    finally:
        SignalsTheProxy.proxy = None
        counts = proxy.stop()
    assert lost.status == "failed" and lost.error.type == "RobotError", lost.error
    msg = lost.error.message
    assert msg.startswith(f"Franka robot at {proxy.host}: the episode failed: libfranka: "
                          f"UDP receive: Timeout"), msg
    assert "connection is lost" in msg and "\n" not in msg
    assert lost.error.phase == "episode" and lost.error.step >= 99
    tr = RunData.load(tmp_path / "lost").trace
    assert len(tr) == lost.n_steps >= 99
    assert np.isfinite(tr.qd_sent[:99][~tr.late[:99]]).all()  # every command written
    assert after.status == "completed", after.error  # the sweep's next run goes on
    assert "dropped=0 " not in counts, counts


def test_a_delay_past_libfrankas_timeout_ends_in_its_error_and_a_short_one_is_ridden_through(
        sim, tmp_path):
    """Every state packet delayed: by 1.2 s (past libfranka's UDP receive timeout) the
    first read times out, libfranka's own error in one paragraph, nothing sent; by 20 ms
    the episode completes within the limits, the loop answering the states it gets."""
    runs, dirs = {}, {}
    for delay in ("1200", "20", "20"):
        if runs.get(delay) is not None:
            # on a loaded 2-core VM franky-sim sometimes ends the 20 ms-delayed move to start
            # with an error in its state and never sends libfranka the Move answer it then
            # waits for; the plant reports that stall within seconds, and it is tried once more
            stalled = runs[delay].status == "failed" and "read no robot state" in \
                runs[delay].error.message
            if not stalled:
                continue
        proxy = start_proxy(sim.host, free_loopback(), "--delay-ms", delay)
        dirs[delay] = tmp_path / f"{delay}-{time.monotonic_ns()}"
        try:
            runs[delay] = run(_spec("baseline", proxy.host, duration=0.3), dirs[delay])
        finally:
            counts = proxy.stop()
        assert "delayed=0 " not in counts, counts
    late = runs["1200"]
    assert late.status == "failed" and late.error.type == "RobotError", late.error
    msg = late.error.message
    assert msg.startswith(f"Franka robot at 127.0.0.") and "libfranka: UDP receive: Timeout" \
        in msg and "\n" not in msg, msg
    assert late.n_steps == 0
    short = runs["20"]
    assert short.status == "completed" and short.n_steps == 300, short.error
    assert_stream_within_limits(RunData.load(dirs["20"]).trace.stream_qd, _limits({}))


def _stuck_loop(monkeypatch, tmp_path):
    """A Franka plant whose loop process read three states and then none (a process that
    sleeps in its place), with the stall threshold at 0.5 s."""
    import oacfw_plugins.plants._franka_loop as L
    import oacfw_plugins.plants.franka as franka

    monkeypatch.setattr(franka, "_LOOP_STALL_S", 0.5)
    monkeypatch.setattr(franka, "_LOOP_SILENT_S", 0.2)
    plant = franka.FrankaPlant(franka.FrankaParams(robot_ip="127.0.0.1", **SIM_PLANT),
                               RobotModel(), 1e-3)
    plant._ch, fd = L.Channel.create(str(tmp_path))
    os.close(fd)
    plant._proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    plant._ch.v[L.LOOP_BEAT] = 3.0
    return plant, L


@pytest.mark.parametrize("where", ["the move to the start configuration", "the episode"])
def test_a_loop_stuck_inside_libfranka_is_stopped_within_seconds(monkeypatch, tmp_path, where):
    """The loop's reads beat in the shared page; a loop whose beat stops (a libfranka call
    that never returns) is killed by its PID and reported, in the move to start (not waited
    for until ``move_timeout_s + 60`` s) and in the episode (whose wait for a tick, silent,
    went on for ever)."""
    plant, L = _stuck_loop(monkeypatch, tmp_path)
    t0 = time.monotonic()
    if where == "the episode":
        plant._tick_r, tick_w = os.pipe()
        os.set_blocking(plant._tick_r, False)  # as the plant's own tick pipe
        with pytest.raises(RobotError, match="read no robot state for") as err:
            plant.step(np.zeros(7), None)
        os.close(tick_w)
        message = str(err.value)
    else:
        assert plant._await_ready() is None
        rec = plant._collect()
        assert rec.status == L.FAILED
        message = rec.message
    assert time.monotonic() - t0 < 5.0
    assert plant._proc.returncode == -9
    assert message.startswith("Franka robot at 127.0.0.1: the 1 kHz loop process"), message
    assert f"s in {where} (it was inside a libfranka call" in message, message
    plant._ch.close()


def test_brief_jitter_and_reordering_are_ridden_through_and_counted(sim, tmp_path,
                                                                    test_registry):
    # the jitter starts in the episode (step 100): from the first packet on, on a loaded
    # 2-core VM franky-sim sometimes ended the move to the start configuration with an error
    # in its state and never sent the Move answer libfranka then waits for (2 of 25 runs);
    # the plant reports that stall (the delay test above), but this test is about episodes
    proxy = start_proxy(sim.host, free_loopback(), "--jitter-ms", "3", "--delay-on-signal")
    try:
        SignalsTheProxy.proxy = proxy
        result = run(_spec("signals_the_proxy", proxy.host, duration=0.5), tmp_path,
                     registry=test_registry)
    finally:
        SignalsTheProxy.proxy = None
        counts = proxy.stop()
    assert result.status == "completed", result.error
    assert "delayed=0 " not in counts, counts
    tr = RunData.load(tmp_path).trace
    assert_stream_within_limits(tr.stream_qd, _limits({}))
    # counted: robot cycles whose state reached the loop late or never (the robot's clock
    # advanced more than 1 ms between two reads), and the success rate libfranka reports
    # (franky-sim reports 1: it does not emulate the robot's packet statistics)
    assert (tr.loop_period_ms > 1).sum() > 0
    assert np.all((tr.control_success_rate > 0) & (tr.control_success_rate <= 1))
