"""The Franka Emika Panda through Pinocchio: kinematics, Jacobians, distances, IK.

The model is example-robot-data's ``panda.urdf`` (a maintained package, not a copied file),
reduced to the 7 arm joints with Pinocchio's ``buildReducedModel`` (fingers locked closed).
Its joint position and velocity limits are libfranka's; the acceleration and jerk limits,
which a URDF cannot carry, come from libfranka's documentation (see :data:`QDD_MAX`).

Distances use the primitive collision model ``panda_collision.urdf`` of the same package
(13 capsules, each given there as a cylinder with two end spheres, which we merge into one
coal ``Capsule`` — the same solid), evaluated by Pinocchio's collision module (coal).  The
capsules enclose the visual meshes; ``tests/test_robot.py`` checks this against the meshes.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
from dataclasses import dataclass
from operator import le as _le
from operator import lt as _lt
from pathlib import Path

import numpy as np

from oacfw._lazy import lazy_import
from oacfw.errors import OacfwError

pin = lazy_import("pinocchio")

#: libfranka's joint acceleration limits [rad/s^2].
QDD_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: libfranka's joint jerk limits [rad/s^3].
JERK_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
#: The Panda's "ready" posture (franka_ros / MoveIt) [rad].
Q_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
#: Tool frame used as the end-effector: the centre between the fingertips.
EE_FRAME = "panda_hand_tcp"


@dataclass(frozen=True)
class PandaFiles:
    """Where example-robot-data installed the Panda description."""

    share: Path  # <site-packages>/cmeel.prefix/share, Pinocchio's package_dirs
    urdf: Path  # visual/collision meshes
    collision_urdf: Path  # capsule primitives
    srdf: Path


@functools.cache
def panda_files() -> PandaFiles:
    """Locate the Panda files of the installed ``example-robot-data`` distribution.

    Raises:
        OacfwError: if the distribution is not installed or lacks the files.
    """
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError:
        raise OacfwError("example-robot-data is not installed: pip install example-robot-data")
    for f in files:
        p = str(f).replace("\\", "/")
        if p.endswith("robots/panda_description/urdf/panda.urdf"):
            urdf = Path(f.locate()).resolve()
            desc = urdf.parent.parent
            return PandaFiles(
                share=desc.parent.parent.parent, urdf=urdf,
                collision_urdf=desc / "urdf" / "panda_collision.urdf",
                srdf=desc / "srdf" / "panda.srdf",
            )
    raise OacfwError("example-robot-data has no robots/panda_description/urdf/panda.urdf")


def _merge_capsules(geom: pin.GeometryModel) -> pin.GeometryModel:
    """Merge each cylinder + two end spheres of equal radius into one coal Capsule."""
    import coal

    out = pin.GeometryModel()
    objs = list(geom.geometryObjects)
    i = 0
    while i < len(objs):
        go = objs[i]
        if isinstance(go.geometry, coal.Cylinder):
            r, h = go.geometry.radius, 2.0 * go.geometry.halfLength
            caps = [o for o in objs[i + 1:i + 3] if isinstance(o.geometry, coal.Sphere)]
            if len(caps) != 2 or any(abs(c.geometry.radius - r) > 1e-9 for c in caps):
                raise OacfwError(f"collision model: {go.name} is not a capsule")
            out.addGeometryObject(pin.GeometryObject(
                go.name.rsplit("_", 1)[0] + f"_capsule{i}", go.parentJoint, go.parentFrame,
                go.placement, coal.Capsule(r, h)))
            i += 3
        else:
            out.addGeometryObject(go)
            i += 1
    return out


@functools.cache
def _load() -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    files = panda_files()
    full = pin.buildModelFromUrdf(str(files.urdf))
    prim = pin.buildGeomFromUrdf(full, str(files.collision_urdf), pin.COLLISION,
                                 package_dirs=[str(files.share)])
    mesh = pin.buildGeomFromUrdf(full, str(files.urdf), pin.COLLISION,
                                 package_dirs=[str(files.share)])
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    q_lock = pin.neutral(full)
    model, (prim_r, mesh_r) = pin.buildReducedModel(full, [prim, mesh], lock, q_lock)
    return model, _merge_capsules(prim_r), mesh_r


def manipulability(jac: np.ndarray) -> float:
    """Yoshikawa's manipulability ``w = sqrt(det(J J^T))`` of eq. (20), for J (m, n).

    Closed-form 3x3 determinant for m = 3 (this runs in the 1 kHz loop); 0 when singular.
    """
    M = jac @ jac.T
    if M.shape[0] == 3:
        (a, b, c), (d, e, f), (g, h, i) = M.tolist()
        det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    else:
        det = float(np.linalg.det(M))
    return math.sqrt(det) if det > 0.0 else 0.0


def skew_cross_jacobian(jac6: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Translational Jacobian of a point at offset ``r`` from a joint's origin.

    Args:
        jac6: the joint's 6xn Jacobian in LOCAL_WORLD_ALIGNED, rows (v, omega).
        r: point minus joint origin, shape (3,) [m], world frame.

    Returns:
        (3, n) Jacobian ``J_v - [r]x J_w`` (since v_p = v_j + w x r).
    """
    jw = jac6[3:]
    return jac6[:3] + np.cross(jw.T, r).T


