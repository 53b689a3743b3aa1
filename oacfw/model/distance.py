"""Closest points between the robot's capsule model and sphere obstacles (coal).

Obstacles are spheres (radius 0 for a point obstacle).  The distance from a convex solid
to a sphere's surface is the distance to its centre minus its radius, so each obstacle is
queried as a point and its radius subtracted afterwards; the closest point on the robot is
the same either way.  Distances are signed: negative means the obstacle's surface has
penetrated the robot's capsule by that depth.

Two robot geometries (``DistanceQuery(geometry=...)``): ``"capsules"``, the 13 capsules of
``panda_collision.urdf`` (the robot's surface; the default and the ground truth), and
``"skeleton"``, the segments between consecutive joint origins and from the last joint to
the tool point, each fixed on the body of its first joint -- what the authors' code
measured to (``getClosestControlPoints`` in HIRO-group/ros_robotic_skin
``src/CartesianPositionController.cpp``).  A skeleton distance is larger than the capsule
distance by about the capsule radius (0.045-0.09 m).
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from oacfw._lazy import lazy_import
from oacfw.model.robot import RobotModel

coal = lazy_import("coal")
pin = lazy_import("pinocchio")

_POINT = 1e-9  # [m] radius of the query sphere standing for a point (coal needs > 0)
_THIN = 1e-9  # [m] radius of the capsules standing for skeleton segments
GEOMETRIES = ("capsules", "skeleton")
#: [m] the one definition of a self-collision (docs/fidelity.md, item 4): two of the
#: robot's bodies (an SRDF-filtered pair) whose link-mesh hulls are closer than this.
#: 2 mm is Bullet's collision margin of two convex hulls (1 mm each: PyBullet's distances
#: to a sphere are 1.0 mm shorter than coal's): PyBullet reports a self-contact where coal
#: measures the hulls up to ~2 mm apart (Ding's DRDO run: at 1.7-2.0 mm), and a gap below
#: it is below what the meshes model.  The ``self_collision_steps`` metric, the score's
#: gate and both plants' ``terminate_on_self_collision`` use it.
SELF_CONTACT_TOLERANCE = 2e-3


def skeleton_segments(robot: RobotModel) -> list[pin.GeometryObject]:
    """The robot's skeleton as thin coal capsules (radius 1e-9 m), one per segment.

    Segment ``i`` runs from joint ``i``'s origin to joint ``i+1``'s (to the tool point for
    the last joint) and is fixed on body ``i``; zero-length segments (the Panda's joints
    1-2 and 5-6 share origins) are left out, and so is the base column (no joint moves it).
    """
    import coal

    model = robot.model
    out = []
    for j in range(1, model.njoints):
        if j + 1 < model.njoints:
            end = np.array(model.jointPlacements[j + 1].translation)
        else:
            end = np.array(model.frames[robot.ee_frame].placement.translation)
        length = float(np.linalg.norm(end))
        if length < 1e-6:
            continue
        z = end / length
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        rot = np.column_stack([x, np.cross(z, x), z])
        out.append(pin.GeometryObject(f"{model.names[j]}_segment", j, pin.SE3(rot, end / 2),
                                      coal.Capsule(_THIN, length)))
    return out


@dataclass(slots=True)
class ClosestPoints:
    """Per-obstacle closest point on the robot body.

    Attributes:
        distance: signed robot-surface to obstacle-surface distance, shape (N,) [m];
            ``inf`` for an obstacle that is not visible.
        point: closest point on the robot surface, shape (N, 3) [m], world frame.
        link: Pinocchio joint index of the body carrying that point, shape (N,) int;
            -1 when not visible.
        normal: the robot's outward unit normal at ``point``, shape (N, 3): the unit vector
            from ``point`` to the obstacle centre when separated.  Moving the robot point
            along ``-normal`` increases the distance (d distance / d point = -normal).
    """

    distance: np.ndarray
    point: np.ndarray
    link: np.ndarray
    normal: np.ndarray

    @staticmethod
    def allocate(n: int) -> ClosestPoints:
        return ClosestPoints(np.full(n, np.inf), np.zeros((n, 3)), np.full(n, -1, np.int64),
                             np.zeros((n, 3)))


class DistanceQuery:
    """Reusable distance computation for a fixed number of obstacles.

    One coal ``GeometryModel`` holds the robot's capsules and a single query sphere; the
    capsule placements are updated once per call (they depend on the robot only) and the
    sphere is moved to each obstacle in turn.  Capsule-sphere distances are analytic in
    coal (no warm start), so sharing the ``GeometryData`` between obstacles is exact.  The
    sphere's placement and the pair results are held as references into it, so one
    obstacle costs a translation write, ``computeDistances`` and a few reads.

    Args:
        robot: the model whose current kinematics (:meth:`RobotModel.update`) are used.
        n_obstacles: number of obstacle slots N of :meth:`compute`'s buffer.
        include_base: include the fixed base capsule (``panda_link0``).  Controllers pass
            ``False`` since no joint velocity can move the base away from an obstacle.
        geometry: ``"capsules"`` (the robot's surface) or ``"skeleton"`` (segments between
            joint origins, see the module docstring; never includes the base).
    """

    def __init__(self, robot: RobotModel, n_obstacles: int, include_base: bool = True,
                 geometry: str = "capsules"):
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometry={geometry!r} is not one of {GEOMETRIES}")
        self.robot = robot
        self._thin = _THIN if geometry == "skeleton" else 0.0
        caps = skeleton_segments(robot) if geometry == "skeleton" else [
            g for g in robot.capsules.geometryObjects if include_base or g.parentJoint != 0]
        self._parent = [int(g.parentJoint) for g in caps]
        gm = pin.GeometryModel()
        for g in caps:
            gm.addGeometryObject(g)
        oid = gm.addGeometryObject(
            pin.GeometryObject("obstacle", 0, pin.SE3.Identity(), coal.Sphere(_POINT)))
        for i in range(len(caps)):
            gm.addCollisionPair(pin.CollisionPair(i, oid))
        self._gm, self._gd = gm, pin.GeometryData(gm)
        self._pose = self._gd.oMg[oid]  # reference; every placement update resets it
        # reference to the sphere's placement in the model, which placement updates copy
        self._placement = gm.geometryObjects[oid].placement
        self._last_point = [[0.0, 0.0, 0.0]] * n_obstacles  # (rows are replaced, not mutated)
        self._results = [self._gd.distanceResults[k] for k in range(len(caps))]  # references
        # coal's ``normal`` is a view of the result's memory, live across calls (tested):
        # taken once, it saves an attribute call per obstacle and step
        self._normals = [r.normal for r in self._results]
        self.out = ClosestPoints.allocate(n_obstacles)
        #: the robot's parts queried (capsules or skeleton segments), in index order
        self.parts = [g.name for g in caps]
        self.last_parts: list[int] = []

    def compute(self, position: np.ndarray, radius: np.ndarray,
                visible: np.ndarray | None = None) -> ClosestPoints:
        """Closest points for obstacles at ``position`` (N, 3) [m] with ``radius`` (N,) [m].

        The returned object is this query's buffer, overwritten by the next call.  An
        obstacle that is not visible, or whose position or radius is not finite, gets distance
        ``inf`` and link -1 (its point and normal keep their last values).
        """
        out, rob = self.out, self.robot
        pin.updateGeometryPlacements(rob.model, rob.data, self._gm, self._gd)
        gm, gd, pose, results, parent = self._gm, self._gd, self._pose, self._results, self._parent
        dist, point, link = out.distance, out.point, out.link
        vis = None if visible is None else visible.tolist()
        rad = radius.tolist()
        for i in range(dist.shape[0]):  # (iterating over a numpy array costs ~1.5 us more)
            p = position[i]
            if (vis is not None and not vis[i]) or not math.isfinite(p[0] + p[1] + p[2] + rad[i]):
                dist[i], link[i] = math.inf, -1
                continue
            pose.translation = p
            c = pin.computeDistances(gm, gd)
            res = results[c]
            # coal's normal points from the robot into the obstacle when separated and
            # along the robot's outward normal when penetrating: the gradient we want.
            dist[i] = res.min_distance + _POINT + self._thin - rad[i]
            point[i] = res.getNearestPoint1()
            out.normal[i] = res.normal
            link[i] = parent[c]
        return out

    def closest_lists(self, position: np.ndarray, radius: list[float], use: list[int],
                      reach: float | list[float] = math.inf, keep: list[int] | None = None,
                      hysteresis: float = 0.0):
        """The same closest points as plain Python lists, for a controller's 1 kHz loop.

        Args:
            position: obstacle centres (N, 3) [m] (rows are passed to coal).
            radius: obstacle radii [m], N floats.
            use: indices of the obstacles to query (visible, finite position).
            reach: the normal is read only for distances below this [m] (a float, or one
                per entry of ``use``); beyond it the caller needs none (``None``).
                Distances within 1e-9 m above ``reach`` still get their normal, so a
                caller comparing ``d + offset < threshold`` with ``reach = threshold -
                offset`` loses nothing to round-off.
            keep: per entry of ``use``, the body part (index into :attr:`parts`) to keep as
                the closest one while it is no more than ``hysteresis`` [m] farther than
                the nearest part (-1: none).  After the call :attr:`last_parts` holds the
                part chosen for each entry of ``use``.
            hysteresis: see ``keep`` [m]; 0 = always the nearest part (ties: the first).

        Returns:
            ``(distance, point, normal, link, seen)``: four lists aligned with ``use`` --
            signed surface distance [m], closest robot point [m] (3-list), the robot's
            outward unit normal there (3-list or None), Pinocchio joint index of its body --
            and the positions ``k`` in ``use`` with a finite distance.
        """
        rob, gm, gd = self.robot, self._gm, self._gd
        pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
        pose, results, parent, normals = self._pose, self._results, self._parent, self._normals
        dist, pts, nrm, link, seen = [], [], [], [], []
        self.last_parts = parts = []
        one = not isinstance(reach, list)
        thin = _POINT + self._thin
        for k, i in enumerate(use):
            pose.translation = position[i]
            c = pin.computeDistances(gm, gd)
            if keep is not None and hysteresis > 0.0:
                kp = keep[k]
                if kp >= 0 and kp != c and (results[kp].min_distance
                                            <= results[c].min_distance + hysteresis):
                    c = kp
            parts.append(c)
            res = results[c]
            d = res.min_distance + thin - radius[i]
            dist.append(d)
            pts.append(res.getNearestPoint1().tolist())
            nrm.append(normals[c].tolist() if d < (reach if one else reach[k]) + 1e-9 else None)
            link.append(parent[c])
            if d < math.inf:
                seen.append(k)
        return dist, pts, nrm, link, seen

    def clearance_lists(self, q: np.ndarray, position: np.ndarray,
                        radius: list[float]) -> tuple[list[float], list[int], list[float]]:
        """Forward kinematics at ``q``, then :meth:`compute`'s distances, links and points
        as plain lists (no normals): one step of :meth:`clearance_steps`.

        Args:
            q: joint positions, shape (7,) [rad].
            position: obstacle centres (N, 3) [m].
            radius: obstacle radii [m], N floats.

        Returns:
            ``(distance, link, point)`` as :meth:`clearance_steps` yields them.
        """
        return next(self.clearance_steps(np.asarray(q)[None], np.asarray(position)[None],
                                         radius))

    def clearance_steps(self, q: np.ndarray, position: np.ndarray, radius: list[float],
                        ) -> Iterator[tuple[list[float], list[int], list[float]]]:
        """For each step of a trace: forward kinematics at ``q[k]``, then :meth:`compute`'s
        distances, links and points as plain lists (no normals): what a 1 kHz trace
        records of the ground truth (the runner's after-loop pass).

        The first obstacle rides on the same Pinocchio call as the forward kinematics and
        the capsule placements (its sphere is placed in the model, which the placement
        update copies), so one obstacle costs one call.  Each step updates the robot's
        joint placements (``data.oMi``, read by the caller between steps), not its frames
        or Jacobians.

        Args:
            q: joint positions, shape (T, 7) [rad].
            position: obstacle centres (T, N, 3) [m].
            radius: obstacle radii [m], N floats.

        Yields:
            ``(distance, link, point)`` per step: signed surface distances [m] (N), joint
            indices of the closest bodies (N), closest robot points [m] flattened (3N).
            An obstacle with a non-finite position (any of x, y, z) or radius gets
            ``inf``, -1 and its last point (as :meth:`compute`).
        """
        model, data = self.robot.model, self.robot.data
        gm, gd, results, parent = self._gm, self._gd, self._results, self._parent
        sphere, placement, last = self._pose, self._placement, self._last_point
        distances, fk = pin.computeDistances, pin.forwardKinematics
        thin, n_obs = self._thin, len(last)
        with np.errstate(invalid="ignore"):  # the check of every step at once
            finite = (np.isfinite(position).all(axis=-1)
                      & np.isfinite(np.asarray(radius, float))).tolist()
        for k in range(q.shape[0]):
            qk, pk, ok = q[k], position[k], finite[k]
            dist, link, point = [], [], []
            fk_done = False
            for i in range(n_obs):
                if not ok[i]:
                    dist.append(math.inf)
                    link.append(-1)
                    point += last[i]
                    continue
                if fk_done:
                    sphere.translation = pk[i]
                    c = distances(gm, gd)
                else:  # FK + capsule and sphere placements + distances in one call
                    placement.translation = pk[i]
                    c = distances(model, data, gm, gd, qk)
                    fk_done = True
                res = results[c]
                dist.append(res.min_distance + _POINT + thin - radius[i])
                link.append(parent[c])
                last[i] = nearest = res.getNearestPoint1().tolist()
                point += nearest
            if not fk_done:
                fk(model, data, qk)
            yield dist, link, point


@dataclass(slots=True)
class SelfContact:
    """The closest pair of the robot's own bodies at one configuration.

    Attributes:
        distance: signed distance [m] between the convex hulls of the two link meshes
            where the capsules are closer than :data:`SELF_CONTACT_TOLERANCE`, else the
            capsule distance (a lower bound on it, >= the tolerance): exact below the
            tolerance; a self-collision is ``distance < SELF_CONTACT_TOLERANCE``.
        pair: index of that pair in :attr:`SelfDistance.pair_names`.
        capsule_distance: signed distance [m] of the capsule model (the one the
            clearance and the controllers use), which encloses the meshes by 3-55 mm.
    """

    distance: float
    pair: int
    capsule_distance: float


def _srdf_filtered(model: pin.Model, geoms: list[pin.GeometryObject]) -> pin.GeometryModel:
    """A geometry model of ``geoms`` with every pair on different bodies except the pairs
    the Panda's SRDF disables (read by Pinocchio's SRDF parser)."""
    from oacfw.model.robot import panda_files

    gm = pin.GeometryModel()
    for g in geoms:
        gm.addGeometryObject(g)
    gm.addAllCollisionPairs()
    pin.removeCollisionPairs(model, gm, str(panda_files().srdf))
    return gm


@functools.cache
def _hull_objects(robot_meshes: pin.GeometryModel) -> tuple[pin.GeometryObject, ...]:
    """Each collision mesh replaced by its convex hull (coal, qhull): what PyBullet collides."""
    out = []
    for g in robot_meshes.geometryObjects:
        geom = g.geometry
        if isinstance(geom, coal.BVHModelBase):
            geom.buildConvexHull(True, "Qt")
            geom = geom.convex
        out.append(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame, g.placement, geom))
    return tuple(out)


class SelfDistance:
    """Self-collision ground truth: signed distances between the robot's own bodies.

    Pairs: every pair of bodies (Pinocchio's ``addAllCollisionPairs``) minus those the
    Panda's SRDF (``panda.srdf``, MoveIt's ``disable_collisions``) excludes, read by
    Pinocchio's SRDF parser (``removeCollisionPairs``).  Two geometries, both through coal:

    * the **capsule model** of :class:`~oacfw.model.robot.RobotModel` (the one the clearance and
      the controllers use; 28 pairs), about 1.5 us per configuration;
    * the **convex hulls of the link meshes** (the geometry PyBullet collides; 44 pairs),
      about 30 us, evaluated only where the capsules overlap: the capsules enclose the
      meshes, so separated capsules mean separated meshes.

    The capsules alone are too fat to judge a self-collision: in Ding's DRDO run the link-2
    and link-5 capsules (9 cm radius each) overlap from t = 4.73 s while the meshes stay
    apart, and the meshes of links 2 and 6 interpenetrate from t = 8.98 s.  So the
    verdict (:attr:`SelfContact.distance`) is the hulls', and the capsule distance is
    kept beside it.

    Attributes:
        pair_names: ``"<link a>-<link b>"`` of every checked link pair, (P,).
    """

    def __init__(self, robot: RobotModel):
        model = robot.model
        self._model, self._data = model, model.createData()
        self._caps = _srdf_filtered(model, list(robot.capsules.geometryObjects))
        self._hulls = _srdf_filtered(model, list(_hull_objects(robot.meshes)))
        names: list[str] = []

        def pair_index(gm: pin.GeometryModel) -> list[int]:
            out = []
            for p in gm.collisionPairs:
                a, b = (model.frames[gm.geometryObjects[i].parentFrame].name
                        for i in (p.first, p.second))
                name = f"{a}-{b}"
                if name not in names:
                    names.append(name)
                out.append(names.index(name))
            return out

        self._caps_pair, self._hulls_pair = pair_index(self._caps), pair_index(self._hulls)
        self.pair_names = names
        self._cd, self._hd = pin.GeometryData(self._caps), pin.GeometryData(self._hulls)
        self._caps_res = list(self._cd.distanceResults)
        self._hulls_res = list(self._hd.distanceResults)

    def closest(self, q: np.ndarray) -> SelfContact:
        """The closest pair of bodies at ``q`` (7,) [rad] (see :class:`SelfContact`)."""
        c = pin.computeDistances(self._model, self._data, self._caps, self._cd, q)
        return SelfContact(*self._verdict(c, self._data))

    def closest_at(self, data: pin.Data) -> tuple[float, int, float]:
        """:meth:`closest`'s ``(distance [m], pair, capsule_distance [m])`` at the joint
        placements ``data.oMi`` already holds (forward kinematics of this robot's model
        done by the caller, e.g. for the clearance of the same configuration)."""
        pin.updateGeometryPlacements(self._model, data, self._caps, self._cd)
        return self._verdict(pin.computeDistances(self._caps, self._cd), data)

    def _verdict(self, c: int, data: pin.Data) -> tuple[float, int, float]:
        """The hulls' closest pair where the capsules' closest pair ``c`` is closer than
        :data:`SELF_CONTACT_TOLERANCE` (the capsules enclose the hulls, so farther
        capsules mean hulls farther than that)."""
        d_caps = self._caps_res[c].min_distance
        if d_caps >= SELF_CONTACT_TOLERANCE:
            return d_caps, self._caps_pair[c], d_caps
        pin.updateGeometryPlacements(self._model, data, self._hulls, self._hd)
        h = pin.computeDistances(self._hulls, self._hd)
        return self._hulls_res[h].min_distance, self._hulls_pair[h], d_caps


#: columns of a :func:`result_block` row: coal's ``min_distance``, ``normal`` (3) and
#: ``nearest_points`` (2 x 3), which sit in this order in its ``DistanceResult``
RESULT_COLUMNS = ("distance", "nx", "ny", "nz", "p1x", "p1y", "p1z", "p2x", "p2y", "p2z")


def result_block(gd: pin.GeometryData) -> np.ndarray | None:
    """A live read-only (P, 10) view of every pair's distance result in ``gd``: row k holds
    pair k's ``min_distance`` [m], ``normal`` (3), and the nearest points on its first and
    second object (2 x 3) [m], world frame (:data:`RESULT_COLUMNS`).

    coal keeps the results in one ``std::vector<DistanceResult>`` that Pinocchio never
    reallocates after ``GeometryData``'s construction, and each result's ``normal`` is a
    view into it (as :func:`joint_placements` for ``data.oMi``).  One strided view over it
    reads every pair in one numpy copy instead of three Python calls per pair (~1 us each).
    The layout is checked against coal's accessors on a computed set of results; ``None``
    if it is not the expected one (the caller then reads the results one by one).  The
    view is valid while ``gd`` lives: keep both in the same object.
    """
    res = gd.distanceResults
    n = len(res)
    if n == 0:
        return None
    addr = [res[k].normal.__array_interface__["data"][0] for k in range(n)]
    stride = addr[1] - addr[0] if n > 1 else 160
    if stride < 80 or any(a != addr[0] + k * stride for k, a in enumerate(addr)):
        return None
    size = (n - 1) * stride + 80  # from min_distance (8 bytes before normal) to the points
    raw = (ctypes.c_char * size).from_address(addr[0] - 8)
    blk = np.ndarray((n, 10), float, buffer=raw, strides=(stride, 8))
    blk.flags.writeable = False
    return blk


def _block_agrees(blk: np.ndarray, gd: pin.GeometryData) -> bool:
    """Whether ``blk`` reads what coal's accessors return for every result of ``gd``."""
    ref = np.array([[r.min_distance, *r.normal, *r.getNearestPoint1(), *r.getNearestPoint2()]
                    for r in gd.distanceResults])
    return np.array_equal(blk, ref, equal_nan=True)


