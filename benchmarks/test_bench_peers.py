"""One control step of the peers beside oacfw's pair controllers, in the same run (issue 24).

* pink 4.4 (``pin-pink``): ``solve_ik`` with a position ``FrameTask`` on the tool frame and
  a ``BodySphericalBarrier`` between the tool frame and the obstacle (a frame added to the
  model), PIQP; the step includes ``Configuration.update`` (FK + Jacobians), as pink's
  examples call it each cycle.
* NEO (robotics-toolbox-python 1.5, ``examples/neo.py``): the slack QP over ``(qd,
  delta)``, ``joint_velocity_damper`` rows, ``link_collision_damper`` rows of every link
  against the obstacle, the manipulability gradient ``jacobm``, quadprog through
  ``qpsolvers``; the step includes rtb's FK and Jacobians.
* oacfw's ``cbf`` (the barrier filter, pink's barrier defaults) and ``velocity_damper``
  (NEO's damper), each on the same DRDO inputs as ``test_bench_controllers.py``.

The obstacle is DRDO's at t = 1.4 s (11 cm from the hand), the robot at DRDO's start
configuration.  Goals: ``cbf`` at least 2x faster than pink's step, ``velocity_damper`` at
least 25x faster than NEO's; read the ratio of the medians of one run (``lscpu``'s model
beside them).  Skipped when a peer is not installed: ``pip install pin-pink
"roboticstoolbox-python>=1.5" qpsolvers quadprog``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_step
from test_bench_controllers import T, _prepared


def test_pink_barrier_step(benchmark, registry):
    pink = pytest.importorskip("pink", reason="pin-pink is not installed")
    pytest.importorskip("piqp")
    import pinocchio as pin
    from pink.barriers import BodySphericalBarrier
    from pink.tasks import FrameTask

    _, state, obs, ref = make_step(registry, "cbf", t=T)
    robot = make_step(registry, "baseline", t=T)[0].robot  # (its model: oacfw's Panda)
    model = pin.Model(robot.model)
    model.addFrame(pin.Frame("obstacle", 0, 0, pin.SE3(np.eye(3), obs.position[0]),
                             pin.FrameType.OP_FRAME))
    conf = pink.Configuration(model, model.createData(), state.q)
    task = FrameTask("panda_hand_tcp", position_cost=1.0, orientation_cost=0.0)
    task.set_target(pin.SE3(np.eye(3), ref.position))
    barrier = BodySphericalBarrier(("panda_hand_tcp", "obstacle"),
                                   d_min=0.02 + float(obs.radius[0]), gain=1.0)

    def step():
        conf.update(state.q)
        return pink.solve_ik(conf, [task], 1e-3, solver="piqp", barriers=[barrier])

    benchmark.group = "peers, one step"
    qd = benchmark(step)
    assert np.all(np.isfinite(qd))


def test_neo_step(benchmark, registry):
    rtb = pytest.importorskip("roboticstoolbox", reason="robotics-toolbox-python is not "
                              "installed")
    qpsolvers = pytest.importorskip("qpsolvers")
    pytest.importorskip("quadprog")
    sg = pytest.importorskip("spatialgeometry")
    sm = pytest.importorskip("spatialmath")

    _, state, obs, ref = make_step(registry, "velocity_damper", t=T)
    panda = rtb.models.Panda()
    panda.q = state.q.copy()
    sphere = sg.Sphere(radius=max(float(obs.radius[0]), 1e-3), pose=sm.SE3(*obs.position[0]))
    Tep = sm.SE3.Rt(panda.fkine(panda.q).R, ref.position)
    n = 7
    start, end = panda.link_dict["panda_link1"], panda.link_dict["panda_hand"]

    def step():  # rtb's examples/neo.py, one iteration
        wTe = panda.fkine(panda.q)
        eTep = wTe.inv() * Tep
        et = np.sum(np.abs(eTep.A[:3, -1]))
        Q = np.eye(n + 6)
        Q[:n, :n] *= 0.01
        Q[n:, n:] = (1 / max(et, 1e-6)) * np.eye(6)
        v, _ = rtb.p_servo(wTe, Tep, 0.5, 0.01)
        Aeq = np.c_[panda.jacobe(panda.q), np.eye(6)]
        beq = v.reshape((6,))
        Ain = np.zeros((n + 6, n + 6))
        bin_ = np.zeros(n + 6)
        Ain[:n, :n], bin_[:n] = panda.joint_velocity_damper(panda.q, 0.05, 0.9, n)
        c_Ain, c_bin = panda.link_collision_damper(sphere, panda.q[:n], 0.3, 0.05, 1.0,
                                                   start=start, end=end)
        if c_Ain is not None and c_bin is not None:
            Ain = np.r_[Ain, np.c_[c_Ain, np.zeros((c_Ain.shape[0], 6))]]
            bin_ = np.r_[bin_, c_bin]
        c = np.r_[-panda.jacobm(panda.q).reshape((n,)), np.zeros(6)]
        lb = -np.r_[panda.qdlim[:n], 10 * np.ones(6)]
        ub = np.r_[panda.qdlim[:n], 10 * np.ones(6)]
        return qpsolvers.solve_qp(Q, c, Ain, bin_, Aeq, beq, lb=lb, ub=ub, solver="quadprog")

    benchmark.group = "peers, one step"
    qd = benchmark(step)
    assert qd is not None and np.all(np.isfinite(qd[:n]))


@pytest.mark.parametrize("name", ["cbf", "velocity_damper"])
def test_oacfw_step_beside_the_peers(benchmark, registry, name):
    ctrl, state, obs, ref = _prepared(registry, name, 1)
    benchmark.group = "peers, one step"
    out = benchmark(ctrl.step, state, obs, ref)
    assert np.all(np.isfinite(out.qd))
