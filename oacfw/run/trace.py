"""The per-step trace of a run: recorded in preallocated arrays, saved as one NPZ file.

``Trace.load("trace.npz")`` reads it (no pickle) in any readable version: how each column
is stored (exactly, float32, recomputed from ``q``, ...) is :mod:`oacfw.run.trace_storage`'s
per-column policy; a ``full`` layout file is plain arrays for ``np.load``.  Columns (T
steps, N obstacles, K control points; each row is the state at the start of a control
period and what was done in it), as :class:`Trace` gives them:

=================  ===========  =========================================================
key                shape        meaning
=================  ===========  =========================================================
t                  (T,)         time [s]
q                  (T, 7)       measured joint positions [rad]
qd                 (T, 7)       measured joint velocities [rad/s]
qd_cmd             (T, 7)       commanded joint velocities [rad/s]
ee_pos, ee_pos_des (T, 3)       EE position and its reference [m]
ee_rot, ee_rot_des (T, 3, 3)    EE orientation and its reference
obs_pos, obs_vel   (T, N, 3)    ground-truth obstacle centres [m] and velocities [m/s]
obs_visible        (T, N)       whether the controller saw obstacle i
obs_radius         (N,)         obstacle radii [m]
clearance          (T, N)       signed robot-surface to obstacle-surface distance [m]
closest_link       (T, N)       joint index of the robot body closest to obstacle i
closest_point      (T, N, 3)    that closest point on the robot surface [m]
self_clearance     (T,)         self-collision ground truth [m]: signed distance of the
                                closest SRDF-filtered pair of the robot's own bodies (< 0:
                                self-collision), :class:`oacfw.model.distance.SelfContact`
self_pair          (T,)         index of that pair in ``self_pair_names`` (P,) (strings
                                ``"panda_link2-panda_link6"``)
self_clearance_capsule (T,)     the same on the capsule model alone [m] (conservative)
cp_link            (T, K)       control points: body joint index (-1 = unused slot)
cp_pos, cp_dir     (T, K, 3)    position [m]; unit direction pointing away from obstacle
cp_mag, cp_dist    (T, K)       virtual-constraint speed [m/s]; distance [m]
cp_obs, cp_active  (T, K)       obstacle index; whether the constraint acted
n_rows             (T,)         QP inequality rows; ``n_rows_active`` rows at their bound
bounds_active      (T, 7)       binding joint-velocity bounds
status, iterations (T,)         :class:`oacfw.types.SolveStatus` code; solver iterations
in_contact         (T,)         plant reported a robot-obstacle contact
self_collision     (T,)         plant reported a self-collision (its own contact test,
                                kept beside the ground truth ``self_clearance``)
compute_us         (T,)         controller step wall time [us] (the only column that is
                                not deterministic)
contact_step, contact_link, contact_other   (C,)  every contact pair the plant reported
meta               ()           JSON string: dt, names, trace_version (and, version 2,
                                the layout and each column's storage)
=================  ===========  =========================================================

Plants may add columns of their own (``Plant.trace_columns``); a reader must not expect
them from other plants.  The Franka plant (``plant=franka``) adds (S robot cycles of 1 ms):

=====================  ========  ========================================================
qd_sent                (T, 7)    velocity written to the robot in the command's first cycle,
                                 after the command filter [rad/s] (``qd_cmd`` is the
                                 controller's; ``qd`` the measured one); NaN if none
tau_j                  (T, 7)    measured joint torques ``tau_J`` at the row's state [Nm]
control_success_rate   (T,)      libfranka's ``control_command_success_rate`` (0..1)
robot_mode             (T,)      ``pylibfranka.RobotMode`` value (1 Idle, 2 Move, 4 Reflex,
                                 ...; -1 when not read)
stream_qd              (S, 7)    every velocity written, in order, move to start and
                                 ramp-down included [rad/s] (libfranka checks this stream)
stream_phase           (S,)      0 move to start, 1 episode, 2 ramp-down, 3 hold at rest
                                 until the first command
robot_held_ns          (2,)      when the robot's lock was taken and released [ns since
                                 the epoch, wall clock] (one robot, one episode)
loop_priority          (1,)      the 1 kHz loop's SCHED_FIFO priority (0: the normal
                                 scheduler)
loop_nice              (1,)      the 1 kHz loop's nice value (it weighs under the normal
                                 scheduler only)
command_latency_us     (T,)      from the read of the state a command answers to the
                                 command's first write, in the 1 kHz loop [us] (NaN:
                                 step 0, which answers the start, or never written)
command_latency_cycles (T,)      the same in robot cycles (1 at 1 kHz on time; -1 as NaN)
command_cycle          (T,)      the loop cycle of that first write, counted from the
                                 first command's (its stream index after the hold)
late                   (T,)      the command was written more than one controller
                                 period after its state, or never (replaced first)
loop_busy_us           (E,)      the 1 kHz loop's time from the state read to the write
                                 [us]: oacfw's share of each robot cycle, per cycle of the
                                 episode's motion (``stream_qd`` rows S-E-1 .. S-2: the
                                 hold, the episode and its ramp-down)
loop_write_us          (E,)      the part of ``loop_busy_us`` inside libfranka's
                                 ``writeOnce`` (its checks and the UDP send) [us]
loop_period_ms         (E,)      the robot clock's advance between two reads in those
                                 cycles [ms] (1: no robot cycle missed)
=====================  ========  ========================================================

Why a Franka run failed (libfranka's reason, the reflexes in ``last_motion_errors``, the
robot mode) is in ``result.json``'s ``error.message``.
"""

