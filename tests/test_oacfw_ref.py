"""oacfw's reference OAC: libfranka-admissible commands, continuous control points,
collision-free SRDO/DRDO on the kinematic plant, the main task without obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.robot import JERK_MAX, QDD_MAX, Q_READY, RobotModel
from oacfw.runner import run
from oacfw.trace import Trace
from oacfw.types import Obstacles, RobotState, SolveStatus, TaskReference
from oacfw_plugins.controllers.oacfw_ref import (OacfwRef, OacfwRefParams, motion_bounds,
                                                 pair_terms,
                                                 smoothstep)

DT = 1e-3


@pytest.fixture(scope="module")
def episodes(registry, tmp_path_factory):
    """oacfw_ref on SRDO and DRDO (10 s each, kinematic plant), with traces."""
    out = {}
    for scenario in ("srdo", "drdo"):
        d = tmp_path_factory.mktemp(f"ref_{scenario}")
        r = run({"controller": {"name": "oacfw_ref"}, "scenario": {"name": scenario},
                 "metrics": ["safety", "manipulability"]}, out_dir=d, registry=registry)
        assert r.status == "completed", r.error
        out[scenario] = (r, Trace.load(d / "trace.npz"))
    return out


@pytest.mark.parametrize("scenario", ["srdo", "drdo"])
def test_commands_stay_within_libfrankas_acceleration_and_jerk_limits(episodes, scenario):
    """libfranka's check on a velocity command stream: finite differences at the 1 kHz
    rate (the first against the robot at rest).  Within 0.9 x the limits (its margin)."""
    _, tr = episodes[scenario]
    u = np.vstack([np.zeros((1, 7)), tr.qd_cmd])
    acc = np.diff(u, axis=0) / tr.dt
    jerk = np.diff(np.vstack([np.zeros((1, 7)), acc]), axis=0) / tr.dt
    assert np.all(np.abs(acc) <= 0.9 * QDD_MAX * (1 + 1e-9) + 1e-9)
    assert np.all(np.abs(jerk) <= 0.9 * JERK_MAX * (1 + 1e-9) + 1e-6)
    assert np.abs(acc).max() > 0.1  # it does accelerate
    if scenario == "drdo":  # and the box does bind somewhere: jerk at its limit
        assert np.any(np.abs(jerk) > 0.5 * JERK_MAX)


@pytest.mark.parametrize("scenario", ["srdo", "drdo"])
def test_no_control_point_ever_jumps(episodes, scenario):
    r, tr = episodes[scenario]
    assert np.all(tr.cp_link == tr.cp_link[0]) and np.all(tr.cp_link >= 1)  # fixed bodies
    step = np.linalg.norm(np.diff(tr.cp_pos, axis=0), axis=-1).max()
    assert step < 2.0 * tr.dt  # [m] per step: no point moves faster than 2 m/s
    assert r.metrics["cp_switches"] == 0 and r.metrics["manip_jumps"] == 0
    assert tr.cp_active.any()  # the avoidance acted


@pytest.mark.parametrize("scenario", ["srdo", "drdo"])
def test_collision_free_on_the_kinematic_plant(episodes, scenario):
    r, tr = episodes[scenario]
    assert r.metrics["collision_steps"] == 0 and r.metrics["self_collision_steps"] == 0
    assert tr.clearance.min() > 0.05
    # the hard rows may be unmeetable inside the acceleration box at a few steps: then they
    # become heavy soft rows (status FALLBACK, docs/controllers.md), never the safe stop.
    # How many depends on rounding: none on an Intel Xeon, 4 of 10^4 at t = 9.64-9.68 s of
    # DRDO on an AMD EPYC (PIQP reported the hard QP infeasible there)
    assert set(np.unique(tr.status)) <= {SolveStatus.SOLVED, SolveStatus.FALLBACK}
    assert r.qp_fallbacks <= 1e-3 * len(tr)


def test_without_obstacles_it_is_the_main_task(registry, tmp_path):
    """DRDO without its obstacle: the circle's smooth reference never reaches the motion
    limits, so every command equals the baseline's."""
    qd = {}
    for name in ("baseline", "oacfw_ref"):
        r = run({"controller": {"name": name},
                 "scenario": {"name": "drdo", "params": {"obstacle_enabled": False, "duration": 3.0}},
                 "metrics": ["safety"]}, out_dir=tmp_path / name, registry=registry)
        assert r.status == "completed"
        qd[name] = Trace.load(tmp_path / name / "trace.npz")
    base, ref = qd["baseline"], qd["oacfw_ref"]
    assert np.abs(base.qd_cmd).max() > 0.1
    # the same task motion; the 4-dim null space (weight mu + 1e-6 only) is where the
    # solver tolerance shows, and the closed loop lets it drift apart slowly
    np.testing.assert_allclose(ref.ee_pos, base.ee_pos, atol=1e-6)
    np.testing.assert_allclose(ref.qd_cmd, base.qd_cmd, atol=5e-3)


