"""The PyBullet plant: the same runs with rigid-body dynamics, contacts and self-collision.

Select it with ``oacfw +controller=... +scenario=... plant=pybullet`` and tune it with
``plant.<param>=...``.  PyBullet is an optional dependency (``pip install 'oacfw[pybullet]'``)
and is imported only when this plant is built, never when the plugin registers.
"""

from __future__ import annotations

import math
import time
from typing import Literal

import numpy as np
from pydantic import Field

import oacfw
from oacfw.errors import RunError
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.types import NO_EVENTS, Obstacles, PlantEvents, RobotState


class PyBulletParams(PluginParams):
    """Parameters of the PyBullet plant (see :class:`PyBulletPlant` for the model)."""

    gui: bool = Field(False, description="open the PyBullet GUI and run in real time "
                      "(needs a display); default DIRECT, headless")
    real_time_factor: float = Field(1.0, gt=0.0, le=100.0,
                                    description="with gui: simulated s per wall-clock s [1]")
    gui_fps: float = Field(30.0, gt=0.0, le=240.0,
                           description="with gui: how often the GUI shows the state [Hz]")
    gravity: bool = Field(True, description="gravity on (the velocity motors hold the arm)")
    self_collision: bool = Field(True, description="detect robot self-collisions")
    self_collision_exclude: Literal["srdf", "adjacent"] = Field(
        "srdf",
        description="link pairs never checked: 'srdf' = all disable_collisions pairs of "
        "panda.srdf, 'adjacent' = only its Adjacent/Default pairs")
    terminate_on_self_collision: bool = Field(
        True, description="a self-collision ends the episode (status 'terminated'), as the "
        "real Panda's reflex stopped the paper's Ding run; decided by the ground truth "
        "(link-mesh hulls closer than 2 mm, oacfw.distance.SelfDistance), not by "
        "PyBullet's contacts")
    terminate_on_contact: bool = Field(
        False, description="a robot-obstacle contact ends the episode")
    min_obstacle_radius: float = Field(
        0.01, gt=0.0, le=0.5, description="smallest collision sphere for an obstacle [m]; "
        "a point obstacle (radius 0) collides as a sphere of this radius")
    contact_threshold: float = Field(
        0.0, ge=-0.05, le=0.05, description="a contact counts when Bullet's contact "
        "distance is <= this [m] (0 = touching or penetrating)")
    clip_to_bounds: bool = Field(
        True, description="clip commands to the eq. (2) velocity bounds at the measured q, "
        "as the kinematic plant does")
    velocity_gain: float = Field(
        1.0, gt=0.0, le=1.0, description="PyBullet velocity-motor gain (1 = remove the "
        "whole velocity error in one step, torque permitting) [1]")
    solver: Literal["dantzig", "pgs"] = Field(
        "dantzig", description="constraint solver: 'dantzig' (MLCP, exact for the 7 motors: "
        "velocity error ~1e-5 rad/s, faster here) or 'pgs' (Bullet's default iterative one)")
    solver_iterations: int = Field(50, ge=1, le=1000,
                                   description="PyBullet numSolverIterations (PGS, and the "
                                   "Dantzig solver's fallback) [iterations]")