@dataclass(frozen=True)
class Reach:
    """The sphere the end-effector cannot leave: every EE position within the joint limits
    is at most ``radius`` from ``centre`` (joint 2's origin, the shoulder, which joint 1
    does not move).

    Attributes:
        centre: the shoulder, shape (3,) [m], world frame.
        radius: the largest EE distance from it [m].
    """

    centre: np.ndarray
    radius: float


@functools.cache
def sampled_reach() -> tuple[Reach, np.ndarray]:
    """A lower bound of the Panda's :class:`Reach` (the best of 256 seeded random
    configurations within the limits, ~5 ms) and that configuration [rad]: a position
    nearer the shoulder than this radius is surely reachable by distance."""
    robot = RobotModel()
    robot.update(Q_READY)
    centre = robot.joint_origin(2).copy()
    starts = np.random.default_rng(0).uniform(robot.q_lower, robot.q_upper, (256, 7))
    far = []
    for q in starts:
        robot.update(q)
        far.append(float(np.linalg.norm(robot.ee_position() - centre)))
    k = int(np.argmax(far))
    return Reach(centre, far[k]), starts[k]


@functools.cache
def reach() -> Reach:
    """The Panda's :class:`Reach`: the largest shoulder-to-EE distance within the joint
    limits, maximised with SciPy's L-BFGS-B (bounds = the limits, gradient 2 J^T (p - c))
    from :func:`sampled_reach`'s configuration (~0.3 s once per process: ask
    :func:`sampled_reach` first)."""
    from scipy.optimize import minimize

    robot = RobotModel()
    low, q0 = sampled_reach()
    centre = low.centre

    def cost(q: np.ndarray) -> tuple[float, np.ndarray]:
        robot.update(q)
        d = robot.ee_position() - centre
        return -float(d @ d), -2.0 * robot.ee_jacobian(3).T @ d

    out = minimize(cost, q0, jac=True, method="L-BFGS-B",
                   bounds=list(zip(robot.q_lower, robot.q_upper)))
    return Reach(centre, max(low.radius, math.sqrt(-float(out.fun))))


