"""The remote-controller wire format, protocol version 1 (the table is in docs/remote.md).

A message is a 16-byte header and a body::

    header (little-endian): magic "OACF" (4 bytes) | version u16 | type u16 | step u32 |
                            body length u32 [bytes]

The handshake bodies (HELLO, WELCOME) are UTF-8 JSON; ERROR's is UTF-8 text; BYE's is
empty.  Every other body is a packed array of little-endian IEEE-754 float64, the fields
one after the other in the order of :func:`step_fields`, :func:`command_fields`, ...;
arrays are row-major (C order).  Integers and booleans travel as float64 holding an
integer (0.0 / 1.0 for a boolean): one element type keeps every body a ``double[]`` in
any language, and float64 holds every integer below 2**53 exactly.  The shapes depend on
the episode's obstacle count N (RESET) and the client's control-point count K (READY),
so the length of every message is known in advance and checked.

The field tables below are the specification: the docs' schema table is generated from
them (``tests/test_remote.py`` holds the two together).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

PROTOCOL_VERSION = 1
MAGIC = b"OACF"
HEADER = struct.Struct("<4sHHII")
HEADER_SIZE = HEADER.size  # 16
#: largest body accepted [bytes]: 16 MiB (a step with N = 10000 obstacles is ~2.4 MiB)
MAX_BODY = 1 << 24
#: the optional feature a client may ask for in WELCOME: oacfw's kinematics in every STEP
KINEMATICS = "kinematics"


class MsgType(IntEnum):
    """Message types; the arrow is the direction (oacfw -> client or back)."""

    HELLO = 1  # oacfw -> client: JSON {protocol, oacfw_version, dt, params[, shm]}
    WELCOME = 2  # client -> oacfw: JSON {name, version, features}
    RESET = 3  # oacfw -> client: reset_fields(N), f64
    READY = 4  # client -> oacfw: ready_fields(), f64
    STEP = 5  # oacfw -> client: step_fields(N, kinematics), f64
    COMMAND = 6  # client -> oacfw: command_fields(K), f64
    BYE = 7  # both ways, empty body: the session ends
    ERROR = 8  # client -> oacfw: UTF-8 text, the client's own error; the session ends


@dataclass(frozen=True)
class Field:
    """One field of a float64 body.

    Attributes:
        name: field name (the key of :attr:`Frame.v`).
        shape: array shape; ``()`` for a scalar.
        unit: SI unit, or ``1`` for a dimensionless quantity, or the values allowed.
        what: meaning.
    """

    name: str
    shape: tuple[int, ...]
    unit: str
    what: str

    @property
    def size(self) -> int:
        return math.prod(self.shape)


def reset_fields(n: int) -> list[Field]:
    """RESET's body for N = ``n`` obstacle slots (fixed for the episode)."""
    return [Field("n_obstacles", (), "1", "N, the obstacle slots of the episode"),
            Field("t", (), "s", "time since the start of the episode"),
            Field("q", (7,), "rad", "joint positions"),
            Field("qd", (7,), "rad/s", "measured joint velocities"),
            *_obstacle_fields(n)]


def _obstacle_fields(n: int) -> list[Field]:
    return [Field("obs_position", (n, 3), "m", "obstacle centres, world frame; NaN when "
                  "not visible"),
            Field("obs_velocity", (n, 3), "m/s", "obstacle velocities; NaN when unknown"),
            Field("obs_radius", (n,), "m", "sphere radii (0: a point)"),
            Field("obs_visible", (n,), "0/1", "1 when the obstacle is seen this step")]


def ready_fields() -> list[Field]:
    """READY's body."""
    return [Field("n_points", (), "1", "K, the control-point slots of every COMMAND")]


def step_fields(n: int, kinematics: bool) -> list[Field]:
    """STEP's body for N = ``n`` obstacles; the kinematics block only when the client
    asked for it (feature ``"kinematics"`` in WELCOME)."""
    out = [Field("t", (), "s", "time since the start of the episode"),
           Field("dt", (), "s", "control period"),
           Field("q", (7,), "rad", "joint positions"),
           Field("qd", (7,), "rad/s", "measured joint velocities"),
           Field("ref_position", (3,), "m", "desired EE position"),
           Field("ref_rotation", (3, 3), "1", "desired EE orientation (world frame)"),
           Field("ref_linear_velocity", (3,), "m/s", "feed-forward EE velocity"),
           Field("ref_angular_velocity", (3,), "rad/s", "feed-forward EE angular velocity"),
           Field("task_dim", (), "3 or 6", "m: 3 = position task, 6 = pose task"),
           Field("position_gain", (), "1/s", "Kp of eq. (3)"),
           Field("orientation_gain", (), "1/s", "Ko of eq. (3)"),
           *_obstacle_fields(n)]
    if kinematics:
        out += [Field("ee_position", (3,), "m", "EE (panda_hand_tcp) position at q"),
                Field("ee_rotation", (3, 3), "1", "EE orientation at q"),
                Field("ee_jacobian", (6, 7), "m/rad, 1", "EE Jacobian, LOCAL_WORLD_ALIGNED "
                      "(rows: linear x, y, z, angular x, y, z)"),
                Field("qd_lower", (7,), "rad/s", "eq. (2) lower joint-velocity bound at q"),
                Field("qd_upper", (7,), "rad/s", "eq. (2) upper joint-velocity bound at q"),
                Field("closest_distance", (n,), "m", "signed robot-surface to obstacle-"
                      "surface distance (capsules, base excluded); inf when not visible"),
                Field("closest_point", (n, 3), "m", "closest point on the robot"),
                Field("closest_normal", (n, 3), "1", "unit normal at that point towards "
                      "the obstacle (moving the point along it shortens the distance)"),
                Field("closest_link", (n,), "1", "Pinocchio joint index of the body "
                      "carrying the point; -1 when not visible"),
                Field("closest_jacobian", (n, 3, 7), "m/rad", "translational Jacobian of "
                      "that point, fixed on its body")]
    return out