class PyBulletPlant(Plant):
    """The Panda simulated by PyBullet, velocity-controlled at the control rate.

    Model:

    * example-robot-data's ``panda.urdf`` (the URDF Pinocchio loads), fixed base, inertias
      from the file, gravity on; one ``stepSimulation`` of ``dt`` per control period.
    * The 7 arm joints run PyBullet's velocity motors (``VELOCITY_CONTROL``) with the
      command as target velocity and the URDF effort limits as maximum torques (87 Nm for
      joints 1-4, 12 Nm for 5-7, the Panda's datasheet torques); fingers held closed.
      There is no position loop in the plant: the controller's task feedback closes it.
      The motors are solved by Bullet's MLCP solver with Dantzig pivoting (``solver``),
      which holds the commanded velocities to ~1e-5 rad/s against gravity (open loop,
      4 s of the DRDO commands: q within 5e-5 rad of the kinematic plant's) and is faster
      here than the default PGS solver (50 iterations: ~1e-3 rad/s lag, 2e-3 rad drift);
      ``velocity_gain`` 1 asks for the whole velocity error to go in one step.
      With ``clip_to_bounds`` the command is first clipped to the eq. (2) bounds at the
      measured q, as the kinematic plant does.
    * **Measured** q and qd come back from ``getJointStates`` after each step.
    * Obstacles are mass-0 (static) spheres teleported each step to the state passed to
      :meth:`step`; they collide with the robot and are never pushed.  Being teleported,
      they act on the arm through penetration recovery (the solver sees their overlap,
      not their velocity), which pushes the arm out within a few steps.  A sphere of radius
      0 is degenerate, so an obstacle collides with radius
      ``max(radius, min_obstacle_radius)`` (default 1 cm).  Relation to the trace's
      ``clearance`` (capsule model, with the scenario's own radius ``r``): the capsules
      enclose the link meshes, so a PyBullet contact implies a capsule clearance of at most
      ``max(r, min_obstacle_radius) - r`` (1 cm for the paper's point obstacle) plus
      Bullet's contact slop (about 1 mm); ``clearance < 0`` may well happen without a
      PyBullet contact.  Obstacles that are not ``visible`` (a sensor dropout) stay
      where the scenario puts them; only a non-finite position parks a body out of reach.
    * Contacts robot-obstacle and self-collisions come from ``getContactPoints`` after
      every step and go to :attr:`events` with link names (``panda_link1`` ...
      ``panda_link7``, ``panda_hand``, ``panda_leftfinger``, ``panda_rightfinger``).  They
      refer to the configuration at the start of the step, the trace row of that step.
      Self-collision pairs excluded: see :mod:`oacfw_plugins.plants._pybullet_sim`.
    * ``terminate_on_self_collision`` (default on) ends the run with
      ``terminated = "self_collision: panda_link2-panda_link6 at t=... s (hulls ... mm
      apart)"`` at the first step whose configuration is in self-collision by the one
      definition the ``self_collision_steps`` metric counts: an SRDF-filtered pair of link
      hulls closer than :data:`oacfw.distance.SELF_CONTACT_TOLERANCE` (2 mm), tested with
      :class:`oacfw.distance.SelfDistance` on the measured q at the start of the step (its
      trace row), as the kinematic plant does.  PyBullet's own self-contacts (its
      contact test, within Bullet's collision margin) are still reported every step
      (``plant_self_collision_steps``) but decide nothing: within Bullet's margin they
      fire where coal measures the hulls up to ~2 mm apart, and with a 0 tolerance the
      plant ended Ding's DRDO run while the ground truth counted no self-collision
      (docs/fidelity.md, item 4).
    * ``gui=true`` opens the GUI and paces the loop to ``real_time_factor`` x wall clock.
      The physics still runs on its own DIRECT server, so a GUI run computes exactly
      what a headless one does; the GUI is a second server that is shown the state
      ``gui_fps`` times per second.  (Every call into a GUI server waits for its render
      loop, about 13 ms each on a software-rendered display here: stepping physics
      through it at 1 kHz could never keep real time.)  If showing a frame takes longer
      than the frame budget, the run falls behind real time; the results do not change.
    """

    name = "pybullet"
    Params = PyBulletParams

    def __init__(self, params: PyBulletParams, robot, dt: float):
        super().__init__(params, robot, dt)
        self.sim = None
        self.viewer = None
        self._radii: tuple[float, ...] | None = None
        self._self = None
        if params.self_collision and params.terminate_on_self_collision:
            from oacfw.distance import SELF_CONTACT_TOLERANCE, SelfDistance

            self._self, self._tol = SelfDistance(robot), SELF_CONTACT_TOLERANCE

    def _build(self, obstacles: Obstacles) -> None:
        """Start the physics server (and the GUI viewer) with one body per obstacle."""
        from oacfw_plugins.plants._pybullet_sim import PandaSim

        p = self.params
        radii = tuple(max(float(r), p.min_obstacle_radius) for r in obstacles.radius)
        self.close()  # a fresh server per episode (~40 ms): no contact cache carried over
        sim = PandaSim(gui=False, self_collision=p.self_collision,
                       exclude=p.self_collision_exclude, gravity=p.gravity, dt=self.dt,
                       solver_iterations=p.solver_iterations, solver=p.solver)
        for r in radii:
            sim.add_obstacle(r)
        self.sim, self._radii = sim, radii
        if p.gui:
            try:
                self.viewer = PandaSim(gui=True, self_collision=False, gravity=False,
                                       visuals=True)
                for r in radii:
                    self.viewer.add_obstacle(r, collide=False)
            except BaseException:
                self.close()
                raise
        pb = sim.pb
        self._pb, self._cid, self._body, self._arm = pb, sim.cid, sim.robot, sim.arm
        self._forces = sim.max_torque.tolist()
        self._gains = [p.velocity_gain] * 7
        self._velocity_control = pb.VELOCITY_CONTROL

    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        self._build(obstacles)
        q0 = np.asarray(q0, float)
        self.sim.set_configuration(q0)
        # start every velocity motor at rest (a fresh target of 0 at full torque)
        self._pb.setJointMotorControlArray(
            self._body, self._arm, self._velocity_control, targetVelocities=[0.0] * 7,
            forces=self._forces, velocityGains=self._gains, physicsClientId=self._cid)
        if obstacles.count:
            self.sim.move_obstacles(obstacles.position)
        self._k = 0
        self.events = NO_EVENTS
        self._wall0 = time.perf_counter()
        self._next_frame = 0.0
        if self.viewer is not None:
            self.viewer.set_configuration(q0)
            if obstacles.count:
                self.viewer.move_obstacles(obstacles.position)
        return RobotState(0.0, *self._measure())

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        states = self._pb.getJointStates(self._body, self._arm, physicsClientId=self._cid)
        self._q = [s[0] for s in states]
        return np.array(self._q), np.array([s[1] for s in states])

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        if self.sim is None:
            raise RunError("PyBulletPlant.step before reset")
        cmd = qd_command.tolist()
        if not math.isfinite(sum(cmd)):  # NaN or inf anywhere (inf - inf is NaN too)
            raise RunError(f"non-finite joint velocity command {cmd}")
        p = self.params
        if p.clip_to_bounds:
            cmd = self.robot.clip_velocity(self._q, cmd, self.dt)
        if obstacles.count:
            self.sim.move_obstacles(obstacles.position)
        pb = self._pb
        pb.setJointMotorControlArray(
            self._body, self._arm, self._velocity_control, targetVelocities=cmd,
            forces=self._forces, velocityGains=self._gains, physicsClientId=self._cid)
        t_start = self._k * self.dt
        truth = self._self_collision(t_start) if self._self is not None else None
        pb.stepSimulation(physicsClientId=self._cid)
        self._k += 1
        q, qd = self._measure()
        self.events = self._events(t_start, truth)
        if self.viewer is not None:
            self._show(q, obstacles)
        return RobotState(self._k * self.dt, q, qd)

    def _show(self, q: np.ndarray, obstacles: Obstacles) -> None:
        """GUI: show the state if a frame is due, then wait for the wall clock."""
        p = self.params
        now = time.perf_counter() - self._wall0
        if now >= self._next_frame:
            if not self.viewer.pb.isConnected(physicsClientId=self.viewer.cid):
                raise RunError("the PyBullet GUI window was closed")
            self.viewer.show_configuration(q)
            if obstacles.count:
                self.viewer.move_obstacles(obstacles.position)
            self._next_frame = now + 1.0 / p.gui_fps
        lag = self._k * self.dt / p.real_time_factor - (time.perf_counter() - self._wall0)
        if lag > 0:
            time.sleep(lag)

    def _self_collision(self, t: float) -> str | None:
        """The termination reason if the configuration at the start of this step (its trace
        row) is in self-collision by the one definition (``SelfDistance`` below
        ``SELF_CONTACT_TOLERANCE``, the ground truth of ``self_collision_steps``), else None."""
        found = self._self.closest(np.array(self._q))
        if found.distance >= self._tol:
            return None
        return (f"self_collision: {self._self.pair_names[found.pair]} at t={t:.3f} s "
                f"(hulls {found.distance * 1e3:.2f} mm apart)")

    def _events(self, t: float, truth: str | None = None) -> PlantEvents:
        found = self.sim.contacts(self.params.contact_threshold)
        if not found and truth is None:
            return NO_EVENTS
        p = self.params
        pairs = tuple((c.link_a, c.other) for c in found)
        selfc = [f"{a}-{o}" for a, o in pairs if not o.startswith(("obstacle:", "body:"))]
        touch = [f"{a}-{o}" for a, o in pairs if o.startswith(("obstacle:", "body:"))]
        reason = None
        if truth is not None:  # terminate_on_self_collision: the ground truth decides
            reason = truth
        elif touch and p.terminate_on_contact:
            reason = f"contact: {', '.join(touch)} at t={t:.3f} s"
        return PlantEvents(contacts=pairs, self_collision=bool(selfc), terminated=reason)

    def close(self) -> None:
        for sim in (self.sim, self.viewer):
            if sim is not None:
                sim.close()
        self.sim = self.viewer = None
        self._radii = None


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(PyBulletPlant)
