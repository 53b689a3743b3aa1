"""The Panda's visual meshes for the web replay, decimated to a page's budget.

The meshes are example-robot-data's ``panda.urdf`` visual geometry (the Collada files the
metrics' model is drawn with, :func:`oacfw.robot.panda_files`), loaded by Pinocchio (coal
reads them through assimp) on the same 7-DoF reduced model as :class:`oacfw.robot.RobotModel`
(fingers locked closed), then decimated by quadric edge collapse
(``fast_simplification``, the library behind PyVista's ``decimate``): the originals hold
about 160 000 triangles (10.5 MB of Collada), :data:`MAX_TRIANGLES` per body keeps the page
small while the links keep their shape.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from oacfw.robot import panda_files

#: Triangles per body after decimation (11 bodies: base, 7 links, hand, 2 fingers).
MAX_TRIANGLES = 1500


@dataclass(frozen=True)
class BodyMesh:
    """One visual body of the Panda.

    Attributes:
        name: the geometry's name in the URDF model (``panda_link3_0``).
        joint: index of the joint of the reduced model that moves it (0 = the base).
        placement: the mesh frame in that joint's frame, (4, 4) homogeneous [m].
        vertices: (V, 3) float32 [m], in the mesh frame.
        triangles: (F, 3) uint32 vertex indices, counter-clockwise seen from outside.
        color: RGBA in [0, 1], the URDF material's.
    """

    name: str
    joint: int
    placement: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    color: tuple[float, float, float, float]


@functools.cache
def _visual_model() -> tuple[pin.Model, pin.GeometryModel]:
    files = panda_files()
    full = pin.buildModelFromUrdf(str(files.urdf))
    with warnings.catch_warnings():  # coal warns about deprecated accessors on load
        warnings.simplefilter("ignore")
        visual = pin.buildGeomFromUrdf(full, str(files.urdf), pin.VISUAL,
                                       package_dirs=[str(files.share)])
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model, (reduced,) = pin.buildReducedModel(full, [visual], lock, pin.neutral(full))
    return model, reduced


def _triangles(geometry) -> np.ndarray:
    tris = (geometry.tri_indices(i) for i in range(geometry.num_tris))
    return np.array([(t[0], t[1], t[2]) for t in tris], dtype=np.int64).reshape(-1, 3)


@functools.cache
def panda_meshes(max_triangles: int = MAX_TRIANGLES) -> tuple[BodyMesh, ...]:
    """Every visual body of the Panda, each decimated to at most ``max_triangles``.

    Loaded once per process (about 5 s: assimp reads 10.5 MB of Collada).
    """
    import fast_simplification

    _, visual = _visual_model()
    out = []
    for g in visual.geometryObjects:
        v = np.asarray(g.geometry.vertices(), dtype=np.float32) * np.asarray(
            g.meshScale, dtype=np.float32)
        f = _triangles(g.geometry)
        if len(f) > max_triangles:
            v, f = fast_simplification.simplify(v, f.astype(np.int32),
                                                target_count=max_triangles)
        out.append(BodyMesh(name=g.name, joint=int(g.parentJoint),
                            placement=g.placement.homogeneous.copy(),
                            vertices=np.ascontiguousarray(v, np.float32),
                            triangles=np.ascontiguousarray(f, np.uint32),
                            color=tuple(float(c) for c in g.meshColor)))
    return tuple(out)


def body_poses(meshes: tuple[BodyMesh, ...], q: np.ndarray) -> np.ndarray:
    """World poses of ``meshes`` along a joint path.

    Args:
        meshes: from :func:`panda_meshes`.
        q: joint positions, (F, 7) [rad].

    Returns:
        (F, M, 4, 4) homogeneous transforms of each mesh frame in the world [m].
    """
    model, _ = _visual_model()
    data = model.createData()
    q = np.asarray(q, float)
    out = np.empty((len(q), len(meshes), 4, 4))
    placements = [m.placement for m in meshes]
    joints = [m.joint for m in meshes]
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        for j, (joint, local) in enumerate(zip(joints, placements)):
            out[k, j] = data.oMi[joint].homogeneous @ local
    return out
