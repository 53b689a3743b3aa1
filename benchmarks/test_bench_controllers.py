"""Speed of one control step of Flacco, Ding and Escobedo -- and of the velocity damper, the
CBF filter and oacfw_ref (issue 13) --, with 1 and 5 obstacles, and the
floor under it measured in the same run (robot update + EE Jacobian; PIQP update + solve of
a 7-variable QP with as many rows as the controller uses).

Target (issue 3, this 2-core machine), one obstacle: median <= 75 us, p99 <= 200 us.
Run: ``python -m pytest benchmarks/test_bench_controllers.py --benchmark-enable -q``; the
table shows medians, each step benchmark's 99th percentile [us] is stored in its
``extra_info["p99_us"]`` (``--benchmark-json``).

The step is measured in DRDO at t = 1.4 s with the robot at its start configuration: the
obstacle is 11 cm from the hand, so every controller's avoidance is active (Ding's and
Escobedo's rows, Flacco's tightened bounds); with 5 obstacles the extra four sit on a 10 cm
ring around it (3-11 cm from the robot).  Every benchmarked step solves its QP at the first
attempt (asserted), so no fallback path is timed; oacfw_ref, whose bounds depend on its
previous command, is first stepped on the same inputs until it does (a steady command).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_step

from oacfw.qp import QP
from oacfw.robot import RobotModel
from oacfw.types import Obstacles

OACS = ("flacco", "ding", "escobedo", "velocity_damper", "cbf", "oacfw_ref")
T = 1.4  # [s] DRDO time of the benchmarked inputs


def _five(obs: Obstacles) -> Obstacles:
    c = obs.position[0]
    ring = [c] + [c + 0.1 * np.array([np.cos(a), np.sin(a), 0.3]) for a in
                  np.linspace(0, 2 * np.pi, 4, endpoint=False)]
    n = len(ring)
    return Obstacles(np.array(ring), np.repeat(obs.velocity, n, 0), np.zeros(n), np.ones(n, bool))


def _prepared(registry, name, n_obstacles, gap=None):
    ctrl, state, obs, ref = make_step(registry, name, t=T)
    if n_obstacles == 5:
        obs = _five(obs)
        ctrl.reset(state, obs)
    if gap is not None:  # before the first solve: the workspaces are set up with it
        ctrl.qp.eps_gap = gap
    out = ctrl.step(state, obs, ref)  # warm up (first PIQP setup)
    for _ in range(1000):  # oacfw_ref: its acceleration box opens from the previous command;
        if out.diagnostics.status.name == "SOLVED":  # the same inputs converge to a steady
            break  # command (the others are SOLVED at once)
        out = ctrl.step(state, obs, ref)
    cp = out.diagnostics.control_points
    assert out.diagnostics.n_rows > 0 or cp.active.any(), "avoidance must be active"
    assert out.diagnostics.status.name == "SOLVED"
    return ctrl, state, obs, ref


def _record_p99(benchmark) -> None:
    """Store the 99th percentile of the timed rounds [us] (nothing when benchmarks are off)."""
    stats = getattr(getattr(benchmark, "stats", None), "stats", None)
    if stats is not None and stats.data:  # per-call durations [s]
        benchmark.extra_info["p99_us"] = round(float(np.percentile(stats.data, 99)) * 1e6, 1)


@pytest.mark.parametrize("n_obstacles", [1, 5])
@pytest.mark.parametrize("name", OACS)
def test_controller_step(benchmark, registry, name, n_obstacles):
    ctrl, state, obs, ref = _prepared(registry, name, n_obstacles)
    benchmark.group = f"controller step, {n_obstacles} obstacle(s)"
    benchmark.extra_info["n_rows"] = int(ctrl.diagnostics.n_rows)
    out = benchmark(ctrl.step, state, obs, ref)
    _record_p99(benchmark)
    assert np.all(np.isfinite(out.qd))


@pytest.mark.parametrize("name", OACS)
def test_controller_step_with_piqps_default_duality_gap(benchmark, registry, name):
    """The same step with PIQP's default eps_duality_gap_abs (1e-8, before issue 14): what
    the exact null-space answer costs (docs/fidelity.md, item 10)."""
    ctrl, state, obs, ref = _prepared(registry, name, 1, gap=1e-8)
    benchmark.group = "controller step, 1 obstacle(s)"
    out = benchmark(ctrl.step, state, obs, ref)
    assert np.all(np.isfinite(out.qd))


@pytest.mark.parametrize("n_obstacles", [1, 5])
def test_baseline_step_same_inputs(benchmark, registry, n_obstacles):
    ctrl, state, obs, ref = make_step(registry, "baseline", t=T)
    if n_obstacles == 5:
        obs = _five(obs)
        ctrl.reset(state, obs)
    ctrl.step(state, obs, ref)
    benchmark.group = f"controller step, {n_obstacles} obstacle(s)"
    benchmark(ctrl.step, state, obs, ref)
    _record_p99(benchmark)


def test_floor_robot_update_and_ee_jacobian(benchmark, registry):
    _, state, _, _ = make_step(registry, "baseline")
    robot = RobotModel()
    benchmark.group = "floor"

    def update():
        robot.update(state.q)
        return robot.ee_jacobian(3)

    benchmark(update)


@pytest.mark.parametrize("rows", [0, 2, 6])
def test_floor_qp_update_and_solve(benchmark, registry, rows):
    """PIQP update + solve with ``rows`` active-ish rows (Ding uses N + 1, Escobedo N)."""
    ctrl, state, obs, ref = make_step(registry, "baseline")
    ctrl.step(state, obs, ref)
    J, xd = ctrl.ctx.J, ctrl.ctx.xd
    H = J.T @ J + 1e-6 * np.eye(7)
    c = -(xd @ J)
    qp = QP(7, rows)
    rng = np.random.default_rng(0)
    G = rng.normal(size=(rows, 7)) * 0.3
    h = np.full(rows, -0.01)  # all rows want a small retreat: they bind
    lb, ub = ctrl.ctx.lb.copy(), ctrl.ctx.ub.copy()
    sol = qp.solve_rows(H, c, lb, ub, G if rows else None, h if rows else None)
    assert sol.status.name == "SOLVED"
    benchmark.group = "floor"

    def solve():
        if rows:
            qp.G[:rows] = G
            qp.h[:rows] = h
        return qp.solve(H, c, lb, ub, rows)

    benchmark(solve)