def _checked_block(gm: pin.GeometryModel, gd: pin.GeometryData) -> np.ndarray | None:
    """:func:`result_block` of ``gd``, checked on a computed set of results (the objects
    at their placements as they are): ``None`` when the layout is not the expected one."""
    pin.computeDistances(gm, gd)
    blk = result_block(gd)
    return blk if blk is not None and _block_agrees(blk, gd) else None


@dataclass(slots=True)
class PairPoints:
    """Closest points of every (obstacle, capsule) pair, for controllers that constrain
    each link's own closest point (one fixed slot per pair, so no point ever jumps).

    Attributes:
        distance: signed capsule-surface to obstacle-surface distances, shape (M, C) [m],
            for the M queried obstacles and the query's C capsules.
        point: closest point on each capsule's surface, shape (M, C, 3) [m], world frame.
        normal: the capsule's outward unit normal at ``point``, shape (M, C, 3)
            (d distance / d point = -normal, as :class:`ClosestPoints`).
        link: Pinocchio joint index of each capsule's body, shape (C,) int.
    """

    distance: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    link: np.ndarray


def pair_points(query: DistanceQuery, position: np.ndarray, radius: list[float],
                use: list[int]) -> PairPoints:
    """Closest points of obstacle ``use[k]`` to *every* capsule of ``query`` (not only the
    nearest one): one coal ``computeDistances`` per obstacle fills every pair's result.

    Args:
        query: a :class:`DistanceQuery` on a robot whose kinematics are current.
        position: obstacle centres (N, 3) [m].
        radius: obstacle radii [m], N floats.
        use: indices of the obstacles to query (visible, finite position), M of them.

    Returns:
        A new :class:`PairPoints` with M rows, aligned with ``use``.
    """
    rob, gm, gd = query.robot, query._gm, query._gd
    pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
    results, normals = query._results, query._normals
    C, M = len(results), len(use)
    dist, pts, nrm = np.empty((M, C)), np.empty((M, C, 3)), np.empty((M, C, 3))
    for k, i in enumerate(use):
        query._pose.translation = position[i]
        pin.computeDistances(gm, gd)
        dist[k] = [r.min_distance for r in results]
        pts[k] = [r.getNearestPoint1() for r in results]
        nrm[k] = normals
        dist[k] += _POINT - radius[i]
    return PairPoints(dist, pts, nrm, np.array(query._parent, np.int64))


