"""Two controllers stepped side by side through a scenario, their outputs equal bit for bit.

For shortcuts that must not change a command (a controller with the shortcut against one
with it switched off): ``tests/test_oacfw_ref.py``, ``tests/test_pair_controllers.py``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from oac_replay import CP_FIELDS

from oacfw.robot import RobotModel
from oacfw.types import RobotState


def lockstep(a, b, scenario, steps: int, dt: float = 1e-3) -> Iterator[int]:
    """Reset ``a`` and ``b`` at ``scenario``'s initial configuration and step both on its
    inputs for ``steps`` steps (the configuration integrates ``a``'s command, the measured
    velocity is 0); after each, assert their commands, row counts, statuses and every
    control-point field are equal bit for bit, and yield the step index."""
    q = scenario.initial_configuration(RobotModel())
    for c in (a, b):
        c.reset(RobotState(0.0, q.copy(), np.zeros(7)), scenario.obstacles(0.0))
    for k in range(steps):
        t = k * dt
        state = RobotState(t, q.copy(), np.zeros(7))
        obs, ref = scenario.obstacles(t), scenario.reference(t)
        x, y = a.step(state, obs, ref), b.step(state, obs, ref)
        np.testing.assert_array_equal(x.qd, y.qd)
        dx, dy = x.diagnostics, y.diagnostics
        assert (dx.n_rows, dx.status) == (dy.n_rows, dy.status), k
        for f in CP_FIELDS:
            np.testing.assert_array_equal(getattr(dx.control_points, f),
                                          getattr(dy.control_points, f), err_msg=f)
        yield k
        q = q + x.qd * dt
