"""A controller in another process, in any language: ``+controller=remote``.

Every control step sends the controller's inputs over the remote protocol
(:mod:`oacfw.remote.wire`, docs/remote.md) and reads its command and diagnostics back.
"""

from __future__ import annotations

import math
import shlex
import struct
from typing import Any, ClassVar

import numpy as np
from pydantic import Field, field_validator, model_validator

import oacfw
from oacfw.controller import Controller
from oacfw.distance import DistanceQuery
from oacfw.errors import ParameterError
from oacfw.params import PluginParams
from oacfw.remote.errors import EndpointError
from oacfw.remote.wire import HEADER_SIZE
from oacfw.types import ControlOutput, ControlPoints, Diagnostics, Obstacles, RobotState, \
    SolveStatus, TaskReference

_STATUSES = {float(s): s for s in SolveStatus}


class RemoteParams(PluginParams):
    """Where the controller runs and how long oacfw waits for it."""

    command: str | list[str] | None = Field(
        None, description="the client's command line (a string split like a shell, or a "
        "list); oacfw starts it, {endpoint} in it is replaced by the endpoint (also in "
        "$OACFW_REMOTE_ENDPOINT), and stops it by its PID at the end; None: connect to "
        "controller.endpoint")
    endpoint: str | None = Field(
        None, description="unix:///path or tcp://127.0.0.1:PORT of a client already "
        "listening (with command: where the started client must listen; None = a new "
        "Unix socket)")
    params: dict[str, Any] = Field(default_factory=dict, description="the client's own "
                                   "parameters, sent to it in HELLO (JSON)")
    step_timeout_s: float = Field(1.0, gt=0.0, le=600.0, description="longest wait for "
                                  "one step's command [s]; longer = the run fails")
    handshake_timeout_s: float = Field(30.0, gt=0.0, le=600.0, description="longest wait "
                                       "for the client to listen and answer HELLO and "
                                       "RESET [s]")
    spin_us: float = Field(0.0, ge=0.0, le=1e6, description="after sending a STEP, "
                           "busy-poll this long [us] for its COMMAND before blocking "
                           "(Unix-socket endpoints; 0: block at once); for a client that "
                           "spins too (serve --spin-us), each process on a core of its own")
    shared_memory: bool = Field(False, description="after the handshake, exchange the "
                                "messages through shared memory, both ends busy-polling (no "
                                "system call per message; a core each kept busy through the "
                                "episode); Unix-socket endpoints, a client that supports it "
                                "(the Python and C++ SDKs)")

    @field_validator("command")
    @classmethod
    def _command(cls, v: str | list[str] | None) -> str | list[str] | None:
        if v is None:
            return v
        try:
            words = shlex.split(v) if isinstance(v, str) else v
        except ValueError as exc:  # "No closing quotation"
            raise ValueError(f"a command line a shell can split ({exc})") from None
        if not words or not words[0].strip():
            raise ValueError("a non-empty command line (the program, then its arguments)")
        return v

    @field_validator("endpoint")
    @classmethod
    def _endpoint(cls, v: str | None) -> str | None:
        if v is not None:
            from oacfw.remote.transport import parse_endpoint  # (listing plugins needs none)

            try:
                parse_endpoint(v, "endpoint")
            except EndpointError as exc:  # a ValueError for pydantic: a ParameterError
                raise ValueError(str(exc)) from None
        return v

    @model_validator(mode="after")
    def _shared_memory_here(self) -> RemoteParams:
        if self.shared_memory and (self.endpoint or "").startswith("tcp://"):
            raise ValueError("shared_memory needs a Unix-socket endpoint (unix:///path, or "
                             "no endpoint when oacfw starts the client): the region is a file "
                             "of this machine's /dev/shm, which a client behind a tcp "
                             "endpoint (in a container, say) may not see")
        return self


