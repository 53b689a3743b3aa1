"""The Panda in PyBullet: import, connection, robot and obstacle bodies, contacts, camera.

Shared by the ``pybullet`` plant (:mod:`oacfw_plugins.plants.pybullet`) and the replay and
animation tools (:mod:`oacfw_plugins.plants.pybullet_tools`).  Nothing here imports
PyBullet at module import time: :func:`import_pybullet` does it on first use, with the
build banner that PyBullet prints on import kept out of the user's output.

Geometry:

* The robot is example-robot-data's ``panda.urdf`` (the file :class:`oacfw.robot.RobotModel`
  loads into Pinocchio), fixed base, with its STL collision meshes (PyBullet collides their
  convex hulls).  Fingers are held closed at q = 0 (Pinocchio's reduced model locks them
  there too) by a position motor.
* Self-collision: ``URDF_USE_SELF_COLLISION`` alone (PyBullet then skips only
  parent-child pairs).  ``URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS`` would not do for a
  serial arm: every link is an ancestor of the ones after it, so it would switch off every
  pair of the chain, including the link6-link2 collision this plant must see.  Instead the
  pairs that the Panda's SRDF (``panda.srdf``, MoveIt's) lists under ``disable_collisions``
  are filtered out with ``setCollisionFilterPair``: ``"srdf"`` takes all 35 of them
  (reasons Adjacent, Default and Never), ``"adjacent"`` only the 13 Adjacent/Default pairs
  (links that touch by construction, e.g. panda_link7-panda_hand through the massless
  panda_link8, or the two closed fingers).  On 2000 random configurations inside the joint
  limits both give exactly the same contacts (the Never pairs never touched; the tests
  repeat this on 300), and ``"srdf"`` is cheaper: ``stepSimulation`` of the moving arm
  costs 44 us here with it, 55 us with ``"adjacent"``, 43 us without self-collision
  (Dantzig solver; 72/82/71 us with PGS).
* Obstacles are mass-0 spheres (Bullet's static bodies: they collide with the robot but
  no contact moves them), teleported each step with ``resetBasePositionAndOrientation``.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from oacfw.errors import OacfwError
from oacfw.robot import panda_files

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
EE_LINK = "panda_hand_tcp"
BASE_LINK = "panda_link0"
#: A sphere enclosing panda_link0's collision mesh (centre [m], radius [m]).
BASE_SPHERE, BASE_SPHERE_RADIUS = (-0.04, 0.0, 0.07), 0.2
#: Where an obstacle without a finite position is parked (out of reach of the arm).
PARK = (0.0, 0.0, -100.0)

_pb = None


class PyBulletMissing(OacfwError):
    """PyBullet is not installed but a PyBullet feature was asked for."""


class _Quiet:
    """Point file descriptors 1 and 2 at /dev/null (C-level prints of PyBullet)."""

    def __enter__(self):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # a closed or replaced stream: nothing to flush
                pass
        self.saved = []
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            for fd in (1, 2):
                self.saved.append((fd, os.dup(fd)))
                os.dup2(null, fd)
            os.close(null)
        except OSError:  # no real file descriptors (embedded interpreter): stay loud
            self.__exit__()
        return self

    def __exit__(self, *exc):
        try:
            ctypes.CDLL(None).fflush(None)
        except Exception:  # not a POSIX libc: the text may show, nothing else changes
            pass
        for fd, copy in self.saved:
            os.dup2(copy, fd)
            os.close(copy)
        self.saved = []
        return False


def import_pybullet():
    """Import and return the ``pybullet`` module, without its build banner.

    PyBullet 3.2.x prints ``pybullet build time: ...`` from C on import (to stderr in
    3.2.7, to stdout in some builds), so both file descriptors are pointed at /dev/null
    around the import and the C stdio buffers flushed before they are restored.

    Raises:
        PyBulletMissing: with the install command, if pybullet is not installed.
    """
    global _pb
    if _pb is not None:
        return _pb
    if sys.modules.get("pybullet") is not None:  # imported already: no banner to hide
        _pb = sys.modules["pybullet"]
        return _pb
    try:
        with _Quiet():
            import pybullet
    except ImportError as exc:
        raise PyBulletMissing(
            "plant 'pybullet' needs PyBullet, which is not installed: "
            "pip install 'oacfw[pybullet]' (or pip install pybullet)") from exc
    _pb = pybullet
    return _pb


def srdf_disabled_pairs(which: str = "srdf") -> list[tuple[str, str]]:
    """Link pairs the Panda SRDF excludes from self-collision checking.

    Args:
        which: ``"srdf"`` for every ``disable_collisions`` entry, ``"adjacent"`` for those
            with reason Adjacent or Default only.
    """
    root = ET.parse(panda_files().srdf).getroot()
    keep = None if which == "srdf" else {"Adjacent", "Default"}
    return [(d.get("link1"), d.get("link2")) for d in root.iter("disable_collisions")
            if keep is None or d.get("reason") in keep]


@dataclass
class Contact:
    """One contact pair seen in a step (the deepest point of the pair)."""

    link_a: str
    other: str  # a robot link name or "obstacle:<i>"
    distance: float  # [m], <= 0: penetration depth


class PandaSim:
    """One PyBullet physics server with the Panda and ``n_obstacles`` sphere bodies.

    Args:
        gui: open the GUI (needs a display) instead of the headless DIRECT server.
        self_collision: load the robot with ``URDF_USE_SELF_COLLISION``.
        exclude: which SRDF pairs to exclude from self-collision (see the module docs).
        gravity: apply g = 9.81 m/s^2 along -z.
        dt: physics time step [s] (the control period).
        solver_iterations: PyBullet's ``numSolverIterations``.
        solver: ``"pgs"``, Bullet's default projected Gauss-Seidel (sequential impulse)
            with ``solver_iterations``, or ``"dantzig"``, the MLCP solver with Dantzig's
            pivoting method (falls back to PGS when it fails).
        visuals: load the visual meshes (default: only with the GUI).  Only rendering needs
            them, and skipping them cuts ``loadURDF`` from about 500 ms to 7 ms here.
    """

    def __init__(self, gui: bool = False, self_collision: bool = True, exclude: str = "srdf",
                 gravity: bool = True, dt: float = 1e-3, solver_iterations: int = 50,
                 visuals: bool | None = None, solver: str = "pgs"):
        pb = self.pb = import_pybullet()
        if gui:
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                         or os.environ.get("WAYLAND_DISPLAY")):
                raise OacfwError(
                    "the PyBullet GUI needs a display (DISPLAY is not set); headless, run "
                    "with plant.gui=false and look at the run with "
                    "oacfw-animate RUN_DIR -o run.gif (or check it with oacfw-replay --direct)")
            self.cid = pb.connect(pb.GUI)
        else:
            self.cid = pb.connect(pb.DIRECT)
        if self.cid < 0:
            raise OacfwError("could not start a PyBullet physics server"
                             + (" with a GUI" if gui else ""))
        self.gui = gui
        c = self.cid
        try:
            if gui:
                pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=c)
                pb.resetDebugVisualizerCamera(1.6, 50.0, -25.0, (0.3, 0.0, 0.3),
                                              physicsClientId=c)
            pb.setTimeStep(dt, physicsClientId=c)
            pb.setPhysicsEngineParameter(numSolverIterations=int(solver_iterations),
                                         physicsClientId=c)
            if solver == "dantzig":
                with _Quiet():  # PyBullet prints "switched solver" from C
                    pb.setPhysicsEngineParameter(
                        constraintSolverType=pb.CONSTRAINT_SOLVER_LCP_DANTZIG,
                        numNonContactInnerIterations=2, physicsClientId=c)
            elif solver != "pgs":
                raise ValueError(f"solver must be 'dantzig' or 'pgs', got {solver!r}")
            pb.setGravity(0.0, 0.0, -9.81 if gravity else 0.0, physicsClientId=c)
            flags = pb.URDF_USE_INERTIA_FROM_FILE
            if self_collision:
                flags |= pb.URDF_USE_SELF_COLLISION
            if not (gui if visuals is None else visuals):
                flags |= pb.URDF_IGNORE_VISUAL_SHAPES
            files = panda_files()
            pb.setAdditionalSearchPath(str(files.share), physicsClientId=c)
            self.robot = pb.loadURDF(str(files.urdf), useFixedBase=True, flags=flags,
                                     physicsClientId=c)
            self._index_links()
            if self_collision:
                for a, b in srdf_disabled_pairs(exclude):
                    pb.setCollisionFilterPair(self.robot, self.robot, self.link_index[a],
                                              self.link_index[b], 0, physicsClientId=c)
            self.obstacle_ids: list[int] = []
            self.obstacle_radius: list[float] = []
            self._near_base: list[bool] = []
            self._obstacle_at: list[tuple[float, float, float]] = []
        except BaseException:
            self.close()
            raise

    def _index_links(self) -> None:
        pb, c, r = self.pb, self.cid, self.robot
        self.link_index = {BASE_LINK: -1}
        joint_index, efforts = {}, {}
        for j in range(pb.getNumJoints(r, physicsClientId=c)):
            info = pb.getJointInfo(r, j, physicsClientId=c)
            name = info[1].decode()
            joint_index[name] = j
            efforts[name] = float(info[10])
            self.link_index[info[12].decode()] = j
        self.link_names = {v: k for k, v in self.link_index.items()}
        missing = [n for n in ARM_JOINTS + FINGER_JOINTS if n not in joint_index]
        if missing:
            raise OacfwError(f"the Panda URDF in PyBullet lacks joints {missing}")
        self.arm = [joint_index[n] for n in ARM_JOINTS]
        self.fingers = [joint_index[n] for n in FINGER_JOINTS]
        #: URDF effort limits of the arm joints [Nm]: the motors' maximum torques.
        self.max_torque = np.array([efforts[n] for n in ARM_JOINTS])
        self.ee_link = self.link_index[EE_LINK]

    # --- robot -----------------------------------------------------------------------
    def set_configuration(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Teleport the arm to ``q`` (7,) [rad] with velocity ``qd`` (default 0); fingers
        closed and held there by a position motor."""
        pb, c, r = self.pb, self.cid, self.robot
        for i, j in enumerate(self.arm):
            pb.resetJointState(r, j, float(q[i]), 0.0 if qd is None else float(qd[i]),
                               physicsClientId=c)
        for j in self.fingers:
            pb.resetJointState(r, j, 0.0, 0.0, physicsClientId=c)
        pb.setJointMotorControlArray(r, self.fingers, pb.POSITION_CONTROL,
                                     targetPositions=[0.0, 0.0], forces=[100.0, 100.0],
                                     physicsClientId=c)

    def show_configuration(self, q: np.ndarray) -> None:
        """Teleport the arm to ``q`` in one call (for viewers: velocities untouched)."""
        self.pb.resetJointStatesMultiDof(self.robot, self.arm, [[float(v)] for v in q],
                                         physicsClientId=self.cid)

    def link_position(self, link: str) -> np.ndarray:
        """World position of a link frame (the URDF link origin), shape (3,) [m]."""
        st = self.pb.getLinkState(self.robot, self.link_index[link],
                                  computeForwardKinematics=True, physicsClientId=self.cid)
        return np.array(st[4])

    # --- obstacles ---------------------------------------------------------------------
    def add_obstacle(self, radius: float, rgba=(0.9, 0.1, 0.1, 1.0),
                     visual_radius: float | None = None, collide: bool = True) -> int:
        """Add a mass-0 sphere (collision radius ``radius`` [m]); returns its slot."""
        pb, c = self.pb, self.cid
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius,
                                      physicsClientId=c) if collide else -1
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=visual_radius or radius,
                                   rgbaColor=list(rgba), physicsClientId=c)
        body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col,
                                  baseVisualShapeIndex=vis, basePosition=PARK,
                                  physicsClientId=c)
        self.obstacle_ids.append(body)
        self.obstacle_radius.append(radius)
        self._near_base.append(False)
        self._obstacle_at.append(PARK)
        return len(self.obstacle_ids) - 1

    def add_marker(self, position, radius: float = 0.006, rgba=(0.1, 0.7, 0.2, 1.0)) -> int:
        """A visual-only sphere (no collision), e.g. to draw a reference path."""
        pb, c = self.pb, self.cid
        vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba),
                                   physicsClientId=c)
        return pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1,
                                  baseVisualShapeIndex=vis,
                                  basePosition=[float(x) for x in position],
                                  physicsClientId=c)

    def move_obstacles(self, position: np.ndarray) -> None:
        """Teleport obstacle ``i`` to ``position[i]`` (N, 3) [m]; NaN rows are parked."""
        pb, c = self.pb, self.cid
        for i, body in enumerate(self.obstacle_ids):
            x, y, z = position[i].tolist()
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                x, y, z = PARK
            if self._obstacle_at[i] == (x, y, z):
                continue  # a resting obstacle costs nothing
            self._obstacle_at[i] = (x, y, z)
            r = self.obstacle_radius[i]
            bx, by, bz = BASE_SPHERE
            self._near_base[i] = ((x - bx) ** 2 + (y - by) ** 2 + (z - bz) ** 2
                                  < (BASE_SPHERE_RADIUS + r) ** 2)
            pb.resetBasePositionAndOrientation(body, (x, y, z), (0.0, 0.0, 0.0, 1.0),
                                               physicsClientId=c)

    # --- contacts ----------------------------------------------------------------------
    def contacts(self, threshold: float = 0.0) -> list[Contact]:
        """Contact pairs of the robot found by the last collision detection.

        A pair counts when a contact point has ``contactDistance <= threshold`` [m] (Bullet
        keeps manifold points slightly apart too).  One entry per pair, with its deepest
        point.  A self-collision pair names the more distal link first
        (``("panda_link6", "panda_link2")``).
        """
        pb, c, r = self.pb, self.cid, self.robot
        points = pb.getContactPoints(bodyA=r, physicsClientId=c)
        if True in self._near_base:
            # The fixed base and the mass-0 obstacles are both static for Bullet, which
            # never pairs two static objects: ask for base contacts explicitly.
            points = list(points)
            for i, near in enumerate(self._near_base):
                if near:
                    points.extend(pb.getClosestPoints(
                        r, self.obstacle_ids[i], threshold, linkIndexA=-1, physicsClientId=c))
        if not points:
            return []
        deepest: dict[tuple[str, str], float] = {}
        obstacle_slot = {b: i for i, b in enumerate(self.obstacle_ids)}
        names = self.link_names
        for pt in points:
            dist = pt[8]
            if dist > threshold:
                continue
            a, b, la, lb = pt[1], pt[2], pt[3], pt[4]
            if a != r:  # normalise so the robot is body A
                a, b, la, lb = b, a, lb, la
            if b == r:
                if la == lb:
                    continue
                la, lb = max(la, lb), min(la, lb)
                key = (names[la], names[lb])
            elif b in obstacle_slot:
                key = (names[la], f"obstacle:{obstacle_slot[b]}")
            else:
                key = (names[la], f"body:{b}")
            if key not in deepest or dist < deepest[key]:
                deepest[key] = dist
        return [Contact(a, o, d) for (a, o), d in sorted(deepest.items())]

    def detect(self, threshold: float = 0.0) -> list[Contact]:
        """Run collision detection at the current state (no stepping) and list contacts."""
        self.pb.performCollisionDetection(physicsClientId=self.cid)
        return self.contacts(threshold)

    # --- camera ------------------------------------------------------------------------
    def camera(self, width: int, height: int, target=(0.35, 0.0, 0.35), distance: float = 1.7,
               yaw: float = 50.0, pitch: float = -25.0, fov: float = 45.0):
        """View and projection matrices for :meth:`render`."""
        pb = self.pb
        view = pb.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, 0.0, 2)
        proj = pb.computeProjectionMatrixFOV(fov, width / height, 0.05, 10.0)
        return view, proj

    def render(self, width: int, height: int, view, proj) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 from the TinyRenderer (no display needed)."""
        pb = self.pb
        img = pb.getCameraImage(width, height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=self.cid)
        rgba = np.reshape(np.asarray(img[2], np.uint8), (height, width, 4))
        return rgba[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect (idempotent)."""
        cid = getattr(self, "cid", -1)
        if cid is not None and cid >= 0:
            try:
                if self.pb.isConnected(physicsClientId=cid):
                    self.pb.disconnect(physicsClientId=cid)
            finally:
                self.cid = -1