def test_a_jump_in_the_reference_is_followed_within_the_acceleration_limit():
    ctrl = OacfwRef(OacfwRefParams(), RobotModel(), DT)
    robot = RobotModel()
    q = Q_READY.copy()
    robot.update(q)
    ref = TaskReference(robot.ee_position() + [0.2, 0.0, 0.0], np.eye(3), np.zeros(3),
                        np.zeros(3))
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, Obstacles.empty())
    prev_u, prev_a = np.zeros(7), np.zeros(7)
    for k in range(200):
        u = ctrl.step(state, Obstacles.empty(), ref).qd
        a = (u - prev_u) / DT
        assert np.all(np.abs(a) <= 0.9 * QDD_MAX + 1e-9)
        assert np.all(np.abs(a - prev_a) / DT <= 0.9 * JERK_MAX * (1 + 1e-9))
        prev_u, prev_a = u.copy(), a
        q = q + u * DT
        state = RobotState((k + 1) * DT, q.copy(), u.copy())
    robot.update(q)
    assert np.linalg.norm(robot.ee_jacobian(3) @ u) > 0.3  # it got going: ~0.5 m/s wanted


def test_a_point_that_cannot_move_along_its_normal_gets_no_row(monkeypatch):
    """Obstacle straight above the shoulder, upper arm tilted back: link 2's top cannot
    move vertically (reach 0), nor can link 1's capsule.  Neither gets a row (hard or soft);
    the pairs that can comply do (all of them: the rows that cannot act at rest, inside the
    narrow acceleration box, are kept in the QP here)."""
    monkeypatch.setattr(OacfwRef, "prune", False)
    robot = RobotModel()
    q = Q_READY.copy()
    q[1] = -1.5
    ctrl = OacfwRef(OacfwRefParams(), RobotModel(), DT)
    obs = Obstacles(np.array([[0.0, 0.0, 0.333 + 0.09 + 0.08]]), np.full((1, 3), np.nan),
                    np.zeros(1), np.ones(1, bool))
    robot.update(q)
    ref = TaskReference(robot.ee_position().copy(), np.eye(3), np.zeros(3), np.zeros(3))
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    out = ctrl.step(state, obs, ref)
    t = ctrl.terms
    near = t.distance < 0.2
    low = near & (t.reach < 0.02)
    assert np.any(low & (t.link == 2)) and np.all(t.reach[near & (t.link <= 2)] < 0.02)
    active = out.diagnostics.control_points.active[t.slot]
    assert not active[low].any()
    np.testing.assert_array_equal(active, near & (t.reach >= 0.02))
    assert ctrl.ctx.n_rows == int(np.count_nonzero(near & (t.reach >= 0.02)))
    assert np.all(np.linalg.norm(ctrl.ctx.G[:ctrl.ctx.n_rows], axis=1) >= 0.02)
    assert out.diagnostics.status.name == "SOLVED"


