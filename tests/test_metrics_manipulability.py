"""Manipulability metric against closed-form kinematics and Pinocchio's own Jacobians."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oac_synthetic import make_trace, run_of

from oacfw.robot import Q_READY, manipulability
from oacfw_plugins.metrics._kinematics import trace_kinematics
from oacfw_plugins.metrics.manipulability import Manipulability
from oacfw_plugins.metrics.safety import Safety

# Franka's published kinematics (modified DH, Craig): a [m], d [m], alpha [rad] per joint,
# then the flange.  Independent of the URDF that Pinocchio loads.
DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2),
      (0.0825, 0.0, np.pi / 2), (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2),
      (0.088, 0.0, np.pi / 2)]


def dh_frames(q):
    """World pose (4x4) of joint frames 1..7 by the DH table."""
    T, out = np.eye(4), []
    for (a, d, al), th in zip(DH, q):
        ca, sa, ct, st = np.cos(al), np.sin(al), np.cos(th), np.sin(th)
        A = np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa],
                      [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])
        T = T @ A
        out.append(T.copy())
    return out


def dh_point_jacobian(q, link, p_local):
    """Closed-form geometric Jacobian of a point on body ``link``: a_i x (p - o_i)."""
    F = dh_frames(q)
    p = (F[link - 1] @ np.r_[p_local, 1.0])[:3]
    J = np.zeros((6, 7))
    for i in range(link):
        a, o = F[i][:3, 2], F[i][:3, 3]
        J[:3, i] = np.cross(a, p - o)
        J[3:, i] = a
    return p, J


def random_qs(robot, rng, n):
    return rng.uniform(robot.q_lower + 0.05, robot.q_upper - 0.05, (n, 7))


def test_shoulder_points_have_zero_translational_manipulability(robot, rng):
    # Closed form: joints 1-3 of the Panda intersect at the shoulder (0, 0, 0.333), so a
    # point on links 1-3 moves as w x (p - shoulder): rank 2, w = 0 exactly, at any q.
    qs = random_qs(robot, rng, 20)
    link = np.tile([1, 2, 3, 4], (20, 1))
    pos = np.zeros((20, 4, 3))
    for k, q in enumerate(qs):
        robot.update(q)
        for s, j in enumerate(link[k]):
            pos[k, s] = robot.point_on_link(int(j), np.array([0.05, -0.03, 0.02]))
    tr = make_trace(20, q=qs, K=4, cp_link=link, cp_pos=pos)
    w = Manipulability().compute(run_of(tr)).series["cp_manipulability"]
    assert np.all(np.abs(w[:, :3]) < 1e-9)
    assert np.all(w[:, 3] > 1e-5)


def test_matches_closed_form_dh_and_pinocchio(robot, rng):
    n = 25
    qs = random_qs(robot, rng, n)
    links = rng.integers(4, 8, n)
    local = rng.uniform(-0.08, 0.08, (n, 3))
    pos = np.zeros((n, 1, 3))
    w_dh, w_pin, w_ee_dh, w_ee_pin = (np.zeros(n) for _ in range(4))
    for k, q in enumerate(qs):
        p, J = dh_point_jacobian(q, links[k], local[k])
        robot.update(q)
        np.testing.assert_allclose(robot.point_on_link(int(links[k]), local[k]), p, atol=1e-9)
        pos[k, 0] = p
        w_dh[k] = np.sqrt(np.linalg.det(J[:3] @ J[:3].T))
        # Pinocchio's own: a frame attached to the body at the point, LOCAL_WORLD_ALIGNED
        data = robot.model.createData()
        pin.computeJointJacobians(robot.model, data, q)
        Jj = pin.getJointJacobian(robot.model, data, int(links[k]), pin.LOCAL_WORLD_ALIGNED)
        r = p - data.oMi[int(links[k])].translation
        Jp = Jj[:3] - pin.skew(r) @ Jj[3:]
        w_pin[k] = np.sqrt(np.linalg.det(Jp @ Jp.T))
        _, J7 = dh_point_jacobian(q, 7, np.zeros(3))
        w_ee_dh[k] = np.sqrt(np.linalg.det(J7 @ J7.T))
        Jee = pin.computeFrameJacobian(robot.model, data, q, robot.ee_frame,
                                       pin.LOCAL_WORLD_ALIGNED)
        w_ee_pin[k] = manipulability(Jee)
    active = np.ones((n, 1), bool)
    active[::3] = False  # statistics only over samples where the constraint acts
    tr = make_trace(n, q=qs, K=1, cp_link=links[:, None], cp_pos=pos, cp_active=active)
    out = Manipulability().compute(run_of(tr))
    np.testing.assert_allclose(out.series["cp_manipulability"][:, 0], w_dh, rtol=1e-8)
    np.testing.assert_allclose(out.series["cp_manipulability"][:, 0], w_pin, rtol=1e-8)
    # EE 6x7: det(J J^T) does not depend on the point or frame, so the flange (DH) and the
    # TCP (Pinocchio frame Jacobian) agree.
    np.testing.assert_allclose(out.series["ee_manipulability"], w_ee_dh, rtol=1e-8)
    np.testing.assert_allclose(out.series["ee_manipulability"], w_ee_pin, rtol=1e-8)
    assert out.scalars["cp_manip_min"] == pytest.approx(w_dh[active[:, 0]].min())
    assert out.scalars["cp_manip_mean"] == pytest.approx(w_dh[active[:, 0]].mean())
    assert w_dh[active[:, 0]].mean() != pytest.approx(w_dh.mean())
    assert out.scalars["ee_manip_min"] == pytest.approx(w_ee_dh.min())
    assert out.scalars["ee_manip_mean"] == pytest.approx(w_ee_dh.mean())


def test_point_jacobians_match_robot_model(robot, rng):
    qs = random_qs(robot, rng, 10)
    link = rng.integers(0, 8, (10, 3))
    pos = rng.uniform(-0.5, 0.5, (10, 3, 3))
    tr = make_trace(10, q=qs, K=3, cp_link=link, cp_pos=pos)
    jp = trace_kinematics(run_of(tr)).point_jacobians(link, pos)
    for k in range(10):
        robot.update(qs[k])
        for s in range(3):
            np.testing.assert_allclose(jp[k, s], robot.point_jacobian(int(link[k, s]), pos[k, s]),
                                       atol=1e-12)


def test_trace_kinematics_are_the_per_step_pinocchio_values_and_numpy_formula_bit_for_bit(
        robot, rng):
    """Live views of data.J and the EE frame give the copies Pinocchio returns per call;
    the in-place cross products and mask give what the expression ``(v + w x p) * mask``
    gives, to the bit (unused slots and base points included)."""
    n, K = 30, 4
    qs = random_qs(robot, rng, n)
    link = rng.integers(-1, 8, (n, K))
    pos = rng.uniform(-0.5, 0.5, (n, K, 3))
    kin = trace_kinematics(run_of(make_trace(n, q=qs, K=K, cp_link=link, cp_pos=pos)))
    model, data = robot.model, robot.model.createData()
    for k in range(n):
        pin.computeJointJacobians(model, data, qs[k])
        assert kin.J[k].tobytes() == np.ascontiguousarray(data.J).tobytes()
        ee = pin.updateFramePlacement(model, data, robot.ee_frame).translation
        assert kin.ee_pos[k].tobytes() == ee.tobytes()
    v, w = kin.J[:, None, :3, :], kin.J[:, None, 3:, :]
    p = pos[..., None]
    cross = np.stack((w[..., 1, :] * p[..., 2, :] - w[..., 2, :] * p[..., 1, :],
                      w[..., 2, :] * p[..., 0, :] - w[..., 0, :] * p[..., 2, :],
                      w[..., 0, :] * p[..., 1, :] - w[..., 1, :] * p[..., 0, :]), axis=-2)
    mask = kin.support[np.clip(link, 0, None)] & (link >= 0)[..., None]
    expect = (v + cross) * mask[..., None, :]
    assert kin.point_jacobians(link, pos).tobytes() == expect.tobytes()


def test_control_point_gram_is_jp_jp_transpose_summed_joint_by_joint(robot, rng):
    """The Gram matrices, summed joint by joint along the steps, are ``J_p J_p^T`` of the
    point Jacobians (to rounding: another order of the 7 products), exactly symmetric,
    and zero for unused slots and base points."""
    n, K = 40, 5
    qs = random_qs(robot, rng, n)
    link = rng.integers(-1, 8, (n, K))
    pos = rng.uniform(-0.5, 0.5, (n, K, 3))
    kin = trace_kinematics(run_of(make_trace(n, q=qs, K=K, cp_link=link, cp_pos=pos)))
    gram = kin.control_point_gram(link, pos)
    jp = kin.point_jacobians(link, pos)
    assert gram.shape == (n, K, 3, 3)
    np.testing.assert_allclose(gram, jp @ jp.swapaxes(-1, -2), rtol=1e-13, atol=1e-16)
    assert np.array_equal(gram, gram.swapaxes(-1, -2))
    assert not gram[link <= 0].any() and gram[link > 0].any()
    expect = sum(np.einsum("tka,tkb->tkab", jp[..., i], jp[..., i]) for i in range(7))
    assert gram.tobytes() == np.ascontiguousarray(expect).tobytes()


def test_jumps_at_control_point_switches(robot):
    # one slot: on link 7 for 50 steps, then on link 4 (a switch with a large jump), then
    # unused for 10 steps, then link 4 again (re-activation is not a switch).
    T = 100
    q = np.tile(robot.q_lower * 0.3 + robot.q_upper * 0.2, (T, 1))
    robot.update(q[0])
    p7 = robot.point_on_link(7, np.zeros(3))
    p4 = robot.point_on_link(4, np.zeros(3))
    link = np.r_[np.full(50, 7), np.full(30, 4), np.full(10, -1), np.full(10, 4)][:, None]
    pos = np.where((link == 7)[..., None], p7, p4)[:, None, :].reshape(T, 1, 3)
    tr = make_trace(T, q=q, K=1, cp_link=link, cp_pos=pos)
    out = Manipulability().compute(run_of(tr))
    w = out.series["cp_manipulability"][:, 0]
    assert np.isnan(w[80:90]).all()
    assert np.flatnonzero(out.series["cp_switch"][:, 0]).tolist() == [50]
    assert out.scalars["manip_jumps"] == 1
    assert out.scalars["manip_jump_max"] == pytest.approx(abs(w[50] - w[49]))
    assert abs(w[50] - w[49]) > 0.2 * max(w[49], w[50])


def test_no_control_points_gives_nan_cp_statistics():
    out = Manipulability().compute(run_of(make_trace(10)))
    assert np.isnan(out.scalars["cp_manip_min"]) and np.isnan(out.scalars["cp_manip_mean"])
    assert out.scalars["manip_jumps"] == 0 and out.scalars["ee_manip_min"] > 0


def test_jump_threshold_is_relative_to_the_larger_manipulability(robot):
    # a switch between two points of link 4 whose w differ by ~30 % of the larger one (and
    # by more than 40 % of the smaller): jump_rel decides, relative to the larger
    from oacfw_plugins.metrics.manipulability import ManipulabilityParams

    T = 80  # each place held 40 ms: longer than jump_hold, so the switch is a genuine jump
    q = np.tile(robot.q_lower * 0.3 + robot.q_upper * 0.2, (T, 1))
    robot.update(q[0])
    pa, pb = (robot.point_on_link(4, np.array([x, 0.0, 0.0])).copy() for x in (0.33, 0.40))
    wa, wb = (manipulability(robot.point_jacobian(4, p)) for p in (pa, pb))
    rel = abs(wb - wa) / max(wa, wb)
    assert 0.25 < rel < 0.35 and abs(wb - wa) / min(wa, wb) > 0.4
    pos = np.where(np.arange(T)[:, None] < 40, pa, pb)[:, None, :]
    tr = make_trace(T, q=q, K=1, cp_link=np.full((T, 1), 4), cp_pos=pos)
    for jump_rel, n in ((0.2, 1), (rel - 0.01, 1), (rel + 0.01, 0), (0.4, 0)):
        out = Manipulability(ManipulabilityParams(jump_rel=jump_rel)).compute(run_of(tr))
        assert out.scalars["manip_jumps"] == n, jump_rel
        assert out.scalars["manip_jump_max"] == pytest.approx(abs(wb - wa), rel=1e-9)


def test_a_switch_between_two_points_of_zero_manipulability_is_no_jump(robot):
    # two points on link 2: w = 0 exactly in theory (joints 1-3 meet at the shoulder), a few
    # 1e-16 m^3 in floating point; a switch between them changes w by ~100 % of the larger
    # one, which is rounding noise, not a jump (it differed between CPUs)
    T = 80  # each place held 40 ms: a genuine jump
    q = np.tile(robot.q_lower * 0.3 + robot.q_upper * 0.2, (T, 1))
    robot.update(q[0])
    pa, pb = (robot.point_on_link(2, np.array([0.0, y, 0.0])).copy() for y in (-0.05, -0.3))
    pos = np.where(np.arange(T)[:, None] < 40, pa, pb)[:, None, :]
    tr = make_trace(T, q=q, K=1, cp_link=np.full((T, 1), 2), cp_pos=pos)
    out = Manipulability().compute(run_of(tr))
    assert out.series["cp_switch"][:, 0].sum() == 1
    assert np.nanmax(out.series["cp_manipulability"]) < 1e-9
    assert out.scalars["manip_jumps"] == 0


def _switch_trace(robot, pa, pb, T=80, link=4):
    # each place held T/2 = 40 ms (longer than jump_hold): a switch there is genuine when
    # the point moved more than jump_distance
    q = np.tile(robot.q_lower * 0.3 + robot.q_upper * 0.2, (T, 1))
    pos = np.where(np.arange(T)[:, None] < T // 2, pa, pb)[:, None, :]
    return make_trace(T, q=q, K=1, cp_link=np.full((T, 1), link), cp_pos=pos)


def test_the_default_jump_threshold_is_a_fifth_of_the_larger_manipulability(robot):
    """``Manipulability()``'s default ``jump_rel`` = 0.2: a switch whose w changes by 17-19 %
    of the larger value is no jump, one by 21-24 % is (w of each point from its own
    Jacobian, by hand)."""
    robot.update(robot.q_lower * 0.3 + robot.q_upper * 0.2)
    pa = robot.point_on_link(4, np.array([0.33, 0.0, 0.0])).copy()
    wa = manipulability(robot.point_jacobian(4, pa))
    found = {}
    for x in np.arange(0.331, 0.45, 0.0005):
        pb = robot.point_on_link(4, np.array([x, 0.0, 0.0])).copy()
        wb = manipulability(robot.point_jacobian(4, pb))
        rel = abs(wb - wa) / max(wa, wb)
        for band, (lo, hi) in {"below": (0.17, 0.19), "above": (0.21, 0.24)}.items():
            if lo < rel < hi:
                found.setdefault(band, pb)
    assert set(found) == {"below", "above"}
    for band, n in (("below", 0), ("above", 1)):
        robot.update(robot.q_lower * 0.3 + robot.q_upper * 0.2)
        out = Manipulability().compute(run_of(_switch_trace(robot, pa, found[band])))
        assert out.scalars["manip_jumps"] == n, band


def test_the_default_switch_speed_is_5_m_per_s_in_both_metrics(robot):
    """A slot's point displaced by 4.5 mm in one 1 ms step (4.5 m/s) stays the same point;
    by 5.5 mm (5.5 m/s) it jumped: the default ``switch_speed`` of the manipulability and
    safety metrics, 5 m/s (a point fixed on the Panda moves at most ~2 m/s)."""
    from oacfw_plugins.metrics.safety import Safety

    robot.update(robot.q_lower * 0.3 + robot.q_upper * 0.2)
    pa = robot.point_on_link(4, np.zeros(3)).copy()
    for step, n in ((4.5e-3, 0), (5.5e-3, 1)):
        tr = _switch_trace(robot, pa, pa + [step, 0.0, 0.0])
        manip = Manipulability().compute(run_of(tr))
        # a switch of 5.5 mm is shorter than jump_distance (1 cm): chatter, not a jump
        switches = manip.series["cp_switch"] | manip.series["cp_chatter"]
        assert int(switches.sum()) == n and not manip.series["cp_switch"].any(), step
        s = Safety().compute(run_of(tr)).scalars
        assert s["cp_switches"] + s["cp_chatter"] == n, step


def _elbow(robot, T: int):
    """A configuration held for T steps and two near-tied elbow points, on links 4 and 5."""
    q = np.tile(robot.q_lower * 0.3 + robot.q_upper * 0.2, (T, 1))
    robot.update(q[0])
    return q, robot.point_on_link(4, np.zeros(3)).copy(), robot.point_on_link(
        5, np.array([0.0, 0.05, 0.0])).copy()


def test_a_planted_limit_cycle_is_chatter_and_no_jump(robot):
    # Escobedo's SRDO pattern: the nearest part alternates between links 4 and 5 every
    # step for 1 s, then stays on link 4, where it started: 999 + 1 switches, no jump
    T = 1500
    q, p4, p5 = _elbow(robot, T)
    assert np.linalg.norm(p5 - p4) > 0.02  # far enough apart to be a jump if it held
    link = np.full((T, 1), 4)
    link[200:1200:2, 0] = 5  # steps 200, 202, ...: 500 one-step visits to link 5
    pos = np.where((link == 4)[..., None], p4, p5)
    tr = make_trace(T, q=q, K=1, cp_link=link, cp_pos=pos)
    man = Manipulability().compute(run_of(tr))
    safety = Safety().compute(run_of(tr)).scalars
    assert man.series["cp_chatter"].sum() == 1000 and man.series["cp_switch"].sum() == 0
    assert man.scalars["manip_jumps"] == 0 and man.scalars["manip_jump_max"] == 0.0
    assert safety["cp_switches"] == 0 and safety["cp_chatter"] == 1000


def test_a_planted_genuine_jump_counts_once_after_the_chatter_that_precedes_it(robot):
    # the limit cycle of the previous test, but settling on link 5: one genuine jump,
    # at the step the point arrived on link 5 for good, measured from link 4's last hold
    T = 1500
    q, p4, p5 = _elbow(robot, T)
    link = np.full((T, 1), 4)
    link[200:1200:2, 0] = 5
    link[1198:, 0] = 5  # the last visit to link 5 holds to the end
    pos = np.where((link == 4)[..., None], p4, p5)
    tr = make_trace(T, q=q, K=1, cp_link=link, cp_pos=pos)
    man = Manipulability().compute(run_of(tr))
    safety = Safety().compute(run_of(tr)).scalars
    assert np.flatnonzero(man.series["cp_switch"][:, 0]).tolist() == [1198]
    assert safety["cp_switches"] == 1 and safety["cp_chatter"] == 998
    w = man.series["cp_manipulability"][:, 0]
    assert man.scalars["manip_jump_max"] == pytest.approx(abs(w[1198] - w[199]))


@pytest.mark.parametrize("hold_steps, distance, genuine", [
    (25, 0.05, 1),   # held 25 ms > 20 ms, moved 5 cm > 1 cm: genuine
    (15, 0.05, 0),   # held 15 ms: chatter (switched back too soon)
    (100, 0.005, 0),  # moved 5 mm: a hop, not a jump
])
def test_a_jump_needs_the_stated_distance_and_hold(robot, hold_steps, distance, genuine):
    T = 400
    q = np.tile(Q_READY, (T, 1))
    link = np.full((T, 1), 4)
    link[100:100 + hold_steps, 0] = 5
    pos = np.zeros((T, 1, 3))
    pos[100:100 + hold_steps, 0, 0] = distance
    s = Safety().compute(run_of(make_trace(T, q=q, K=1, cp_link=link, cp_pos=pos))).scalars
    # the way back to link 4 at the old place is never a jump (it is < 1 cm from it)...
    # ...unless the visit to link 5 held: then the return moves by `distance` again
    assert s["cp_switches"] == genuine * 2
    assert s["cp_switches"] + s["cp_chatter"] == 2
