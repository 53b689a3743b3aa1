"""The Panda in MuJoCo: the project's own URDF compiled by MuJoCo, actuators, obstacles.

Used by the ``mujoco`` plant (:mod:`oacfw_plugins.plants.mujoco`).  Nothing here imports
MuJoCo at module import time: :func:`import_mujoco` does it on first use.

Model:

* example-robot-data's ``panda.urdf``, the file :class:`oacfw.robot.RobotModel` loads into
  Pinocchio and the PyBullet plant into PyBullet, compiled by MuJoCo's URDF importer (not
  mujoco-menagerie's Panda: its link frames, inertias and collision geometry are not the
  ones the metrics, the controllers and the other plants use; the same file for all three
  simulators is what makes their runs comparable).  Before compiling, the two finger joints
  become fixed (Pinocchio's reduced model locks them closed at q = 0 too) and the
  ``package://`` mesh paths absolute; visuals are dropped (MuJoCo's viewer shows the
  collision meshes), static links are kept as bodies (``fusestatic="false"``), so the
  contacts can be named by link.  ``tests/test_mujoco_plant.py`` checks every link pose
  against Pinocchio over random configurations (to 1e-9 m and 1e-9 rad) and the joint
  limits against libfranka's.
* MuJoCo collides the STL meshes as their convex hulls, as PyBullet does and as
  :class:`oacfw.distance.SelfDistance` (the ground truth the runner records) does.
  Self-collision pairs: every pair of bodies except those the Panda's SRDF
  (``panda.srdf``) lists under ``disable_collisions`` (added as MuJoCo ``exclude`` pairs)
  -- the same pair set as :class:`~oacfw.distance.SelfDistance`.
* Actuation: per arm joint an ``intvelocity`` actuator (MuJoCo's integrated-velocity servo:
  its activation integrates the commanded velocity into a reference position ``q_ref``,
  clamped to the joint range, and it pushes with ``kp (q_ref - q)``) and a ``velocity``
  actuator (``kv (qd_cmd - qd)``), with gravity compensation through the actuators
  (``gravcomp`` on every body, ``actuatorgravcomp`` on every joint) and the joint's total
  actuator torque clamped to the URDF effort limits (87 Nm joints 1-4, 12 Nm joints 5-7,
  the Panda's datasheet torques; ``actuatorfrcrange``).  That is the Panda's own joint
  velocity interface: an internal joint impedance loop on the integrated command, with
  gravity compensated and the torques limited.
* Obstacles are mocap bodies carrying one sphere each: the arm collides with them, they are
  never pushed.

Speed: ``benchmarks/test_bench_mujoco.py`` (a control step, and 10 s DRDO runs next to
PyBullet's).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from oacfw.errors import OacfwError
from oacfw.robot import panda_files

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
EE_BODY = "panda_hand_tcp"
#: Where an obstacle without a finite position is parked (out of reach of the arm) [m].
PARK = (0.0, 0.0, -100.0)


class MuJoCoMissing(OacfwError):
    """MuJoCo is not installed but a MuJoCo feature was asked for."""


def import_mujoco():
    """Import and return the ``mujoco`` module.

    Raises:
        MuJoCoMissing: with the install command, if mujoco is not installed.
    """
    try:
        import mujoco
    except ImportError as exc:
        raise MuJoCoMissing(
            "plant 'mujoco' needs MuJoCo, which is not installed: "
            "pip install 'oacfw[mujoco]' (or pip install mujoco)") from exc
    return mujoco


@functools.cache
def panda_urdf_xml() -> str:
    """The Panda URDF as MuJoCo compiles it: fingers fixed, absolute mesh paths, no visuals."""
    files = panda_files()
    root = ET.parse(files.urdf).getroot()
    for joint in root.iter("joint"):
        if joint.get("name") in FINGER_JOINTS:
            joint.set("type", "fixed")
            for child in list(joint):
                if child.tag in ("limit", "mimic", "dynamics", "axis"):
                    joint.remove(child)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            mesh.set("filename", str(files.share / name.removeprefix("package://")))
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", strippath="false", discardvisual="true",
                  fusestatic="false")
    return ET.tostring(root, encoding="unicode")


def srdf_disabled_pairs() -> list[tuple[str, str]]:
    """Every ``disable_collisions`` link pair of the Panda's SRDF."""
    root = ET.parse(panda_files().srdf).getroot()
    return [(d.get("link1"), d.get("link2")) for d in root.iter("disable_collisions")]


@dataclass(frozen=True)
class PandaModel:
    """A compiled MuJoCo model of the Panda and its obstacles, with index tables.

    Attributes:
        model: the ``mujoco.MjModel``.
        qpos: ``qpos`` address of each arm joint, (7,) int.
        dof: ``qvel`` address of each arm joint, (7,) int.
        act_pos: the ``intvelocity`` actuators' ids (ctrl = qd_cmd [rad/s]), (7,) int.
        act_vel: the ``velocity`` actuators' ids (ctrl = qd_cmd [rad/s]), (7,) int.
        obstacle_geom: the sphere geom of each obstacle, (N,) int.
        obstacle_mocap: each obstacle's mocap index, (N,) int.
        robot_body: body id -> link name, for the robot's bodies.
        base_geoms: geoms of ``panda_link0`` (welded to the world, as the mocap bodies are:
            MuJoCo never pairs them, so their contacts are asked for explicitly).
        max_torque: the joints' actuator torque limits [Nm], (7,).
    """

    model: object
    qpos: np.ndarray
    dof: np.ndarray
    act_pos: np.ndarray
    act_vel: np.ndarray
    obstacle_geom: np.ndarray
    obstacle_mocap: np.ndarray
    robot_body: dict[int, str]
    base_geoms: tuple[int, ...]
    max_torque: np.ndarray