from __future__ import annotations

import functools
import json
import struct
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from oacfw.errors import TraceError
from oacfw.run.files import atomic_path
from oacfw.run.trace_storage import Layout, as_decoded, decode, encode, ground_truth

if TYPE_CHECKING:
    from oacfw.model.distance import DistanceQuery, SelfDistance
    from oacfw.run.results import RunResult
    from oacfw.model.robot import RobotModel

TRACE_VERSION = 2
#: Versions :meth:`Trace.load` reads: 1 = every column as recorded (the ``full`` layout),
#: 2 = per-column storage policies (:mod:`oacfw.run.trace_storage`).
READABLE_VERSIONS = (1, 2)
_CONSTANTS = ("contact_step", "contact_link", "contact_other")
DETERMINISTIC_EXCLUDE = ("compute_us",)


def _columns(n_obstacles: int, n_points: int) -> list[tuple[str, tuple[int, ...], type]]:
    """The per-step columns in the order :meth:`TraceRecorder.record` writes a row."""
    N, K = n_obstacles, n_points
    point_cols = [("cp_link", (K,), np.int64), ("cp_pos", (K, 3), float),
                  ("cp_dir", (K, 3), float), ("cp_mag", (K,), float), ("cp_dist", (K,), float),
                  ("cp_obs", (K,), np.int64), ("cp_active", (K,), bool)]
    return [("t", (), float), ("q", (7,), float), ("qd", (7,), float),
            ("qd_cmd", (7,), float), ("ee_pos_des", (3,), float), ("ee_rot_des", (3, 3), float),
            ("obs_pos", (N, 3), float), ("obs_vel", (N, 3), float), ("obs_visible", (N,), bool),
            *point_cols, ("n_rows", (), np.int64), ("n_rows_active", (), np.int64),
            ("bounds_active", (7,), bool), ("status", (), np.int64),
            ("iterations", (), np.int64), ("compute_us", (), float)]


