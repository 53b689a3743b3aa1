"""QP layer: unconstrained = damped least squares; constraints hold; row counts change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from kkt_reference import exact_qp, seed_from_multipliers

from oacfw.errors import OacfwError
from oacfw.qp import QP, REDUNDANT_MARGIN, box_max, box_redundant
from oacfw.types import SolveStatus

TOL = 1e-6


def _task(rng, m=3, mu=1e-3):
    J = rng.normal(size=(m, 7))
    xd = rng.normal(size=m) * 0.1
    H = J.T @ J + mu * np.eye(7)
    return J, xd, H, -(J.T @ xd)


def test_without_active_constraints_equals_damped_least_squares(rng):
    qp = QP(7, 0)
    wide = np.full(7, 100.0)
    for mu in (1e-4, 1e-2, 0.1):
        J, xd, H, c = _task(rng, mu=mu)
        sol = qp.solve(H, c, -wide, wide)
        dls = J.T @ np.linalg.solve(J @ J.T + mu * np.eye(3), xd)
        assert sol.status is SolveStatus.SOLVED
        np.testing.assert_allclose(sol.x, dls, atol=TOL)


def test_active_bounds_and_rows_are_satisfied(rng):
    qp = QP(7, 4)
    for _ in range(20):
        J, xd, H, c = _task(rng)
        c *= 50  # a fast task so the constraints bind
        lb, ub = -np.full(7, 0.3), np.full(7, 0.2)
        G = rng.normal(size=(4, 7))
        h = rng.uniform(-0.05, 0.05, 4)
        sol = qp.solve_rows(H, c, lb, ub, G, h)
        if sol.status is not SolveStatus.SOLVED:  # random rows may be infeasible with bounds
            continue
        assert np.all(sol.x >= lb - TOL) and np.all(sol.x <= ub + TOL)
        assert np.all(G @ sol.x <= h + TOL)
        unconstrained = np.linalg.solve(H, -c)
        assert np.linalg.norm(sol.x - unconstrained) > 1e-3  # the constraints really acted


def test_changing_the_number_of_rows_between_steps_gives_the_right_answer(rng):
    """PIQP's update() cannot change the row count; one workspace per count hides that."""
    qp = QP(7, 5)
    J, xd, H, c = _task(rng)
    box = np.full(7, 10.0)
    free = np.linalg.solve(H, -c)
    g = free / np.linalg.norm(free)
    for m in (3, 0, 5, 1, 0, 2):
        G = np.tile(g, (m, 1)) if m else None
        h = np.full(m, 0.5 * g @ free) if m else None
        sol = qp.solve_rows(H, c, -box, box, G, h)
        fresh = QP(7, max(m, 1)).solve_rows(H, c, -box, box, G, h)  # a brand-new workspace
        assert sol.status is SolveStatus.SOLVED
        np.testing.assert_allclose(sol.x, fresh.x, atol=TOL)
        if m:
            assert g @ sol.x == pytest.approx(0.5 * g @ free, abs=TOL)
        else:
            np.testing.assert_allclose(sol.x, free, atol=TOL)


def test_infeasible_problem_is_reported_not_raised(rng):
    qp = QP(7, 2)
    J, xd, H, c = _task(rng)
    g = np.zeros(7)
    g[0] = 1.0
    sol = qp.solve_rows(H, c, -np.ones(7), np.ones(7), np.stack([g, -g]), np.array([-0.5, -0.5]))
    assert sol.status is SolveStatus.INFEASIBLE


def test_too_many_rows_is_an_error(rng):
    qp = QP(7, 1)
    J, xd, H, c = _task(rng)
    with pytest.raises(OacfwError, match="at most 1"):
        qp.solve_rows(H, c, -np.ones(7), np.ones(7), np.ones((2, 7)), np.ones(2))
    with pytest.raises(OacfwError):
        QP(7, -1)


