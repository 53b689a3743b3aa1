"""The law of ``main.cpp`` in Python: damped least-squares EE tracking with a velocity
damper against the closest obstacle, as an :class:`oacfw.remote.Session` (numpy only).

Equations (numbered as in ``main.cpp``)::

    (1) xd = [v_ref + Kp (p_ref - p) ; w_ref + Ko log3(R_ref R^T)]            (m rows)
    (2) w = sqrt(det(J J^T)),  alpha = mu(w) + eps,
        mu(w) = lambda0 (1 - w/w0)^2 for w < w0, else 0                  (paper eq. 11)
    (3) qd0 = J^T (J J^T + alpha I)^-1 xd                    (damped least squares)
    (4) closest visible obstacle i; when d < d_i: g = n^T J_p, b = xi (d - d_s)/(d_i - d_s)
        + n . v_o, and qd = qd0 - max(0, g qd0 - b) g^T / |g|^2   (if |g|^2 > 1e-6)
    (5) qd = clip(qd, qd_lower, qd_upper)                                   (eq. 2)

``tests/test_remote_cpp.py`` compares the C++ binary with this class step by step over a
DRDO episode (1e-12 rad/s).  Serve it with ``python -m oacfw.remote serve --session
dls_damper:DlsDamper`` (this directory on ``PYTHONPATH``).
"""

from __future__ import annotations

import math

import numpy as np

from oacfw.remote import Command, Session, StepInput


def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of ``R`` (3, 3) [rad]; below theta = 1e-8 its first-order form."""
    c = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    theta = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * v
    return (theta / (2.0 * math.sin(theta))) * v


class DlsDamper(Session):
    """Parameters (``controller.params``): ``xi`` [m/s] (1.0), ``d_i`` [m] (0.3), ``d_s``
    [m] (0.05), ``lambda0`` [1] (0.1), ``w0`` [1] (1e-3), ``regularization`` [1] (1e-6)."""

    name, version, features = "dls_damper_py", "1.0", ("kinematics",)

    def __init__(self, params: dict, dt: float):
        super().__init__(params, dt)
        g = params.get
        self.xi, self.d_i, self.d_s = g("xi", 1.0), g("d_i", 0.3), g("d_s", 0.05)
        self.lambda0, self.w0, self.eps = g("lambda0", 0.1), g("w0", 1e-3), g(
            "regularization", 1e-6)
        if not self.d_s < self.d_i:
            raise ValueError("need d_s < d_i [m]")

    def reset(self, state, obstacles) -> int:
        return 1

    def step(self, inp: StepInput, out: Command) -> None:
        kin, ref, obs = inp.kinematics, inp.reference, inp.obstacles
        m = ref.dim
        xd = np.empty(m)  # (1)
        xd[:3] = ref.linear_velocity + ref.position_gain * (ref.position - kin.ee_position)
        if m == 6:
            xd[3:] = ref.angular_velocity + ref.orientation_gain * log3(
                ref.rotation @ kin.ee_rotation.T)
        J = kin.ee_jacobian[:m]
        JJt = J @ J.T  # (2)
        w = math.sqrt(max(np.linalg.det(JJt), 0.0))
        mu = self.lambda0 * (1.0 - w / self.w0) * (1.0 - w / self.w0) if w < self.w0 else 0.0
        qd = J.T @ np.linalg.solve(JJt + (mu + self.eps) * np.eye(m), xd)  # (3)
        best = -1  # (4)
        for i in range(obs.count):
            if obs.visible[i] and kin.closest_link[i] >= 0 and (
                    best < 0 or kin.closest_distance[i] < kin.closest_distance[best]):
                best = i
        if best >= 0 and kin.closest_distance[best] < self.d_i:
            d, n, vo = kin.closest_distance[best], kin.closest_normal[best], obs.velocity[best]
            g = n @ kin.closest_jacobian[best]
            along = float(n @ vo) if np.all(np.isfinite(vo)) else 0.0
            b = self.xi * (d - self.d_s) / (self.d_i - self.d_s) + along
            gg, excess = float(g @ g), float(g @ qd) - b
            act = excess > 0.0 and gg > 1e-6
            if act:
                qd = qd - (excess / gg) * g
            out.n_rows[...], out.n_rows_active[...] = 1, int(act)
            out.cp_link[0], out.cp_position[0], out.cp_direction[0] = (
                kin.closest_link[best], kin.closest_point[best], -n)
            out.cp_magnitude[0], out.cp_distance[0] = -b, d
            out.cp_obstacle[0], out.cp_active[0] = best, act
        out.qd[:] = np.minimum(np.maximum(qd, kin.qd_lower), kin.qd_upper)  # (5)
        out.bounds_active[:] = out.qd != qd
