"""The MuJoCo plant: the same runs on a second physics engine, for plant sensitivity.

Select it with ``oacfw +controller=... +scenario=... plant=mujoco`` and tune it with
``plant.<param>=...``.  MuJoCo is an optional dependency (``pip install 'oacfw[mujoco]'``)
and is imported only when this plant is built, never when the plugin registers.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np
from pydantic import Field, field_validator

import oacfw
from oacfw.errors import OacfwError, RunError
from oacfw.params import PluginParams
from oacfw.plant import Plant
from oacfw.types import NO_EVENTS, Obstacles, PlantEvents, RobotState

#: libfranka's example joint impedance gains (``examples/joint_impedance_control.cpp``),
#: stiffness [Nm/rad] and damping [Nm s/rad]; the defaults are ten times these.
FRANKA_EXAMPLE_K = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
FRANKA_EXAMPLE_D = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)


def _seven(name: str, value: list[float]) -> list[float]:
    if len(value) != 7 or not all(math.isfinite(v) and v >= 0.0 for v in value):
        raise ValueError(f"{name} must be 7 finite values >= 0 (one per arm joint), "
                         f"got {value}")
    return value


class MuJoCoParams(PluginParams):
    """Parameters of the MuJoCo plant (see :class:`MuJoCoPlant` for the model)."""

    gui: bool = Field(False, description="open MuJoCo's passive viewer and run in real "
                      "time (needs a display); default headless")
    real_time_factor: float = Field(1.0, gt=0.0, le=100.0,
                                    description="with gui: simulated s per wall-clock s [1]")
    gui_fps: float = Field(30.0, gt=0.0, le=240.0,
                           description="with gui: how often the viewer shows the state [Hz]")
    gravity: bool = Field(True, description="gravity on (compensated through the actuators, "
                          "as the Panda does)")
    self_collision: bool = Field(True, description="detect robot self-collisions (SRDF "
                                 "disable_collisions pairs excluded)")
    terminate_on_self_collision: bool = Field(
        True, description="a self-collision ends the episode (status 'terminated'), as on "
        "plant=pybullet")
    terminate_on_contact: bool = Field(
        False, description="a robot-obstacle contact ends the episode")
    min_obstacle_radius: float = Field(
        0.01, gt=0.0, le=0.5, description="smallest collision sphere for an obstacle [m]; "
        "a point obstacle (radius 0) collides as a sphere of this radius")
    clip_to_bounds: bool = Field(
        True, description="clip commands to the eq. (2) velocity bounds at the measured q, "
        "as the other plants do")
    kp: list[float] = Field(
        [10.0 * k for k in FRANKA_EXAMPLE_K],
        description="stiffness of each joint's integrated-velocity servo [Nm/rad], 7 values "
        "(default 10x libfranka's example joint impedance gains)")
    kv: list[float] = Field(
        [10.0 * d for d in FRANKA_EXAMPLE_D],
        description="gain of each joint's velocity feedback kv (qd_cmd - qd) [Nm s/rad], "
        "7 values (default 10x libfranka's example damping)")
    substeps: int = Field(3, ge=1, le=20, description="MuJoCo steps per control period "
                          "(timestep = dt / substeps) [1]; the default gains need 3 at "
                          "dt = 1 ms where the torque limits clamp a step change of the "
                          "command (with 1 or 2 the clamped implicit damping of joint 7 "
                          "oscillates)")

    @field_validator("kp", "kv")
    @classmethod
    def _seven_gains(cls, value: list[float], info) -> list[float]:
        return _seven(info.field_name, value)


class MuJoCoPlant(Plant):
    """The Panda simulated by MuJoCo, driven through a joint velocity interface.

    Model (details in :mod:`oacfw_plugins.plants._mujoco_model`):

    * example-robot-data's ``panda.urdf`` -- the file Pinocchio and PyBullet load --
      compiled by MuJoCo, fingers fixed closed; its link poses equal Pinocchio's to
      1e-9 m (tested).  Implicit-in-velocity integration (``implicitfast``), one MuJoCo
      step of ``dt / substeps`` per substep.
    * Input: the commanded joint velocity ``qd_cmd`` (7,) [rad/s], first clipped to the
      eq. (2) bounds at the measured q (``clip_to_bounds``), drives per joint the torque

          tau = kp (q_ref - q) + kv (qd_cmd - qd) + g(q),   q_ref' = qd_cmd,   (1)

      clamped to the Panda's torque limits (87 / 12 Nm), with ``q_ref`` the integrated
      command (MuJoCo ``intvelocity`` actuator, reference clamped to the joint range) and
      ``g(q)`` the gravity torque.  Why a servo and not MuJoCo's pure velocity actuator:
      the Panda's joint velocity interface is itself an impedance loop on the integrated
      command with gravity compensated, so the position term removes the drift a velocity
      loop alone leaves (gravity sag, Coriolis), and the torque limits act on the total as
      on the robot.  The default gains track a smooth 0.6 rad/s, 0.5 Hz command within
      1e-2 rad/s and 2e-3 rad of the integrated command (``tests/test_plant_mujoco.py``);
      a step change of the command is followed as fast as the torque limits allow.
    * **Measured** q and qd (``qpos``, ``qvel``) come back after each step.
    * Obstacles are mocap bodies with a sphere of radius ``max(radius,
      min_obstacle_radius)``, moved to the state passed to :meth:`step` before the step:
      they push the arm, nothing pushes them.  Non-finite positions park them out of reach.
    * Contacts (MuJoCo's, between convex hulls of the link meshes and the spheres, or of
      two links) are read after every MuJoCo step and go to :attr:`events` with link
      names; a self-collision pair names the more distal link first, obstacles are
      ``obstacle:<i>``.  They refer to the configuration at the start of the step (the
      trace row of that step).  The self-collision pairs are those of
      :class:`oacfw.distance.SelfDistance`, the ground truth the runner records: every
      pair of links but the SRDF's ``disable_collisions``.  ``panda_link0`` and the mocap
      bodies are both welded to the world, which MuJoCo never pairs, so their distance is
      asked for explicitly (``mj_geomDistance``).
    * ``terminate_on_self_collision`` (default on) ends the run at the first step whose
      configuration (its trace row) is in self-collision by the one definition the
      ``self_collision_steps`` metric counts (link hulls closer than
      :data:`oacfw.distance.SELF_CONTACT_TOLERANCE`, :class:`oacfw.distance.SelfDistance`),
      ``terminated = "self_collision: panda_link2-panda_link6 at t=... s (hulls ... mm
      apart)"``; MuJoCo's own self-contacts are reported beside it and decide nothing.
    * Deterministic: a new ``MjData`` per episode, no noise; equal commands give equal runs.
    * ``gui=true`` opens MuJoCo's passive viewer and paces the loop to
      ``real_time_factor`` x wall clock; the viewer only shows the state, so a GUI run
      computes exactly what a headless one does.
    """

    name = "mujoco"
    Params = MuJoCoParams

    def __init__(self, params: MuJoCoParams, robot, dt: float):
        super().__init__(params, robot, dt)
        from oacfw_plugins.plants._mujoco_model import import_mujoco

        self._mj = import_mujoco()
        self._models: dict[tuple[float, ...], object] = {}
        self._self = None
        if params.self_collision and params.terminate_on_self_collision:
            from oacfw.distance import SELF_CONTACT_TOLERANCE, SelfDistance

            self._self, self._tol = SelfDistance(robot), SELF_CONTACT_TOLERANCE
        self.pm = self.data = self.viewer = None

    def _build(self, obstacles: Obstacles) -> None:
        from oacfw_plugins.plants._mujoco_model import build_panda

        p = self.params
        radii = tuple(max(float(r), p.min_obstacle_radius) for r in obstacles.radius)
        if radii not in self._models:  # compiling costs ~0.1 s: once per obstacle set
            self._models[radii] = build_panda(
                radii, self.dt / p.substeps, tuple(p.kp), tuple(p.kv), gravity=p.gravity,
                self_collision=p.self_collision)
        self.pm = pm = self._models[radii]
        self.data = self._mj.MjData(pm.model)
        geom_body = pm.model.geom_bodyid
        self._link_of_geom = {g: pm.robot_body[int(b)] for g, b in enumerate(geom_body)
                              if int(b) in pm.robot_body}
        self._body_rank = {name: int(b) for b, name in pm.robot_body.items()}
        self._obstacle_of_geom = {int(g): i for i, g in enumerate(pm.obstacle_geom)}
        self._fromto = np.zeros(6)

    def reset(self, q0: np.ndarray, obstacles: Obstacles) -> RobotState:
        self.close()
        self._build(obstacles)
        pm, d, mj = self.pm, self.data, self._mj
        q0 = np.asarray(q0, float)
        d.qpos[:7] = q0
        d.qvel[:] = 0.0
        d.act[:] = q0  # the servos' references q_ref (their activations, in joint order)
        d.ctrl[:] = 0.0
        mj.mj_kinematics(pm.model, d)
        # panda_link0 never moves: its geoms' bounding spheres, for the base contact test
        self._base = [(bg, *d.geom_xpos[bg].tolist(), float(pm.model.geom_rbound[bg]))
                      for bg in pm.base_geoms]
        self._radius = pm.model.geom_rbound[pm.obstacle_geom].tolist()
        self._at: list[tuple[float, float, float] | None] = [None] * len(self._radius)
        self._near_base: list[tuple[int, int]] = []
        self._move(obstacles)
        mj.mj_forward(pm.model, d)
        self._k = 0
        self._q = q0.tolist()
        self.events = NO_EVENTS
        if self.params.gui:
            self._open_viewer()
        return RobotState(0.0, q0.copy(), np.zeros(7))

    def _move(self, obstacles: Obstacles) -> None:
        """Put the mocap spheres at ``obstacles.position`` (non-finite rows parked), and
        list the (obstacle, base geom) pairs whose bounding spheres overlap."""
        from oacfw_plugins.plants._mujoco_model import PARK

        if not obstacles.count:
            return
        mocap, slots, moved = self.data.mocap_pos, self.pm.obstacle_mocap, False
        for i, (x, y, z) in enumerate(obstacles.position.tolist()):
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                x, y, z = PARK
            if self._at[i] != (x, y, z):  # a resting obstacle costs nothing
                self._at[i] = (x, y, z)
                mocap[slots[i]] = (x, y, z)
                moved = True
        if moved:
            self._near_base = [
                (i, bg) for i, (x, y, z) in enumerate(self._at)
                for bg, bx, by, bz, br in self._base
                if (x - bx) ** 2 + (y - by) ** 2 + (z - bz) ** 2 < (br + self._radius[i]) ** 2]

    def step(self, qd_command: np.ndarray, obstacles: Obstacles) -> RobotState:
        if self.data is None:
            raise RunError("MuJoCoPlant.step before reset")
        cmd = qd_command.tolist()
        if not math.isfinite(sum(cmd)):  # NaN or inf anywhere (inf - inf is NaN too)
            raise RunError(f"non-finite joint velocity command {cmd}")
        p, pm, d, mj = self.params, self.pm, self.data, self._mj
        truth = self._self_collision(self._k * self.dt) if self._self is not None else None
        if p.clip_to_bounds:
            cmd = self.robot.clip_velocity(self._q, cmd, self.dt)
        self._move(obstacles)
        ctrl = d.ctrl  # actuators in joint order, servo then velocity feedback
        ctrl[0::2] = cmd
        ctrl[1::2] = cmd
        found: dict[tuple[str, str], None] = {}
        for _ in range(p.substeps):
            mj.mj_step(pm.model, d)
            if d.ncon:
                self._contacts(found)
            for i, bg in self._near_base:  # the base: welded to the world, as the spheres
                if mj.mj_geomDistance(pm.model, d, bg, int(pm.obstacle_geom[i]), 0.0,
                                      self._fromto) < 0.0:
                    found[("panda_link0", f"obstacle:{i}")] = None
        t_start = self._k * self.dt
        self._k += 1
        q = d.qpos[:7].copy()
        self._q = q.tolist()
        self.events = (self._events(tuple(found), t_start, truth) if found or truth
                       else NO_EVENTS)
        if self.viewer is not None:
            self._show()
        return RobotState(self._k * self.dt, q, d.qvel[:7].copy())

    def _contacts(self, found: dict[tuple[str, str], None]) -> None:
        """Add the last MuJoCo step's robot contacts to ``found`` (ordered pairs)."""
        d, links, obst = self.data, self._link_of_geom, self._obstacle_of_geom
        for c in d.contact[:d.ncon]:
            if c.dist > 0.0:
                continue
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if g1 not in links:
                g1, g2 = g2, g1
            if g1 not in links:
                continue
            if g2 in links:
                a, b = links[g1], links[g2]
                if self._body_rank[a] < self._body_rank[b]:
                    a, b = b, a
                found[(a, b)] = None
            elif g2 in obst:
                found[(links[g1], f"obstacle:{obst[g2]}")] = None

    def _self_collision(self, t: float) -> str | None:
        """The termination reason if the configuration at the start of this step (its trace
        row) is in self-collision by the one definition (``SelfDistance`` below
        ``SELF_CONTACT_TOLERANCE``, the ground truth of ``self_collision_steps``)."""
        found = self._self.closest(np.array(self._q))
        if found.distance >= self._tol:
            return None
        return (f"self_collision: {self._self.pair_names[found.pair]} at t={t:.3f} s "
                f"(hulls {found.distance * 1e3:.2f} mm apart)")

    def _events(self, pairs: tuple[tuple[str, str], ...], t: float,
                truth: str | None = None) -> PlantEvents:
        p = self.params
        selfc = [f"{a}-{o}" for a, o in pairs if not o.startswith("obstacle:")]
        touch = [f"{a}-{o}" for a, o in pairs if o.startswith("obstacle:")]
        reason = None
        if truth is not None:  # terminate_on_self_collision: the ground truth decides
            reason = truth
        elif touch and p.terminate_on_contact:
            reason = f"contact: {', '.join(touch)} at t={t:.3f} s"
        return PlantEvents(contacts=pairs, self_collision=bool(selfc), terminated=reason)

    def _open_viewer(self) -> None:
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                     or os.environ.get("WAYLAND_DISPLAY")):
            raise OacfwError("MuJoCo's viewer needs a display (DISPLAY is not set); "
                             "headless, run with plant.gui=false")
        try:
            import mujoco.viewer

            self.viewer = mujoco.viewer.launch_passive(self.pm.model, self.data)
        except Exception as exc:  # no GLFW, no OpenGL context on this display, ...
            raise OacfwError(f"MuJoCo's viewer could not open ({type(exc).__name__}: "
                             f"{exc}); run with plant.gui=false") from exc
        self._wall0 = time.perf_counter()
        self._next_frame = 0.0

    def _show(self) -> None:
        """Viewer: show the state if a frame is due, then wait for the wall clock."""
        p = self.params
        now = time.perf_counter() - self._wall0
        if now >= self._next_frame:
            if not self.viewer.is_running():
                raise RunError("the MuJoCo viewer window was closed")
            self.viewer.sync()
            self._next_frame = now + 1.0 / p.gui_fps
        lag = self._k * self.dt / p.real_time_factor - (time.perf_counter() - self._wall0)
        if lag > 0:
            time.sleep(lag)

    def close(self) -> None:
        if self.viewer is not None:
            try:
                self.viewer.close()
            except Exception as exc:  # a viewer that died with its window
                self.close_error = f"closing the MuJoCo viewer: {exc}"
        self.viewer = None
        self.data = None


@oacfw.hookimpl
def oacfw_register_plants(register):
    register(MuJoCoPlant)