def test_multipliers_flag_exactly_the_binding_constraints():
    qp = QP(7, 2)
    H = np.eye(7)
    c = -np.array([2.0, 0.5, 0, 0, 0, 0, -3.0])  # unconstrained optimum x = -c
    g = np.zeros((2, 7))
    g[0, 1] = 1.0  # x1 <= 0.2 binds (x1 wants 0.5)
    g[1, 2] = 1.0  # x2 <= 1.0 does not (x2 wants 0)
    sol = qp.solve_rows(H, c, -np.ones(7), np.ones(7), g, np.array([0.2, 1.0]))
    np.testing.assert_allclose(sol.x, [1.0, 0.2, 0, 0, 0, 0, -1.0], atol=1e-6)
    assert sol.active_bounds().tolist() == [True, False, False, False, False, False, True]
    assert sol.active_rows(2) == 1


def test_answers_match_piqp_with_its_default_settings(rng):
    """Our settings (no preconditioning, absolute tolerance only) change no answer."""
    import piqp

    qp = QP(7, 6)
    for _ in range(40):
        m = int(rng.integers(0, 7))
        J, xd, H, c = _task(rng, m=int(rng.choice([3, 6])), mu=10.0 ** rng.uniform(-6, -1))
        c *= rng.uniform(1, 30)
        lb, ub = -rng.uniform(0.01, 2.6, 7), rng.uniform(0.01, 2.6, 7)
        G = rng.normal(size=(m, 7)) * 10.0 ** rng.uniform(-2, 0)
        h = rng.uniform(0.0, 0.2, m)
        sol = qp.solve_rows(H, c, lb, ub, G if m else None, h if m else None)
        ref = piqp.DenseSolver()
        ref.settings.verbose = False
        if m:
            ref.setup(H, c, None, None, G, np.full(m, -np.inf), h, lb, ub)
        else:
            ref.setup(H, c, None, None, None, None, None, lb, ub)
        assert (ref.solve() == piqp.Status.PIQP_SOLVED) == (sol.status is SolveStatus.SOLVED)
        if sol.status is SolveStatus.SOLVED:
            # with mu down to 1e-6 the optimum is flat along J's null space: compare the
            # objective and feasibility, and x where H is well conditioned
            f = lambda x: 0.5 * x @ H @ x + c @ x  # noqa: E731
            assert f(sol.x) == pytest.approx(f(ref.result.x), rel=1e-8, abs=1e-8)
            assert np.all(sol.x >= lb - 1e-8) and np.all(sol.x <= ub + 1e-8)
            assert np.all(G @ sol.x <= h + 1e-8)
            if np.linalg.eigvalsh(H)[0] > 1e-3:
                np.testing.assert_allclose(sol.x, ref.result.x, atol=1e-5)
            assert sol.z_rows.shape == (m,)


def test_solutions_read_the_solvers_current_result(rng):
    """QP keeps numpy views of PIQP's result; they must follow every later solve."""
    qp = QP(7, 2)
    box = np.full(7, 10.0)
    for m in (0, 2, 0, 2, 2):
        J, xd, H, c = _task(rng)
        G, h = rng.normal(size=(m, 7)), rng.uniform(0.0, 0.1, m)
        sol = qp.solve_rows(H, c, -box, box, G if m else None, h if m else None)
        res = qp._solvers[m].result
        np.testing.assert_array_equal(sol.x, res.x)
        np.testing.assert_array_equal(sol.z_upper, res.z_bu)
        assert sol.iterations == res.info.iter
        fresh = QP(7, m).solve_rows(H, c, -box, box, G if m else None, h if m else None)
        np.testing.assert_allclose(sol.x, fresh.x, atol=1e-9)


ILL = Path(__file__).parent / "data" / "qp_ill_conditioned.npz"


@pytest.fixture(scope="module")
def ill_conditioned():
    """30 QPs recorded from real runs (tools/record_qp_problems.py): null-space curvature
    1e-6 (5e-5 for Escobedo), where PIQP's default duality gap answered up to 0.066 rad/s
    off."""
    with np.load(ILL) as z:
        return {k: z[k] for k in z.files}


def _problem(d, k):
    m = int(d["m"][k])
    return d["H"][k], d["c"][k], d["lb"][k], d["ub"][k], d["G"][k][:m], d["h"][k][:m]


def test_exact_reference_certifies_the_recorded_minimisers(ill_conditioned):
    """The KKT reference is independent of PIQP and reproduces the recorded minimisers."""
    d = ill_conditioned
    for k in range(len(d["m"])):
        x = exact_qp(*_problem(d, k))
        assert x is not None, d["source"][k]
        np.testing.assert_allclose(x, d["x"][k], atol=1e-12, err_msg=str(d["source"][k]))


