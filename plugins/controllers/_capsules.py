"""Closest capsule points for the 1 kHz loop of Ding and Escobedo, in plain Python floats.

:class:`ClosestCapsule` computes exactly what :meth:`oacfw.distance.DistanceQuery.compute`
computes (same capsules, same coal calls, same arithmetic), with fewer Python/pybind calls:

* one ``GeometryModel`` holding the capsules and a single obstacle sphere, instead of one
  model per obstacle, so the capsule placements are updated once per step rather than once
  per obstacle (they depend on the robot only);
* the obstacle sphere's placement and the pair results are held as references into the
  ``GeometryData`` (fetched once), so a query is ``translation = p`` +
  ``computeDistances`` + three reads;
* results are returned as lists of floats, which the controllers use directly, instead of
  being written element by element into numpy buffers.

The capsule-sphere distance of coal is analytic (no GJK warm start), so sharing one
``GeometryData`` between the obstacles gives bit-identical results.
"""

from __future__ import annotations

import math

import coal
import pinocchio as pin

from oacfw.distance import _POINT


class ClosestCapsule:
    """Per-obstacle closest point on the robot's capsules, base capsule excluded.

    Args:
        robot: the model whose current kinematics (:meth:`RobotModel.update`) are used.
    """

    def __init__(self, robot):
        self.robot = robot
        caps = [g for g in robot.capsules.geometryObjects if g.parentJoint != 0]
        self._parent = [int(g.parentJoint) for g in caps]
        gm = pin.GeometryModel()
        for g in caps:
            gm.addGeometryObject(g)
        oid = gm.addGeometryObject(
            pin.GeometryObject("obstacle", 0, pin.SE3.Identity(), coal.Sphere(_POINT)))
        for i in range(len(caps)):
            gm.addCollisionPair(pin.CollisionPair(i, oid))
        self._gm, self._gd = gm, pin.GeometryData(gm)
        self._pose = self._gd.oMg[oid]  # reference, reset to the identity by every update
        self._results = [self._gd.distanceResults[k] for k in range(len(caps))]  # references

    def compute(self, position, radius: list, use: list[int]):
        """Closest points of the obstacles ``use`` (indices into ``position``/``radius``).

        Args:
            position: obstacle centres (N, 3) [m] (numpy; rows are passed to coal).
            radius: obstacle radii [m], N floats.
            use: indices of the obstacles to query (visible, finite position).

        Returns:
            ``(distance, point, normal, link)``: four lists aligned with ``use``; signed
            surface distance [m], closest robot point [m] (3-list), the robot's outward unit
            normal there (3-list), Pinocchio joint index of its body.
        """
        rob, gm, gd = self.robot, self._gm, self._gd
        pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
        pose, results, parent = self._pose, self._results, self._parent
        dist, pts, nrm, link = [], [], [], []
        for i in use:
            pose.translation = position[i]
            k = pin.computeDistances(gm, gd)
            res = results[k]
            dist.append(res.min_distance + _POINT - radius[i])
            pts.append(res.getNearestPoint1().tolist())
            nrm.append(res.normal.tolist())
            link.append(parent[k])
        return dist, pts, nrm, link


def usable(visible: list, position: list) -> list[int]:
    """Indices of the obstacles with a reading: visible and a finite position."""
    return [i for i, (v, p) in enumerate(zip(visible, position)) if v and math.isfinite(p[0])]
