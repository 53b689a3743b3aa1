"""coal's distance results read in one strided view (``oacfw.distance.result_block``): the
pair queries built on it return what coal's accessors return, to the bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from oacfw.distance import (DistanceQuery, PairQuery, SelfPairs, _block_agrees, pair_points,
                            result_block)
from oacfw.robot import RobotModel


def _obstacles(rng, n):
    """``n`` obstacle centres around the arm [m] and radii [m]."""
    return rng.uniform([-0.6, -0.6, 0.0], [0.8, 0.6, 1.1], (n, 3)), rng.uniform(0, 0.1, n)


def test_the_block_reads_every_result_as_coals_accessors_do(robot, rng):
    sp = SelfPairs(robot)
    assert sp._block is not None, "the layout check failed on this coal: the slow path runs"
    for _ in range(20):
        robot.update(rng.uniform(robot.q_lower, robot.q_upper))
        pin.updateGeometryPlacements(robot.model, robot.data, sp._gm, sp._gd)
        pin.computeDistances(sp._gm, sp._gd)
        assert _block_agrees(sp._block, sp._gd)
    view = result_block(sp._gd)
    assert not view.flags.writeable


def test_pair_query_equals_pair_points_to_the_bit(rng):
    robot = RobotModel()
    for n in (1, 3):
        pq, dq = PairQuery(robot, n), DistanceQuery(robot, n, include_base=False)
        for _ in range(25):
            robot.update(rng.uniform(robot.q_lower, robot.q_upper))
            pos, rad = _obstacles(rng, n)
            use = sorted(rng.choice(n, rng.integers(1, n + 1), replace=False).tolist())
            got = pq.compute(pos, rad.tolist(), use)
            want = pair_points(dq, pos, rad.tolist(), use)
            for f in ("distance", "point", "normal", "link"):
                np.testing.assert_array_equal(getattr(got, f), getattr(want, f), err_msg=f)


def test_pair_query_without_the_block_reads_the_same(rng):
    robot = RobotModel()
    fast, slow = PairQuery(robot, 2), PairQuery(robot, 2)
    slow._block = None  # the one-by-one path the layout check falls back to
    for _ in range(10):
        robot.update(rng.uniform(robot.q_lower, robot.q_upper))
        pos, rad = _obstacles(rng, 2)
        a, b = fast.compute(pos, rad.tolist(), [0, 1]), slow.compute(pos, rad.tolist(), [1])
        np.testing.assert_array_equal(a.distance[1:], b.distance)
        np.testing.assert_array_equal(a.point[1:], b.point)
        np.testing.assert_array_equal(a.normal[1:], b.normal)


def test_self_pairs_equal_coals_results_one_by_one(rng):
    robot = RobotModel()
    sp = SelfPairs(robot)
    for _ in range(10):
        robot.update(rng.uniform(robot.q_lower, robot.q_upper))
        got = sp.compute()
        res = sp._results  # as computed by that call
        np.testing.assert_array_equal(got.distance, [r.min_distance for r in res])
        np.testing.assert_array_equal(got.point_a, [r.getNearestPoint1() for r in res])
        np.testing.assert_array_equal(got.point_b, [r.getNearestPoint2() for r in res])
        np.testing.assert_array_equal(got.normal, [r.normal for r in res])
        # and the distance is the capsules' separation along the normal
        gap = np.einsum("ij,ij->i", got.point_b - got.point_a, got.normal)
        np.testing.assert_allclose(gap, got.distance, atol=1e-9)
