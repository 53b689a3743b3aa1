"""Look at a finished run in PyBullet: ``oacfw-replay`` (GUI) and ``oacfw-animate`` (GIF).

Both read a run directory (``result.json`` + ``trace.npz``), put the Panda in the
recorded measured configurations and the obstacles at their recorded positions.  Nothing
is simulated: a replay shows exactly what the trace holds, whatever plant produced it.

* ``oacfw-replay RUN_DIR`` opens the PyBullet GUI and plays the run in real time
  (``--speed``, ``--fps``, ``--loop``), dropping steps rather than falling behind when the
  display is slow.  ``--direct`` replays headless instead and checks PyBullet's
  forward kinematics of every replayed configuration against the trace's ``ee_pos``
  (computed by Pinocchio on the same URDF): it prints the largest difference and exits
  with 1 if it exceeds ``--tol`` (1e-6 m).
* ``oacfw-animate RUN_DIR -o run.gif`` renders frames with PyBullet's TinyRenderer (CPU,
  needs no display) and writes an animated GIF with Pillow (a dependency of matplotlib,
  so no new package), or an MP4 if ``ffmpeg`` is on the PATH.  ``--fps`` sets both the
  sampling of the trace and the playback rate (``--speed`` > 1 plays faster than real
  time), ``--width/--height`` the resolution; the defaults (10 fps, 400x300) render a
  10 s run in about 100 frames, a few seconds on a small machine.

Point obstacles (radius 0) are drawn as spheres of ``--obstacle-radius`` (1 cm).  Frames
where the plant reported a contact show the obstacle in orange and name the links.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from oacfw._argtypes import number
from oacfw.errors import OacfwError
from oacfw.run.files import atomic_path


def _load(run_dir: str):
    from oacfw.trace import RunData

    path = Path(run_dir)
    if not path.is_dir():
        raise OacfwError(f"{run_dir} is not a run directory")
    try:
        return RunData.load(path)
    except FileNotFoundError as exc:
        raise OacfwError(f"{run_dir}: {exc}") from exc


def _contacts_by_step(trace) -> dict[int, list[str]]:
    out: dict[int, list[str]] = {}
    if "contact_step" not in trace:
        return out
    for k, a, b in zip(trace.contact_step.tolist(), trace.contact_link.tolist(),
                       trace.contact_other.tolist()):
        out.setdefault(int(k), []).append(f"{a}-{b}")
    return out


def _scene(trace, gui: bool, obstacle_radius: float, path_markers: int, floor: bool):
    """A PandaSim showing the run's robot, obstacles and reference path (no collisions)."""
    from oacfw_plugins.plants._pybullet_sim import PandaSim

    sim = PandaSim(gui=gui, self_collision=False, gravity=False, visuals=True)
    pb = sim.pb
    if floor:
        import pybullet_data

        pb.loadURDF(str(Path(pybullet_data.getDataPath()) / "plane.urdf"), (0, 0, -0.001),
                    physicsClientId=sim.cid)
    for r in np.atleast_1d(trace.obs_radius).tolist():
        sim.add_obstacle(max(float(r), obstacle_radius), collide=False)
    ref = trace.ee_pos_des
    if path_markers and len(ref) > 1:
        ks = np.linspace(0, len(ref) - 1, path_markers).round().astype(int)
        if gui:  # one call (GUI calls are slow); the TinyRenderer does not draw these
            pb.addUserDebugPoints(ref[ks].tolist(), [[0.1, 0.7, 0.2]] * len(ks), pointSize=4,
                                  physicsClientId=sim.cid)
        else:
            for k in ks:
                sim.add_marker(ref[k])
    return sim


def _pose(sim, trace, k: int, contact: bool) -> None:
    sim.show_configuration(trace.q[k])
    if trace.obs_pos.shape[1]:
        sim.move_obstacles(trace.obs_pos[k])
        color = (1.0, 0.55, 0.0, 1.0) if contact else (0.9, 0.1, 0.1, 1.0)
        if color != getattr(sim, "_obstacle_color", None):  # GUI calls are slow: only on change
            for body in sim.obstacle_ids:
                sim.pb.changeVisualShape(body, -1, rgbaColor=color, physicsClientId=sim.cid)
            sim._obstacle_color = color


# --- replay ---------------------------------------------------------------------------
def _gui_frames(n: int, dt: float, speed: float, fps: float):
    """Step indices to show in real time: the step due now, at most ``fps`` per second,
    skipping steps when showing one takes longer than the frame budget."""
    wall0 = time.perf_counter()
    last = -1
    while True:
        k = int((time.perf_counter() - wall0) * speed / dt)
        if k >= n:
            if last < n - 1:
                yield n - 1
            return
        if k > last:
            yield k
            last = k
        time.sleep(1.0 / fps)


