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
  being written element by element into numpy buffers;
* the normal is read only for the obstacles close enough to need it (``reach``).

The capsule-sphere distance of coal is analytic (no GJK warm start), so sharing one
``GeometryData`` between the obstacles gives bit-identical results
(``benchmarks/test_bench_controllers.py`` checks it against ``DistanceQuery``).
"""

from __future__ import annotations

import math

import coal
import pinocchio as pin

from oacfw.distance import _POINT

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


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
        self._o7 = robot.data.oMi[7]  # reference: joint 7's placement, current after update

    def jacobian7(self):
        """Joint 7's 6x7 LOCAL_WORLD_ALIGNED Jacobian (:meth:`RobotModel.joint_jacobian`)."""
        rob = self.robot
        return pin.getJointJacobian(rob.model, rob.data, 7, _LWA)

    def origin7(self) -> list:
        """Joint 7's origin [m], 3 floats (:meth:`RobotModel.joint_origin`)."""
        return self._o7.translation.tolist()

    def compute(self, position, radius: list, use: list[int], reach: float | list = math.inf):
        """Closest points of the obstacles ``use`` (indices into ``position``/``radius``).

        Args:
            position: obstacle centres (N, 3) [m] (numpy; rows are passed to coal).
            radius: obstacle radii [m], N floats.
            use: indices of the obstacles to query (visible, finite position).
            reach: the normal is read only for distances below this [m] (a float, or one
                per entry of ``use``); beyond it the caller needs none (``None``).  Distances
                within 1e-9 m above ``reach`` still get their normal, so a caller comparing
                ``d + offset < threshold`` with ``reach = threshold - offset`` loses nothing
                to round-off.

        Returns:
            ``(distance, point, normal, link, seen)``: four lists aligned with ``use`` --
            signed surface distance [m], closest robot point [m] (3-list), the robot's
            outward unit normal there (3-list or None), Pinocchio joint index of its body --
            and the positions ``k`` in ``use`` with a finite distance.
        """
        rob, gm, gd = self.robot, self._gm, self._gd
        pin.updateGeometryPlacements(rob.model, rob.data, gm, gd)
        pose, results, parent = self._pose, self._results, self._parent
        dist, pts, nrm, link, seen = [], [], [], [], []
        one = not isinstance(reach, list)
        for k, i in enumerate(use):
            pose.translation = position[i]
            c = pin.computeDistances(gm, gd)
            res = results[c]
            d = res.min_distance + _POINT - radius[i]
            dist.append(d)
            pts.append(res.getNearestPoint1().tolist())
            nrm.append(res.normal.tolist() if d < (reach if one else reach[k]) + 1e-9 else None)
            link.append(parent[c])
            if d < math.inf:
                seen.append(k)
        return dist, pts, nrm, link, seen


def usable(visible: list, position: list) -> list[int]:
    """Indices of the obstacles with a reading: visible and a finite position."""
    return [i for i, (v, p) in enumerate(zip(visible, position)) if v and math.isfinite(p[0])]
