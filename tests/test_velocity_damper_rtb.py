"""The velocity damper's rows against robotics-toolbox-python's NEO
(``Robot.link_collision_damper``), on rtb's own Panda and geometry, same configuration.

Skipped when ``roboticstoolbox`` is not installed (it is not in the ``test`` extra: it
brings about 20 packages, and its ``spatialgeometry`` needs ``coal``).  To run it::

    python3 -m venv /tmp/rtb && /tmp/rtb/bin/pip install -e ".[test,peers]"
    /tmp/rtb/bin/python -m pytest tests/test_velocity_damper_rtb.py

(measured: robotics-toolbox-python 1.5.0, spatialgeometry 1.4.2, coal 3.0.3 install beside
oacfw's pins without conflict.)  What it shows: the bound ``xi (d - d_s)/(d_i - d_s)`` is
rtb's to round-off; our row ``n^T J_p`` (world-frame Jacobian of the closest point) is minus
the finite-difference gradient of rtb's own distance, while rtb's row (``n^T`` times the
Jacobian of the collision shape's origin in that shape's frame, ``jacobe(..., tool=
shape.T)``) is not.
"""

from __future__ import annotations

import numpy as np
import pytest

from oacfw.robot import Q_READY

rtb = pytest.importorskip("roboticstoolbox", reason="robotics-toolbox-python is not "
                          "installed (optional peer; see this module's docstring to run it)")
sg = pytest.importorskip("spatialgeometry")
SE3 = pytest.importorskip("spatialmath").SE3

DI, DS, XI = 0.3, 0.05, 1.0  # NEO's example values, our defaults


def test_rows_and_bounds_against_neos_link_collision_damper():
    from oacfw_plugins.controllers._pairs import PairTerms
    from oacfw_plugins.controllers.velocity_damper import VelocityDamper, VelocityDamperParams

    panda = rtb.models.Panda()
    q = Q_READY.copy()
    ee = panda.fkine(q).t
    sphere = sg.Sphere(radius=0.05, pose=SE3(*(ee + [0.1, 0.05, 0.05])))
    start, end = panda.link_dict["panda_link1"], panda.link_dict["panda_hand"]
    links, _, _ = panda.get_path(start=start, end=end)
    shapes = [(link, col) for link in links for col in link.collision]

    def update(qq):
        panda.q = qq
        panda._update_link_tf(qq)
        panda.update()
        sphere.update()

    def distances(qq):
        update(qq)
        return np.array([col.closest_point(sphere, 10.0)[0] for _, col in shapes])

    update(q)
    A_rtb, b_rtb = panda.link_collision_damper(sphere, q, DI, DS, XI, start=start, end=end)
    d0 = distances(q)
    inside = d0 < DI
    assert A_rtb.shape == (int(inside.sum()), 7) and inside.sum() >= 5
    eps = 1e-6
    fd = np.array([(distances(q + eps * e) - distances(q - eps * e)) / (2 * eps)
                   for e in np.eye(7)]).T[inside]  # dd/dq of rtb's own distance
    update(q)
    ours, d_in = [], []
    for (link, col), d in zip(shapes, d0):
        if not d < DI:
            continue
        d, p_link, p_obs = col.closest_point(sphere, DI)
        n = (p_obs - p_link) / d
        tool = panda.fkine(q, end=link).inv() * SE3(p_link)
        J = panda.jacob0(q, end=link, tool=tool)  # world frame, at the closest point
        row = np.zeros(7)
        row[:J.shape[1]] = n @ J[:3]
        ours.append(row)
        d_in.append(d)
    ours, d_in = np.array(ours), np.array(d_in)
    # the bound: oacfw's formula on rtb's distances equals rtb's bin (static obstacle)
    P = len(d_in)
    terms = PairTerms(np.arange(P), np.zeros(P, int), np.ones(P, int), d_in, np.zeros((P, 3)),
                      np.zeros((P, 3)), ours, np.zeros(P))
    ctrl = VelocityDamper(VelocityDamperParams(xi=XI, d_i=DI, d_s=DS), _robot(), 1e-3)
    np.testing.assert_allclose(ctrl.bound(terms), b_rtb, atol=1e-12)
    # the rows: ours is -dd/dq; rtb's is not (frame and point of its Jacobian)
    np.testing.assert_allclose(ours, -fd, atol=1e-5)
    rtb_err = np.abs(A_rtb + fd).max(axis=1)
    assert np.mean(rtb_err > 1e-2) > 0.5, rtb_err


def _robot():
    from oacfw.robot import RobotModel

    return RobotModel()