class PairQuery:
    """:func:`pair_points` for a fixed number of obstacles in one coal call per step.

    One coal ``GeometryModel`` holds the robot's capsules (the base's left out: no joint
    moves it) and one query sphere per obstacle slot, with every (obstacle, capsule) pair;
    one ``computeDistances`` fills all of them and one copy of :func:`result_block`'s view
    reads them.  The distances, points and normals are those of :func:`pair_points` to
    the bit (the same coal call per pair and the same arithmetic; ``tests/test_distance_blocks.py``).

    Args:
        robot: the model whose current kinematics (:meth:`RobotModel.update`) are used.
        n_obstacles: number of obstacle slots N.
    """

    def __init__(self, robot: RobotModel, n_obstacles: int):
        self.robot = robot
        caps = [g for g in robot.capsules.geometryObjects if g.parentJoint != 0]
        C, N = len(caps), n_obstacles
        gm = pin.GeometryModel()
        for g in caps:
            gm.addGeometryObject(g)
        oids = [gm.addGeometryObject(pin.GeometryObject(f"obstacle_{i}", 0, pin.SE3.Identity(),
                                                        coal.Sphere(_POINT)))
                for i in range(N)]
        for oid in oids:  # pair index = obstacle * C + capsule
            for c in range(C):
                gm.addCollisionPair(pin.CollisionPair(c, oid))
        self._gm, self._gd = gm, pin.GeometryData(gm)
        self._poses = [self._gd.oMg[oid] for oid in oids]  # references, reset by each update
        self._results = list(self._gd.distanceResults)
        blk = _checked_block(gm, self._gd) if N else None
        self._block = None if blk is None else blk.reshape(N, C, 10)
        #: Pinocchio joint index of each capsule's body, shape (C,) int
        self.link = np.array([int(g.parentJoint) for g in caps], np.int64)
        self.n_capsules, self.n_obstacles = C, N

    def compute(self, position: np.ndarray, radius: list[float], use: list[int]) -> PairPoints:
        """Every (obstacle ``use[k]``, capsule) pair, as :func:`pair_points`.

        Args:
            position: obstacle centres (N, 3) [m].
            radius: obstacle radii [m], N floats.
            use: indices of the obstacles to query (visible, finite position), M of them;
                the other slots' spheres stay where the placement update puts them.

        Returns:
            A new :class:`PairPoints` with M rows, aligned with ``use``.
        """
        rob, gm, gd, poses = self.robot, self._gm, self._gd, self._poses
        pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
        for i in use:
            poses[i].translation = position[i]
        pin.computeDistances(gm, gd)
        if self._block is None:  # read one by one
            C = self.n_capsules
            b = np.array([[[r.min_distance, *r.normal, *r.getNearestPoint1()]
                           for r in self._results[i * C:(i + 1) * C]] for i in use])
        else:
            b = self._block[use] if len(use) < self.n_obstacles else self._block.copy()
        off = np.array([_POINT - radius[i] for i in use])
        return PairPoints(b[:, :, 0] + off[:, None], b[:, :, 4:7], b[:, :, 1:4], self.link)


