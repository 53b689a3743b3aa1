"""Shared, vectorised kinematics for the metrics that need Jacobians along a trace.

Not a plugin (no entry point): the ``manipulability`` and ``projection`` metrics both need
the translational Jacobian of every control point at every step, so it is computed once
per trace and cached (weakly keyed by the :class:`~oacfw.trace.Trace` object).

How it is fast: per step we make exactly one Pinocchio call, ``computeJointJacobians``,
and copy ``data.J`` (6x7, every joint's motion axis in the WORLD frame: column i is
``(v_i, w_i)``, the velocity of the point at the world origin and the angular velocity
when joint i moves at 1 rad/s), plus one ``updateFramePlacement`` for the EE.  Everything
else is batched numpy: the linear Jacobian of a point ``p`` fixed on the body of joint
``j`` is, column by column, ``v_i + w_i x p`` for the joints i that support j and 0 for the
others.  A 10,000-step trace costs about 25 ms of Pinocchio calls (AMD EPYC).  The batched
arrays are laid out with the steps innermost ((3, 7, K, T), (3, 3, n)), so every numpy loop
runs along the trace; laid out (T, K, 3, 7) the same products ran 7 elements at a time.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from oacfw._lazy import lazy_import
from oacfw.params import PluginParams

pin = lazy_import("pinocchio")

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass
class TraceKinematics:
    """Kinematics of every step of a trace.

    Attributes:
        J: world-frame joint Jacobian stack, shape (T, 6, 7) (rows v, w).
        ee_pos: EE (``panda_hand_tcp``) position, shape (T, 3) [m].
        support: shape (n_joints, 7) bool; ``support[j, i]`` = joint i+1 moves body j.
    """

    J: np.ndarray
    ee_pos: np.ndarray
    support: np.ndarray
    _cp_gram: np.ndarray | None = None

    def control_point_gram(self, link: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``J_p J_p^T`` (T, K, 3, 3) of the trace's control points (computed once).

        Entry (a, b) is ``sum_i J_p[a, i] J_p[b, i]`` over the 7 joints, summed joint by
        joint on the columns as :meth:`_point_columns` lays them out (a 3x7 matmul per
        point and step, 60,000 of them for a 10 s Flacco trace, took 3x as long).
        """
        if self._cp_gram is None or self._cp_gram.shape[:2] != link.shape:
            cols = self._point_columns(link, pos)  # (3, 7, K, T)
            gram = np.empty((3, 3, *cols.shape[2:]))
            for a in range(3):
                for b in range(a, 3):
                    gram[a, b] = gram[b, a] = (cols[a] * cols[b]).sum(axis=0)
            self._cp_gram = gram.transpose(3, 2, 0, 1)
        return self._cp_gram

    def ee_jacobian(self) -> np.ndarray:
        """EE Jacobian (T, 6, 7) in LOCAL_WORLD_ALIGNED (linear rows at the EE point)."""
        jac = self.J.copy()
        w = np.ascontiguousarray(self.J[:, 3:].transpose(1, 2, 0))  # (3, 7, T)
        jac[:, :3] += _cross_rows(w, np.ascontiguousarray(self.ee_pos.T)[:, None]
                                  ).transpose(2, 0, 1)
        return jac

    def point_jacobians(self, link: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Translational Jacobians of points fixed on bodies.

        Args:
            link: body joint index, shape (T, K) int; -1 (unused) and 0 (base) give zeros.
            pos: world positions, shape (T, K, 3) [m].

        Returns:
            (T, K, 3, 7): ``d pos / dt = J qd`` (a view of :meth:`_point_columns`).
        """
        return self._point_columns(link, pos).transpose(3, 2, 0, 1)

    def _point_columns(self, link: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """:meth:`point_jacobians` laid out (3, 7, K, T): row, joint, point, step.

        Column i is ``(v_i + w_i x p) * mask_i`` (mask_i: joint i moves the point's body).
        Laid out so, every numpy loop runs along the T steps; laid out (T, K, 3, 7) they
        run 7 elements at a time, 6x slower for the same products.
        """
        jt = np.ascontiguousarray(self.J.transpose(1, 2, 0))[:, :, None]  # (6, 7, 1, T)
        cols = _cross_rows(jt[3:], np.ascontiguousarray(pos.transpose(2, 1, 0))[:, None])
        cols += jt[:3]  # v_i + w_i x p (the same sums in either order)
        mask = self.support[np.clip(link, 0, self.support.shape[0] - 1)]
        mask &= (link >= 0)[..., None]
        cols *= mask.transpose(2, 1, 0)
        return cols


def _cross_rows(w: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``w x p`` along the first axis: w (3, ...), p (3, ...) -> (3, ...), the other
    dimensions broadcast.  Written row by row into one new array (no temporaries per
    product, no stacking copy); each element is ``a * b - c * d``."""
    shape = np.broadcast_shapes(w.shape[1:], p.shape[1:])
    out = np.empty((3, *shape))
    tmp = np.empty(shape)
    wx, wy, wz = w
    px, py, pz = p
    for row, (a, b, c, d) in enumerate(((wy, pz, wz, py), (wz, px, wx, pz), (wx, py, wy, px))):
        np.multiply(a, b, out=out[row])
        np.multiply(c, d, out=tmp)
        np.subtract(out[row], tmp, out=out[row])
    return out


def trace_kinematics(run) -> TraceKinematics:
    """The (cached) kinematics of ``run.trace``, computed with ``run.robot``'s model."""
    tr = run.trace
    hit = _CACHE.get(tr)
    if hit is not None:
        return hit
    robot = run.robot
    model, data = robot.model, robot.model.createData()
    q = np.ascontiguousarray(tr.q, dtype=float)
    T = q.shape[0]
    J = np.empty((T, 6, model.nv))
    ee = np.empty((T, 3))
    cjj, ufp, fid = pin.computeJointJacobians, pin.updateFramePlacement, robot.ee_frame
    ufp(model, data, fid)
    # views of data's memory, live across calls: a copy per step, no conversion
    data_J, data_ee = data.J, data.oMf[fid].translation
    for k in range(T):
        cjj(model, data, q[k])
        J[k] = data_J
        ufp(model, data, fid)
        ee[k] = data_ee
    support = np.zeros((model.njoints, model.nv), bool)
    for j in range(1, model.njoints):
        for s in model.supports[j]:
            if s > 0:
                jm = model.joints[s]
                support[j, jm.idx_v:jm.idx_v + jm.nv] = True
    kin = TraceKinematics(J, ee, support)
    _CACHE[tr] = kin
    return kin


def det3(M: np.ndarray) -> np.ndarray:
    """Determinants of a stack of 3x3 matrices (..., 3, 3), closed form."""
    a, b, c = M[..., 0, 0], M[..., 0, 1], M[..., 0, 2]
    d, e, f = M[..., 1, 0], M[..., 1, 1], M[..., 1, 2]
    g, h, i = M[..., 2, 0], M[..., 2, 1], M[..., 2, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def smallest_eigenvectors(M: np.ndarray, gap: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Unit eigenvector of the smallest eigenvalue of symmetric 3x3 matrices, closed form.

    Vectorised (``np.linalg.eigh`` on 10^4-10^5 small matrices costs 0.1-0.2 s, this about
    10 ms): the smallest eigenvalue from the trigonometric solution of the characteristic
    cubic, the eigenvector as the largest cross product of two rows of ``M - lambda_min I``.
    It is accurate when the two smallest eigenvalues are apart; matrices where they are
    within ``gap`` times the largest are flagged (their minimum axis is ill-conditioned or
    not unique) for the caller to treat with ``eigh``.

    Args:
        M: (n, 3, 3) symmetric positive semi-definite.

    Returns:
        (v_min (n, 3), flagged (n,) bool; v_min is NaN where flagged).
    """
    n = M.shape[0]
    # laid out (3, 3, n): every numpy loop runs along the n matrices, not 3 elements at a time
    Mt = np.ascontiguousarray(M.transpose(1, 2, 0))
    a00, a11, a22 = Mt[0, 0], Mt[1, 1], Mt[2, 2]
    a01, a02, a12 = Mt[0, 1], Mt[0, 2], Mt[1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01**2 + a02**2 + a12**2
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    eye = np.eye(3)[:, :, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        B = (Mt - q * eye) / p
        r = np.clip(det3(B.transpose(2, 0, 1)) / 2.0, -1.0, 1.0)
    phi = np.arccos(np.nan_to_num(r, nan=1.0)) / 3.0
    l_max = q + 2.0 * p * np.cos(phi)
    l_min = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    l_mid = 3.0 * q - l_max - l_min
    A = Mt - l_min * eye  # A[i]: row i of M - lambda_min I, (3, n)
    c = np.stack([_cross_rows(A[0], A[1]), _cross_rows(A[0], A[2]),
                  _cross_rows(A[1], A[2])])  # (3 candidates, 3, n)
    norms = np.sqrt(c[:, 0] ** 2 + c[:, 1] ** 2 + c[:, 2] ** 2)  # (3 candidates, n)
    rows = np.arange(n)
    best = np.argmax(norms, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = c[best, :, rows] / norms[best, rows][:, None]
    flagged = ~((l_mid - l_min) > gap * np.maximum(l_max, 0.0) + 1e-300)
    flagged |= ~np.isfinite(v).all(axis=1)
    v[flagged] = np.nan
    return v, flagged


class JumpParams(PluginParams):
    """The parameters of :func:`control_point_jumps`, shared by the metrics that count
    control-point jumps (``manipulability``, ``safety``), so both count the same jumps."""

    switch_speed: float = Field(
        5.0, gt=0.0, description="a control point moving faster than this jumped [m/s]")
    jump_distance: float = Field(
        0.01, ge=0.0, description="a switch is a genuine jump only if the point lands more "
        "than this far from where it last held still [m]")
    jump_hold: float = Field(
        0.02, gt=0.0, description="... and then holds its new place (no further switch) for "
        "at least this long [s]; other switches are chatter")


def control_point_switches(trace, switch_speed: float) -> np.ndarray:
    """Steps at which a control-point slot jumped to another place on the robot.

    A slot "switches" at step t when it is used at t-1 and t (``cp_link >= 0``) and either
    its body changed or its position moved faster than ``switch_speed`` [m/s] (a point
    fixed on the Panda moves at most about 2 m/s, so a faster displacement is a jump to
    another point, e.g. Ding's/Escobedo's closest point leaving one link for another).

    Returns:
        (T, K) bool; row 0 is False.
    """
    link, pos = trace.cp_link, trace.cp_pos
    out = np.zeros(link.shape, bool)
    if link.shape[0] < 2 or link.shape[1] == 0:
        return out
    used = link >= 0
    both = used[1:] & used[:-1]
    moved = np.linalg.norm(pos[1:] - pos[:-1], axis=-1) > switch_speed * trace.dt
    out[1:] = both & ((link[1:] != link[:-1]) | moved)
    return out



@dataclass(frozen=True)
class Jumps:
    """The control-point switches of a trace, split into genuine jumps and chatter.

    Attributes:
        genuine: (T, K) bool; True at the step where a slot's point arrives at a place it
            then keeps for at least ``min_hold`` [s] (no further switch) and that lies more
            than ``min_distance`` [m] from where the point last held still.
        chatter: (T, K) bool; every other switch (reverted, or followed by another one,
            within ``min_hold``, or a hop of at most ``min_distance``): e.g. the numerical
            limit cycle of a nearest-part rule between two near-tied body parts.
        source: (T, K) int; at a genuine jump, the step the point last held still before
            it (the end of the previous held stretch); -1 elsewhere.
    """

    genuine: np.ndarray
    chatter: np.ndarray
    source: np.ndarray


def control_point_jumps(trace, switch_speed: float, min_distance: float,
                        min_hold: float) -> Jumps:
    """Split :func:`control_point_switches` into genuine jumps and chatter.

    Per slot, the switches cut the steps where it is used (``cp_link >= 0``) into
    stretches with no switch; a stretch lasting at least ``min_hold`` [s] is *held*.  A held
    stretch starts with a genuine jump when its first point is more than ``min_distance``
    [m] from the last point of the previous held stretch (a change of body part, or of place
    on one body); every other switch is chatter.  A limit cycle A, B, A, B, ... that settles
    on B thus counts one genuine jump (A -> B, if B is far enough from A), the rest chatter;
    one that settles back on A counts none.
    """
    sw = control_point_switches(trace, switch_speed)
    link, pos = trace.cp_link, trace.cp_pos
    T, K = link.shape
    genuine, chatter = np.zeros((T, K), bool), np.zeros((T, K), bool)
    source = np.full((T, K), -1, np.int64)
    hold = max(1, int(np.ceil(min_hold / trace.dt - 1e-9)))
    for k in range(K):
        steps = np.flatnonzero(link[:, k] >= 0)
        if steps.size < 2:
            continue
        cut = np.flatnonzero(sw[steps, k])  # stretches start here (indices into steps)
        starts = np.r_[0, cut]
        ends = np.r_[cut, steps.size]  # exclusive
        last = None  # step where the point last held still
        for a, b in zip(starts.tolist(), ends.tolist()):
            held = steps[b - 1] - steps[a] + 1 >= hold
            t0 = steps[a]
            if held and last is not None and a > 0 and \
                    np.linalg.norm(pos[t0, k] - pos[last, k]) > min_distance:
                genuine[t0, k], source[t0, k] = True, last
            elif a > 0:
                chatter[t0, k] = True
            if held:
                last = steps[b - 1]
    return Jumps(genuine, chatter, source)
