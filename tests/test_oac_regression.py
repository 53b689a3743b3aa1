"""The three OACs reproduce the outputs the pre-optimisation implementations produced.

``data/oac_regression.npz`` holds, for Flacco, Ding and Escobedo with the parameters of then
(the defaults, and Ding's and Escobedo's memoryless switch rule: ``oac_replay.RECORDED``),
short windows (150-250 consecutive 1 ms steps from a reset) of SRDO and DRDO closed loops:
the inputs of every step (q, obstacles with radii and visibility flicker for the 5-obstacle
sets, task reference) and what the controllers as of commit d6149a1 returned: the QP they
built (eq. 2 bounds tightened by eq. 10, rows G qd <= h of eqs. 12-13, xd after eqs. 5-7 /
17), the diagnostics and the command.  Any change of a control law, of the feasibility
guards or of the diagnostics shows up here.

The QP data must agree to 1e-9 (they do to ~3e-16: only the row arithmetic changed).  The
command also depends on PIQP (``oacfw/model/qp.py``): it is compared to 1e-7 rad/s where the QP is
well conditioned (one obstacle, position task) and to 1e-5 rad/s elsewhere, because with the
6-D task or several nearly active rows the interior-point tolerance lets a one-ulp change of
a row move ``qd`` by up to ~1e-5 rad/s in the null space (seen with other solver settings).

The commands were regenerated (``tools/make_oac_regression.py --write``, inputs and QP data
unchanged) when issue 14 tightened PIQP's duality-gap tolerance: the old ones sat up to
0.044 rad/s away from the exact minimiser along the task null space (``oacfw/model/qp.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from oac_replay import CP_FIELDS, DATA, SEQS, replay, window

WELL_CONDITIONED = ("drdo1", "srdo1")


@pytest.fixture(scope="module")
def golden():
    with np.load(DATA) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("seq", SEQS)
@pytest.mark.parametrize("name", ("flacco", "ding", "escobedo"))
def test_outputs_equal_the_recorded_ones(golden, name, seq):
    g = window(golden, name, seq)
    for k, t, ctrl, out in replay(name, g):
        ctx, d = ctrl.ctx, out.diagnostics
        m = int(g["n_rows"][k])
        where = f"{name} {seq} step {k} (t = {t:.3f} s)"
        assert d.n_rows == m, where
        np.testing.assert_allclose(ctx.lb, g["lb"][k], atol=1e-9, rtol=0, err_msg=where)
        np.testing.assert_allclose(ctx.ub, g["ub"][k], atol=1e-9, rtol=0, err_msg=where)
        np.testing.assert_allclose(ctx.G[:m], g["G"][k][:m], atol=1e-9, rtol=0, err_msg=where)
        np.testing.assert_allclose(ctx.h[:m], g["h"][k][:m], atol=1e-9, rtol=0, err_msg=where)
        np.testing.assert_allclose(ctx.xd, g["xd"][k], atol=1e-9, rtol=0, err_msg=where)
        cp = d.control_points
        for f in CP_FIELDS:
            np.testing.assert_allclose(getattr(cp, f), g[f][k], atol=1e-9, rtol=0,
                                       err_msg=f"{where}: control_points.{f}")
        tol = 1e-7 if seq in WELL_CONDITIONED else 1e-5
        np.testing.assert_allclose(out.qd, g["qd"][k], atol=tol, rtol=0, err_msg=where)


def test_the_recorded_windows_exercise_the_avoidance(golden):
    """Guards the data: every controller acts in most windows, and the windows cover the
    paths (rows, relaxed re-solves, vanished obstacles) the comparison is meant to pin."""
    for name in ("flacco", "ding", "escobedo"):
        acting = sum(golden[f"{name}/{s}/active"].any(axis=1).sum() > 0 for s in SEQS)
        assert acting >= 4, name
    for name in ("ding", "escobedo"):
        assert all(golden[f"{name}/{s}/n_rows"].max() > 0 for s in SEQS), name
    vis = golden["escobedo/drdo5/obs_visible"]
    assert vis.all(axis=1).any() and not vis.all()  # obstacles vanish inside the window
