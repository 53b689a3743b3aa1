"""The per-step trace of a run: recorded in preallocated arrays, saved as one NPZ file.

``np.load("trace.npz")`` opens it (no pickle).  Columns (T steps, N obstacles, K control
points; each row is the state at the start of a control period and what was done in it):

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
cp_link            (T, K)       control points: body joint index (-1 = unused slot)
cp_pos, cp_dir     (T, K, 3)    position [m]; unit direction pointing away from obstacle
cp_mag, cp_dist    (T, K)       virtual-constraint speed [m/s]; distance [m]
cp_obs, cp_active  (T, K)       obstacle index; whether the constraint acted
n_rows             (T,)         QP inequality rows; ``n_rows_active`` rows at their bound
bounds_active      (T, 7)       binding joint-velocity bounds
status, iterations (T,)         :class:`oacfw.types.SolveStatus` code; solver iterations
in_contact         (T,)         plant reported a robot-obstacle contact
self_collision     (T,)         plant reported a self-collision
compute_us         (T,)         controller step wall time [us] (the only column that is
                                not deterministic)
contact_step, contact_link, contact_other   (C,)  every contact pair the plant reported
meta               ()           JSON string: dt, names, trace_version
=================  ===========  =========================================================
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from oacfw.errors import TraceError

if TYPE_CHECKING:
    from oacfw.results import RunResult
    from oacfw.robot import RobotModel

TRACE_VERSION = 1
DETERMINISTIC_EXCLUDE = ("compute_us",)


class TraceRecorder:
    """Preallocated trace buffers for ``n_steps`` steps."""

    def __init__(self, n_steps: int, n_obstacles: int, n_points: int):
        T, N, K = n_steps, n_obstacles, n_points
        z = np.zeros
        self.a: dict[str, np.ndarray] = {
            "t": z(T), "q": z((T, 7)), "qd": z((T, 7)), "qd_cmd": z((T, 7)),
            "ee_pos": z((T, 3)), "ee_pos_des": z((T, 3)),
            "ee_rot": z((T, 3, 3)), "ee_rot_des": z((T, 3, 3)),
            "obs_pos": z((T, N, 3)), "obs_vel": z((T, N, 3)), "obs_visible": z((T, N), bool),
            "clearance": z((T, N)), "closest_link": z((T, N), np.int64),
            "closest_point": z((T, N, 3)),
            "cp_link": z((T, K), np.int64), "cp_pos": z((T, K, 3)), "cp_dir": z((T, K, 3)),
            "cp_mag": z((T, K)), "cp_dist": z((T, K)), "cp_obs": z((T, K), np.int64),
            "cp_active": z((T, K), bool),
            "n_rows": z(T, np.int64), "n_rows_active": z(T, np.int64),
            "bounds_active": z((T, 7), bool), "status": z(T, np.int64),
            "iterations": z(T, np.int64), "in_contact": z(T, bool),
            "self_collision": z(T, bool), "compute_us": z(T),
        }
        self.contacts: list[tuple[int, str, str]] = []
        self.n = 0

    def record(self, state, obstacles, reference, out, robot, closest, compute_us: float) -> None:
        """Append one step (see the module docstring for what each argument fills)."""
        a, k = self.a, self.n
        a["t"][k] = state.t
        a["q"][k] = state.q
        a["qd"][k] = state.qd
        a["qd_cmd"][k] = out.qd
        a["ee_pos"][k] = robot.ee_position()
        a["ee_rot"][k] = robot.ee_rotation()
        a["ee_pos_des"][k] = reference.position
        a["ee_rot_des"][k] = reference.rotation
        if obstacles.count:
            a["obs_pos"][k] = obstacles.position
            a["obs_vel"][k] = obstacles.velocity
            a["obs_visible"][k] = obstacles.visible
            a["clearance"][k] = closest.distance
            a["closest_link"][k] = closest.link
            a["closest_point"][k] = closest.point
        d = out.diagnostics
        cp = d.control_points
        if cp.size:
            a["cp_link"][k] = cp.link
            a["cp_pos"][k] = cp.position
            a["cp_dir"][k] = cp.direction
            a["cp_mag"][k] = cp.magnitude
            a["cp_dist"][k] = cp.distance
            a["cp_obs"][k] = cp.obstacle
            a["cp_active"][k] = cp.active
        a["n_rows"][k] = d.n_rows
        a["n_rows_active"][k] = d.n_rows_active
        a["bounds_active"][k] = d.bounds_active
        a["status"][k] = d.status
        a["iterations"][k] = d.iterations
        a["compute_us"][k] = compute_us
        self.n = k + 1

    def record_events(self, events) -> None:
        """Attach the plant's events of the step just recorded."""
        k = self.n - 1
        if events.contacts:
            self.a["in_contact"][k] = any(not o.startswith("panda_") for _, o in events.contacts)
            self.contacts.extend((k, link, other) for link, other in events.contacts)
        self.a["self_collision"][k] = events.self_collision

    def arrays(self, obs_radius: np.ndarray, meta: dict[str, Any]) -> dict[str, np.ndarray]:
        """The recorded rows (truncated to the steps actually run) plus constants."""
        out = {key: v[: self.n] for key, v in self.a.items()}
        out["obs_radius"] = np.asarray(obs_radius, float)
        steps = [c[0] for c in self.contacts]
        out["contact_step"] = np.array(steps, np.int64)
        out["contact_link"] = np.array([c[1] for c in self.contacts], dtype="U64")
        out["contact_other"] = np.array([c[2] for c in self.contacts], dtype="U64")
        out["meta"] = np.array(json.dumps({**meta, "trace_version": TRACE_VERSION}))
        return out

    def save(self, path: Path, obs_radius: np.ndarray, meta: dict[str, Any]) -> Trace:
        arrays = self.arrays(obs_radius, meta)
        np.savez_compressed(path, **arrays)
        return Trace(arrays)