class RobotModel:
    """Kinematics of the 7-DoF Panda with its own Pinocchio ``Data``.

    Create one per user (controller, runner, metric): instances share the immutable model
    but never the mutable data.  Call :meth:`update` once per configuration; every query
    after it reads the cached FK and joint Jacobians.

    Attributes:
        model: the reduced Pinocchio model (nq = nv = 7).
        q_lower, q_upper: joint position limits, shape (7,) [rad].
        qd_max: joint velocity limits, shape (7,) [rad/s].
        qdd_max: joint acceleration limits, shape (7,) [rad/s^2].
        jerk_max: joint jerk limits, shape (7,) [rad/s^3].
        ee_frame: Pinocchio frame id of the end-effector (``panda_hand_tcp``).
    """

    n = 7

    def __init__(self) -> None:
        self.model, self.capsules, self.meshes = _load()
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.data = self.model.createData()
        self.q_lower = self.model.lowerPositionLimit.copy()
        self.q_upper = self.model.upperPositionLimit.copy()
        self.qd_max = self.model.velocityLimit.copy()
        self._limits = np.stack([self.q_lower, self.q_upper])
        self._bound_lo = np.stack([-self.qd_max, np.zeros(7)])
        self._bound_hi = np.stack([np.zeros(7), self.qd_max])
        self._free = np.stack([-self.qd_max, self.qd_max])  # eq. (2) away from the limits
        self._lo_list, self._hi_list = self.q_lower.tolist(), self.q_upper.tolist()
        self._qd_list = self.qd_max.tolist()
        self._neg_qd_list = (-self.qd_max).tolist()
        self._band_dt = 0.0
        self.qdd_max = QDD_MAX.copy()
        self.jerk_max = JERK_MAX.copy()
        self.ee_frame = self.model.getFrameId(EE_FRAME)
        # live views of the EE placement in ``data`` (its frames never move in memory):
        # reading them through ``data.oMf[...]`` costs ~1 us a call at 1 kHz
        pose = self.data.oMf[self.ee_frame]
        self._ee_translation, self._ee_rotation = pose.translation, pose.rotation
        self.q = np.full(7, np.nan)

    # --- kinematics -------------------------------------------------------------------
    def update(self, q: np.ndarray) -> None:
        """FK, joint Jacobians and frame placements at ``q`` (shape (7,) [rad])."""
        pin.computeJointJacobians(self.model, self.data, q)  # also runs forwardKinematics
        pin.updateFramePlacements(self.model, self.data)
        self.q = q

    def link_name(self, joint: int) -> str:
        """Name of the body moved by ``joint`` (``panda_link0`` for the base, 0)."""
        return f"panda_link{joint}"

    def ee_position(self) -> np.ndarray:
        """EE position, shape (3,) [m] (a live view: the next :meth:`update` changes it)."""
        return self._ee_translation

    def ee_rotation(self) -> np.ndarray:
        """EE orientation, shape (3, 3) (a live view: the next :meth:`update` changes it)."""
        return self._ee_rotation

    def ee_jacobian(self, dim: int = 6) -> np.ndarray:
        """EE Jacobian in LOCAL_WORLD_ALIGNED, shape (dim, 7): dim 3 (linear) or 6."""
        jac = pin.getFrameJacobian(self.model, self.data, self.ee_frame, self._lwa)
        return jac[:dim]

    def joint_origin(self, joint: int) -> np.ndarray:
        """World position of ``joint``'s origin, shape (3,) [m]."""
        return self.data.oMi[joint].translation

    def joint_jacobian(self, joint: int) -> np.ndarray:
        """6x7 Jacobian of ``joint``'s frame in LOCAL_WORLD_ALIGNED."""
        return pin.getJointJacobian(self.model, self.data, joint, self._lwa)

    def point_jacobian(self, joint: int, point: np.ndarray) -> np.ndarray:
        """Translational Jacobian of a point fixed on ``joint``'s body.

        Args:
            joint: Pinocchio joint index (0 = base, whose Jacobian is zero).
            point: the point's current world position, shape (3,) [m].

        Returns:
            (3, 7) Jacobian: d(point)/dt = J qd.
        """
        if joint == 0:
            return np.zeros((3, 7))
        return skew_cross_jacobian(self.joint_jacobian(joint), point - self.joint_origin(joint))

    def point_on_link(self, joint: int, local: np.ndarray) -> np.ndarray:
        """World position of a point given in ``joint``'s frame, shape (3,) [m]."""
        return self.data.oMi[joint].act(local)

    def joint_velocity_bounds(self, q: np.ndarray, dt: float,
                              out: np.ndarray | None = None) -> np.ndarray:
        """Eq. (2) joint-velocity bounds at ``q``: ``out[0] <= qd <= out[1]`` [rad/s].

        Interpretation: eq. (2) zeroes the bound once a joint is at its limit; at a discrete
        rate a full-speed step could still cross the limit by ``qd_max dt``, so the bound
        is also capped at ``(q_limit - q)/dt`` (never past zero), which keeps q inside:
        ``lb = clip((q_l - q)/dt, -qd_max, 0)``, ``ub = clip((q_u - q)/dt, 0, qd_max)``.

        Args:
            q: joint positions, shape (7,) [rad].
            dt: control period [s].
            out: optional (2, 7) buffer to write into (rows: lower, upper).

        Returns:
            (2, 7) array of bounds (``out`` if given).
        """
        out = np.empty((2, 7)) if out is None else out
        if self._away_from_limits(q.tolist(), dt):
            np.copyto(out, self._free)
            return out
        np.subtract(self._limits, q, out=out)  # four ufunc calls on a (2, 7) block
        out *= 1.0 / dt
        np.maximum(out, self._bound_lo, out=out)
        np.minimum(out, self._bound_hi, out=out)
        return out

    def _away_from_limits(self, q: list[float], dt: float) -> bool:
        """Every joint farther than ``qd_max dt`` from its limits, where eq. (2) is just
        ``|qd| <= qd_max``.  ``map`` over operator functions: no generator frame."""
        if dt != self._band_dt:  # the band within qd_max dt of the limits, per dt
            self._band_dt = dt
            self._safe_lo = (self.q_lower + self.qd_max * dt).tolist()
            self._safe_hi = (self.q_upper - self.qd_max * dt).tolist()
        return all(map(_lt, self._safe_lo, q)) and all(map(_lt, q, self._safe_hi))

    def clip_velocity(self, q: list[float], qd: list[float], dt: float) -> list[float]:
        """Clip a command to the :meth:`joint_velocity_bounds` at ``q``, in plain floats.

        Plants call this every step on 7 values, where Python floats beat numpy's per-call
        overhead.  Fast path: every joint more than ``qd_max dt`` from its limits and every
        command within ``qd_max`` means nothing to clip.

        Args:
            q: joint positions [rad], 7 floats.
            qd: commanded joint velocities [rad/s], 7 floats.
            dt: control period [s].

        Returns:
            The clipped command (``qd`` itself when nothing was clipped).
        """
        if (self._away_from_limits(q, dt)
                and all(map(_le, self._neg_qd_list, qd)) and all(map(_le, qd, self._qd_list))):
            return qd
        inv_dt = 1.0 / dt
        out = []
        for v, x, lo, hi, vmax in zip(qd, q, self._lo_list, self._hi_list, self._qd_list):
            lb = min(max((lo - x) * inv_dt, -vmax), 0.0)
            ub = max(min((hi - x) * inv_dt, vmax), 0.0)
            out.append(lb if v < lb else ub if v > ub else v)
        return out

    # --- inverse kinematics -----------------------------------------------------------
    def inverse_kinematics(self, position: np.ndarray, rotation: np.ndarray | None,
                           q_init: np.ndarray = Q_READY, tol: float = 1e-10,
                           max_iter: int = 500) -> np.ndarray:
        """Damped closed-loop IK of the EE frame, starting from ``q_init``.

        Args:
            position: target EE position, shape (3,) [m].
            rotation: target orientation (3, 3), or ``None`` to leave it free.
            q_init: start configuration [rad]; the solution is the nearest one reached by
                Gauss-Newton descent from it, within the joint limits.

        Raises:
            OacfwError: if the target is not reached within 1e-6 m / 1e-6 rad.
        """
        q = np.array(q_init, float)
        target = pin.SE3(np.eye(3) if rotation is None else rotation, np.asarray(position))
        for _ in range(max_iter):
            self.update(q)
            cur = self.data.oMf[self.ee_frame]
            err = np.concatenate([target.translation - cur.translation,
                                  pin.log3(target.rotation @ cur.rotation.T)])
            jac = self.ee_jacobian(6)
            if rotation is None:
                err, jac = err[:3], jac[:3]
            if np.linalg.norm(err) < tol:
                break
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-8 * np.eye(len(err)), err)
            q = np.clip(q + dq, self.q_lower, self.q_upper)
        self.update(q)
        if np.linalg.norm(err) > 1e-6:
            raise OacfwError(f"IK did not reach {np.round(position, 4).tolist()} "
                             f"(residual {np.linalg.norm(err):.2e})")
        return q
