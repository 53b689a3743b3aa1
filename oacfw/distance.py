"""Closest points between the robot's capsule model and sphere obstacles (coal).

Obstacles are spheres (radius 0 for a point obstacle).  The distance from a convex solid
to a sphere's surface is the distance to its centre minus its radius, so each obstacle is
queried as a point and its radius subtracted afterwards; the closest point on the robot is
the same either way.  Distances are signed: negative means the obstacle's surface has
penetrated the robot's capsule by that depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from oacfw.robot import RobotModel

_POINT = 1e-9  # [m] radius of the query sphere standing for a point (coal needs > 0)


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

    Args:
        robot: the model whose current kinematics (:meth:`RobotModel.update`) are used.
        n_obstacles: number of obstacle slots N.
        include_base: include the fixed base capsule (``panda_link0``).  Controllers pass
            ``False`` since no joint velocity can move the base away from an obstacle.
    """

    def __init__(self, robot: RobotModel, n_obstacles: int, include_base: bool = True):
        self.robot = robot
        caps = [g for g in robot.capsules.geometryObjects if include_base or g.parentJoint != 0]
        self._parent = np.array([g.parentJoint for g in caps], np.int64)
        self._models, self._datas, self._ids = [], [], []
        for _ in range(n_obstacles):
            gm = pin.GeometryModel()
            for g in caps:
                gm.addGeometryObject(g)
            oid = gm.addGeometryObject(
                pin.GeometryObject("obstacle", 0, pin.SE3.Identity(), coal.Sphere(_POINT)))
            for i in range(len(caps)):
                gm.addCollisionPair(pin.CollisionPair(i, oid))
            self._models.append(gm)
            self._datas.append(pin.GeometryData(gm))
            self._ids.append(oid)
        self._pose = pin.SE3.Identity()
        self.out = ClosestPoints.allocate(n_obstacles)

    def compute(self, position: np.ndarray, radius: np.ndarray,
                visible: np.ndarray | None = None) -> ClosestPoints:
        """Closest points for obstacles at ``position`` (N, 3) [m] with ``radius`` (N,) [m].

        The returned object is this query's buffer, overwritten by the next call.
        """
        out, rob, pose = self.out, self.robot, self._pose
        for i, gm in enumerate(self._models):
            p = position[i]
            if (visible is not None and not visible[i]) or not math.isfinite(p[0]):
                out.distance[i], out.link[i] = math.inf, -1
                continue
            gd = self._datas[i]
            pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
            pose.translation = p
            gd.oMg[self._ids[i]] = pose
            k = pin.computeDistances(gm, gd)
            res = gd.distanceResults[k]
            # coal's normal points from the robot into the obstacle when separated and
            # along the robot's outward normal when penetrating: the gradient we want.
            out.distance[i] = res.min_distance + _POINT - radius[i]
            out.point[i] = res.getNearestPoint1()
            out.normal[i] = res.normal
            out.link[i] = self._parent[k]
        return out