class TraceRecorder:
    """Preallocated trace buffer for ``n_steps`` steps.

    A step is one row of a float64 matrix, packed by a single ``struct`` call from the
    plain-float values of its inputs (at 1 kHz one call beats one numpy write per column
    several times over); :meth:`columns` splits the rows into the named columns.  Integer
    and boolean columns travel as float64, which holds them exactly (|value| < 2**53).

    The ground-truth columns that follow from the recorded ``q`` and ``obs_pos`` alone
    (``ee_pos``, ``ee_rot``, ``clearance``, ``closest_link``, ``closest_point``,
    ``self_clearance``, ``self_pair``) are not recorded in the loop:
    :meth:`add_ground_truth` computes them for every recorded step, whatever the plant.
    """

    def __init__(self, n_steps: int, n_obstacles: int, n_points: int):
        self._cols: dict[str, tuple[int, tuple[int, ...], type]] = {}  # key: offset, shape, dtype
        width = 0
        for key, shape, dtype in _columns(n_obstacles, n_points):
            self._cols[key] = (width, shape, dtype)
            width += int(np.prod(shape))
        self._rows = np.zeros((n_steps, width))
        self._stride = 8 * width  # [bytes] per row
        self._pack = struct.Struct(f"={width}d").pack_into
        self._points = n_points > 0
        self._in_contact = np.zeros(n_steps, bool)
        self._self_collision = np.zeros(n_steps, bool)
        self._truth: dict[str, np.ndarray] = {}
        self.n_obstacles = n_obstacles
        self.contacts: list[tuple[int, str, str]] = []
        self._self_pair_names: list[str] = []
        self.n = 0

    def record(self, state, obstacles, reference, out, compute_us: float) -> None:
        """Append one step (see the module docstring for what each argument fills)."""
        d0, d1, d2 = reference.rotation.tolist()
        row = [state.t, *state.q.tolist(), *state.qd.tolist(), *out.qd.tolist(),
               *reference.position.tolist(), *d0, *d1, *d2,
               *obstacles.position.ravel().tolist(), *obstacles.velocity.ravel().tolist(),
               *obstacles.visible.tolist()]
        d = out.diagnostics
        if self._points:
            cp = d.control_points
            row += cp.link.tolist()
            row += cp.position.ravel().tolist()
            row += cp.direction.ravel().tolist()
            row += cp.magnitude.tolist()
            row += cp.distance.tolist()
            row += cp.obstacle.tolist()
            row += cp.active.tolist()
        self._pack(self._rows, self.n * self._stride, *row, d.n_rows, d.n_rows_active,
                   *d.bounds_active.tolist(), d.status, d.iterations, compute_us)
        self.n += 1

    def record_events(self, events) -> None:
        """Attach the plant's events of the step just recorded."""
        k = self.n - 1
        if events.contacts:
            self._in_contact[k] = any(not o.startswith("panda_") for _, o in events.contacts)
            self.contacts.extend((k, link, other) for link, other in events.contacts)
        if events.self_collision:  # the buffer starts all False
            self._self_collision[k] = True

    def add_ground_truth(self, robot: RobotModel, query: DistanceQuery,
                         radius: list[float], self_distance: SelfDistance | None = None,
                         ) -> None:
        """Compute the EE pose, clearance and self-clearance columns of every recorded step.

        One tight pass after the episode over the recorded ``q`` and ``obs_pos``: the same
        calls the loop would make, but out of the control loop (whose cache misses made
        them about twice as slow there).

        Args:
            robot: a model for this pass (its ``Data`` is overwritten).
            query: a :class:`~oacfw.model.distance.DistanceQuery` on ``robot`` for N obstacles,
                with the base capsule.
            radius: obstacle radii [m], N floats.
            self_distance: the self-collision test on the same capsules; ``None`` leaves
                the ``self_*`` columns out.
        """
        self._truth = ground_truth(robot, query, self._block("q"), self._block("obs_pos"),
                                   radius, self_distance)
        if self_distance is not None:
            self._self_pair_names = list(self_distance.pair_names)

    def _block(self, key: str) -> np.ndarray:
        """View of column ``key`` of the recorded rows, shape (n, *shape), as float64."""
        j, shape, _ = self._cols[key]
        return self._rows[:self.n, j:j + int(np.prod(shape))].reshape((self.n, *shape))

    def columns(self) -> dict[str, np.ndarray]:
        """The recorded steps as named columns (new arrays, shapes of the module docstring),
        with the ground truth once :meth:`add_ground_truth` has run."""
        out = {}
        for key, (_, _, dtype) in self._cols.items():
            block = self._block(key)
            # a contiguous copy; exact since every value is a float64 or a small integer
            out[key] = block != 0.0 if dtype is bool else block.astype(dtype)
        out["in_contact"] = self._in_contact[:self.n].copy()
        out["self_collision"] = self._self_collision[:self.n].copy()
        out.update(self._truth)
        return out

    def arrays(self, obs_radius: np.ndarray, meta: dict[str, Any],
               plant_columns: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The recorded rows (truncated to the steps actually run) plus constants, plus the
        plant's own columns (``Plant.trace_columns``), every column as recorded (``meta``
        gets ``trace_version`` 1, the layout these are)."""
        out = self.columns()
        clash = set(plant_columns or ()) & {*out, "obs_radius", "meta", *_CONSTANTS}
        if clash:
            raise TraceError(f"plant trace columns {sorted(clash)} collide with the trace's")
        out.update(plant_columns or {})
        out["obs_radius"] = np.asarray(obs_radius, float)
        steps = [c[0] for c in self.contacts]
        out["contact_step"] = np.array(steps, np.int64)
        out["contact_link"] = np.array([c[1] for c in self.contacts], dtype="U64")
        out["contact_other"] = np.array([c[2] for c in self.contacts], dtype="U64")
        if "self_clearance" in self._truth:
            out["self_pair_names"] = np.array(self._self_pair_names, dtype="U64")
        out["meta"] = np.array(json.dumps({**meta, "trace_version": 1}))
        return out

    def stored(self, path: Path, obs_radius: np.ndarray, meta: dict[str, Any],
               plant_columns: dict[str, np.ndarray] | None = None,
               layout: Layout = "compact") -> tuple[Trace, dict[str, np.ndarray]]:
        """The trace as ``trace.npz`` at ``path`` in ``layout`` holds it (what re-scoring
        the file gives) and the NPZ arrays to write there (:func:`write_npz`), without
        writing.  Where the stored trace follows from the recorded columns
        (:func:`~oacfw.run.trace_storage.as_decoded`: ``compact``, whose lossy columns are only
        rounded to float32) it is built from them, else the encoded arrays are decoded."""
        arrays = self.arrays(obs_radius, meta, plant_columns)
        if layout == "full":
            return Trace(arrays), arrays
        stored = _encode_file(arrays, layout)
        same = as_decoded({k: v for k, v in arrays.items() if k != "meta"}, layout)
        if same is None:
            return Trace.from_stored(stored, str(path)), stored
        trace = Trace({**same[0], "meta": stored["meta"]})
        trace._dropped, trace._source = same[1], str(path)
        return trace, stored

    @staticmethod
    def bytes_needed(n_steps: int, n_obstacles: int, n_points: int) -> int:
        """Memory [bytes] the buffers of a run of ``n_steps`` take: the recorded rows, the
        ground-truth pass and the flags (before any copy made for writing)."""
        width = sum(int(np.prod(shape)) for _, shape, _ in _columns(n_obstacles, n_points))
        return n_steps * (8 * (width + 15 + 5 * n_obstacles) + 2)


#: zlib level of ``trace.npz``: on a 10 s DRDO Flacco compact trace, level 1 wrote in
#: 38 ms what ``np.savez_compressed`` (level 6) wrote in 77 ms, 1.01 MB instead of 0.95
#: (AMD EPYC, medians of 7)
ZLIB_LEVEL = 1


def save_npz(path: str | Path, arrays: dict[str, np.ndarray], level: int = ZLIB_LEVEL) -> None:
    """``np.savez_compressed(path, **arrays)`` at zlib ``level`` (no pickles): the same
    NPZ format, which :func:`numpy.load` reads whatever the level."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=level) as zf:
        for key, a in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """:func:`save_npz` to ``path`` atomically (:func:`oacfw.run.files.atomic_path`): a write
    that fails or is killed never leaves a torn file there."""
    with atomic_path(path) as tmp:
        save_npz(tmp, arrays)


