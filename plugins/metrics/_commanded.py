"""Commanded-motion limit checks the way the Panda's controller applies them.

A Panda driven through libfranka's joint-velocity interface receives one commanded velocity
``dq_c`` per 1 ms cycle and rejects a command stream whose finite differences exceed its
limits: the motion stops with ``joint_motion_generator_velocity_limits_violation``,
``..._acceleration_discontinuity`` or ``..._joint_position_limits_violation`` (libfranka's
``franka::ControlException``; limits in ``include/franka/rate_limiting.h``, the Panda's
table in Franka's FCI documentation, :data:`oacfw.robot.QDD_MAX` and
:data:`oacfw.robot.JERK_MAX`).  Here, from the trace's commanded velocities:

* acceleration ``a_k = (dq_c[k] - dq_c[k-1]) / dt`` and jerk ``j_k = (a_k - a_{k-1}) / dt``,
  backward differences at the trace's period (the robot's is 1 ms), with the robot at rest
  before the first command (``dq_c[-1] = 0``, ``a_{-1} = 0``);
* velocity ``|dq_c|`` against the model's limits (:attr:`RobotModel.qd_max`, libfranka's);
* position: ``q + dt dq_c`` outside the model's position limits.

No filter is involved: this is what the robot itself would see, and answers "would the real
robot have aborted this command stream?" (first violation time, :class:`CommandChecks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oacfw.robot import JERK_MAX, QDD_MAX


@dataclass(frozen=True)
class CommandChecks:
    """Commanded-motion checks of one trace.

    Attributes:
        acc: commanded acceleration, (T, 7) [rad/s^2].
        jerk: commanded jerk, (T, 7) [rad/s^3].
        acc_ratio, jerk_ratio, vel_ratio: worst |value| / limit over steps and joints [1].
        acc_violations, jerk_violations, vel_violations, position_violations: steps with
            any joint over its limit.
        first_violation: index of the first step with any violation (-1 if none).
        violating: whether step k has any violation, (T,) bool.
    """

    acc: np.ndarray
    jerk: np.ndarray
    violating: np.ndarray
    acc_ratio: float
    jerk_ratio: float
    vel_ratio: float
    acc_violations: int
    jerk_violations: int
    vel_violations: int
    position_violations: int
    first_violation: int


def check_commands(qd_cmd: np.ndarray, q: np.ndarray, dt: float, qd_max: np.ndarray,
                   q_lower: np.ndarray, q_upper: np.ndarray) -> CommandChecks:
    """Apply the checks of the module docstring.

    Args:
        qd_cmd: commanded joint velocities, (T, 7) [rad/s].
        q: measured joint positions at each command, (T, 7) [rad].
        dt: command period [s].
        qd_max: velocity limits (7,) [rad/s]; q_lower, q_upper: position limits (7,) [rad].
    """
    qd_cmd = np.asarray(qd_cmd, float)
    acc = np.diff(qd_cmd, axis=0, prepend=0.0) / dt
    jerk = np.diff(acc, axis=0, prepend=0.0) / dt
    over_a = np.abs(acc) > QDD_MAX
    over_j = np.abs(jerk) > JERK_MAX
    over_v = np.abs(qd_cmd) > qd_max
    nxt = q + dt * qd_cmd
    over_p = (nxt < q_lower) | (nxt > q_upper)
    any_step = (over_a | over_j | over_v | over_p).any(axis=1)
    first = np.flatnonzero(any_step)

    def worst(x, lim):
        return float((np.abs(x) / lim).max()) if x.size else 0.0

    return CommandChecks(
        acc=acc, jerk=jerk, violating=any_step, acc_ratio=worst(acc, QDD_MAX), jerk_ratio=worst(jerk, JERK_MAX),
        vel_ratio=worst(qd_cmd, qd_max),
        acc_violations=int(over_a.any(axis=1).sum()), jerk_violations=int(over_j.any(axis=1).sum()),
        vel_violations=int(over_v.any(axis=1).sum()),
        position_violations=int(over_p.any(axis=1).sum()),
        first_violation=int(first[0]) if first.size else -1)
