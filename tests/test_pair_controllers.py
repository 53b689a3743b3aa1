"""The velocity damper and the CBF filter: rows against finite differences of coal's
distance, the property that defines each in closed loop, and NEO's slack formulation."""

from __future__ import annotations

import numpy as np
import piqp
import pytest
from lockstep import lockstep

from oacfw.distance import DistanceQuery, pair_points
from oacfw.robot import Q_READY, RobotModel
from oacfw.runner import run
from oacfw.trace import Trace
from oacfw.types import Obstacles, RobotState, SolveStatus, TaskReference
from oacfw_plugins.controllers._pairs import pair_rows
from oacfw_plugins.controllers.cbf import CBF, CBFParams
from oacfw_plugins.controllers.oacfw_ref import OacfwRef
from oacfw_plugins.controllers.velocity_damper import VelocityDamper, VelocityDamperParams

DT = 1e-3


def _obstacles(pos, radius=None, vel=None) -> Obstacles:
    pos = np.atleast_2d(np.asarray(pos, float))
    n = len(pos)
    vel = np.full((n, 3), np.nan) if vel is None else np.asarray(vel, float).reshape(n, 3)
    return Obstacles(pos, vel, np.zeros(n) if radius is None else np.asarray(radius, float),
                     np.ones(n, bool))


def _pair_distances(robot, query, q, obs) -> np.ndarray:
    """Every (obstacle, capsule) distance at ``q``, flattened (P,) [m]: coal, independently."""
    robot.update(q)
    return pair_points(query, obs.position, obs.radius.tolist(),
                       list(range(obs.count))).distance.reshape(-1)