@dataclass(slots=True)
class SelfPairPoints:
    """Closest points of the robot's self-collision pairs (:class:`SelfPairs`).

    Attributes:
        distance: signed capsule distances, shape (S,) [m].
        point_a, point_b: the closest points on each pair's first and second body,
            shape (S, 3) each [m], world frame.
        normal: unit normal from the first body towards the second (coal's convention),
            shape (S, 3).
    """

    distance: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray


class SelfPairs:
    """Closest points of every self-collision pair of the capsule model (the SRDF-filtered
    pairs of :class:`SelfDistance`), for controllers that keep the links apart.

    Args:
        robot: the model whose current kinematics (:meth:`RobotModel.update`) are used.
    """

    def __init__(self, robot: RobotModel):
        self.robot = robot
        gm = _srdf_filtered(robot.model, list(robot.capsules.geometryObjects))
        self._gm, self._gd = gm, pin.GeometryData(gm)
        self._results = list(self._gd.distanceResults)
        self._block = _checked_block(gm, self._gd)
        objs = gm.geometryObjects
        #: Pinocchio joint index of each pair's two bodies, shape (S, 2) int
        self.links = np.array([[objs[p.first].parentJoint, objs[p.second].parentJoint]
                               for p in gm.collisionPairs], np.int64)

    def compute(self) -> SelfPairPoints:
        """Every pair's distance, closest points and normal at the current kinematics (one
        coal call, read in one copy of :func:`result_block`'s view)."""
        rob, gm, gd = self.robot, self._gm, self._gd
        pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
        pin.computeDistances(gm, gd)
        if self._block is not None:
            b = self._block.copy()
        else:
            b = np.array([[r.min_distance, *r.normal, *r.getNearestPoint1(),
                           *r.getNearestPoint2()] for r in self._results])
        return SelfPairPoints(b[:, 0], b[:, 4:7], b[:, 7:10], b[:, 1:4])
