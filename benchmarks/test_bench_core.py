"""Speed of the core: baseline step, plant step, robot model update, a whole episode.

Targets (issue 2, this 2-core machine): baseline step median <= 50 us; a 10 s DRDO episode
(10 000 steps) <= 1 s excluding process start-up.
"""

from __future__ import annotations

import numpy as np
from conftest import floor_step, make_step

from oacfw.distance import DistanceQuery
from oacfw.robot import Q_READY, RobotModel
from oacfw.runner import run
from oacfw.types import Obstacles


def test_baseline_step(benchmark, registry):
    ctrl, state, obs, ref = make_step(registry, "baseline")
    out = benchmark(ctrl.step, state, obs, ref)
    assert np.all(np.isfinite(out.qd))


def test_kinematic_plant_step(benchmark, registry):
    cls = registry.get("plant", "kinematic").cls
    plant = cls(cls.Params(), RobotModel(), 1e-3)
    plant.reset(Q_READY, Obstacles.empty())
    cmd = np.full(7, 1e-3)
    benchmark(plant.step, cmd, Obstacles.empty())


def test_robot_model_update_fk_jacobians_distances(benchmark):
    robot = RobotModel()
    query = DistanceQuery(robot, 1, include_base=False)
    pos, radius = np.array([[0.45, -0.2, 0.45]]), np.zeros(1)

    def update():
        robot.update(Q_READY)
        robot.ee_jacobian(3)
        return query.compute(pos, radius)

    benchmark(update)


def test_qp_floor_piqp_update_and_solve(benchmark, registry):
    """The floor under any QP controller step: PIQP on the baseline's problem."""
    ctrl, state, obs, ref = make_step(registry, "baseline")
    ctrl.step(state, obs, ref)
    J = ctrl.ctx.J
    H = J.T @ J + 1e-6 * np.eye(7)
    c = -(ctrl.ctx.xd @ J)
    benchmark(ctrl.qp.solve, H, c, ctrl.ctx.lb, ctrl.ctx.ub, 0)


def test_floor_bare_eq1_eq3_step(benchmark, registry):
    """The least a Python QP step can do: the floor under the baseline step.

    Pinocchio FK + EE Jacobian, eq. (3)'s xd, H and c, one PIQP update + solve (workspace
    reused, the settings of oacfw.qp), the solution clipped to the bounds -- and nothing
    else: no eq. (2) bounds (held fixed), no eq. (11) damping, no diagnostics, no status
    handling.  If this alone exceeds a step target, that target is out of reach for any
    controller written in Python on Pinocchio and PIQP on this machine.
    """
    bare_step, (ctrl, state, obs, ref) = floor_step(registry)
    qd = benchmark(bare_step)
    np.testing.assert_allclose(qd, ctrl.step(state, obs, ref).qd, atol=1e-6)


def test_drdo_episode_10s(benchmark, registry):
    spec = {"controller": {"name": "baseline"}, "scenario": {"name": "drdo"}, "metrics": [],
            "save_trace": False}
    result = benchmark.pedantic(run, args=(spec,), kwargs={"registry": registry}, rounds=3,
                                iterations=1)
    assert result.status == "completed" and result.n_steps == 10_000
