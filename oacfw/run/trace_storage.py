"""How each trace column is stored in ``trace.npz``: one storage policy per column.

A trace is written in one of three *layouts* (``RunSpec.trace_storage``):

``compact`` (default, ``trace_version`` 2)
    Every column by its policy in :data:`POLICIES`; a column without an entry gets the
    default of its dtype (:func:`policy_for`), so a column that a new plant or controller
    adds is stored losslessly without touching this module.
``light`` (``trace_version`` 2)
    As ``compact``, but every float column is stored as float32 (also ``q``, ``qd`` and
    ``qd_cmd``): about half the size; metrics computed from it differ from the run's own by
    the tolerances stated in ``docs/sweeps.md`` (measured by a command there).
``full`` (``trace_version`` 1)
    The original layout: every column as recorded, float64, including the ground truth.

Policies (all but :class:`Float32` and :class:`Derived` are lossless, bit for bit):

- :class:`Exact`: the array as is; integers in the smallest integer dtype holding their
  range (``cp_link`` is -1..8: int8).
- :class:`XorDelta`: floats; the bit patterns read as integers, their third differences
  along time (wrapping integer arithmetic, so exactly invertible by three cumulative sums),
  zigzag-coded and split into byte planes.  A smooth 1 kHz signal leaves small residuals
  whose high bytes are zero, so the planes deflate far better than the floats do.
- :class:`Predicted`: floats; XOR against a prediction from other columns that is usually
  exact (``qd_cmd`` is the next row's ``qd`` on the kinematic plant, ``t`` is ``k dt``);
  where the prediction misses (another plant) the residual still restores the exact value.
- :class:`Integrated`: ``q``, XOR against ``q[k-1] + dt qd[k]``, the kinematic plant's own
  integration; decoded row by row.
- :class:`Float32`: rounded to float32 (relative error <= 6e-8), then :class:`XorDelta`.
  Only for columns that no metric differentiates.
- :class:`Derived`: not stored; recomputed on first access from the stored ``q``,
  ``obs_pos`` and ``obs_radius`` by the same code the runner uses (:func:`ground_truth`),
  so the values are identical to the run's.

Encoded columns are ``uint8`` arrays in the NPZ; read them through
:meth:`oacfw.run.trace.Trace.load`, which decodes them (``np.load`` alone gives the bytes).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from oacfw.errors import TraceError

Layout = Literal["compact", "light", "full"]
LAYOUTS: tuple[str, ...] = ("compact", "light", "full")


@dataclass(frozen=True)
class Exact:
    """Stored as is; integers downcast to the smallest dtype that holds their range."""

    codec = "exact"


@dataclass(frozen=True)
class XorDelta:
    """Lossless: third differences of the bit patterns as integers, byte planes (floats)."""

    codec = "delta"


@dataclass(frozen=True)
class Float32:
    """Rounded to float32 (relative error <= 2**-24), then stored as :class:`XorDelta`."""

    codec = "f32"


@dataclass(frozen=True)
class Predicted:
    """Lossless: XOR with ``predict(columns, dt)``, computed from the ``needs`` columns."""

    predict: Callable[[Mapping[str, np.ndarray], float, int], np.ndarray]
    needs: tuple[str, ...] = ()
    codec = "pred"


@dataclass(frozen=True)
class Integrated:
    """Lossless: XOR with ``x[k-1] + dt * rate[k]`` (``x[0]`` against 0)."""

    rate: str
    codec = "int"

    @property
    def needs(self) -> tuple[str, ...]:
        return (self.rate,)


@dataclass(frozen=True)
class Derived:
    """Not stored: recomputed on access by the group's function (:data:`DERIVED_GROUPS`)."""

    group: str
    codec = "derived"


@dataclass(frozen=True)
class Dropped:
    """Not stored (``light`` layout); reading it raises :class:`~oacfw.errors.TraceError`."""

    codec = "dropped"


Policy = Exact | XorDelta | Float32 | Predicted | Integrated | Derived | Dropped


def _next_row(name: str) -> Callable[[Mapping[str, np.ndarray], float, int], np.ndarray]:
    """Prediction ``x[k] = name[k+1]`` (the last row against 0)."""
    def predict(cols: Mapping[str, np.ndarray], dt: float, n: int) -> np.ndarray:
        src = cols[name]
        out = np.zeros_like(src)
        out[:-1] = src[1:]
        return out
    return predict


