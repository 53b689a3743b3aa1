"""End-effector reference paths of the scenario families: hold, circle, minimum-jerk waypoints.

Each path is a pure function of time returning the desired EE position [m] and its
derivative [m/s] as two 3-lists of floats (they run at 1 kHz, where Python floats beat
numpy's per-call cost).  Every path is C^2 in position where it starts from rest, so the
reference a controller tracks has no velocity step.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

Vec = list[float]


def smooth_phase(t: float, omega: float, ramp: float) -> tuple[float, float]:
    """Phase and phase rate of a motion that ramps its rate from 0 to ``omega`` [rad/s].

    ``theta(t) = omega T (u^3 - u^4/2)`` with ``u = t/T`` for ``t < T = ramp`` [s] (rate
    ``omega (3u^2 - 2u^3)``, a smoothstep), then ``omega (t - T/2)``: the phase law of the
    paper's DRDO circle (:mod:`oacfw_plugins.scenarios.drdo`).
    """
    if ramp > 0 and t < ramp:
        u = t / ramp
        return omega * ramp * (u**3 - 0.5 * u**4), omega * (3 * u**2 - 2 * u**3)
    return omega * (t - 0.5 * ramp), omega


@dataclass(frozen=True)
class Hold:
    """The EE held at ``point`` [m]."""

    point: tuple[float, float, float]

    def __call__(self, t: float) -> tuple[Vec, Vec]:
        return list(self.point), [0.0, 0.0, 0.0]


@dataclass(frozen=True)
class Circle:
    """A horizontal circle (DRDO's law): centre [m], radius [m], speed [m/s], start phase
    [rad] (0 = +x from the centre), ``sign`` +1 counter-clockwise seen from +z, -1
    clockwise, speed ramp [s] (:func:`smooth_phase`)."""

    center: tuple[float, float, float]
    radius: float
    speed: float
    start_angle: float
    sign: float = 1.0
    ramp: float = 1.0

    def __call__(self, t: float) -> tuple[Vec, Vec]:
        theta, rate = smooth_phase(t, self.speed / self.radius, self.ramp)
        theta = self.start_angle + self.sign * theta
        rate *= self.sign
        c, s, r = math.cos(theta), math.sin(theta), self.radius
        cx, cy, cz = self.center
        return [cx + r * c, cy + r * s, cz], [-r * s * rate, r * c * rate, 0.0]


def min_jerk(tau: float) -> tuple[float, float]:
    """Minimum-jerk profile (Flash & Hogan 1985) ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and
    ``ds/dtau = 30 tau^2 - 60 tau^3 + 30 tau^4`` for ``tau`` in [0, 1] (clamped)."""
    tau = 0.0 if tau < 0.0 else 1.0 if tau > 1.0 else tau
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2)


#: peak of ``ds/dtau`` of :func:`min_jerk` (at tau = 1/2)
MIN_JERK_PEAK = 1.875


class Waypoints:
    """Minimum-jerk segments between waypoints, with dwells: lines and pick-and-place.

    Segment ``k`` moves from ``points[k]`` to ``points[k+1]`` over ``[starts[k],
    starts[k] + durations[k]]`` with :func:`min_jerk` (rest to rest, so position, velocity
    and acceleration are continuous); between segments and after the last one the EE
    rests at the waypoint reached.  Before ``starts[0]`` it rests at ``points[0]``.

    Args:
        points: K + 1 waypoints [m].
        starts: K segment start times [s], increasing.
        durations: K segment durations [s], each > 0 and ending before the next start.
    """

    def __init__(self, points: Sequence[Sequence[float]], starts: Sequence[float],
                 durations: Sequence[float]):
        if len(points) != len(starts) + 1 or len(starts) != len(durations):
            raise ValueError("Waypoints needs K+1 points for K starts and durations")
        self.points = [[float(v) for v in p] for p in points]
        self.starts = [float(s) for s in starts]
        self.durations = [float(d) for d in durations]
        for k in range(len(self.starts)):
            end = self.starts[k] + self.durations[k]
            if self.durations[k] <= 0 or (k + 1 < len(self.starts) and end > self.starts[k + 1]):
                raise ValueError(f"segment {k} overlaps the next or has no duration")

    @classmethod
    def chain(cls, points: Sequence[Sequence[float]], peak_speed: float,
              dwells: Sequence[float], t0: float = 0.0) -> Waypoints:
        """Segments through ``points`` in order, each lasting ``1.875 L / peak_speed``
        (so its peak speed is ``peak_speed`` [m/s]; L = segment length [m]), the first one
        starting at ``t0`` [s] and segment k+1 starting ``dwells[k]`` [s] after segment k
        ends (``dwells`` is cycled)."""
        starts, durations, t = [], [], t0
        for k in range(len(points) - 1):
            length = math.dist(points[k], points[k + 1])
            d = max(MIN_JERK_PEAK * length / peak_speed, 1e-3)
            starts.append(t)
            durations.append(d)
            t += d + (dwells[k % len(dwells)] if dwells else 0.0)
        return cls(points, starts, durations)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Waypoints) and self.points == other.points
                and self.starts == other.starts and self.durations == other.durations)

    def __repr__(self) -> str:
        return f"Waypoints({len(self.starts)} segments, {self.points[:2]}...)"

    def __call__(self, t: float) -> tuple[Vec, Vec]:
        k = bisect.bisect_right(self.starts, t) - 1
        if k < 0:
            return list(self.points[0]), [0.0, 0.0, 0.0]
        T = self.durations[k]
        a, b = self.points[k], self.points[k + 1]
        if t >= self.starts[k] + T:
            return list(b), [0.0, 0.0, 0.0]
        s, ds = min_jerk((t - self.starts[k]) / T)
        rate = ds / T
        return ([ai + s * (bi - ai) for ai, bi in zip(a, b)],
                [rate * (bi - ai) for ai, bi in zip(a, b)])
