"""Benchmark fixtures (run with ``pytest benchmarks --benchmark-enable``)."""

from __future__ import annotations

import json
import os
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from oacfw.qp import EPS_GAP
from oacfw.registry import default_registry
from oacfw.robot import RobotModel
from oacfw.types import RobotState


@pytest.fixture(scope="session")
def registry():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return default_registry()


def make_step(registry, controller: str, scenario: str = "drdo", t: float = 3.0, **cparams):
    """A controller reset on a scenario, and the inputs of its step at time ``t``."""
    sc_cls = registry.get("scenario", scenario).cls
    sc = sc_cls(sc_cls.Params())
    q0 = sc.initial_configuration(RobotModel())
    c_cls = registry.get("controller", controller).cls
    ctrl = c_cls(c_cls.Params(**cparams), RobotModel(), 1e-3)
    state = RobotState(t, q0, np.zeros(7))
    obs = sc.obstacles(t)
    ctrl.reset(state, obs)
    return ctrl, state, obs, sc.reference(t)


def floor_step(registry):
    """The floor's step (``test_floor_bare_eq1_eq3_step``): Pinocchio FK + EE Jacobian,
    eq. (3)'s xd, H and c, one PIQP update + solve, the clip -- nothing else; and the
    baseline's (ctrl, state, obs, ref) it was built from."""
    import piqp
    import pinocchio as pin

    ctrl, state, obs, ref = make_step(registry, "baseline")
    ctrl.step(state, obs, ref)
    robot = ctrl.robot
    model, data, ee = robot.model, robot.data, robot.ee_frame
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    lb, ub, eye = ctrl.ctx.lb.copy(), ctrl.ctx.ub.copy(), 1e-6 * np.eye(7)
    solver = piqp.DenseSolver()
    st = solver.settings
    st.verbose, st.preconditioner_iter, st.eps_abs, st.eps_rel = False, 0, 1e-9, 0.0
    # oacfw.qp's duality-gap tolerance: PIQP's default leaves qd ~1e-4 rad/s off along the
    # task null space (oacfw/model/qp.py), and the floor must solve the controller's problem
    st.eps_duality_gap_abs, st.eps_duality_gap_rel = EPS_GAP, 0.0
    J = pin.computeFrameJacobian(model, data, state.q, ee, lwa)[:3]
    solver.setup(J.T @ J + eye, -(ref.linear_velocity @ J), None, None, None, None, None,
                 lb, ub)
    x = solver.result.x
    q, v_ref, p_ref, gain = state.q, ref.linear_velocity, ref.position, ref.position_gain

    def bare_step():
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, ee)
        J = pin.getFrameJacobian(model, data, ee, lwa)[:3]
        xd = v_ref + gain * (p_ref - data.oMf[ee].translation)
        H = J.T @ J
        H += eye
        c = xd @ J
        np.negative(c, out=c)
        solver.update(P=H.T, c=c, x_l=lb, x_u=ub)
        solver.solve()
        qd = np.maximum(x, lb)
        return np.minimum(qd, ub, out=qd)

    return bare_step, (ctrl, state, obs, ref)


def cpu_model() -> str:
    """`lscpu`'s model name (every speed figure names its CPU)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except OSError:
        return "unknown"
    return next((ln.split(":", 1)[1].strip() for ln in out.splitlines()
                 if ln.startswith("Model name")), "unknown")


def record_speed(file: str, entry: str, **data) -> None:
    """Merge ``data`` (and the CPU) as ``entry`` into ``$OACFW_SPEED_DIR/file``, which
    docs/speed.md's generated blocks read (``oacfw.reporting.speed_blocks``); nothing when
    OACFW_SPEED_DIR is not set."""
    root = os.environ.get("OACFW_SPEED_DIR")
    if not root:
        return
    path = Path(root) / file
    path.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(path.read_text()) if path.is_file() else {}
    old[entry] = {"cpu": cpu_model(), **data}
    path.write_text(json.dumps(old, indent=1))

