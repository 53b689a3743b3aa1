"""Ellipsoid projection (eq. 19): 1 along v_min, 0 orthogonal to it."""

from __future__ import annotations

import numpy as np
import pytest
from oac_synthetic import make_trace, run_of

from oacfw_plugins.metrics._kinematics import smallest_eigenvectors
from oacfw_plugins.metrics.projection import Projection, ellipsoid_projection


def _setup(robot, rng, n=12, link=6):
    qs = rng.uniform(robot.q_lower + 0.1, robot.q_upper - 0.1, (n, 7))
    pos, vmin, vmax = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    for k, q in enumerate(qs):
        robot.update(q)
        p = robot.point_on_link(link, np.array([0.02, 0.01, 0.05]))
        J = robot.point_jacobian(link, p)
        U, S, _ = np.linalg.svd(J)  # independent of eigh: left singular vectors
        pos[k], vmin[k], vmax[k] = p, U[:, 2], U[:, 0]
    return qs, pos, vmin, vmax


def _trace(qs, pos, dirs, link=6, active=None):
    n = len(qs)
    active = np.ones(n, bool) if active is None else active
    return make_trace(n, q=qs, K=1, cp_link=np.full((n, 1), link), cp_pos=pos[:, None],
                      cp_dir=dirs[:, None], cp_active=active[:, None], cp_mag=np.ones((n, 1)))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_aligned_is_one_and_orthogonal_is_zero(robot, rng, sign):
    qs, pos, vmin, vmax = _setup(robot, rng)
    out = Projection().compute(run_of(_trace(qs, pos, sign * vmin)))
    np.testing.assert_allclose(out.series["projection"][:, 0], 1.0, atol=1e-9)
    assert out.scalars["projection_mean"] == pytest.approx(1.0)
    assert out.scalars["projection_above_0_9"] == 1.0
    ortho = np.cross(vmin, rng.normal(size=vmin.shape))
    out = Projection().compute(run_of(_trace(qs, pos, 3.0 * ortho)))  # length irrelevant
    np.testing.assert_allclose(out.series["projection"][:, 0], 0.0, atol=1e-9)
    out = Projection().compute(run_of(_trace(qs, pos, vmax)))
    np.testing.assert_allclose(out.series["projection"][:, 0], 0.0, atol=1e-9)


def test_oblique_direction_gives_cosine(robot, rng):
    qs, pos, vmin, vmax = _setup(robot, rng)
    ang = np.deg2rad(60.0)
    d = np.cos(ang) * vmin + np.sin(ang) * vmax
    out = Projection().compute(run_of(_trace(qs, pos, d)))
    np.testing.assert_allclose(out.series["projection"][:, 0], 0.5, atol=1e-9)
    assert out.scalars["projection_above_0_9"] == 0.0


def test_inactive_samples_are_ignored(robot, rng):
    qs, pos, vmin, vmax = _setup(robot, rng)
    active = np.zeros(len(qs), bool)
    active[:4] = True
    d = np.where(active[:, None], vmin, vmax)
    out = Projection().compute(run_of(_trace(qs, pos, d, active=active)))
    p = out.series["projection"][:, 0]
    assert np.isnan(p[4:]).all() and np.allclose(p[:4], 1.0)
    assert out.scalars["projection_mean"] == pytest.approx(1.0)
    np.testing.assert_array_equal(np.isnan(out.series["projection_max"]), ~active)


def test_degenerate_eigenspace():
    # J = 0 (a base point): every direction is least manipulable -> 1
    assert ellipsoid_projection(np.zeros((1, 3, 3)), np.array([[0.3, 0.4, 0.0]]))[0] == 1.0
    # J J^T = diag(1, 1, 4): the minimum eigenspace is the x-y plane
    M = np.diag([1.0, 1.0, 4.0])[None]
    d = np.array([[1.0, 1.0, np.sqrt(2.0)]])  # 45 deg out of the plane
    assert ellipsoid_projection(M, d)[0] == pytest.approx(np.sqrt(0.5))
    assert np.isnan(ellipsoid_projection(M, np.zeros((1, 3)))[0])


def test_closed_form_eigenvectors_match_eigh(rng):
    A = rng.normal(size=(2000, 3, 7)) * rng.uniform(0.01, 1.0, (2000, 3, 1))
    M = A @ A.swapaxes(1, 2)
    M[:10] = np.diag([1e-8, 0.3, 0.5])  # tiny but distinct smallest eigenvalue
    v, flagged = smallest_eigenvectors(M)
    lam, vec = np.linalg.eigh(M)
    ok = ~flagged
    assert ok.mean() > 0.99
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", v[ok], vec[ok, :, 0])), 1.0,
                               atol=1e-7)
    # flagged ones are exactly those with (nearly) repeated smallest eigenvalues
    assert np.all((lam[flagged, 1] - lam[flagged, 0]) <= 1e-6 * lam[flagged, 2] * 1.01)


def test_no_active_constraint_gives_nan():
    out = Projection().compute(run_of(make_trace(5, K=2)))
    assert np.isnan(out.scalars["projection_mean"])
    assert np.isnan(out.series["projection_max"]).all()