def test_smoothstep_blends_continuously():
    x = np.linspace(-0.5, 1.5, 20001)
    s = np.array([smoothstep(v) for v in x.tolist()])
    np.testing.assert_array_equal(s, _smoothstep(x))  # numpy's clip, to the bit
    assert s[0] == 0.0 and s[-1] == 1.0 and smoothstep(0.5) == 0.5 and smoothstep(-0.0) == 0.0
    assert np.all(np.diff(s) >= 0) and np.abs(np.diff(s)).max() < 1.5 * (x[1] - x[0]) * 1.001
    slope = np.diff(s) / np.diff(x)
    assert abs(slope[0]) < 1e-12 and abs(slope[-1]) < 1e-12  # C1 at both ends


def _motion_box_numpy(u, a, q, dt, A, Jm, V, b, q_lower, q_upper):
    """R4's formulas on 7-vectors (the class docstring's), as they were written first."""
    j_lo, j_hi = np.maximum(-A, a - Jm * dt), np.minimum(A, a + Jm * dt)
    vb_hi = np.sqrt(2.0 * b * np.maximum(q_upper - q - 1e-3, 0.0))
    vb_lo = np.sqrt(2.0 * b * np.maximum(q - q_lower - 1e-3, 0.0))
    fall_hi = np.minimum(b * np.maximum(u, 0.0) / np.maximum(vb_hi, 1e-9), A)
    fall_lo = np.minimum(b * np.maximum(-u, 0.0) / np.maximum(vb_lo, 1e-9), A)
    c_hi = np.minimum(np.sqrt(2.0 * Jm * np.maximum(V - u, 0.0)),
                      np.sqrt(2.0 * Jm * np.maximum(vb_hi - u, 0.0)) - fall_hi)
    c_lo = np.maximum(-np.sqrt(2.0 * Jm * np.maximum(V + u, 0.0)),
                      -np.sqrt(2.0 * Jm * np.maximum(vb_lo + u, 0.0)) + fall_lo)
    a_hi = np.clip(c_hi, j_lo, j_hi)
    a_lo = np.clip(c_lo, j_lo, a_hi)
    return u + a_lo * dt, u + a_hi * dt


def test_motion_bounds_per_joint_equal_the_vector_formulas_to_the_bit(rng):
    robot = RobotModel()
    ctrl = OacfwRef(OacfwRefParams(), robot, DT)
    A, Jm, V, b = ctrl._A, ctrl._Jm, ctrl._V, ctrl._brake
    for _ in range(300):
        # near and far from the position limits, at and beyond the velocity ceiling
        q = rng.uniform(robot.q_lower - 0.01, robot.q_upper + 0.01)
        u = rng.uniform(-1.1, 1.1, 7) * robot.qd_max
        a = rng.uniform(-1.2, 1.2, 7) * A
        want = _motion_box_numpy(u, a, q, DT, A, Jm, V, b, robot.q_lower, robot.q_upper)
        got = np.array([motion_bounds(*x, DT, *lim) for x, lim in
                        zip(zip(u.tolist(), a.tolist(), q.tolist()), ctrl._limits)]).T
        np.testing.assert_array_equal(got, np.array(want))


def test_rows_left_out_of_the_qp_change_no_command(registry):
    """The rows oacfw_ref leaves out (box-redundant) are rows that cannot act: through
    DRDO's closest approach, a controller that keeps every row in its QP, given the same
    inputs and previous command at each step, commands the same joint velocities to the
    solver's tolerance: 1e-4 rad/s, what ``oacfw/model/qp.py`` guarantees of the interior
    point's answer against the exact minimiser along the task's null space (seen: 1.9e-5
    rad/s at the worst of the 400 steps)."""
    class KeepsEveryRow(OacfwRef):
        prune = False

    sc_cls = registry.get("scenario", "drdo").cls
    sc = sc_cls(sc_cls.Params())
    q, qd = sc.initial_configuration(RobotModel()), np.zeros(7)
    pruned = OacfwRef(OacfwRefParams(), RobotModel(), DT)
    full = KeepsEveryRow(OacfwRefParams(), RobotModel(), DT)
    for c in (pruned, full):
        c.reset(RobotState(1.2, q, qd), sc.obstacles(1.2))
    rows, rows_full, worst = 0, 0, 0.0
    for k in range(400):  # t = 1.2-1.6 s: the obstacle passes the hand
        t = 1.2 + k * DT
        full._u, full._a = pruned._u.copy(), pruned._a.copy()  # the same previous command
        state, obs, ref = RobotState(t, q.copy(), qd), sc.obstacles(t), sc.reference(t)
        a, b = pruned.step(state, obs, ref), full.step(state, obs, ref)
        assert a.diagnostics.status is b.diagnostics.status is SolveStatus.SOLVED
        rows += a.diagnostics.n_rows
        rows_full += b.diagnostics.n_rows
        worst = max(worst, float(np.abs(a.qd - b.qd).max()))
        qd = a.qd
        q = q + qd * DT
    assert rows < rows_full / 2  # most rows were left out
    assert worst < 1e-4, worst