def test_ill_conditioned_problems_from_real_runs_are_solved_to_their_exact_minimiser(
        ill_conditioned):
    """Along the flat null space an interior point is only as close as its duality gap
    allows: with the tightened gap every answer is within 1e-4 rad/s of the exact KKT
    point, where PIQP's default gap (1e-8) was up to 0.066 rad/s off."""
    d = ill_conditioned
    qp = QP(7, 6)
    loose = QP(7, 6, eps_gap=1e-8)  # PIQP's default: the setting before issue 14
    worst_loose = 0.0
    for k in range(len(d["m"])):
        H, c, lb, ub, G, h = _problem(d, k)
        exact = exact_qp(H, c, lb, ub, G, h)
        m = G.shape[0]
        sol = qp.solve_rows(H, c, lb, ub, G if m else None, h if m else None)
        assert sol.status is SolveStatus.SOLVED, d["source"][k]
        assert np.abs(np.clip(sol.x, lb, ub) - exact).max() < 1e-4, d["source"][k]
        old = loose.solve_rows(H, c, lb, ub, G if m else None, h if m else None)
        worst_loose = max(worst_loose, np.abs(np.clip(old.x, lb, ub) - exact).max())
    assert worst_loose > 0.03  # the data really is the hard case the tolerance is for


def test_exact_reference_agrees_with_the_qp_on_random_well_conditioned_problems(rng):
    qp = QP(7, 4)
    for _ in range(30):
        J, xd, H, c = _task(rng, mu=0.05)
        c *= 20
        lb, ub = -rng.uniform(0.05, 1, 7), rng.uniform(0.05, 1, 7)
        G, h = rng.normal(size=(4, 7)), rng.uniform(0.0, 0.2, 4)
        sol = qp.solve_rows(H, c, lb, ub, G, h)
        exact = exact_qp(H, c, lb, ub, G, h,
                         seed_from_multipliers(sol.z_upper, sol.z_lower, sol.z_rows))
        assert sol.status is SolveStatus.SOLVED and exact is not None
        np.testing.assert_allclose(sol.x, exact, atol=1e-7)


def test_box_max_is_the_largest_value_of_each_row_over_the_box_corners(rng):
    lb, ub = rng.uniform(-1, 0, 7), rng.uniform(0, 1, 7)
    G = rng.normal(size=(5, 7))
    corners = np.where(rng.integers(0, 2, (4000, 7)).astype(bool), lb, ub)
    top = box_max(G, lb, ub)
    assert np.all(corners @ G.T <= top + 1e-12)
    best = np.where(G > 0, ub, lb)  # the maximising corner of each row
    np.testing.assert_allclose(np.einsum("ij,ij->i", best, G), top, rtol=0, atol=1e-15)


def test_dropping_box_redundant_rows_leaves_the_solution(rng):
    """Rows every point of the box satisfies (hard or soft) change nothing: the QP solved
    without them has the same minimiser, which meets them."""
    checked = 0
    for _ in range(30):
        J, xd, H, c = _task(rng)
        c *= 50  # a fast task: the box and the binding rows act
        lb, ub = -rng.uniform(0.01, 0.3, 7), rng.uniform(0.01, 0.3, 7)
        G = rng.normal(size=(8, 7)) * 0.5
        top = box_max(G, lb, ub)
        h = np.where(rng.random(8) < 0.5, top + rng.uniform(0, 0.1, 8),  # redundant
                     top * rng.uniform(-0.5, 0.9, 8))  # may bind
        drop = box_redundant(top, h)
        assert np.array_equal(drop, top <= h - REDUNDANT_MARGIN)
        if not drop.any() or drop.all():
            continue
        full = QP(7, 8).solve_rows(H, c, lb, ub, G, h)
        if full.status is not SolveStatus.SOLVED:
            continue
        full_x = full.x.copy()
        kept = QP(7, 8).solve_rows(H, c, lb, ub, G[~drop], h[~drop])
        assert kept.status is SolveStatus.SOLVED
        np.testing.assert_allclose(kept.x, full_x, atol=1e-7)
        qd = np.clip(kept.x, lb, ub)  # what a controller commands
        assert np.all(G[drop] @ qd <= h[drop])
        checked += 1
    assert checked >= 10