class Trace:
    """Read access to a trace: ``trace.q``, ``trace["q"]``, ``trace.meta`` (dict)."""

    def __init__(self, arrays: dict[str, np.ndarray]):
        self._a = dict(arrays)
        self.meta: dict[str, Any] = json.loads(str(self._a.get("meta", "{}")))

    @classmethod
    def load(cls, path: str | Path) -> Trace:
        path = Path(path)
        if not path.is_file():
            raise TraceError(f"no trace at {path}")
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
        except Exception as exc:
            raise TraceError(f"cannot read trace {path}: {exc}") from exc
        trace = cls(arrays)
        version = trace.meta.get("trace_version")
        if version != TRACE_VERSION:
            raise TraceError(f"{path}: trace_version {version!r}, this oacfw reads {TRACE_VERSION}")
        return trace

    def __getattr__(self, key: str) -> np.ndarray:
        try:
            return self._a[key]
        except KeyError:
            raise AttributeError(key) from None

    def __getitem__(self, key: str) -> np.ndarray:
        return self._a[key]

    def __contains__(self, key: str) -> bool:
        return key in self._a

    def keys(self):
        return self._a.keys()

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
        result: the run's :class:`~oacfw.results.RunResult` (``None`` while the runner is
            still scoring a fresh run).
        run_dir: where the run was written, if anywhere.
    """

    def __init__(self, trace: Trace, result: RunResult | None = None,
                 run_dir: Path | None = None):
        self.trace, self.result, self.run_dir = trace, result, run_dir

    @functools.cached_property
    def robot(self) -> RobotModel:
        """A robot model for kinematic post-processing (created on first use)."""
        from oacfw.robot import RobotModel

        return RobotModel()

    @classmethod
    def load(cls, run_dir: str | Path) -> RunData:
        """Load ``result.json`` and ``trace.npz`` of a run directory."""
        from oacfw.results import RunResult

        run_dir = Path(run_dir)
        result = RunResult.load(run_dir / "result.json")
        return cls(Trace.load(run_dir / (result.trace_file or "trace.npz")), result, run_dir)