class Remote(Controller):
    """A controller served over oacfw's remote protocol (C++, Python, anything).

    Each step sends ``t``, ``dt``, ``q``, ``qd``, the task reference and the obstacles as
    the controller perceives them (hidden rows NaN), plus, when the client asks for the
    feature ``"kinematics"`` in its handshake, what oacfw computes at ``q``: the EE pose and
    6x7 Jacobian, eq. (2)'s bounds, and per obstacle the closest point on the robot's
    capsules, its normal, link and 3x7 point Jacobian (so a client needs no robot model).
    The client answers ``qd`` (7) [rad/s] and the diagnostics of :mod:`oacfw.types`
    (K control points, K announced at reset).

    Faults end the run ``failed`` (the trace so far is kept) with a
    :class:`~oacfw.remote.errors.RemoteControllerError` naming the client and the step:
    the client crashed or closed the connection, did not answer within
    ``step_timeout_s`` (or ``handshake_timeout_s``), spoke another protocol version, sent a
    message of another type or length, a non-finite ``qd`` or malformed diagnostics, or
    reported its own error.  A step slower than the control period is counted in
    ``compute_time.over_budget_steps`` like any controller's (the timed step includes the
    round trip).  The client's name and version go to ``result.json`` (``controller.
    provenance``).
    """

    name = "remote"
    Params: ClassVar[type[RemoteParams]] = RemoteParams

    def __init__(self, params: RemoteParams, robot, dt: float):
        super().__init__(params, robot, dt)
        if params.command is None and params.endpoint is None:
            raise ParameterError("controller remote", [(
                "controller.command", None, "set controller.command (oacfw starts the "
                "client) or controller.endpoint (a client already listening)")])
        from oacfw.remote.link import RemoteLink  # the protocol, when a session starts

        self.link = RemoteLink(params.endpoint, params.command, dict(params.params), dt,
                               params.handshake_timeout_s, params.step_timeout_s,
                               params.spin_us * 1e-6, params.shared_memory)
        self._k = 0

    @property
    def provenance(self) -> dict[str, Any]:
        """The client's name, version, protocol version, features and endpoint."""
        return self.link.info.provenance()

    @property
    def max_control_points(self) -> int:
        return self._k

    def reset(self, state: RobotState, obstacles: Obstacles) -> None:
        link = self.link
        self._k = k = link.reset(state.t, state.q, state.qd, obstacles)
        c = link.command  # views of the receive buffer: the float fields are used as they are
        self._head = np.frombuffer(link.rbuf, "<f8", 11, HEADER_SIZE)  # qd (7), 4 scalars
        self._c = c
        self._diag = Diagnostics(ControlPoints(
            np.full(k, -1, np.int64), c["cp_position"], c["cp_direction"], c["cp_magnitude"],
            c["cp_distance"], np.full(k, -1, np.int64), np.zeros(k, bool)))
        self._query = (DistanceQuery(self.robot, obstacles.count, include_base=False)
                       if link.kinematics else None)
        self._bounds = np.zeros((2, 7))
        n = obstacles.count
        self._pack = struct.Struct("<" + "d" * (37 + 8 * n)).pack_into
        self._buf, self._v, self._n = link.step_frame.buf, link.step_frame.v, 0

    def close(self) -> None:
        """End the session and stop a client oacfw started."""
        self.link.close()

    def step(self, state: RobotState, obstacles: Obstacles,
             reference: TaskReference) -> ControlOutput:
        # 1 kHz: one pack of the STEP's fields (in wire order) into the send buffer
        ref, obs = reference, obstacles
        self._pack(self._buf, HEADER_SIZE, state.t, self.dt, *state.q.tolist(),
                   *state.qd.tolist(), *ref.position.tolist(), *ref.rotation.ravel().tolist(),
                   *ref.linear_velocity.tolist(), *ref.angular_velocity.tolist(), ref.dim,
                   ref.position_gain, ref.orientation_gain, *obs.position.ravel().tolist(),
                   *obs.velocity.ravel().tolist(), *obs.radius.tolist(), *obs.visible.tolist())
        if self._query is not None:
            self._kinematics(state, obstacles, self._v)
        k = self._n
        self._n += 1
        self.link.exchange(k)
        return self._decode(k)

    def _kinematics(self, state: RobotState, obstacles: Obstacles, v) -> None:
        robot = self.robot
        robot.update(state.q)
        v["ee_position"][:], v["ee_rotation"][:] = robot.ee_position(), robot.ee_rotation()
        v["ee_jacobian"][:] = robot.ee_jacobian(6)
        robot.joint_velocity_bounds(state.q, self.dt, self._bounds)
        v["qd_lower"][:], v["qd_upper"][:] = self._bounds
        if not obstacles.count:
            return
        cl = self._query.compute(obstacles.position, obstacles.radius, obstacles.visible)
        v["closest_distance"][:], v["closest_point"][:] = cl.distance, cl.point
        v["closest_normal"][:], v["closest_link"][:] = cl.normal, cl.link
        jac = v["closest_jacobian"]
        for i, link in enumerate(cl.link.tolist()):
            jac[i] = robot.point_jacobian(link, cl.point[i]) if link >= 0 else 0.0

    def _decode(self, k: int) -> ControlOutput:
        head = self._head.tolist()
        qd = head[:7]
        if not math.isfinite(sum(qd)):
            self.link.fail(k, f"its qd is not finite: {qd} [rad/s]")
        status, its, rows, active = head[7:]
        if status not in _STATUSES:
            self.link.fail(k, f"its status {status} is not an oacfw.types.SolveStatus (0-5)")
        if not (its.is_integer() and rows.is_integer() and active.is_integer()
                and its >= 0 and 0 <= active <= rows):
            self.link.fail(k, f"its iterations, n_rows, n_rows_active {head[8:]} must be "
                           "integers >= 0 with n_rows_active <= n_rows")
        c, d = self._c, self._diag
        d.status, d.iterations = _STATUSES[status], int(its)
        d.n_rows, d.n_rows_active = int(rows), int(active)
        d.bounds_active = c["bounds_active"] != 0.0
        if self._k:
            cp = d.control_points
            link, obstacle = c["cp_link"].tolist(), c["cp_obstacle"].tolist()
            # (on 2K floats, Python's float.is_integer is 3x faster than numpy's rint test;
            # NaN and inf are not integers either)
            if not all(map(float.is_integer, link + obstacle)):
                self.link.fail(k, f"its cp_link {link} / cp_obstacle {obstacle} are not "
                               "integers")
            cp.link[:], cp.obstacle[:] = link, obstacle
            np.not_equal(c["cp_active"], 0.0, out=cp.active)
        return ControlOutput(np.array(qd), d)


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Remote)
