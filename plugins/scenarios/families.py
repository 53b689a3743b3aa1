"""The seeded scenario families: ``approach``, ``crossing`` and ``pick_place`` (version 1).

Each is :class:`~oacfw_plugins.scenarios._family.FamilyScenario` with its own default
ranges; the sampling law, the feasibility checks and every parameter are documented in
:mod:`oacfw_plugins.scenarios._family`.  Any default here is part of the family's
definition: changing one changes scores and must bump ``version``.
"""

from __future__ import annotations

from pydantic import Field

import oacfw
from oacfw_plugins.scenarios._family import (FamilyParams, FamilyScenario, IntRange, Target,
                                            Task)


class ApproachParams(FamilyParams):
    tasks: tuple[Task, ...] = Field(("hold",), min_length=1,
                                    description="robot tasks to draw from (equally likely)")
    n_obstacles: IntRange = Field((1, 1), description="number of obstacles, inclusive [1]")


class Approach(FamilyScenario):
    """SRDO generalised: the EE holds a random point of the workspace while one obstacle
    comes at the EE, forearm, elbow or upper arm from a random direction and speed."""

    name = "approach"
    version = 1
    Params = ApproachParams


class CrossingParams(FamilyParams):
    tasks: tuple[Task, ...] = Field(("circle", "line"), min_length=1,
                                    description="robot tasks to draw from (equally likely)")
    n_obstacles: IntRange = Field((1, 3), description="number of obstacles, inclusive [1]")


class Crossing(FamilyScenario):
    """DRDO generalised: the EE tracks a random circle or a back-and-forth line while one
    to three obstacles cross its path, each aimed at a body point of the moving robot."""

    name = "crossing"
    version = 1
    Params = CrossingParams


class PickPlaceParams(FamilyParams):
    tasks: tuple[Task, ...] = Field(("point_to_point",), min_length=1,
                                    description="robot tasks to draw from (equally likely)")
    n_obstacles: IntRange = Field((1, 2), description="number of obstacles, inclusive [1]")
    targets: tuple[Target, ...] = Field(
        ("ee", "forearm"), min_length=1,
        description="body points obstacles are aimed at (equally likely)")


class PickPlace(FamilyScenario):
    """Pick-and-place: minimum-jerk point-to-point moves (pick, lift, carry, place, back)
    with dwells, while one or two obstacles are aimed at the hand or the forearm."""

    name = "pick_place"
    version = 1
    Params = PickPlaceParams


@oacfw.hookimpl
def oacfw_register_scenarios(register):
    register(Approach)
    register(Crossing)
    register(PickPlace)