def _encode_file(arrays: dict[str, np.ndarray], layout: Layout) -> dict[str, np.ndarray]:
    """The NPZ arrays of a ``trace_version`` 2 file from every column as recorded."""
    meta = json.loads(str(arrays["meta"]))
    cols = {k: v for k, v in arrays.items() if k != "meta"}
    enc = encode(cols, float(meta["dt"]), layout)
    meta.update(trace_version=TRACE_VERSION, layout=layout, columns=enc.columns)
    return {**enc.arrays, "meta": np.array(json.dumps(meta))}


class Trace:
    """Read access to a trace: ``trace.q``, ``trace["q"]``, ``trace.meta`` (dict).

    Columns of a derived group (:data:`oacfw.run.trace_storage.DERIVED_GROUPS`, e.g. the EE
    pose and the clearances of a ``compact`` file) are computed on first access.
    """

    def __init__(self, arrays: dict[str, np.ndarray]):
        self._a = dict(arrays)
        self.meta: dict[str, Any] = json.loads(str(self._a.get("meta", "{}")))
        self._pending: dict[str, Any] = {}
        self._dropped: list[str] = []
        self._source = "<memory>"

    @classmethod
    def from_stored(cls, arrays: dict[str, np.ndarray], source: str = "<memory>") -> Trace:
        """A trace from the arrays of an NPZ file of any readable version."""
        trace = cls(arrays)
        trace._source = source
        version = trace.meta.get("trace_version")
        if version not in READABLE_VERSIONS:
            raise TraceError(f"{source}: trace_version {version!r}, this oacfw reads "
                             f"{', '.join(map(str, READABLE_VERSIONS))}")
        if version == 2:
            trace._a, trace._pending, trace._dropped = decode(trace._a, trace.meta.get("columns", {}),
                                              float(trace.meta["dt"]))
        return trace

    @classmethod
    def load(cls, path: str | Path) -> Trace:
        path = Path(path)
        if not path.is_file():
            raise TraceError(f"no trace at {path}")
        if not zipfile.is_zipfile(path):
            with path.open("rb") as f:
                head = f.read(16)
            raise TraceError(f"cannot read trace {path}: not an .npz archive (first bytes "
                             f"{head!r}); the file is corrupt or not a trace")
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
        except Exception as exc:
            raise TraceError(f"cannot read trace {path}: {type(exc).__name__}: {exc}; the "
                             f"archive is corrupt or not a trace") from exc
        if "meta" not in arrays:
            raise TraceError(f"cannot read trace {path}: it has no 'meta' entry (arrays "
                             f"{sorted(arrays)}); not an oacfw trace")
        try:
            return cls.from_stored(arrays, str(path))
        except TraceError:
            raise
        except Exception as exc:  # a torn or hand-made archive: columns missing, bad meta
            raise TraceError(f"cannot read trace {path}: {type(exc).__name__}: {exc}") from exc

    def columns(self) -> dict[str, np.ndarray]:
        """Every column (derived ones computed) and ``meta`` in the ``full`` layout."""
        meta = {k: v for k, v in self.meta.items() if k not in ("layout", "columns")}
        out = {k: self[k] for k in self.keys() if k != "meta"}
        out["meta"] = np.array(json.dumps({**meta, "trace_version": 1}))
        return out

    def save(self, path: str | Path, layout: Layout = "compact") -> None:
        """Write this trace to ``path`` in ``layout`` (e.g. to make old runs lighter)."""
        arrays = self.columns()
        write_npz(path, arrays if layout == "full" else _encode_file(arrays, layout))

    def _derive(self, key: str) -> bool:
        for name, group in self._pending.items():
            if key in group.keys:
                try:
                    self._a.update(group.compute(self._a))
                except Exception as exc:
                    raise TraceError(f"{self._source}: cannot recompute {key!r} "
                                     f"({name}): {exc}") from exc
                del self._pending[name]
                return True
        return False

    def __getattr__(self, key: str) -> np.ndarray:
        if key.startswith("_"):
            raise AttributeError(key)
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._a and not self._derive(key):
            if key in self._dropped:
                raise TraceError(f"{self._source}: column {key!r} was not stored (layout "
                                 f"{self.meta.get('layout')!r}); its metrics are in "
                                 f"result.json")
            raise KeyError(key)
        return self._a[key]

    def __contains__(self, key: str) -> bool:
        return key in self._a or any(key in g.keys for g in self._pending.values())

    def keys(self):
        return [*self._a.keys(), *(k for g in self._pending.values() for k in g.keys)]

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return float(self.meta["dt"])

    def __len__(self) -> int:
        return int(self._a["t"].shape[0])


class RunData:
    """Everything a metric may read about one run.

    Attributes:
        trace: the run's trace.
        result: the run's :class:`~oacfw.run.results.RunResult` (``None`` while the runner is
            still scoring a fresh run).
        run_dir: where the run was written, if anywhere.  While the runner scores a fresh
            run its ``trace.npz`` is still being written there (in a thread, meanwhile):
            a metric reads the trace from ``trace``, never from the file.
    """

    def __init__(self, trace: Trace, result: RunResult | None = None,
                 run_dir: Path | None = None):
        self.trace, self.result, self.run_dir = trace, result, run_dir

    @functools.cached_property
    def robot(self) -> RobotModel:
        """A robot model for kinematic post-processing (created on first use)."""
        from oacfw.model.robot import RobotModel

        return RobotModel()

    @classmethod
    def load(cls, run_dir: str | Path) -> RunData:
        """Load ``result.json`` and ``trace.npz`` of a run directory."""
        from oacfw.run.results import RunResult

        run_dir = Path(run_dir)
        result = RunResult.load(run_dir / "result.json")
        return cls(Trace.load(run_dir / (result.trace_file or "trace.npz")), result, run_dir)