def test_pair_rows_equal_each_points_own_jacobian(rng):
    robot = RobotModel()
    for _ in range(10):
        robot.update(rng.uniform(robot.q_lower, robot.q_upper))
        link = rng.integers(1, 8, 6)
        pts = np.array([robot.point_on_link(int(j), rng.normal(0, 0.1, 3)) for j in link])
        nrm = rng.normal(size=(6, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        rows = pair_rows(robot.data.J, link, pts, nrm)
        for k, j in enumerate(link):
            np.testing.assert_allclose(rows[k], nrm[k] @ robot.point_jacobian(int(j), pts[k]),
                                       atol=1e-12)


@pytest.mark.parametrize("cls,params", [(VelocityDamper, VelocityDamperParams(d_i=0.6)),
                                        (CBF, CBFParams())])
def test_rows_are_minus_the_finite_difference_gradient_of_coals_distance(cls, params, rng):
    """Each row in the QP is ``-dd/dq`` (= ``-dh/dq`` of the CBF) of its pair, checked against
    central differences of coal's capsule-sphere distance; the bounds follow their formula."""
    ctrl = cls(params, RobotModel(), DT)
    fd_robot = RobotModel()
    checked = 0
    for _ in range(8):
        q = rng.uniform(fd_robot.q_lower + 0.2, fd_robot.q_upper - 0.2)
        fd_robot.update(q)
        centres = [fd_robot.joint_origin(int(j)) + rng.uniform(0.15, 0.35) * v / np.linalg.norm(v)
                   for j, v in zip(rng.choice(np.arange(3, 8), 2, replace=False),
                                   rng.normal(size=(2, 3)))]
        obs = _obstacles(centres, radius=rng.uniform(0.0, 0.05, 2))
        fd_robot.update(q)
        ref = TaskReference(fd_robot.ee_position().copy(), np.eye(3), np.zeros(3), np.zeros(3))
        state = RobotState(0.0, q.copy(), np.zeros(7))
        ctrl.reset(state, obs)
        ctrl.step(state, obs, ref)
        t = ctrl.terms
        query = DistanceQuery(fd_robot, 2, include_base=False)
        eps = 1e-6
        fd = np.array([(_pair_distances(fd_robot, query, q + eps * e, obs)
                        - _pair_distances(fd_robot, query, q - eps * e, obs)) / (2 * eps)
                       for e in np.eye(7)]).T  # (P, 7)
        np.testing.assert_allclose(t.distance, _pair_distances(fd_robot, query, q, obs),
                                   atol=1e-12)
        np.testing.assert_allclose(-t.row, fd, atol=2e-6)
        m = ctrl.ctx.n_rows
        G, h = ctrl.ctx.G[:m], ctrl.ctx.h[:m]
        slots = np.array(ctrl._row_slot)
        np.testing.assert_array_equal(G, t.row[slots])
        d = t.distance[slots]
        if cls is CBF:
            np.testing.assert_allclose(h, 1.0 * (d - 0.02), atol=1e-12)
        else:
            np.testing.assert_allclose(h, 1.0 * (d - 0.05) / (0.6 - 0.05), atol=1e-12)
            assert np.all(d < 0.6)
        checked += m
    assert checked > 20


def _approach(ctrl, steps=1500):
    """Drive the EE through an obstacle 0.3 m ahead; check every pair at every step with an
    independent coal query and the points' own Jacobians.  Returns (d, approach) (T, P)."""
    robot = RobotModel()
    q = Q_READY.copy()
    robot.update(q)
    ee0 = robot.ee_position().copy()
    obs = _obstacles(ee0 + [0.3, 0.0, 0.0], radius=[0.02])
    query = DistanceQuery(robot, 1, include_base=False)
    state = RobotState(0.0, q.copy(), np.zeros(7))
    ctrl.reset(state, obs)
    ds, app = [], []
    for k in range(steps):
        ref = TaskReference(ee0 + [0.5, 0.0, 0.0], np.eye(3), np.array([0.3, 0.0, 0.0]),
                            np.zeros(3))
        out = ctrl.step(state, obs, ref)
        assert out.diagnostics.status is SolveStatus.SOLVED
        robot.update(q)
        pp = pair_points(query, obs.position, [0.02], [0])
        rows = np.array([n @ robot.point_jacobian(int(j), p) for j, p, n in
                         zip(pp.link, pp.point[0], pp.normal[0])])
        ds.append(pp.distance[0])
        app.append(rows @ out.qd)
        q = q + out.qd * DT
        state = RobotState((k + 1) * DT, q.copy(), out.qd.copy())
    return np.array(ds), np.array(app)


def test_damper_bounds_the_approach_velocity_of_every_links_closest_point():
    d, approach = _approach(VelocityDamper(VelocityDamperParams(), RobotModel(), DT))
    bound = 1.0 * (d - 0.05) / (0.3 - 0.05)
    inside = d < 0.3
    assert inside.sum() > 1000  # many (step, pair) samples within d_i
    assert np.all(approach[inside] <= bound[inside] + 1e-6)
    assert np.any(np.isclose(approach[inside], bound[inside], atol=1e-4))  # it binds
    assert d.min() > 0.05 - 1e-3  # the damper's stopping distance holds


def test_cbf_keeps_h_dot_above_minus_gamma_h_while_an_obstacle_approaches(tmp_path):
    """DRDO (the obstacle moves at 0.15 m/s): along the recorded run, every pair's
    h = d - d_safe, differenced over one step, satisfies h_dot >= -gamma h up to the
    first-order discretisation; and the barrier does bind (the test can fail)."""
    r = run({"controller": {"name": "cbf", "params": {"gamma": 5.0}},
             "scenario": {"name": "drdo"}, "metrics": ["safety"]}, out_dir=tmp_path)
    assert r.status == "completed" and r.metrics["collision_steps"] == 0
    tr = Trace.load(tmp_path / "trace.npz")
    h = tr.cp_dist - 0.02  # (T, K), every slot always used: one per (obstacle, capsule)
    assert np.all(tr.cp_link >= 1)
    h_dot = np.diff(h, axis=0) / tr.dt
    gap = h_dot + 5.0 * h[:-1]
    assert gap.min() > -2e-3  # [m/s]: O(dt) of the discrete step
    assert np.mean(np.abs(gap) < 2e-3) > 1e-3  # some (step, pair) samples sit on the barrier
    assert r.metrics["min_clearance"] > 0.02 - 1e-3


def test_neo_slack_formulation_equals_the_explicit_slack_qp(rng):
    """NEO's QP over (qd, delta): min lq/2 |qd|^2 + 1/(2e) |delta|^2, J qd + delta = nu,
    damper rows, bounds -- solved by PIQP with the equality -- gives the damper's command
    with ``slack=True`` (mu = lq e)."""
    robot = RobotModel()
    ctrl = VelocityDamper(VelocityDamperParams(slack=True, regularization=0.0), RobotModel(), DT)
    n_ok = n_rows = 0
    for _ in range(6):
        q = rng.uniform(robot.q_lower + 0.3, robot.q_upper - 0.3)
        robot.update(q)
        ee = robot.ee_position().copy()
        obs = _obstacles(ee + rng.normal(0, 0.1, 3), radius=[0.02])
        ref = TaskReference(ee + rng.normal(0, 0.05, 3), np.eye(3), rng.normal(0, 0.1, 3),
                            np.zeros(3))
        state = RobotState(0.0, q.copy(), np.zeros(7))
        ctrl.reset(state, obs)
        out = ctrl.step(state, obs, ref)
        if out.diagnostics.status is not SolveStatus.SOLVED:
            continue
        ctx = ctrl.ctx
        e = float(np.abs(ref.position - ee).sum())
        J, nu, m = ctx.J, ctx.xd, ctx.n_rows
        P = np.diag(np.r_[np.full(7, 0.01), np.full(3, 1.0 / e)])
        s = piqp.DenseSolver()
        s.settings.verbose, s.settings.eps_abs, s.settings.eps_rel = False, 1e-10, 0.0
        s.settings.eps_duality_gap_abs, s.settings.eps_duality_gap_rel = 1e-12, 0.0
        G = np.hstack([ctx.G[:m], np.zeros((m, 3))]) if m else None
        s.setup(P, np.zeros(10), np.hstack([J, np.eye(3)]), nu, G,
                np.full(m, -np.inf) if m else None, ctx.h[:m].copy() if m else None,
                np.r_[ctx.lb, np.full(3, -10.0)], np.r_[ctx.ub, np.full(3, 10.0)])
        assert s.solve() == piqp.Status.PIQP_SOLVED
        np.testing.assert_allclose(out.qd, s.result.x[:7], atol=1e-5)
        assert ctx.mu == pytest.approx(0.01 * e)
        n_ok += 1
        n_rows += m
    assert n_ok >= 4 and n_rows > 0


@pytest.mark.parametrize("cls, steps, fewest, most", [(OacfwRef, 2000, 200, 1900),
                                                      (VelocityDamper, 3000, 100, 2900)])
def test_a_step_with_every_pair_beyond_the_row_cut_skips_to_the_same_commands(
        registry, cls, steps, fewest, most):
    """The shortcut of a step whose pairs are all at or beyond ``row_cut`` (oacfw_ref:
    max(d_avoid, d_hard); the damper: d_i; no row can exist) gives the commands and
    diagnostics of the full computation, bit for bit, over DRDO's first seconds (the
    obstacle far, then passing the hand)."""
    sc_cls = registry.get("scenario", "drdo").cls
    short, full = (cls(cls.Params(), RobotModel(), DT) for _ in range(2))
    assert np.isfinite(short.row_cut)
    full.row_cut = np.inf  # never takes the shortcut
    skipped = sum(bool(short.terms.distance.min() >= short.row_cut)
                  for _ in lockstep(short, full, sc_cls(sc_cls.Params()), steps))
    assert fewest < skipped < most, skipped  # both paths were taken


class _SelectsEveryStep(CBF):
    """CBF as before its shortcuts: each step's rows built with their masks computed anew,
    every pair's bound computed against ``d_detect`` (inf by default), the rows and their
    slots' diagnostics selected by a boolean mask also when every pair keeps its row."""

    def pairs(self, ctx):
        t = super().pairs(ctx)
        if t is not None:
            t.row = pair_rows(self._jac, t.link, t.point, t.normal)
        return t

    def avoid(self, ctx):
        self.terms = t = self.pairs(ctx)
        if t is None:
            return
        b = self.bound(t)
        b[~(t.distance < self._detect)] = np.nan
        keep = np.isfinite(b) & (np.einsum("ij,ij->i", t.row, t.row) >= 1e-6)
        m = int(np.count_nonzero(keep))
        if m:
            ctx.G[:m], ctx.h[:m] = t.row[keep], b[keep]
            ctx.n_rows = m
            self._row_slot = t.slot[keep].tolist()
            self.mark(ctx, t, keep, -b[keep])


def test_pair_rows_masks_kept_per_obstacle_set_change_no_bit(registry):
    """A pair controller keeps each set of usable obstacles' row masks and buffers (which
    joints move each pair's point) instead of building them every step: through
    crossing-v1 with perception faults (obstacles vanish and come back, so the set of
    pairs changes), cbf's commands and diagnostics are those of the step that builds
    them anew, bit for bit."""
    sc_cls = registry.get("scenario", "crossing").cls
    fast, ref = CBF(CBFParams(), RobotModel(), DT), _SelectsEveryStep(CBFParams(), RobotModel(), DT)
    sc = sc_cls(sc_cls.Params(perception_faults=True))
    sc.reset(np.random.default_rng(0))
    layouts = set()
    for _ in lockstep(fast, ref, sc, 2500):
        layouts.add(fast._layout_key)
    assert len(layouts) > 3, layouts  # the obstacle set changed


def test_along_is_each_pairs_normal_dot_its_obstacles_velocity_and_0_where_unknown(rng):
    """``n . v_obs`` per pair, for three obstacles of which the middle one's velocity is
    unknown (NaN): that obstacle's pairs get 0, the others their own obstacle's velocity
    against their normal (checked pair by pair)."""
    ctrl = CBF(CBFParams(), RobotModel(), DT)
    q = RobotModel().q_lower * 0.3
    vel = np.array([[0.1, -0.2, 0.3], [np.nan, 0.0, 0.0], [-0.3, 0.05, 0.2]])
    obs = _obstacles([[0.5, 0.0, 0.4], [0.3, 0.3, 0.6], [0.4, -0.3, 0.2]], vel=vel)
    state = RobotState(0.0, q, np.zeros(7))
    ctrl.reset(state, obs)
    ctrl.step(state, obs, TaskReference(np.array([0.4, 0.0, 0.5]), np.eye(3), np.zeros(3),
                                        np.zeros(3)))
    t = ctrl.terms
    C = ctrl.n_capsules
    assert t.along.shape == (3 * C,)
    for k in range(3 * C):
        o = t.obstacle[k]
        want = 0.0 if o == 1 else float(t.normal[k] @ vel[o])
        assert t.along[k] == pytest.approx(want, abs=1e-15)
    assert np.any(t.along[:C] != 0.0) and np.all(t.along[C:2 * C] == 0.0)