def test_the_soft_rows_qp_is_solved_to_its_exact_minimiser_in_few_iterations(registry):
    """The QP with slacks (R3's rows, over ``(qd, s)``) along 0.4 s of DRDO where they act: every
    answer is within 1e-6 rad/s of the exact KKT point of the same problem
    (``tests/kkt_reference.py``, numpy, independent of PIQP), in at most 18 interior-point
    iterations, 12 at the median.  With a finite upper bound on the slacks (1e3 m/s,
    before) and a relative duality gap of 1e-12 the same problems took 19-22 iterations,
    up to 3.3e-4 rad/s off."""
    from kkt_reference import exact_qp, seed_from_multipliers

    solved = []

    class Records(OacfwRef):
        def solve_soft(self, H, c, m):
            sol = super().solve_soft(H, c, m)
            x = sol.x.copy()  # (a view of the solver's result, which the next solve reuses)
            k = self.ctx.n_soft
            qp, Ha, ca, lo, hi = self._soft[k]
            n = m + k
            full = qp.solve(Ha, ca, lo, hi, n)  # the same problem again: its multipliers
            seed = seed_from_multipliers(full.z_upper, full.z_lower, full.z_rows)
            exact = exact_qp(Ha.copy(), ca.copy(), lo.copy(), hi.copy(), qp.G[:n].copy(),
                             qp.h[:n].copy(), seed)
            solved.append((x, sol.iterations, exact, lo[:7].copy(), hi[:7].copy()))
            return sol

    T0 = 4.0  # [s] R3's rows act from t ~ 3.5 s to 9 s of DRDO
    sc_cls = registry.get("scenario", "drdo").cls
    sc = sc_cls(sc_cls.Params())
    q, qd = sc.initial_configuration(RobotModel()), np.zeros(7)
    ctrl = Records(OacfwRefParams(), RobotModel(), DT)
    ctrl.reset(RobotState(T0, q, qd), sc.obstacles(T0))
    for k in range(400):
        t = T0 + k * DT
        out = ctrl.step(RobotState(t, q.copy(), qd), sc.obstacles(t), sc.reference(t))
        assert out.diagnostics.status is SolveStatus.SOLVED
        qd = out.qd
        q = q + qd * DT
    assert len(solved) > 50  # R3 acts on many of these steps
    its = [s[1] for s in solved]
    worst = 0.0
    for x, _, exact, lb, ub in solved:
        assert exact is not None
        worst = max(worst, float(np.abs(np.clip(x, lb, ub) - exact[:7]).max()))
    assert worst < 1e-6, worst  # (seen here: 1.6e-8)
    # (seen here: 15 and 9; the old settings: 21 and 19-20)
    assert max(its) <= 18 and np.median(its) <= 12, (np.median(its), max(its))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """S of :func:`smoothstep` on arrays (numpy)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _vector_terms(d, r, along, p):
    """R2 and R3 of every pair as the vector formulas of :class:`OacfwRef` (numpy)."""
    beta = _smoothstep((p.d_avoid - d) / (p.d_avoid - p.d_full))
    chi = _smoothstep((r - p.reach_min) / (p.reach_full - p.reach_min))
    w = p.weight * beta * chi
    capable = np.minimum(1.0, p.qd_budget * r / p.v_retreat) if p.v_retreat else 0.0 * r
    v = capable * p.v_retreat * np.minimum(1.0, (p.d_hold - d) / (p.d_hold - p.d_full))
    return w, along - v, p.gamma * (d - p.d_safe) + along, (d < p.d_hard) & (r >= p.reach_min)


@pytest.mark.parametrize("params", [{}, {"v_retreat": 0.0}, {"d_hard": 0.3, "d_full": 0.0}])
def test_pair_terms_equal_the_vector_formulas_to_the_bit(rng, params):
    p = OacfwRefParams(**params)
    ctrl = OacfwRef(p, RobotModel(), DT)
    # inside, at and beyond each breakpoint of the blends and of the retreat demand
    d = np.r_[rng.uniform(-0.05, 0.35, 4000), p.d_avoid, p.d_full, p.d_hold, p.d_hard, 0.0]
    r = np.r_[rng.uniform(0.0, 0.3, 4000), p.reach_min, p.reach_full, 0.0, 0.05, 1.0]
    along = np.r_[rng.uniform(-1.0, 1.0, 4000), 0.0, -0.0, 0.3, -0.3, 0.0]
    want = _vector_terms(d, r, along, p)
    got = [pair_terms(a, b, c, ctrl._terms) for a, b, c in zip(d.tolist(), r.tolist(),
                                                                along.tolist())]
    for k, column in enumerate(zip(*got)):
        np.testing.assert_array_equal(np.array(column), want[k])
        if k < 3:  # signed zeros too
            assert (np.signbit(np.array(column)) == np.signbit(want[k])).all()


@pytest.mark.parametrize("scenario,steps,params", [
    ("drdo", 5000, {}), ("crossing", 2500, {}),
    ("drdo", 2500, {"gamma": 0.1, "d_hard": 0.4, "d_avoid": 0.3})])  # hard rows in the QP
def test_the_terms_of_the_near_pairs_alone_give_the_same_commands(registry, scenario, steps,
                                                                  params):
    """oacfw_ref computes R2 and R3 in floats for its pairs within ``row_cut`` only; a
    controller computing them with the vector formulas on every pair (the code before)
    gives the same commands, rows, statuses and diagnostics to the bit, through steps where
    both kinds of rows act."""
    from lockstep import lockstep
    from oacfw.qp import box_max, box_redundant

    class EveryPairInNumpy(OacfwRef):
        def avoid(self, ctx):
            p = self.params
            ctx.bounds[:] = self.motion_box(ctx.state.q, ctx.lb.tolist(), ctx.ub.tolist())
            if self._self is not None:
                self.self_rows(ctx)
            t = self.row_pairs(ctx)
            if t is None:
                return
            w, h_soft, b_hard, hard = _vector_terms(t.distance, t.reach, t.along, p)
            soft = w > 0.0
            act = soft | hard
            self.mark(ctx, t, act, np.where(soft, -h_soft, -b_hard)[act])
            self.seen[2] += int(hard.any())
            top = box_max(t.row, ctx.lb, ctx.ub)
            hard &= ~box_redundant(top, b_hard)
            soft &= ~box_redundant(top, h_soft)
            ctx.add_rows(t.row[hard], b_hard[hard])
            ctx.add_soft_rows(t.row[soft], h_soft[soft], w[soft])
            self.seen[0] += int(hard.any())
            self.seen[1] += int(soft.any())

    sc_cls = registry.get("scenario", scenario).cls
    sc = sc_cls(sc_cls.Params())
    if hasattr(sc, "reset"):  # a family: its instance of seed 0
        sc.reset(np.random.default_rng(0))
    p = OacfwRefParams(**params)
    ref = EveryPairInNumpy(p, RobotModel(), DT)
    ref.seen = [0, 0, 0]  # steps with hard rows in the QP, soft rows, hard rows at all
    for _ in lockstep(ref, OacfwRef(p, RobotModel(), DT), sc, steps):
        pass
    # the defaults: soft rows in the QP (hard ones all box-redundant); the tight barrier:
    # hard rows in the QP
    assert (ref.seen[0] if params else ref.seen[1]) > 0 and ref.seen[2] > 0, ref.seen