def _step_times(cols: Mapping[str, np.ndarray], dt: float, n: int) -> np.ndarray:
    return np.arange(n) * dt


_GROUND_TRUTH = Derived("ground_truth")

#: The storage policy of every column the core records (columns not listed get
#: :func:`policy_for`'s default).  ``q``, ``qd``, ``obs_pos``, ``ee_pos_des`` and ``cp_pos``
#: stay exact: the jerk metric differentiates ``qd`` three times, the ground truth is
#: recomputed from ``q`` and ``obs_pos``, the tracking metrics subtract nearly equal paths,
#: and the manipulability jump count compares near-zero volumes at control-point switches
#: (float32 positions changed it by 3 % on Ding/SRDO).  Float32 only where a metric reads
#: the value itself (a direction, a speed, a distance), never a difference of it.
POLICIES: dict[str, Policy] = {
    "t": Predicted(_step_times),
    "q": Integrated("qd"),
    "qd": XorDelta(),
    "qd_cmd": Predicted(_next_row("qd"), needs=("qd",)),
    "ee_pos_des": XorDelta(),
    "ee_rot_des": XorDelta(),
    "obs_pos": XorDelta(),
    "obs_vel": Float32(),
    "cp_pos": XorDelta(),
    "cp_dir": Float32(),
    "cp_mag": Float32(),
    "cp_dist": Float32(),
    "compute_us": Float32(),
    "ee_pos": _GROUND_TRUTH,
    "ee_rot": _GROUND_TRUTH,
    "clearance": _GROUND_TRUTH,
    "closest_link": _GROUND_TRUTH,
    "closest_point": _GROUND_TRUTH,
}


#: What ``light`` changes: the constraint diagnostics of the control points (direction,
#: speed, distance: a third of a compact file) are not stored, so the metrics that read them
#: (projection, virtual_constraints) keep only their values in ``result.json``; the
#: control-point positions stay (safety's switch count and manipulability read them).
LIGHT_POLICIES: dict[str, Policy] = {k: Dropped() for k in ("cp_dir", "cp_mag", "cp_dist")}


@dataclass
class DerivedGroup:
    """Columns recomputed together from stored ones: ``compute(columns) -> {key: array}``."""

    keys: tuple[str, ...]
    needs: tuple[str, ...]
    compute: Callable[[Mapping[str, np.ndarray]], dict[str, np.ndarray]]


