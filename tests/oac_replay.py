"""Replay of the recorded controller inputs of ``data/oac_regression.npz``.

Used by ``tests/test_oac_regression.py`` (compare) and ``tools/make_oac_regression.py``
(regenerate the outputs after a deliberate change of behaviour).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from oacfw.registry import default_registry
from oacfw.robot import RobotModel
from oacfw.types import Obstacles, RobotState, TaskReference

DATA = Path(__file__).parent / "data" / "oac_regression.npz"
SEQS = ("drdo1", "drdo1pose", "srdo1", "drdo5", "srdo5")
OACS = ("flacco", "ding", "escobedo")
CP_FIELDS = ("link", "position", "direction", "magnitude", "distance", "obstacle", "active")
#: the recorded outputs (everything else in a window is an input)
OUTPUTS = ("qd", "lb", "ub", "G", "h", "xd", "n_rows") + CP_FIELDS


def window(golden: dict, name: str, seq: str) -> dict:
    """The arrays of one window, keyed without the ``name/seq/`` prefix."""
    return {k.rsplit("/", 1)[1]: v for k, v in golden.items() if k.startswith(f"{name}/{seq}/")}


#: parameters whose default changed after the data was recorded, at their value then: the
#: memoryless nearest-part rule of Ding and Escobedo (the default is 1 cm since issue 21)
RECORDED = {"ding": {"switch_hysteresis": 0.0}, "escobedo": {"switch_hysteresis": 0.0}}


def replay(name: str, g: dict) -> Iterator[tuple[int, float, object, object]]:
    """Step a fresh controller with the recorded version's parameters (:data:`RECORDED`)
    through window ``g``'s inputs; yields ``(k, t, controller, output)`` after each step."""
    cls = default_registry().get("controller", name).cls
    ctrl = cls(cls.Params(**RECORDED.get(name, {})), RobotModel(), 1e-3)
    space, (kp, ko) = str(g["ref_space"]), g["ref_gains"]
    for k, t in enumerate(g["t"]):
        state = RobotState(float(t), g["q"][k].copy(), np.zeros(7))
        obs = Obstacles(g["obs_position"][k].copy(), g["obs_velocity"][k].copy(),
                        g["obs_radius"].copy(), g["obs_visible"][k].copy())
        ref = TaskReference(g["ref_position"][k], g["ref_rotation"][k],
                            g["ref_linear_velocity"][k], g["ref_angular_velocity"][k],
                            space, float(kp), float(ko))
        if k == 0:
            ctrl.reset(state, obs)
        yield k, float(t), ctrl, ctrl.step(state, obs, ref)


def outputs(ctrl, out, max_rows: int) -> dict[str, np.ndarray]:
    """One step's recorded outputs, shaped as in the data file."""
    ctx, d = ctrl.ctx, out.diagnostics
    m = d.n_rows
    G, h = np.zeros((max_rows, 7)), np.zeros(max_rows)
    G[:m], h[:m] = ctx.G[:m], ctx.h[:m]
    rec = {"qd": out.qd.copy(), "lb": ctx.lb.copy(), "ub": ctx.ub.copy(), "G": G, "h": h,
           "xd": ctx.xd.copy(), "n_rows": np.int64(m)}
    for f in CP_FIELDS:
        rec[f] = np.array(getattr(d.control_points, f))
    return rec