def replay(run_dir: str, direct: bool = False, speed: float = 1.0, fps: float = 60.0,
           loop: bool = False, obstacle_radius: float = 0.01) -> float:
    """Replay a run; returns the largest |PyBullet FK - trace ee_pos| over the steps [m]
    (with ``direct``; 0 in the GUI).

    ``direct``: every step, headless.  Otherwise in the GUI in real time (x ``speed``),
    up to ``fps`` frames per second, until the end (or the window closes, with ``loop``).
    """
    data = _load(run_dir)
    tr = data.trace
    contacts = _contacts_by_step(tr)
    sim = _scene(tr, gui=not direct, obstacle_radius=obstacle_radius,
                 path_markers=0 if direct else 60, floor=False)
    worst = 0.0
    try:
        while True:
            frames = range(len(tr)) if direct else _gui_frames(len(tr), tr.dt, speed, fps)
            prev = -1
            for k in frames:
                if not direct and not sim.pb.isConnected(physicsClientId=sim.cid):
                    return worst  # the user closed the window
                hit = any(j in contacts for j in range(prev + 1, k + 1))
                prev = k
                _pose(sim, tr, k, hit)
                if direct:  # (each GUI call waits for a frame: no FK check there)
                    fk = sim.link_position("panda_hand_tcp")
                    worst = max(worst, float(np.linalg.norm(fk - tr.ee_pos[k])))
            if direct or not loop:
                break
    finally:
        sim.close()
    return worst


def replay_main(argv: Sequence[str] | None = None) -> int:
    """``oacfw-replay RUN_DIR``: play a finished run in the PyBullet GUI."""
    ap = argparse.ArgumentParser(
        prog="oacfw-replay", description="Replay a finished oacfw run in the PyBullet GUI.")
    ap.add_argument("run_dir", help="a run directory (holding result.json and trace.npz)")
    ap.add_argument("--speed", type=number(gt=0.0), default=1.0,
                    help="playback speed (1 = real time)")
    ap.add_argument("--fps", type=number(gt=0.0), default=60.0,
                    help="GUI frames per second (default 60)")
    ap.add_argument("--loop", action="store_true", help="play until the window is closed")
    ap.add_argument("--direct", action="store_true",
                    help="no GUI: replay headless and check PyBullet FK against the trace")
    ap.add_argument("--tol", type=number(ge=0.0), default=1e-6,
                    help="with --direct: largest allowed FK difference [m] (default 1e-6)")
    ap.add_argument("--obstacle-radius", type=number(ge=0.0), default=0.01,
                    help="drawn radius of point obstacles [m]")
    args = ap.parse_args(argv)
    try:
        worst = replay(args.run_dir, direct=args.direct, speed=args.speed,
                       fps=args.fps, loop=args.loop,
                       obstacle_radius=args.obstacle_radius)
    except OacfwError as exc:
        print(f"oacfw-replay: error: {exc}", file=sys.stderr)
        return 2
    if args.direct:
        print(f"max |EE(PyBullet FK) - trace ee_pos| = {worst:.3e} m")
    if args.direct and worst > args.tol:
        print(f"oacfw-replay: FK differs by more than --tol {args.tol:g} m", file=sys.stderr)
        return 1
    return 0


# --- animation ------------------------------------------------------------------------
def _label(img: np.ndarray, text: str, alert: str | None) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    draw.text((8, 6), text, fill=(20, 20, 20))
    if alert:
        draw.text((8, 20), alert, fill=(200, 40, 0))
    return np.asarray(im)


def render_frames(run_dir: str, fps: float = 10.0, speed: float = 1.0, width: int = 400,
                  height: int = 300, stride: int | None = None, yaw: float = 50.0,
                  pitch: float = -25.0, distance: float = 1.6,
                  target: Sequence[float] = (0.25, 0.0, 0.4), obstacle_radius: float = 0.01,
                  path_markers: int = 40, floor: bool = True,
                  label: bool = True) -> tuple[list[np.ndarray], float]:
    """Render a run's frames headless; returns (frames (H, W, 3) uint8, frame rate [Hz])."""
    data = _load(run_dir)
    tr = data.trace
    dt = tr.dt
    step = stride or max(1, int(round(speed / (fps * dt))))
    rate = speed / (step * dt) if stride else fps
    contacts = _contacts_by_step(tr)
    title = ""
    if data.result is not None:
        r = data.result
        title = f"{r.controller.name} / {r.scenario.name} / {r.plant.name}"
    sim = _scene(tr, gui=False, obstacle_radius=obstacle_radius, path_markers=path_markers,
                 floor=floor)
    frames = []
    try:
        view, proj = sim.camera(width, height, target=tuple(target), distance=distance,
                                yaw=yaw, pitch=pitch)
        ks = list(range(0, len(tr), step))
        if data.result is not None and data.result.termination and ks[-1] != len(tr) - 1:
            ks.append(len(tr) - 1)  # show the step that ended the run
        prev = -1
        for k in ks:
            # contacts anywhere since the previous frame, so short touches are not skipped
            hit = sorted({c for j in range(prev + 1, k + 1) for c in contacts.get(j, ())})
            prev = k
            touch = [c for c in hit if "obstacle:" in c]
            selfc = [c for c in hit if "obstacle:" not in c]
            _pose(sim, tr, k, bool(touch))
            img = sim.render(width, height, view, proj)
            if label:
                alerts = ([f"contact: {', '.join(touch[:3])}"] if touch else []) + (
                    [f"self-collision: {', '.join(selfc[:3])}"] if selfc else [])
                if k == len(tr) - 1 and data.result is not None and data.result.termination:
                    alerts.append(f"terminated: {data.result.termination.split(':')[0]}")
                img = _label(img, f"{title}   t = {tr.t[k]:5.2f} s", "; ".join(alerts) or None)
            frames.append(img)
    finally:
        sim.close()
    return frames, rate