def command_fields(k: int) -> list[Field]:
    """COMMAND's body for K = ``k`` control points (the Diagnostics contract of
    :mod:`oacfw.types`)."""
    return [Field("qd", (7,), "rad/s", "joint velocity command"),
            Field("status", (), "0-5", "oacfw.types.SolveStatus (5 = not applicable)"),
            Field("iterations", (), "1", "solver iterations"),
            Field("n_rows", (), "1", "inequality rows of the step's problem"),
            Field("n_rows_active", (), "1", "rows at their bound"),
            Field("bounds_active", (7,), "0/1", "joints whose velocity bound binds"),
            Field("cp_link", (k,), "1", "Pinocchio joint index of the point's body; -1 = "
                  "unused slot"),
            Field("cp_position", (k, 3), "m", "control point positions"),
            Field("cp_direction", (k, 3), "1", "unit direction of the repulsion"),
            Field("cp_magnitude", (k,), "m/s", "speed of the virtual constraint"),
            Field("cp_distance", (k,), "m", "distance to the obstacle surface"),
            Field("cp_obstacle", (k,), "1", "obstacle index; -1 if none"),
            Field("cp_active", (k,), "0/1", "whether the constraint acts this step")]


def body_size(fields: list[Field]) -> int:
    """Body length of ``fields`` [bytes]."""
    return 8 * sum(f.size for f in fields)


class Frame:
    """A preallocated message: header + float64 body, with one numpy view per field.

    ``buf`` is what goes on the wire; writing ``frame.v["q"][:] = q`` writes into it.

    Args:
        mtype: the message type of the header.
        fields: the body's fields.
    """

    def __init__(self, mtype: MsgType, fields: list[Field]):
        self.mtype, self.fields = mtype, fields
        self.size = HEADER_SIZE + body_size(fields)
        self.buf = bytearray(self.size)
        HEADER.pack_into(self.buf, 0, MAGIC, PROTOCOL_VERSION, mtype, 0, self.size - HEADER_SIZE)
        self.v = field_views(self.buf, fields)

    def set_step(self, step: int) -> None:
        """Write ``step`` into the header."""
        struct.pack_into("<I", self.buf, 8, step)

    def scalar(self, name: str) -> float:
        return float(self.v[name])


def field_views(buf: bytearray, fields: list[Field]) -> dict[str, np.ndarray]:
    """One writable numpy view per field over the float64 body of ``buf`` (the header's
    16 bytes skipped); a scalar is a 0-d view."""
    body = np.frombuffer(buf, "<f8", body_size(fields) // 8, HEADER_SIZE)
    out, i = {}, 0
    for f in fields:
        view = body[i:i + f.size]
        out[f.name] = view[0:1].reshape(()) if not f.shape else view.reshape(f.shape)
        i += f.size
    return out


def message(mtype: MsgType, step: int = 0, body: bytes = b"",
            version: int = PROTOCOL_VERSION) -> bytes:
    """A whole message with a bytes body (handshake, BYE, ERROR)."""
    return HEADER.pack(MAGIC, version, mtype, step, len(body)) + body


@dataclass(frozen=True)
class Header:
    """A received header.

    Attributes:
        version: protocol version the sender speaks.
        mtype: message type (an int: an unknown type is reported, not raised here).
        step: control step index the message belongs to.
        length: body length the header announces [bytes].
    """

    version: int
    mtype: int
    step: int
    length: int


def parse_header(data: bytes | bytearray | memoryview) -> Header:
    """The header of a received message.

    Raises:
        ValueError: fewer than 16 bytes, or not starting with the magic ``OACF``.
    """
    if len(data) < HEADER_SIZE:
        raise ValueError(f"a message of {len(data)} bytes is shorter than the "
                         f"{HEADER_SIZE}-byte header")
    magic, version, mtype, step, length = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise ValueError(f"the message does not start with {MAGIC!r} (got {bytes(magic)!r}): "
                         "not an oacfw remote-protocol message")
    return Header(version, mtype, step, length)


def type_name(mtype: int) -> str:
    """``STEP``... for a known type, ``type 42`` for another."""
    try:
        return MsgType(mtype).name
    except ValueError:
        return f"type {mtype}"


def schema_markdown() -> str:
    """The schema table of docs/remote.md, from the field tables above (N obstacles,
    K control points)."""
    bodies = [("RESET", "oacfw -> client", reset_fields(-1)),
              ("READY", "client -> oacfw", ready_fields()),
              ("STEP", "oacfw -> client", step_fields(-1, kinematics=False)),
              ("STEP, appended when the client asks for `kinematics`", None,
               step_fields(-1, kinematics=True)[len(step_fields(-1, False)):]),
              ("COMMAND", "client -> oacfw", command_fields(-2))]
    rows = ["| message | field | shape | unit | meaning |", "|---|---|---|---|---|"]
    for msg, way, fields in bodies:
        for i, f in enumerate(fields):
            shape = "scalar" if not f.shape else "(" + ", ".join(
                {-1: "N", -2: "K"}.get(d, str(d)) for d in f.shape) + ")"
            head = "" if i else (f"{msg} ({way})" if way else msg)
            rows.append(f"| {head} | `{f.name}` | {shape} | {f.unit} | {f.what} |")
    return "\n".join(rows) + "\n"
