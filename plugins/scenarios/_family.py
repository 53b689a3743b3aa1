"""Seeded scenario families: a task and 1-N obstacles sampled from documented laws.

A family instance is drawn in :meth:`FamilyScenario.reset` from the run's
``numpy.random.Generator`` (seeded with the run seed), so the same seed gives the same
scenario and different seeds differ.  Every instance is checked at sampling, never hoped
feasible; a failed check draws again from the same generator (deterministic), and after
``max_attempts`` draws :class:`~oacfw.errors.ScenarioSamplingError` names the check that kept
failing.  The checks:

* **the task is trackable within the joint limits**: the no-avoidance baseline controller
  (:mod:`oacfw_plugins.controllers.baseline`, the same eq. 1-3 QP every controller builds
  on) tracks the reference without obstacles at ``check_rate_hz`` with exact velocity
  integration (as the kinematic plant), starting from the IK solution of the reference at
  t = 0; the EE must stay within ``max_tracking_error`` of the reference and every joint
  at least ``joint_margin`` inside its limits for the whole episode, and free of
  self-collision (:class:`oacfw.distance.SelfDistance`, the test the plants and the
  ``self_collision_steps`` metric use: the link hulls' distance stays positive);
* **no obstacle starts inside (or near) the robot**: its sphere's distance to the robot's
  capsule model (coal, :class:`oacfw.distance.DistanceQuery`) is at least
  ``start_clearance`` at every checked instant while it waits at its start, along the
  baseline's configurations; its whole path stays above the floor (centre height >= radius).

Sampling law (all uniform on the given ranges unless stated; ranges are ``[lo, hi]``):

1. task: one of ``tasks`` (equally likely); its EE points lie in the ``workspace`` box
   (base frame [m]):
   ``hold`` a point; ``circle`` a horizontal circle (radius ``circle_radius``, speed
   ``ee_speed``, random start phase and direction, 1 s smoothstep speed ramp);
   ``line`` back and forth between two points ``line_length`` apart (random 3-D
   direction) with minimum-jerk segments of peak speed ``ee_speed``;
   ``point_to_point`` pick-and-place: pick A and place B at heights in the lower
   ``place_band`` of the box, lifted by ``lift_height`` in between
   (A, A+h, B+h, B, B+h, A+h, A, ...), minimum-jerk segments of peak speed ``ee_speed``,
   ``dwell`` at A and B.  Every task first rests ``start_rest`` [s].
2. obstacles: a count in ``n_obstacles`` (integers, inclusive; the scenario has the upper
   end's number of slots, the unused ones empty: never visible, parked 100 m below the
   base); each one independently:
   radius ``obstacle_radius``, speed ``obstacle_speed``, a body point to aim at from
   ``targets`` (``ee`` = the tool frame; ``forearm`` = midpoint of joints 4 and 5;
   ``elbow`` = joint 4; ``upper_arm`` = midpoint of joints 2 and 4, Pinocchio joint
   origins), a direction it comes from (azimuth ``approach_azimuth``, elevation
   ``approach_elevation`` [deg], base frame), a travel distance to the target
   ``start_distance``, and a hit time in ``hit_time`` x duration, drawn in
   ``[max(lo, obstacle_delay + distance/speed), hi]``.  It waits at its start, moves at
   constant speed through the aimed point of the baseline's configuration at the hit time
   and on for the same distance, then holds.  Without a reaction it therefore hits the
   chosen body part (or passes within its radius of the point).
3. perception faults (only with ``perception_faults = true``; the controller's view only,
   the metrics keep the ground truth): the sensor runs at ``sensor_rate_hz``; per frame
   and obstacle, a dropout with probability ``dropout_probability`` (the obstacle is not
   visible that frame); Gaussian position noise of standard deviation ``noise_std`` [m]
   per axis and frame (velocities are reported noise-free); late detection: each obstacle
   is first seen ``detection_delay`` [s] after it starts moving.  Drawn after 1-2 from the
   same generator, so switching faults on keeps the task and the obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, Field

from oacfw.distance import DistanceQuery, SelfDistance
from oacfw.errors import ScenarioSamplingError
from oacfw.robot import Q_READY, RobotModel
from oacfw.scenario import Scenario, ScenarioParams
from oacfw.types import Obstacles, RobotState, TaskReference
from oacfw_plugins.scenarios._paths import Circle, Hold, Waypoints

Task = Literal["hold", "circle", "line", "point_to_point"]
Target = Literal["ee", "forearm", "elbow", "upper_arm"]
Vec3 = tuple[float, float, float]


def _ordered(r: tuple[float, float]) -> tuple[float, float]:
    if r[0] > r[1]:
        raise ValueError(f"range [{r[0]}, {r[1]}] has lo > hi")
    return r


Range = Annotated[tuple[float, float], AfterValidator(_ordered)]
IntRange = Annotated[tuple[int, int], AfterValidator(_ordered)]

#: where an empty obstacle slot is parked (never visible; 100 m below the base) [m]
PARKED = (0.0, 0.0, -100.0)
#: body points an obstacle can be aimed at: Pinocchio joints whose origins are averaged
BODY_POINTS: dict[str, tuple[int, ...]] = {"forearm": (4, 5), "elbow": (4,), "upper_arm": (2, 4)}


class FamilyParams(ScenarioParams):
    """The sampling distributions of a family (see :mod:`._family` for the law)."""

    duration: float = Field(5.0, gt=0.0, le=3600.0, description="episode length [s]")
    tasks: tuple[Task, ...] = Field(
        ("hold", "circle", "line", "point_to_point"), min_length=1,
        description="robot tasks to draw from (equally likely)")
    workspace_min: Vec3 = Field((0.3, -0.35, 0.2), description="EE box, lower corner [m]")
    workspace_max: Vec3 = Field((0.65, 0.35, 0.6), description="EE box, upper corner [m]")
    ee_speed: Range = Field((0.1, 0.3), description="circle speed / segment peak speed [m/s]")
    circle_radius: Range = Field((0.1, 0.2), description="circle radius [m]")
    line_length: Range = Field((0.2, 0.4), description="line length [m]")
    lift_height: Range = Field((0.08, 0.15), description="pick-and-place lift [m]")
    place_band: float = Field(0.15, gt=0.0, description="pick/place heights: lowest band of "
                              "the box this thick [m]")
    dwell: Range = Field((0.2, 0.5), description="rest at pick and place [s]")
    start_rest: float = Field(0.5, ge=0.0, description="rest before the task moves [s]")
    n_obstacles: IntRange = Field((1, 3), description="number of obstacles, inclusive "
                                  "(n_obstacles = the upper end: unused slots are empty) [1]")
    obstacle_radius: Range = Field((0.0, 0.05), description="obstacle sphere radius [m]")
    obstacle_speed: Range = Field((0.1, 0.35), description="obstacle speed [m/s]")
    targets: tuple[Target, ...] = Field(
        ("ee", "forearm", "elbow", "upper_arm"), min_length=1,
        description="body points obstacles are aimed at (equally likely)")
    approach_azimuth: Range = Field((-180.0, 180.0), description="azimuth the obstacle "
                                    "comes from, 0 = +x [deg]")
    approach_elevation: Range = Field((-20.0, 45.0), description="elevation it comes from "
                                      "[deg]")
    start_distance: Range = Field((0.35, 0.6), description="start-to-target distance [m]")
    hit_time: Range = Field((0.35, 0.8), description="time of closest approach, fraction of "
                            "the duration [1]")
    obstacle_delay: float = Field(0.5, ge=0.0, description="no obstacle moves earlier [s]")
    perception_faults: bool = Field(False, description="dropouts, noise, late detection")
    sensor_rate_hz: float = Field(30.0, gt=0.0, le=1000.0, description="sensor frame rate "
                                  "for the faults [Hz]")
    dropout_probability: float = Field(0.1, ge=0.0, lt=1.0, description="per frame and "
                                       "obstacle [1]")
    noise_std: float = Field(0.01, ge=0.0, le=0.2, description="position noise per axis [m]")
    detection_delay: Range = Field((0.1, 0.5), description="first detection after the "
                                   "obstacle starts moving [s]")
    start_clearance: float = Field(0.12, ge=0.0, description="min obstacle-robot distance "
                                   "while an obstacle waits at its start [m]")
    joint_margin: float = Field(0.05, ge=0.0, description="min distance of the baseline's "
                                "joints to their limits [rad]")
    max_tracking_error: float = Field(0.01, gt=0.0, description="max baseline EE error [m]")
    check_rate_hz: float = Field(50.0, ge=10.0, le=1000.0, description="rate of the "
                                 "feasibility rollout [Hz]")
    max_attempts: int = Field(200, ge=1, le=10000, description="draws before giving up [1]")


@dataclass(frozen=True)
class SampledObstacle:
    """One drawn obstacle: straight line at constant speed, waits then holds."""

    start: tuple[float, float, float]  # [m]
    end: tuple[float, float, float]  # [m]
    speed: float  # [m/s]
    radius: float  # [m]
    t_start: float  # [s] when it starts moving
    t_hit: float  # [s] when it passes the aimed point
    target: str
    detect_at: float  # [s] first seen (-inf without faults)


@dataclass(frozen=True)
class Instance:
    """One sampled family instance (what a seed decides)."""

    task: str
    path: object  # Hold | Circle | Waypoints
    obstacles: tuple[SampledObstacle, ...]
    attempts: int  # draws needed (1 = the first was feasible)


def _uniform(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


class FamilyScenario(Scenario):
    """A seeded scenario family; subclasses set ``name``, ``version`` and ``Params``.

    After :meth:`reset`, :attr:`instance` holds the sampled task and obstacles.
    """

    Params = FamilyParams

    def __init__(self, params: FamilyParams):
        super().__init__(params)
        self.instance: Instance | None = None
        self.q0: np.ndarray | None = None
        self.rotation = np.eye(3)

    # --- sampling ----------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        """Draw a feasible instance from ``rng`` (see the module docstring)."""
        p = self.params
        robot = RobotModel()
        robot.update(Q_READY)
        self.rotation = robot.ee_rotation().copy()
        own = SelfDistance(robot)
        why: dict[str, int] = {}
        for attempt in range(1, p.max_attempts + 1):
            task, path = self._draw_task(rng)
            roll = (self._rollout(robot, path, own) if self._in_workspace(path)
                    else "task leaves the workspace box")
            if isinstance(roll, str):
                why[roll] = why.get(roll, 0) + 1
                continue
            times, qs = roll
            obstacles = self._draw_obstacles(rng, robot, times, qs)
            if isinstance(obstacles, str):
                why[obstacles] = why.get(obstacles, 0) + 1
                continue
            obstacles = self._draw_faults(rng, obstacles)
            self.instance = Instance(task, path, tuple(obstacles), attempt)
            self.q0 = qs[0].copy()
            self._build()
            return
        reasons = ", ".join(f"{k} ({v}x)" for k, v in sorted(why.items(), key=lambda kv: -kv[1]))
        raise ScenarioSamplingError(
            f"scenario {self.name}: no feasible instance in {p.max_attempts} draws; checks "
            f"that failed: {reasons}.{self._timing_hint() if 'hit time window' in why else ''}"
            f" Widen the ranges (e.g. workspace_min/max, hit_time, start_distance) or raise "
            f"max_attempts.")

    def _timing_hint(self) -> str:
        """Why the hit time window was empty: the obstacle's travel against the duration."""
        p = self.params
        fastest = p.obstacle_delay + p.start_distance[0] / max(p.obstacle_speed[1], 1e-9)
        slowest = p.obstacle_delay + p.start_distance[1] / max(p.obstacle_speed[0], 1e-9)
        latest = p.hit_time[1] * p.duration
        return (f" An obstacle reaches its target obstacle_delay + start_distance / "
                f"obstacle_speed = {fastest:.3g}-{slowest:.3g} s after the start, but "
                f"hit_time x scenario.duration allows at most {latest:.3g} s "
                f"(scenario.duration={p.duration:g}): lengthen scenario.duration (>= "
                f"{fastest / p.hit_time[1]:.3g} s for some draws to fit, >= "
                f"{slowest / p.hit_time[1]:.3g} s for all), or shorten obstacle_delay or "
                f"start_distance, or raise obstacle_speed.")

    def _draw_task(self, rng: np.random.Generator) -> tuple[str, object]:
        p = self.params
        lo, hi = np.array(p.workspace_min), np.array(p.workspace_max)
        task = p.tasks[int(rng.integers(len(p.tasks)))]
        speed = _uniform(rng, p.ee_speed)
        t0 = p.start_rest
        if task == "hold":
            return task, Hold(tuple(rng.uniform(lo, hi).tolist()))
        if task == "circle":
            r = _uniform(rng, p.circle_radius)
            c = rng.uniform(lo + [r, r, 0.0], np.maximum(hi - [r, r, 0.0], lo + [r, r, 0.0]))
            return task, _Delayed(Circle(tuple(c.tolist()), r, speed,
                                         float(rng.uniform(-math.pi, math.pi)),
                                         1.0 if rng.random() < 0.5 else -1.0), t0)
        if task == "line":
            a = rng.uniform(lo, hi)
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            b = a + _uniform(rng, p.line_length) * u
            points = [a, b] * (2 + int(p.duration * speed / max(p.line_length[0], 1e-3)))
            return task, Waypoints.chain(points, speed, [0.0], t0)
        # point_to_point
        top = min(lo[2] + p.place_band, hi[2])
        a = rng.uniform(lo, [hi[0], hi[1], top])
        b = rng.uniform(lo, [hi[0], hi[1], top])
        h = np.array([0.0, 0.0, _uniform(rng, p.lift_height)])
        d = _uniform(rng, p.dwell)
        cycle = [a, a + h, b + h, b, b + h, a + h]
        n = 2 + int(p.duration * speed / 0.1)
        points = (cycle * n)[: 6 * n] + [a]
        # rest at A and B (after segments 0->A+h... ends at B and at A), pass via points
        dwells = [0.0, 0.0, d, 0.0, 0.0, d]
        return task, Waypoints.chain(points, speed, dwells, t0)

    def _in_workspace(self, path) -> bool:
        """Every waypoint (or the circle's extent) inside the workspace box."""
        p = self.params
        lo, hi = np.array(p.workspace_min) - 1e-9, np.array(p.workspace_max) + 1e-9
        if isinstance(path, Hold):
            pts = [path.point]
        elif isinstance(path, _Delayed):
            c, r = np.array(path.path.center), path.path.radius
            pts = [c + [r, r, 0.0], c - [r, r, 0.0]]
        else:
            pts = path.points
        pts = np.asarray(pts)
        return bool(np.all(pts >= lo) and np.all(pts <= hi))

    def _rollout(self, robot: RobotModel, path,
                 own: SelfDistance) -> tuple[np.ndarray, np.ndarray] | str:
        """The baseline tracking ``path`` without obstacles (times (n,) [s], joint
        positions (n, 7) [rad]), or the failed check's name."""
        from oacfw_plugins.controllers.baseline import Baseline

        p = self.params
        dt = 1.0 / p.check_rate_hz
        ref = TaskReference(np.zeros(3), self.rotation, np.zeros(3), np.zeros(3),
                            p.task_space, p.position_gain, p.orientation_gain)
        pos0, _ = path(0.0)
        try:
            q = robot.inverse_kinematics(np.array(pos0), self.rotation, Q_READY)
        except Exception:
            return "start not reachable by IK"
        ctrl = Baseline(Baseline.Params(), RobotModel(), dt)
        state = RobotState(0.0, q, np.zeros(7))
        ctrl.reset(state, Obstacles.empty())
        n = int(math.ceil(p.duration / dt)) + 1
        times, qs = np.arange(n) * dt, np.empty((n, 7))
        lo, hi = robot.q_lower + p.joint_margin, robot.q_upper - p.joint_margin
        for k in range(n):
            t = float(times[k])
            qs[k] = q
            if np.any(q < lo) or np.any(q > hi):
                return "joint limits"
            if own.closest(q).distance <= 0.0:
                return "self-collision"
            pos, vel = path(t)
            ref.position[:], ref.linear_velocity[:] = pos, vel
            robot.update(q)
            if np.linalg.norm(robot.ee_position() - ref.position) > p.max_tracking_error:
                return "tracking"
            qd = ctrl.step(RobotState(t, q, state.qd), Obstacles.empty(), ref).qd
            state = RobotState(t, q, qd)
            q = q + dt * qd
        return times, qs

    def _draw_obstacles(self, rng: np.random.Generator, robot: RobotModel,
                        times: np.ndarray, qs: np.ndarray) -> list[SampledObstacle] | str:
        p = self.params
        count = int(rng.integers(p.n_obstacles[0], p.n_obstacles[1] + 1))
        query = DistanceQuery(robot, 1, include_base=True)
        out = []
        for _ in range(count):
            radius, speed = _uniform(rng, p.obstacle_radius), _uniform(rng, p.obstacle_speed)
            target = p.targets[int(rng.integers(len(p.targets)))]
            az = math.radians(_uniform(rng, p.approach_azimuth))
            el = math.radians(_uniform(rng, p.approach_elevation))
            dist = _uniform(rng, p.start_distance)
            lo = max(p.hit_time[0] * p.duration, p.obstacle_delay + dist / speed)
            hi = p.hit_time[1] * p.duration
            if lo > hi:
                return "hit time window"
            t_hit = float(rng.uniform(lo, hi))
            k_hit = min(int(round(t_hit * p.check_rate_hz)), len(times) - 1)
            robot.update(qs[k_hit])
            aim = body_point(robot, target)
            come = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                             math.sin(el)])
            start, end = aim + dist * come, aim - dist * come
            if min(start[2], end[2]) < radius:
                return "floor"
            t_start = t_hit - dist / speed
            k_start = min(int(math.ceil(t_start * p.check_rate_hz)), len(times) - 1)
            centre, rad = start[None, :], np.array([radius])
            for k in range(0, k_start + 1):
                robot.update(qs[k])
                if query.compute(centre, rad).distance[0] < p.start_clearance:
                    return "obstacle starts near the robot"
            out.append(SampledObstacle(tuple(start.tolist()), tuple(end.tolist()), speed,
                                       radius, t_start, t_hit, target, -math.inf))
        return out

    def _draw_faults(self, rng: np.random.Generator,
                     obstacles: list[SampledObstacle]) -> list[SampledObstacle]:
        p = self.params
        self._frames = int(math.ceil(p.duration * p.sensor_rate_hz)) + 1
        n = self.n_obstacles
        if not p.perception_faults:
            self._dropout = np.zeros((self._frames, n), bool)
            self._noise = np.zeros((self._frames, n, 3))
            return obstacles
        self._dropout = rng.random((self._frames, n)) < p.dropout_probability
        self._noise = rng.normal(0.0, p.noise_std, (self._frames, n, 3))
        return [SampledObstacle(o.start, o.end, o.speed, o.radius, o.t_start, o.t_hit,
                                o.target, o.t_start + _uniform(rng, p.detection_delay))
                for o in obstacles]

    # --- the episode -------------------------------------------------------------------
    def _build(self) -> None:
        obs = self.instance.obstacles
        n = self.n_obstacles
        self._start = [list(o.start) for o in obs]
        self._end = [list(o.end) for o in obs]
        self._travel = [math.dist(o.start, o.end) / o.speed for o in obs]
        self._u = [[(e - s) / math.dist(o.start, o.end) for s, e in zip(o.start, o.end)]
                   for o in obs]
        self._v = [[o.speed * c for c in u] for o, u in zip(obs, self._u)]
        self._t0 = [o.t_start for o in obs]
        self._detect = [o.detect_at for o in obs]
        radius = np.zeros(n)
        radius[:len(obs)] = [o.radius for o in obs]
        # slots beyond the drawn count stay empty: parked far away, never visible
        parked = np.tile(PARKED, (n, 1))
        self._obs = Obstacles(parked, np.zeros((n, 3)), radius, np.zeros(n, bool))
        self._seen = Obstacles(parked.copy(), np.zeros((n, 3)), radius.copy(),
                               np.zeros(n, bool))
        p = self.params
        self._ref = TaskReference(np.zeros(3), self.rotation, np.zeros(3), np.zeros(3),
                                  p.task_space, p.position_gain, p.orientation_gain)
        self._path = self.instance.path

    def _require(self) -> None:
        if self.instance is None:
            raise ScenarioSamplingError(f"scenario {self.name}: call reset(rng) first (the "
                                        f"instance is drawn from the run's seed)")

    @property
    def n_obstacles(self) -> int:
        """Obstacle slots N: the upper end of ``n_obstacles`` (constant, known before
        :meth:`reset`); an instance with fewer obstacles leaves the last slots empty:
        never visible, parked at :data:`PARKED` (so no clearance is ever theirs)."""
        return int(self.params.n_obstacles[1])

    def initial_configuration(self, robot: RobotModel) -> np.ndarray:
        """The baseline rollout's start: IK of the reference at t = 0 from the ready pose."""
        self._require()
        return self.q0.copy()

    def reference(self, t: float) -> TaskReference:
        """The sampled task at ``t`` [s]; the returned object is reused by the next call."""
        pos, vel = self._path(t)
        ref = self._ref
        ref.position[:] = pos
        ref.linear_velocity[:] = vel
        return ref

    def obstacles(self, t: float) -> Obstacles:
        """Ground truth at ``t`` [s]; ``visible`` carries dropouts and late detection.
        The returned object is reused by the next call."""
        out, pos, vel, vis = self._obs, self._obs.position, self._obs.velocity, self._obs.visible
        frame = min(int(t * self.params.sensor_rate_hz), self._frames - 1)
        drop = self._dropout[frame].tolist()
        for i in range(len(self._t0)):
            s = t - self._t0[i]
            if s <= 0.0:
                pos[i], vel[i] = self._start[i], 0.0
            elif s < self._travel[i]:
                d = self._v[i]
                pos[i] = [a + c * s for a, c in zip(self._start[i], d)]
                vel[i] = d
            else:
                pos[i], vel[i] = self._end[i], 0.0
            vis[i] = t >= self._detect[i] and not drop[i]
        return out

    def perceive(self, t: float, truth: Obstacles) -> Obstacles:
        """Ground truth plus this sensor frame's position noise (faults on), else truth."""
        if not self.params.perception_faults:
            return truth
        frame = min(int(t * self.params.sensor_rate_hz), self._frames - 1)
        seen = self._seen
        np.add(truth.position, self._noise[frame], out=seen.position)
        np.copyto(seen.velocity, truth.velocity)
        np.copyto(seen.visible, truth.visible)
        return seen


@dataclass(frozen=True)
class _Delayed:
    """A path that rests at its t = 0 point for ``delay`` [s], then runs from its t = 0."""

    path: Circle
    delay: float

    def __call__(self, t: float):
        return self.path(t - self.delay if t > self.delay else 0.0)


def body_point(robot: RobotModel, target: str) -> np.ndarray:
    """World position [m], shape (3,), of a named body point at the robot's current
    kinematics (:meth:`RobotModel.update`): ``ee`` or one of :data:`BODY_POINTS`."""
    if target == "ee":
        return robot.ee_position().copy()
    return np.mean([robot.joint_origin(j) for j in BODY_POINTS[target]], axis=0)
