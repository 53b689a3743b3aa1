"""The Franka plant's command filter: every joint velocity written to the robot obeys
libfranka's joint position, velocity, acceleration and jerk limits.

Pure Python on 7 floats (no pylibfranka, no numpy in the cycle), one call per 1 kHz cycle.

**The limits** (:class:`JointLimits`, :meth:`JointLimits.panda`) are the Panda's published
ones: position limits from the URDF of example-robot-data (libfranka's, see
:mod:`oacfw.robot`), velocity ``2.175`` (joints 1-4) / ``2.61`` rad/s (5-7), acceleration
``15, 7.5, 10, 12.5, 15, 20, 20`` rad/s^2 and jerk ``7500, 3750, 5000, 6250, 7500, 10000,
10000`` rad/s^3 (Franka's "Robot and interface specifications", and libfranka's
``include/franka/rate_limiting.h`` up to 0.9.2, the last release for the Panda).  As in
that header, each limit is reduced by ``kLimitEps = 1e-3`` and the velocity limit also by
``3 kDeltaT a_max`` (its margin for three lost packets), then all are scaled by
``speed_scale``; positions are kept ``position_margin`` inside the limits.

**How libfranka checks** a joint-velocity stream: the commanded velocity ``v_k`` and its
finite differences at ``dt = 1 ms``, ``a_k = (v_k - v_{k-1})/dt`` and
``j_k = (a_k - a_{k-1})/dt``, against the limits; the commanded position is the
integral ``q_k = q_{k-1} + dt v_k`` (the robot's ``q_d``).  The stream starts and ends
at rest (``v = a = 0``).

**The law** (one joint; the filter runs it on each).  With the state ``(q, v, a)`` of
the last command and a target velocity ``u``, the next acceleration ``a'`` is chosen in
the jerk band ``[a - J dt, a + J dt]`` intersected with ``[-A, A]``, so the acceleration
and jerk limits hold by construction.  Velocity: an acceleration ``a' > 0`` can still be
ramped down to 0 at jerk ``J`` with a velocity gain of at most ``a'^2 / (2 J)`` (the
discrete sum is a right Riemann sum of the continuous ramp, so it is smaller), hence

    v + a' dt + a'^2 / (2 J) <= V_u                                              (F1)

keeps ``v <= V_u`` now and later, and the ramp-down ``a'' = max(a' - J dt, 0)`` keeps (F1)
true the next cycle (it lowers the left side by ``J dt^2 / 2``), so a feasible ``a'``
always exists; the same holds mirrored for the lower bound.  (F1) solved for ``a'``:
``a' <= r(V_u - v)`` with ``r(e) = J (sqrt(dt^2 + 2 e / J) - dt)`` for ``e >= 0`` and
``e / dt`` for ``e < 0``.  The same root towards the (clipped) target, ``a* = r(u - v)``
(mirrored for ``u < v``), reaches the target without overshoot; ``a'`` is ``a*`` clipped to
the band and to the bounds; when the exact step to the target, ``a' = (u - v)/dt``, is
itself inside the band, at most ``J dt`` and keeps (F1), it is taken (the stream then
follows a smooth target exactly).  Position: the velocity bounds are lowered near the limits to
``V_u = min(V, sqrt(2 A_p d_u))`` with ``d_u`` the distance to the upper (inner) limit and
``A_p = A / 4`` (the deceleration of the braking curve, a quarter of the limit so that
the filter can follow it under the jerk limit), mirrored below; past the inner limit the
bound turns negative and brings the joint back.  When the bound drops faster than the
jerk band allows (only possible right at the inner limit), the filter brakes as hard as
the band allows; ``position_margin`` absorbs the residual (sub-millimetre) overshoot.
The property tests (``tests/test_franka_filter.py``) check all four limits on adversarial
streams.

**Ramps.** :meth:`CommandFilter.start` begins at rest; targets are scaled by a smooth
``3 s^2 - 2 s^3`` ramp over ``ramp_in_s``.  :meth:`CommandFilter.stop` latches a zero
target (end of episode, controller exception, NaN/inf, watchdog); :attr:`at_rest` says
when ``v = a = 0`` exactly, after which ``motion_finished`` may be sent.  A non-finite
target also latches the stop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: libfranka's ``kLimitEps``, subtracted from every limit (rate_limiting.h)
LIMIT_EPS = 1e-3
#: libfranka's ``kTolNumberPacketsLost`` for the Panda (rate_limiting.h <= 0.9.2)
PACKETS_LOST = 3.0
#: the robot's cycle [s] (``kDeltaT``)
DT = 1e-3
#: the Panda's published limits (see the module docstring)
PANDA_V_MAX = (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
PANDA_A_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
PANDA_J_MAX = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
#: below this |v| [rad/s] with a zero target the filter snaps v to 0 (the jump is
#: ~1e-9 rad/s^2 of acceleration, far inside every limit)
_SNAP = 1e-12


@dataclass(frozen=True)
class JointLimits:
    """Limits of the 7 joints that every written command obeys (SI units).

    Attributes:
        q_min, q_max: position limits [rad], 7 floats each.
        v_max: velocity limit [rad/s]; a_max: acceleration [rad/s^2]; j_max: jerk [rad/s^3].
    """

    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    v_max: tuple[float, ...]
    a_max: tuple[float, ...]
    j_max: tuple[float, ...]

    @classmethod
    def panda(cls, q_min: Sequence[float], q_max: Sequence[float],
              speed_scale: float = 1.0) -> JointLimits:
        """The Panda's limits as libfranka enforces them (margins of the module docstring),
        velocity, acceleration and jerk scaled by ``speed_scale`` in (0, 1]."""
        if not 0.0 < speed_scale <= 1.0:
            raise ValueError(f"speed_scale must be in (0, 1], got {speed_scale}")
        a = tuple(speed_scale * (x - LIMIT_EPS) for x in PANDA_A_MAX)
        v = tuple(speed_scale * (x - LIMIT_EPS - PACKETS_LOST * DT * ax)
                  for x, ax in zip(PANDA_V_MAX, PANDA_A_MAX))
        j = tuple(speed_scale * (x - LIMIT_EPS) for x in PANDA_J_MAX)
        return cls(tuple(map(float, q_min)), tuple(map(float, q_max)), v, a, j)


class CommandFilter:
    """Turns any target joint-velocity stream into one that obeys :class:`JointLimits`.

    Args:
        limits: the limits to enforce.
        position_margin: kept from the position limits [rad].
        ramp_in_s: duration of the smooth ramp-in of the targets after :meth:`start` [s].
        dt: cycle [s] (1 ms on a Franka).

    Attributes:
        q: commanded position, the integral of the written velocities [rad], 7 floats.
        v: last written velocity [rad/s]; a: its finite-difference acceleration [rad/s^2].
        stopping: a stop was requested (or a target was not finite).
        cycles: commands produced since :meth:`start`.
    """

    def __init__(self, limits: JointLimits, position_margin: float = 0.01,
                 ramp_in_s: float = 0.1, dt: float = DT):
        self.limits, self.dt, self.ramp_in_s = limits, float(dt), float(ramp_in_s)
        self._lo = [x + position_margin for x in limits.q_min]
        self._hi = [x - position_margin for x in limits.q_max]
        if any(lo >= hi for lo, hi in zip(self._lo, self._hi)):
            raise ValueError(f"position_margin {position_margin} rad leaves no room in the "
                             f"joint limits")
        # per joint: V, A, J, the jerk band J dt (at most A), A_p (the braking deceleration
        # of the position bound), the distance beyond which that bound is V, 1/(2J), limits
        self._joints = [(v, a, j, min(j * dt, a), 0.25 * a, v * v / (0.5 * a), 0.5 / j, lo, hi)
                        for v, a, j, lo, hi in zip(limits.v_max, limits.a_max, limits.j_max,
                                                   self._lo, self._hi)]
        self.q = [0.0] * 7
        self.v = [0.0] * 7
        self.a = [0.0] * 7
        self.stopping = False
        self.cycles = 0

    def start(self, q: Sequence[float]) -> None:
        """Begin a stream at rest at the commanded position ``q`` [rad] (the robot's q_d)."""
        self.q = [float(x) for x in q]
        self.v = [0.0] * 7
        self.a = [0.0] * 7
        self.stopping = False
        self.cycles = 0

    def sync_position(self, q: Sequence[float]) -> None:
        """Take the robot's commanded position ``q_d`` [rad] as :attr:`q` (the robot
        extrapolates over a lost packet, so its ``q_d`` may run ahead of the integral)."""
        self.q = [float(x) for x in q]

    def stop(self) -> None:
        """Latch a zero target: the stream ramps down to rest within the limits."""
        self.stopping = True

    @property
    def at_rest(self) -> bool:
        """Velocity and acceleration are exactly zero (the stream may end here)."""
        return not any(self.v) and not any(self.a)

    def __call__(self, target: Sequence[float]) -> list[float]:
        """One cycle: the velocity to write [rad/s], 7 floats, for ``target`` [rad/s]."""
        if not self.stopping and not all(map(math.isfinite, target)):
            self.stopping = True  # NaN or inf: ramp down, never pass it on
        self.cycles += 1
        if self.stopping:
            gain = 0.0
        elif self.cycles * self.dt < self.ramp_in_s:
            s = self.cycles * self.dt / self.ramp_in_s
            gain = s * s * (3.0 - 2.0 * s)
        else:
            gain = 1.0
        dt, inv_dt = self.dt, 1.0 / self.dt
        qs, vs, as_ = self.q, self.v, self.a
        for i, (vmax, amax, jmax, jdt, ap, far, inv2j, lo, hi) in enumerate(self._joints):
            q, v, a = qs[i], vs[i], as_[i]
            u = gain * target[i] if gain else 0.0
            # velocity bounds lowered near the (inner) position limits (no sqrt when far)
            du, dl = hi - q, q - lo
            vu = vmax if du >= far else (
                math.sqrt(2.0 * ap * du) if du > 0.0 else -math.sqrt(-2.0 * ap * du))
            vl = vmax if dl >= far else (
                math.sqrt(2.0 * ap * dl) if dl > 0.0 else -math.sqrt(-2.0 * ap * dl))
            u = -vl if u < -vl else vu if u > vu else u
            # exact tracking when the step to u is inside the band and keeps (F1)
            a_new = (u - v) * inv_dt
            if (-jdt <= a_new <= jdt and -jdt <= a_new - a <= jdt
                    and (a_new <= 0.0 or u + a_new * a_new * inv2j <= vu)
                    and (a_new >= 0.0 or u - a_new * a_new * inv2j >= -vl)):
                v_new = u
            else:
                # (F1): the accelerations that keep v within [-vl, vu]
                a_hi = _root(vu - v, jmax, dt)
                a_lo = -_root(v + vl, jmax, dt)
                e = u - v
                a_new = _root(e, jmax, dt) if e >= 0.0 else -_root(-e, jmax, dt)
                band_lo, band_hi = max(a - jdt, -amax), min(a + jdt, amax)
                a_new = max(min(a_new, a_hi), a_lo)
                a_new = band_lo if a_new < band_lo else band_hi if a_new > band_hi else a_new
                v_new = v + a_new * dt
                if u == 0.0 and abs(v_new) < _SNAP and band_lo <= -v * inv_dt <= band_hi:
                    v_new = 0.0
            a_new = (v_new - v) * inv_dt
            if v_new == 0.0 and abs(a_new) < _SNAP:
                a_new = 0.0
            qs[i] = q + v_new * dt
            vs[i], as_[i] = v_new, a_new
        return list(vs)


def _root(e: float, jmax: float, dt: float) -> float:
    """The largest ``a`` with ``a dt + max(a, 0)^2 / (2 jmax) <= e`` [rad/s^2] (eq. F1)."""
    if e <= 0.0:
        return e / dt
    return jmax * (math.sqrt(dt * dt + 2.0 * e / jmax) - dt)