def _ground_truth_group(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    from oacfw.model.distance import DistanceQuery
    from oacfw.model.robot import RobotModel

    robot = RobotModel()
    radius = np.atleast_1d(cols["obs_radius"]).astype(float)
    query = DistanceQuery(robot, radius.size, include_base=True)
    return ground_truth(robot, query, cols["q"], cols["obs_pos"], radius.tolist())


def ground_truth(robot, query, q: np.ndarray, obs_pos: np.ndarray, radius: list[float],
                 self_distance=None) -> dict[str, np.ndarray]:
    """EE pose, clearance and self-clearance columns of every step (the runner's
    after-loop pass).

    One forward kinematics per step (:meth:`DistanceQuery.clearance_steps
    <oacfw.model.distance.DistanceQuery.clearance_steps>`) feeds the EE frame, the clearance and
    the self-distance (:meth:`~oacfw.model.distance.SelfDistance.closest_at`); the EE pose is
    read through live views of ``robot.data.oMf`` (no SE3 conversion per step).

    Args:
        robot: a :class:`~oacfw.model.robot.RobotModel` (its ``Data`` is overwritten).
        query: a fresh :class:`~oacfw.model.distance.DistanceQuery` on ``robot`` for N obstacles,
            with the base capsule (it carries state from one step to the next).
        q: joint positions (T, 7) [rad]; obs_pos: obstacle centres (T, N, 3) [m].
        radius: obstacle radii [m], N floats.
        self_distance: a :class:`~oacfw.model.distance.SelfDistance` on ``robot``'s model, or
            ``None`` to leave the ``self_*`` columns out.

    Returns:
        ``ee_pos`` (T, 3), ``ee_rot`` (T, 3, 3), ``clearance`` (T, N), ``closest_link``
        (T, N) int64, ``closest_point`` (T, N, 3) [m]; with ``self_distance`` also
        ``self_clearance`` (T,) [m], ``self_pair`` (T,) int64 and
        ``self_clearance_capsule`` (T,) [m].
    """
    import struct

    import pinocchio as pin

    n, N = q.shape[0], len(radius)
    width = 12 + 5 * N + (3 if self_distance is not None else 0)
    rows = np.zeros((n, width))
    pack, stride = struct.Struct(f"={width}d").pack_into, 8 * width
    model, data, frame = robot.model, robot.data, robot.ee_frame
    place = pin.updateFramePlacement
    pose = data.oMf[frame]
    rot, pos = pose.rotation, pose.translation  # views of data's memory, live across calls
    self_at = self_distance.closest_at if self_distance is not None else None
    steps = query.clearance_steps(q, obs_pos, radius)
    for k, (dist, link, point) in enumerate(steps):  # each after the FK of step k
        place(model, data, frame)
        r0, r1, r2 = rot.tolist()
        extra = self_at(data) if self_at is not None else ()
        pack(rows, k * stride, *r0, *r1, *r2, *pos.tolist(), *dist, *link, *point, *extra)
    c = 12 + 5 * N
    out = {
        "ee_pos": rows[:, 9:12].copy(),
        "ee_rot": rows[:, :9].reshape(n, 3, 3).copy(),
        "clearance": rows[:, 12:12 + N].copy(),
        "closest_link": rows[:, 12 + N:12 + 2 * N].astype(np.int64),
        "closest_point": rows[:, 12 + 2 * N:c].reshape(n, N, 3).copy(),
    }
    if self_at is not None:
        out.update(self_clearance=rows[:, c].copy(), self_pair=rows[:, c + 1].astype(np.int64),
                   self_clearance_capsule=rows[:, c + 2].copy())
    return out


DERIVED_GROUPS: dict[str, DerivedGroup] = {
    "ground_truth": DerivedGroup(("ee_pos", "ee_rot", "clearance", "closest_link",
                                  "closest_point"), ("q", "obs_pos", "obs_radius"),
                                 _ground_truth_group),
}


def policy_for(key: str, array: np.ndarray, layout: Layout = "compact") -> Policy:
    """The policy of column ``key``: its entry in :data:`POLICIES`, else by dtype (floats
    :class:`XorDelta`, everything else :class:`Exact`).  ``light`` applies
    :data:`LIGHT_POLICIES` first and stores every :class:`XorDelta` column as
    :class:`Float32` (predicted columns stay exact: they cost nothing where the prediction
    holds)."""
    if layout == "light" and key in LIGHT_POLICIES:
        return LIGHT_POLICIES[key]
    pol = POLICIES.get(key)
    is_float = array.dtype.kind == "f" and array.ndim >= 1
    if pol is None:
        pol = XorDelta() if is_float else Exact()
    if layout == "light" and isinstance(pol, XorDelta):
        return Float32()
    return pol


# ----------------------------------------------------------------------------- codecs

_UINT = {4: np.uint32, 8: np.uint64}


_SINT = {4: np.int32, 8: np.int64}
_ORDER = 3  # differences taken by XorDelta


def _planes(r: np.ndarray, itemsize: int) -> np.ndarray:
    """(T, E) unsigned residuals -> byte planes (itemsize, E, T), flattened."""
    planes = r.view(np.uint8).reshape(r.shape[0], r.shape[1], itemsize)
    return np.ascontiguousarray(planes.transpose(2, 1, 0)).ravel()


def _xor_encode(x: np.ndarray, prediction: np.ndarray | None) -> np.ndarray:
    """Byte planes of the residual of ``x`` (T, ...): with a prediction, ``bits(x) ^
    bits(prediction)`` (a non-finite prediction counts as 0, so the bits never depend on a
    machine's NaN rules); without, the zigzag-coded third differences of the bits."""
    x = np.ascontiguousarray(x)
    n = x.itemsize
    if prediction is None:
        d = x.view(_SINT[n]).reshape(x.shape[0], -1).copy()
        with np.errstate(over="ignore"):
            for _ in range(_ORDER):
                d[1:] = d[1:] - d[:-1].copy()
        r = ((d << 1) ^ (d >> (8 * n - 1))).view(_UINT[n])  # zigzag: small |d|, small r
    else:
        p = np.ascontiguousarray(prediction, x.dtype).reshape(x.shape[0], -1)
        p = np.where(np.isfinite(p), p, 0.0).astype(x.dtype)
        r = x.view(_UINT[n]).reshape(x.shape[0], -1) ^ p.view(_UINT[n])
    return _planes(r, n)


def _undelta(res: np.ndarray) -> np.ndarray:
    """Inverse of the zigzag third differences: (T, E) uints -> the bit patterns."""
    n = res.dtype.itemsize
    d = (res >> 1).view(_SINT[n]) ^ -(res & 1).view(_SINT[n])
    with np.errstate(over="ignore"):
        for _ in range(_ORDER):
            d = np.cumsum(d, axis=0, dtype=d.dtype)
    return d.view(_UINT[n])


def _xor_residual(raw: np.ndarray, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """Inverse of the byte-plane split: the XOR residual rows (T, elements) as uints."""
    itemsize = dtype.itemsize
    T = shape[0] if shape else 1
    per_row = int(np.prod(shape[1:], dtype=int)) if len(shape) > 1 else 1
    planes = raw.reshape(itemsize, per_row, T).transpose(2, 1, 0)
    return np.ascontiguousarray(planes).view(_UINT[itemsize]).reshape(T, per_row)


def _bits(x: np.ndarray, dtype: np.dtype) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype)
    return x.view(_UINT[dtype.itemsize]).reshape(x.shape[0], -1)


@dataclass
class Encoded:
    """What :func:`encode` writes: the NPZ arrays and the per-column description."""

    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    columns: dict[str, dict[str, Any]] = field(default_factory=dict)


def _smallest_int(a: np.ndarray) -> np.ndarray:
    if a.dtype.kind not in "iu" or a.size == 0:
        return a
    lo, hi = int(a.min()), int(a.max())
    for t in (np.int8, np.int16, np.int32):
        info = np.iinfo(t)
        if info.min <= lo and hi <= info.max:
            return a.astype(t)
    return a


def encode(cols: Mapping[str, np.ndarray], dt: float, layout: Layout = "compact") -> Encoded:
    """Encode the columns of a trace (``trace_version`` 2) by their policies."""
    out = Encoded()
    n = next((int(a.shape[0]) for k, a in cols.items() if k == "t"), 0)
    for key, a in cols.items():
        a = np.asarray(a)
        pol = policy_for(key, a, layout)
        desc: dict[str, Any] = {"codec": pol.codec, "dtype": a.dtype.str,
                                "shape": list(a.shape)}
        if isinstance(pol, Derived | Dropped):
            if isinstance(pol, Derived):
                desc["group"] = pol.group
            out.columns[key] = desc
            continue
        floats = a.dtype.kind == "f" and a.ndim >= 1 and a.shape[0] > 0
        if isinstance(pol, Exact) or not floats:
            out.arrays[key] = _smallest_int(a)
            desc["codec"] = "exact"
        elif isinstance(pol, Float32):
            out.arrays[key] = _xor_encode(a.astype(np.float32), None)
            desc["stored"] = "<f4"
        elif isinstance(pol, XorDelta):
            out.arrays[key] = _xor_encode(a, None)
        elif isinstance(pol, Predicted):
            out.arrays[key] = _xor_encode(a, pol.predict(cols, dt, n))
            desc["needs"] = list(pol.needs)
        elif isinstance(pol, Integrated):
            pred = np.zeros_like(a)
            pred[1:] = a[:-1] + dt * np.asarray(cols[pol.rate])[1:]
            out.arrays[key] = _xor_encode(a, pred)
            desc["needs"] = [pol.rate]
        out.columns[key] = desc
    return out


def _needs(pol: Policy) -> tuple[str, ...]:
    """The columns a column of policy ``pol`` is restored or recomputed from."""
    if isinstance(pol, Derived):
        return DERIVED_GROUPS[pol.group].needs
    return getattr(pol, "needs", ())


def as_decoded(cols: Mapping[str, np.ndarray], layout: Layout = "compact",
               ) -> tuple[dict[str, np.ndarray], list[str]] | None:
    """What :func:`decode` gives for ``encode(cols, dt, layout)``, without the round trip.

    Decoding restores the lossless columns bit for bit and a :class:`Float32` one as its
    float32 rounding; a predicted, integrated or derived column is restored (recomputed)
    from other stored columns, so it equals its value in ``cols`` only if those inputs are
    themselves stored losslessly (``light`` stores ``qd`` as float32, from which ``q`` is
    then integrated: there the file has to be decoded).

    Args:
        cols: every column as recorded (as :func:`encode` takes them), derived ones
            included where they were computed.

    Returns:
        ``(columns, dropped)`` as :func:`decode` returns them (no derived group pending:
        the derived columns are those of ``cols``), or ``None`` when some column is
        restored from inputs stored lossily.
    """
    pols = {k: policy_for(k, np.asarray(a), layout) for k, a in cols.items()}
    lossy = (Float32, Dropped, Derived)
    for pol in pols.values():
        if any(n not in pols or isinstance(pols[n], lossy) for n in _needs(pol)):
            return None
    out, dropped = {}, []
    for key, a in cols.items():
        a, pol = np.asarray(a), pols[key]
        if isinstance(pol, Dropped):
            dropped.append(key)
        elif isinstance(pol, Float32) and a.dtype.kind == "f" and a.ndim >= 1 and a.shape[0]:
            out[key] = a.astype(np.float32).astype(a.dtype)
        else:
            out[key] = a
    return out, dropped


def decode(arrays: Mapping[str, np.ndarray], columns: Mapping[str, Mapping[str, Any]],
           dt: float) -> tuple[dict[str, np.ndarray], dict[str, DerivedGroup], list[str]]:
    """Decode a ``trace_version`` 2 file.

    Returns:
        (columns, pending, dropped): the stored columns decoded to their recorded dtype and
        shape, the derived groups still to compute (group name -> group), and the columns
        that were not stored.
    """
    out: dict[str, np.ndarray] = {k: v for k, v in arrays.items() if k not in columns}
    pending: dict[str, DerivedGroup] = {}
    dropped = [k for k, d in columns.items() if d["codec"] == "dropped"]
    todo = {k: d for k, d in columns.items() if k not in dropped}
    n = int(columns["t"]["shape"][0]) if "t" in columns else 0
    while todo:
        progressed = False
        for key, desc in list(todo.items()):
            codec, dtype, shape = desc["codec"], np.dtype(desc["dtype"]), tuple(desc["shape"])
            if codec == "derived":
                group = DERIVED_GROUPS.get(desc["group"])
                if group is None:
                    raise TraceError(f"column {key!r}: unknown derived group {desc['group']!r}; "
                                     f"known: {', '.join(DERIVED_GROUPS)}")
                pending[desc["group"]] = group
                del todo[key]
                progressed = True
                continue
            pol = POLICIES.get(key)
            if any(d in todo for d in desc.get("needs", ())):
                continue
            if key not in arrays:
                raise TraceError(f"column {key!r} is described but not stored")
            raw = np.asarray(arrays[key])
            if codec == "exact":
                out[key] = raw.astype(dtype, copy=False).reshape(shape)
            elif codec in ("delta", "f32"):
                stored = np.dtype(desc.get("stored", dtype.str))
                bits = _undelta(_xor_residual(raw, stored, shape))
                out[key] = bits.view(stored).reshape(shape).astype(dtype)
            elif codec == "pred":
                if not isinstance(pol, Predicted):
                    raise TraceError(f"column {key!r}: stored as predicted but this oacfw "
                                     f"has no predictor for it")
                res = _xor_residual(raw, dtype, shape)
                p = np.asarray(pol.predict(out, dt, n), dtype).reshape(res.shape)
                pred = _bits(np.where(np.isfinite(p), p, 0.0), dtype)
                out[key] = (res ^ pred).view(dtype).reshape(shape)
            elif codec == "int":
                res = _xor_residual(raw, dtype, shape)
                rate = out[desc["needs"][0]].reshape(res.shape)
                x = np.empty(res.shape, dtype)
                ui = _UINT[dtype.itemsize]
                x[0] = res[0].view(dtype)
                for k in range(1, res.shape[0]):
                    p = x[k - 1] + dt * rate[k]
                    p[~np.isfinite(p)] = 0.0
                    x[k] = (res[k] ^ p.view(ui)).view(dtype)
                out[key] = x.reshape(shape)
            else:
                raise TraceError(f"column {key!r}: unknown codec {codec!r}")
            del todo[key]
            progressed = True
        if not progressed:
            raise TraceError(f"columns {sorted(todo)} depend on each other or on missing ones")
    return out, pending, dropped
