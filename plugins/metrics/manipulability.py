"""Manipulability scalar (paper eq. 20) at every control point and at the end-effector."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw_plugins.metrics._kinematics import (JumpParams, control_point_jumps, det3,
                                               trace_kinematics)


class ManipulabilityParams(JumpParams):
    jump_rel: float = Field(
        0.2, gt=0.0, description="a switch is a manipulability jump when |dw| exceeds this "
        "fraction of the larger of the two values [1]")
    w_zero: float = Field(
        1e-9, gt=0.0, description="a manipulability below this is zero up to rounding: a "
        "switch between two such points is no jump [m^3]")


class Manipulability(Metric):
    """Yoshikawa's manipulability ``w = sqrt(det(J J^T))`` (eq. 20) over time (Fig. 6).

    * **Control points**: ``J`` is the *translational* 3x7 Jacobian of the point
      ``cp_pos`` fixed on the body ``cp_link``.  A 6x7 Jacobian would be rank-deficient for
      every point on the proximal links (a point on link j < 6 has only j joint columns, so
      ``det(J J^T) = 0`` exactly): w would be 0 and carry no information.  The 3x7 one
      measures what matters for avoidance, how freely the point can *translate*.
      Unit m^3 (J in m/rad).  Base points (link 0) have w = 0.
    * **End-effector**: the full 6x7 Jacobian of ``panda_hand_tcp`` (rows v, w; its
      determinant does not depend on the reference point or frame of the linear rows).
    * **Jumps**: a control-point *switch* is a slot whose point jumps to another body or
      place (see :func:`~oacfw_plugins.metrics._kinematics.control_point_switches`); only a
      *genuine* one counts: the point lands more than ``jump_distance`` (1 cm) from where it
      last held still and keeps its new place for at least ``jump_hold`` (20 ms); every
      other switch is chatter (:func:`~oacfw_plugins.metrics._kinematics.control_point_jumps`;
      the count is ``safety``'s ``cp_chatter``).  With capsule distances two links are often
      within micrometres of each other, and a nearest-part rule then alternates between
      them every step (a 500 Hz limit cycle at 1 kHz): that is chatter, not the paper's
      jump.  A genuine jump is a manipulability *jump* when
      ``|w(t) - w(s)| > jump_rel * max(w(t), w(s))`` (``s``: the step the point last held
      still) and that larger value exceeds ``w_zero`` (1e-9 m^3).  Points on links 1-3 have w = 0
      exactly in theory and 1e-16-1e-11 m^3 in floating point, with rounding that differs
      between CPUs (BLAS kernels): without the floor a switch between two such points
      counted as a jump by the noise alone (Ding's SRDO run counted 325 jumps on an Intel
      Xeon and 330 on an AMD EPYC, 329 of them between points with w < 1e-11 m^3; with the
      floor, 1).
      The paper's Fig. 6 shows such jumps for Ding and Escobedo and none for Flacco.

    ``cp_manip_min``/``cp_manip_mean`` are over the (step, slot) samples where a constraint
    *acts* (``cp_active``): the manipulability available where the avoidance asks for
    motion, which is what the paper's argument is about (a constraint on a proximal,
    poorly manipulable point conflicts with the main task).  NaN when no constraint ever
    acts (the baseline).  Note that every point on links 1-3 of the Panda has w = 0
    exactly: joints 1-3 intersect at the shoulder, so such a point can only move on a
    sphere around it (rank-2 translational Jacobian).  The series cover every used slot.

    Series: ``ee_manipulability`` (T,), ``cp_manipulability`` (T, K) (NaN where unused),
    ``cp_switch`` (T, K) bool (genuine jumps), ``cp_chatter`` (T, K) bool.
    """

    name = "manipulability"
    Params = ManipulabilityParams
    scalars = (
        ScalarSpec("ee_manip_min", "m^3", "higher", "min", "smallest EE manipulability (6x7)"),
        ScalarSpec("ee_manip_mean", "m^3", "higher", "mean", "mean EE manipulability (6x7)"),
        ScalarSpec("cp_manip_min", "m^3", "higher", "min",
                   "smallest manipulability (3x7) of an active control point"),
        ScalarSpec("cp_manip_mean", "m^3", "higher", "mean",
                   "mean manipulability (3x7) of active control points"),
        ScalarSpec("manip_jumps", "events", "lower", "mean",
                   "genuine control-point jumps that change w by > jump_rel"),
        ScalarSpec("manip_jump_max", "m^3", "lower", "max",
                   "largest |dw| at a genuine control-point jump"),
    )

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        kin = trace_kinematics(run)
        Jee = kin.ee_jacobian()
        w_ee = np.sqrt(np.clip(np.linalg.det(Jee @ Jee.transpose(0, 2, 1)), 0.0, None))
        link = tr.cp_link
        used = link >= 0
        T, K = link.shape
        w_cp = np.full((T, K), np.nan)
        if used.any():
            M = kin.control_point_gram(link, tr.cp_pos)
            w_cp = np.where(used, np.sqrt(np.clip(det3(M), 0.0, None)), np.nan)
        p = self.params
        jumps = control_point_jumps(tr, p.switch_speed, p.jump_distance, p.jump_hold)
        sw = jumps.genuine
        t_new, k_new = np.nonzero(sw)
        w_new, w_old = w_cp[t_new, k_new], w_cp[jumps.source[t_new, k_new], k_new]
        at_switch = np.abs(w_new - w_old)
        big = np.fmax(w_new, w_old)
        n_jumps = int(np.count_nonzero((at_switch > p.jump_rel * big) & (big > p.w_zero)))
        samples = w_cp[used & tr.cp_active]
        nan = float("nan")
        return MetricOutput(
            {
                "ee_manip_min": float(w_ee.min()) if T else nan,
                "ee_manip_mean": float(w_ee.mean()) if T else nan,
                "cp_manip_min": float(samples.min()) if samples.size else nan,
                "cp_manip_mean": float(samples.mean()) if samples.size else nan,
                "manip_jumps": float(n_jumps),
                "manip_jump_max": float(at_switch.max()) if at_switch.size else 0.0,
            },
            {"ee_manipulability": w_ee, "cp_manipulability": w_cp, "cp_switch": sw,
             "cp_chatter": jumps.chatter},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Manipulability)
