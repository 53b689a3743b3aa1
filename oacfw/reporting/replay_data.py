"""What the web replay of a run shows, from its ``trace.npz`` and ``result.json``.

Two rates: the 3-D scene is sampled at the display rate (:data:`DISPLAY_FPS` frames per
second of the run, the last step always included), the plots and the collision marks are
computed from every recorded step (a collision of one step is never lost between frames).
Columns a trace layout left out (``light`` keeps no control points, say) leave their layer
out of the page, never the page.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oacfw.errors import OacfwError
from oacfw.results import RunResult
from oacfw.trace import RunData, Trace

#: The file name of a run's replay page, in its run directory.
REPLAY_FILE = "replay.html"
#: Frames per second of run time in the 3-D scene.
DISPLAY_FPS = 30.0


@dataclass(frozen=True)
class Interval:
    """A run of consecutive steps with a property, [t0, t1] [s] (t1 = the last step's end)."""

    t0: float
    t1: float


@dataclass(frozen=True)
class Series:
    """The per-step curves under the scene (every recorded step).

    Attributes:
        t: time (T,) [s].
        clearance: smallest robot-obstacle clearance (T,) [m] (NaN without obstacles).
        ee_error: |EE position - its reference| (T,) [m].
        vel_ratio, acc_ratio, jerk_ratio: commanded velocity, acceleration and jerk of the
            worst joint over libfranka's limit (T,) [1], from the commanded velocities as
            the robot would receive them (``oacfw_plugins.metrics._commanded``).
    """

    t: np.ndarray
    clearance: np.ndarray
    ee_error: np.ndarray
    vel_ratio: np.ndarray
    acc_ratio: np.ndarray
    jerk_ratio: np.ndarray


@dataclass(frozen=True)
class Frames:
    """The scene at the display rate (F frames, N obstacles, K control-point slots).

    Attributes:
        step: trace step of each frame (F,).
        t: time (F,) [s].
        q: joint positions (F, 7) [rad].
        obs_pos: obstacle centres (F, N, 3) [m]; obs_visible (F, N): seen by the controller.
        closest_obstacle: obstacle of the closest robot-obstacle pair (F,) (-1: none).
        closest_robot, closest_obstacle_point: its two surface points (F, 3) [m].
        closest_clearance: its signed clearance (F,) [m].
        closest_link: joint index of the robot body of that pair (F,) (-1: none).
        self_pair: the closest self-collision pair of bodies (F,) (names in
            :attr:`ReplayData.self_pair_names`), -1 without the column.
        self_clearance: its signed distance (F,) [m] (NaN without the column).
        cp_pos, cp_dir: control points and their repulsion direction (F, K, 3) [m], [1];
            ``None`` when the trace has no control points.
        cp_mag: virtual-constraint speed (F, K) [m/s]; cp_used, cp_active (F, K) bool.
    """

    step: np.ndarray
    t: np.ndarray
    q: np.ndarray
    obs_pos: np.ndarray
    obs_visible: np.ndarray
    closest_obstacle: np.ndarray
    closest_robot: np.ndarray
    closest_obstacle_point: np.ndarray
    closest_clearance: np.ndarray
    closest_link: np.ndarray
    self_pair: np.ndarray
    self_clearance: np.ndarray
    cp_pos: np.ndarray | None = None
    cp_dir: np.ndarray | None = None
    cp_mag: np.ndarray | None = None
    cp_used: np.ndarray | None = None
    cp_active: np.ndarray | None = None


@dataclass(frozen=True)
class ReplayData:
    """Everything one replay page shows (see the module docstring)."""

    result: RunResult
    frames: Frames
    series: Series
    obs_radius: np.ndarray  # (N,) [m]
    ee_path: np.ndarray  # (F, 3) [m], at the frames
    ref_path: np.ndarray  # (F, 3) [m]
    collisions: list[Interval] = field(default_factory=list)
    self_collisions: list[Interval] = field(default_factory=list)
    self_pair_names: list[str] = field(default_factory=list)
    dt: float = 0.001


def frame_steps(t: np.ndarray, fps: float = DISPLAY_FPS) -> np.ndarray:
    """Indices of the steps shown at ``fps`` frames per second of run time (sorted,
    unique, first and last step included), for step times ``t`` (T,) [s]."""
    if fps <= 0:
        raise OacfwError(f"replay frame rate fps={fps!r} is invalid: expected a rate > 0 "
                         "frames per second")
    if len(t) == 0:
        return np.zeros(0, np.int64)
    want = np.arange(t[0], t[-1], 1.0 / fps)
    idx = np.searchsorted(t, want).clip(0, len(t) - 1)
    return np.unique(np.append(idx, len(t) - 1)).astype(np.int64)


def intervals(t: np.ndarray, flag: np.ndarray, dt: float) -> list[Interval]:
    """The maximal runs of consecutive steps where ``flag`` (T,) holds, as time intervals."""
    f = np.asarray(flag, bool)
    if not f.any():
        return []
    edges = np.diff(np.concatenate([[0], f.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [Interval(float(t[a]), float(t[b] + dt)) for a, b in zip(starts, ends)]


def _series(trace: Trace, robot) -> Series:
    from oacfw_plugins.metrics._commanded import check_commands

    clear = trace.clearance
    cmin = clear.min(axis=1) if clear.shape[1] else np.full(len(trace), np.nan)
    chk = check_commands(trace.qd_cmd, trace.q, trace.dt, robot.qd_max, robot.q_lower,
                         robot.q_upper)
    return Series(
        t=trace.t, clearance=cmin,
        ee_error=np.linalg.norm(trace.ee_pos - trace.ee_pos_des, axis=1),
        vel_ratio=(np.abs(trace.qd_cmd) / robot.qd_max).max(axis=1),
        acc_ratio=(np.abs(chk.acc) / robot.qdd_max).max(axis=1),
        jerk_ratio=(np.abs(chk.jerk) / robot.jerk_max).max(axis=1))


def _closest(trace: Trace, steps: np.ndarray, radius: np.ndarray):
    """The closest robot-obstacle pair at each frame: obstacle, both surface points, and
    the signed clearance (the obstacle's point is on its sphere towards the robot's)."""
    F = len(steps)
    clear = trace.clearance[steps]  # (F, N)
    if clear.shape[1] == 0:
        nan3 = np.full((F, 3), np.nan)
        return np.full(F, -1), nan3, nan3.copy(), np.full(F, np.nan)
    i = clear.argmin(axis=1)
    rows = np.arange(F)
    robot_pt = trace.closest_point[steps][rows, i]
    centre = trace.obs_pos[steps][rows, i]
    d = robot_pt - centre
    n = np.linalg.norm(d, axis=1, keepdims=True)
    unit = np.divide(d, n, out=np.zeros_like(d), where=n > 0)
    return i, robot_pt, centre + radius[i][:, None] * unit, clear[rows, i]


def load_replay(run_dir: str | Path, fps: float = DISPLAY_FPS) -> ReplayData:
    """The replay of the run in ``run_dir`` (its ``result.json`` and trace).

    Raises:
        OacfwError: the run has no trace (``save_trace=false``) or an empty one.
    """
    run_dir = Path(run_dir)
    result = RunResult.load(run_dir / "result.json")
    trace_path = run_dir / (result.trace_file or "trace.npz")
    if not trace_path.is_file():
        raise OacfwError(f"{run_dir}: no trace ({trace_path.name}); a replay is drawn from "
                         "the trace: re-run with save_trace=true")
    run = RunData(Trace.load(trace_path), result, run_dir)
    trace = run.trace
    if len(trace) == 0:
        raise OacfwError(f"{trace_path}: the trace holds no step ({result.status} run): "
                         "nothing to replay")
    steps = frame_steps(trace.t, fps)
    radius = np.asarray(trace.obs_radius, float)
    ci, c_rob, c_obs, c_clear = _closest(trace, steps, radius)
    has_self = "self_clearance" in trace
    frames_kw = {}
    if "cp_pos" in trace and trace.cp_pos.shape[1]:
        frames_kw = dict(cp_pos=trace.cp_pos[steps], cp_dir=trace.cp_dir[steps],
                         cp_mag=trace.cp_mag[steps], cp_used=trace.cp_link[steps] >= 0,
                         cp_active=trace.cp_active[steps])
    frames = Frames(
        step=steps, t=trace.t[steps], q=trace.q[steps], obs_pos=trace.obs_pos[steps],
        obs_visible=trace.obs_visible[steps], closest_obstacle=ci, closest_robot=c_rob,
        closest_obstacle_point=c_obs, closest_clearance=c_clear,
        closest_link=trace.closest_link[steps][np.arange(len(steps)), ci] if ci.min() >= 0
        else np.full(len(steps), -1),
        self_pair=trace.self_pair[steps] if has_self else np.full(len(steps), -1),
        self_clearance=trace.self_clearance[steps] if has_self
        else np.full(len(steps), np.nan), **frames_kw)
    series = _series(trace, run.robot)
    hit = trace.in_contact | (np.nan_to_num(series.clearance, nan=1.0) < 0.0)
    # as the safety metric counts them: ``collision_steps`` (any clearance < 0 or a contact
    # the plant reported), ``self_collision_steps`` (the ground truth, else the plant's)
    self_hit = trace.self_clearance < 0.0 if has_self else trace.self_collision
    return ReplayData(
        result=result, frames=frames, series=series, obs_radius=radius,
        ee_path=trace.ee_pos[steps], ref_path=trace.ee_pos_des[steps],
        collisions=intervals(trace.t, hit, trace.dt),
        self_collisions=intervals(trace.t, self_hit, trace.dt),
        self_pair_names=[str(s) for s in trace.self_pair_names] if "self_pair_names" in trace
        else [], dt=trace.dt)