def build_panda(radii: tuple[float, ...], timestep: float, kp: tuple[float, ...],
                kv: tuple[float, ...], gravity: bool = True,
                self_collision: bool = True) -> PandaModel:
    """Compile the Panda with one mocap sphere per obstacle.

    Args:
        radii: collision radius of each obstacle [m], N values (> 0).
        timestep: MuJoCo's integration step [s].
        kp: position gain of each joint's integrated-velocity servo [Nm/rad], 7 values.
        kv: gain of each joint's velocity feedback [Nm s/rad], 7 values.
        gravity: g = 9.81 m/s^2 along -z (compensated through the actuators).
        self_collision: collide the robot's links with each other (SRDF pairs excluded).
    """
    mujoco = import_mujoco()
    spec = mujoco.MjSpec.from_string(panda_urdf_xml())
    spec.option.timestep = float(timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81 if gravity else 0.0]
    robot_bodies = [b.name for b in spec.bodies if b.name.startswith("panda_")]
    for b in spec.bodies:
        if b.name.startswith("panda_"):
            b.gravcomp = 1.0
    for name in ARM_JOINTS:
        joint = spec.joint(name)
        joint.actgravcomp = True
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
    if self_collision:
        for a, b in srdf_disabled_pairs():
            if a in robot_bodies and b in robot_bodies:
                spec.add_exclude(bodyname1=a, bodyname2=b)
    else:
        for g in spec.geoms:
            g.contype, g.conaffinity = 2, 1  # robot geoms: never each other, only spheres
    for i, name in enumerate(ARM_JOINTS):
        servo = spec.add_actuator(name=f"{name}_servo", target=name,
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT)
        servo.set_to_intvelocity(kp=float(kp[i]), kv=0.0, inheritrange=1.0)
        damper = spec.add_actuator(name=f"{name}_velocity", target=name,
                                   trntype=mujoco.mjtTrn.mjTRN_JOINT)
        damper.set_to_velocity(kv=float(kv[i]))
    for i, r in enumerate(radii):
        body = spec.worldbody.add_body(name=f"obstacle_{i}", mocap=True, pos=list(PARK))
        body.add_geom(name=f"obstacle_{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[float(r), 0.0, 0.0], rgba=[0.9, 0.1, 0.1, 1.0],
                      contype=1, conaffinity=3)
    model = spec.compile()
    # the plant writes q, qd, ctrl and act by slices: arm joints first, actuators in joint
    # order (servo, velocity feedback), one activation per servo
    if not (model.nq == model.nv == 7 and model.nu == 14 and model.na == 7):
        raise OacfwError(f"the Panda in MuJoCo has nq={model.nq}, nv={model.nv}, "
                         f"nu={model.nu}, na={model.na}; expected 7, 7, 14, 7")
    ids = lambda kind, names: np.array(  # noqa: E731
        [mujoco.mj_name2id(model, kind, n) for n in names], np.int64)
    jid = ids(mujoco.mjtObj.mjOBJ_JOINT, ARM_JOINTS)
    bodies = {int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)): n
              for n in robot_bodies}
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "panda_link0")
    obstacle_geom = ids(mujoco.mjtObj.mjOBJ_GEOM, [f"obstacle_{i}" for i in range(len(radii))])
    obstacle_body = ids(mujoco.mjtObj.mjOBJ_BODY, [f"obstacle_{i}" for i in range(len(radii))])
    act_pos = ids(mujoco.mjtObj.mjOBJ_ACTUATOR, [f"{n}_servo" for n in ARM_JOINTS])
    act_vel = ids(mujoco.mjtObj.mjOBJ_ACTUATOR, [f"{n}_velocity" for n in ARM_JOINTS])
    order = np.arange(7)
    if not (np.array_equal(model.jnt_qposadr[jid], order)
            and np.array_equal(model.jnt_dofadr[jid], order)
            and np.array_equal(act_pos, 2 * order) and np.array_equal(act_vel, 2 * order + 1)
            and np.array_equal(model.actuator_actadr[act_pos], order)):
        raise OacfwError("the Panda in MuJoCo: joints or actuators not in joint order")
    return PandaModel(
        model=model, qpos=model.jnt_qposadr[jid].copy(), dof=model.jnt_dofadr[jid].copy(),
        act_pos=act_pos, act_vel=act_vel,
        obstacle_geom=obstacle_geom,
        obstacle_mocap=model.body_mocapid[obstacle_body].copy(),
        robot_body=bodies,
        base_geoms=tuple(int(g) for g in np.flatnonzero(model.geom_bodyid == base)),
        max_torque=model.jnt_actfrcrange[jid, 1].copy())
