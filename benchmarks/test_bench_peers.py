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
least 25x faster than NEO's.  Beside each, the step's library calls alone
(:func:`library_calls`): the peer's step over their time is the largest ratio a step on
these libraries can reach.  ``test_one_step`` times each step alone (pytest-benchmark's
table); ``test_each_pair_controller_interleaved_with_its_peer`` times each controller, its
peer and its library calls in alternating blocks, and its ratios are the ones to read
(``lscpu``'s model beside them).
With ``OACFW_SPEED_DIR`` set, its medians go into docs/speed.md's peer table
(``oacfw.reporting.speed_blocks.PEERS_FILE``).  Skipped when a peer is not installed:
``pip install pin-pink "roboticstoolbox-python>=1.5" qpsolvers quadprog``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import cpu_model, make_step, record_speed
from test_bench_controllers import T, _prepared

from oacfw.reporting.speed_blocks import LIBRARY_CALLS, PEER_GOALS, PEERS_FILE


#: the interleaved comparison: rounds, and calls of each step per round
ROUNDS, CALLS = 150, 20


def pink_step(registry):
    """pink's barrier step on the benchmark's inputs (skips without pin-pink)."""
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

    return step


def neo_step(registry):
    """NEO's step on the benchmark's inputs (skips without robotics-toolbox-python)."""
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
        qd = qpsolvers.solve_qp(Q, c, Ain, bin_, Aeq, beq, lb=lb, ub=ub, solver="quadprog")
        return None if qd is None else qd[:n]  # (qd, delta): the joint velocities

    return step


def oacfw_step(registry, name: str):
    """oacfw controller ``name``'s step on the benchmark's inputs."""
    ctrl, state, obs, ref = _prepared(registry, name, 1)
    return lambda: ctrl.step(state, obs, ref).qd


def library_calls(registry, name: str):
    """The library calls of pair controller ``name``'s step, on its inputs, and nothing
    else: Pinocchio's FK, joint Jacobians, frame placements and EE Jacobian; coal's
    distances of every (obstacle, capsule) pair (``computeDistances`` after the
    placements); PIQP's update + solve of the step's own QP (its H, c, rows and bounds,
    copied from a step of the controller, in a solver of its own with the controller's
    settings).  These are the calls oacfw's step makes, and a step on Pinocchio, coal and
    PIQP (the design card's libraries; PIQP for every QP) needs their like: the arm's
    kinematics, every pair's distance, one solve of a QP with every pair's row.  So their
    time is a floor under such a step (up to a cheaper choice among Pinocchio's
    kinematics calls), and the peer's step over it the largest ratio it can reach."""
    import piqp
    import pinocchio as pin

    ctrl, state, obs, ref = _prepared(registry, name, 1)
    ctrl.step(state, obs, ref)
    robot, pq, qp, ctx = ctrl.robot, ctrl._pq, ctrl.qp, ctrl.ctx
    m = ctx.n_rows
    assert m > 0 and ctx.n_soft == 0, "the step must solve a QP with rows and no slacks"
    J = robot.ee_jacobian(3)
    H, c = J.T @ J + (ctx.mu + ctx.k + ctrl.params.regularization) * np.eye(7), -(ctx.xd @ J)
    G, h, lb, ub = ctx.G[:m].copy(), ctx.h[:m].copy(), ctx.lb.copy(), ctx.ub.copy()
    s = piqp.DenseSolver()
    st = s.settings
    st.eps_abs, st.eps_rel, st.max_iter, st.verbose = qp.eps_abs, 0.0, qp.max_iter, False
    st.eps_duality_gap_abs, st.eps_duality_gap_rel = qp.eps_gap, qp.eps_gap_rel
    st.preconditioner_iter = 0
    H = H.T  # (its F-order view, as oacfw.qp passes it: free, H is symmetric)
    s.setup(H, c, None, None, G, np.full(m, -np.inf), h, lb, ub)
    assert s.solve() == piqp.PIQP_SOLVED
    model, data, ee = robot.model, robot.data, robot.ee_frame
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    gm, gd, pose = pq._gm, pq._gd, pq._poses[0]
    q, p = state.q, obs.position[0]
    x = s.result.x

    def step():
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, ee, lwa)
        pin.updateGeometryPlacements(model, data, gm, gd)
        pose.translation = p
        pin.computeDistances(gm, gd)
        s.update(H, c, None, None, G, None, h, lb, ub)
        s.solve()
        return x

    return step


STEPS = {"pink": pink_step, "neo": neo_step}
#: oacfw controller -> the peer it is compared with (docs/speed.md's peer table)
PEER_OF = {name: peer for name, (peer, _, _) in PEER_GOALS.items()}


@pytest.mark.parametrize("name", ["pink", "neo", "cbf", "velocity_damper",
                                  f"cbf {LIBRARY_CALLS}", f"velocity_damper {LIBRARY_CALLS}"])
def test_one_step(benchmark, registry, name):
    if name.endswith(f" {LIBRARY_CALLS}"):
        step = library_calls(registry, name.split()[0])
    else:
        step = STEPS[name](registry) if name in STEPS else oacfw_step(registry, name)
    benchmark.group = "peers, one step"
    qd = benchmark(step)
    assert qd is not None and np.all(np.isfinite(qd))


@pytest.mark.parametrize("name", list(PEER_OF))
def test_each_pair_controller_interleaved_with_its_peer(benchmark, registry, name):
    """oacfw's step, its peer's and the step's library calls (:func:`library_calls`), in
    alternating blocks of :data:`CALLS` calls over :data:`ROUNDS` rounds, so that all three
    see the same moments of a machine whose speed drifts (timed one after the other, the
    ratio of two medians moved by a factor of 1.6 between runs minutes apart); the medians
    of each call's wall time go into docs/speed.md's peer table."""
    peer, floor = PEER_OF[name], f"{name} {LIBRARY_CALLS}"
    steps = {name: oacfw_step(registry, name), peer: STEPS[peer](registry),
             floor: library_calls(registry, name)}
    for f in steps.values():
        f()  # warm

    def rounds():
        times = {key: [] for key in steps}
        clock = time.perf_counter_ns
        for _ in range(ROUNDS):
            for key, f in steps.items():
                for _ in range(CALLS):
                    t0 = clock()
                    f()
                    times[key].append(clock() - t0)
        return times

    times = benchmark.pedantic(rounds, rounds=1, iterations=1)
    med = {k: float(np.median(v)) * 1e-3 for k, v in times.items()}  # [us]
    benchmark.extra_info.update({f"{k}_median_us": round(v, 1) for k, v in med.items()},
                                ratio=round(med[peer] / med[name], 2), cpu=cpu_model())
    for key, v in med.items():
        record_speed(PEERS_FILE, key, median_us=round(v, 2), drdo_time_s=T,
                     interleaved_with=[k for k in steps if k != key])
    print(f"\n{name} {med[name]:.0f} us, {peer} {med[peer]:.0f} us: "
          f"{med[peer] / med[name]:.2f}x; its library calls {med[floor]:.0f} us: "
          f"{med[peer] / med[floor]:.2f}x at most; {cpu_model()}")
    assert med[floor] < med[name], "the library calls are a part of the step"