def write_animation(frames: list[np.ndarray], rate: float, out: str | Path) -> Path:
    """Write frames as ``.gif`` (Pillow) or ``.mp4`` (ffmpeg on the PATH)."""
    out = Path(out)
    if not frames:
        raise OacfwError("no frames to write")
    suffix = out.suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
                  for f in frames]
        with atomic_path(out) as tmp:  # never a torn file (a kill, a concurrent render)
            images[0].save(tmp, save_all=True, append_images=images[1:],
                           duration=max(20, int(round(1000.0 / rate))), loop=0,
                           optimize=False)
    elif suffix == ".mp4":
        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg is None:
            raise OacfwError("writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
        h, w = frames[0].shape[:2]
        cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", f"{rate:g}", "-i", "-", "-pix_fmt", "yuv420p",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"]
        with atomic_path(out) as tmp:
            proc = subprocess.run([*cmd, str(tmp)], input=b"".join(f.tobytes() for f in frames),
                                  capture_output=True)
            if proc.returncode:
                raise OacfwError(f"ffmpeg failed: {proc.stderr.decode(errors='replace')[-500:]}")
    else:
        raise OacfwError(f"unknown animation format {out.suffix!r}: use .gif or .mp4")
    return out


def animate_main(argv: Sequence[str] | None = None) -> int:
    """``oacfw-animate RUN_DIR -o run.gif``: a headless animation of a finished run."""
    ap = argparse.ArgumentParser(
        prog="oacfw-animate",
        description="Render a finished oacfw run to an animated GIF (or MP4) without a display.")
    ap.add_argument("run_dir", help="a run directory (holding result.json and trace.npz)")
    ap.add_argument("-o", "--output", default=None, help="output .gif or .mp4 "
                    "(default RUN_DIR/run.gif)")
    ap.add_argument("--fps", type=number(gt=0.0), default=10.0,
                    help="frames per second (default 10)")
    ap.add_argument("--speed", type=number(gt=0.0), default=1.0,
                    help="simulated seconds per second of animation (default 1)")
    ap.add_argument("--stride", type=number(int, ge=1), default=None,
                    help="render every N-th step (overrides the sampling from --fps/--speed)")
    ap.add_argument("--width", type=number(int, ge=16), default=400)
    ap.add_argument("--height", type=number(int, ge=16), default=300)
    ap.add_argument("--yaw", type=number(), default=50.0, help="camera yaw [deg]")
    ap.add_argument("--pitch", type=number(), default=-25.0, help="camera pitch [deg]")
    ap.add_argument("--distance", type=number(gt=0.0), default=1.6, help="camera distance [m]")
    ap.add_argument("--target", type=number(), nargs=3, default=(0.25, 0.0, 0.4),
                    metavar=("X", "Y", "Z"), help="camera target [m]")
    ap.add_argument("--obstacle-radius", type=number(ge=0.0), default=0.01,
                    help="drawn radius of point obstacles [m]")
    ap.add_argument("--no-path", action="store_true", help="do not draw the EE reference path")
    ap.add_argument("--no-floor", action="store_true", help="do not draw the floor")
    ap.add_argument("--no-label", action="store_true", help="no time/contact text")
    args = ap.parse_args(argv)
    out = args.output or str(Path(args.run_dir) / "run.gif")
    t0 = time.perf_counter()
    try:
        frames, rate = render_frames(
            args.run_dir, fps=args.fps, speed=args.speed, width=args.width,
            height=args.height, stride=args.stride, yaw=args.yaw, pitch=args.pitch,
            distance=args.distance, target=args.target, obstacle_radius=args.obstacle_radius,
            path_markers=0 if args.no_path else 40, floor=not args.no_floor,
            label=not args.no_label)
        path = write_animation(frames, rate, out)
    except OacfwError as exc:
        print(f"oacfw-animate: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({len(frames)} frames, {args.width}x{args.height}, "
          f"{rate:.3g} fps) in {time.perf_counter() - t0:.1f} s")
    return 0
