"""A run's web replay: one self-contained HTML page, ``replay.html`` in the run directory.

``oacfw-view RUN [--open]`` writes it (``view=true`` on a sweep writes one for every run,
:mod:`oacfw.reporting.callback`; the leaderboard links each run to it).  The page holds
everything it draws and opens offline from a file: the Panda's visual meshes
(:mod:`oacfw.reporting.replay_meshes`), the obstacles with their radii, the reference and
EE paths, the control points with their repulsive vectors, the closest robot-obstacle
pair with its clearance, at the display rate (:mod:`oacfw.reporting.replay_data`); a time
slider and play/pause; the clearance, EE error and commanded-limit-ratio plots of every
step under it with a cursor (:mod:`oacfw.reporting.replay_plots`); collisions and
self-collisions marked on the timeline.

The 3-D view is MeshCat's browser viewer (three.js, the viewer of Pinocchio's
``MeshcatVisualizer``), vendored as its 850 kB JavaScript bundle
(``assets/meshcat/``, MIT): a classic script, so it runs inlined from ``file://`` with no
module loader or server, and its scene tree (paths, per-node transforms, a panel to toggle
each layer) is what a replay drives frame by frame.  The page's own script is
``assets/replay.js``.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import sys
import webbrowser
from importlib import resources
from pathlib import Path

import numpy as np

from oacfw._argtypes import number
from oacfw.errors import OacfwError
from oacfw.reporting.replay_data import DISPLAY_FPS, REPLAY_FILE, ReplayData, load_replay
from oacfw.reporting.replay_meshes import body_poses, panda_meshes
from oacfw.reporting.replay_plots import COLLISION, SELF_COLLISION, plot_series

#: Length of a repulsive vector per speed of its virtual constraint [s]: 1 m/s -> 0.25 m.
ARROW_S = 0.25
#: Obstacles smaller than this are drawn with this radius [m] (DRDO's is a point).
MIN_DRAWN_RADIUS = 0.01


def _b64(a: np.ndarray, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).astype(
        np.dtype(dtype).newbyteorder("<"), copy=False).tobytes()).decode("ascii")


def _asset(name: str) -> str:
    return (resources.files("oacfw.reporting") / "assets" / name).read_text(encoding="utf-8")


def page_title(data: ReplayData) -> str:
    """``flacco on drdo-v1 (kinematic, seed 0)``."""
    r = data.result
    return (f"{r.controller.name} on {r.scenario_id or r.scenario.name} ({r.plant.name}, "
            f"seed {r.seed})")


def page_data(data: ReplayData, fps: float) -> dict:
    """The JSON the page's script reads (see ``assets/replay.js``)."""
    fr = data.frames
    meshes = panda_meshes()
    poses = body_poses(meshes, fr.q)[:, :, :3, :]  # (F, M, 3, 4)
    plot = plot_series(data)
    r = data.result
    cp = None
    if fr.cp_pos is not None:
        cp = {"k": int(fr.cp_pos.shape[1]), "pos": _b64(fr.cp_pos, np.float32),
              "dir": _b64(fr.cp_dir, np.float32), "mag": _b64(fr.cp_mag, np.float32),
              "used": _b64(fr.cp_used, np.uint8), "active": _b64(fr.cp_active, np.uint8)}
    centre = np.nanmean(data.ee_path, axis=0) if len(data.ee_path) else np.zeros(3)
    return {
        "title": page_title(data),
        "status": r.status + (f" ({r.termination})" if r.termination else ""),
        "fps": fps, "n_frames": int(len(fr.t)), "t": _b64(fr.t, np.float32),
        "t_end": float(data.series.t[-1] + data.dt),
        "view": {"target": [0.25, 0.0, 0.45 * float(centre[2]) + 0.2],
                 "offset": [0.8, 0.6, 0.25]},
        "meshes": [{"name": m.name, "color": list(m.color[:3]),
                    "vertices": _b64(m.vertices, np.float32),
                    "triangles": _b64(m.triangles, np.uint32)} for m in meshes],
        "poses": _b64(poses, np.float32),
        "obstacles": {"radius": [float(x) for x in data.obs_radius],
                      "min_drawn_radius": MIN_DRAWN_RADIUS,
                      "pos": _b64(fr.obs_pos, np.float32),
                      "visible": _b64(fr.obs_visible, np.uint8)},
        "ee_path": _b64(data.ee_path, np.float32), "ref_path": _b64(data.ref_path, np.float32),
        "closest": {"obstacle": _b64(fr.closest_obstacle, np.int32),
                    "link": _b64(fr.closest_link, np.int32),
                    "robot": _b64(np.nan_to_num(fr.closest_robot), np.float32),
                    "obstacle_point": _b64(np.nan_to_num(fr.closest_obstacle_point),
                                           np.float32),
                    "clearance": _b64(fr.closest_clearance, np.float32)},
        "self": {"pair": _b64(fr.self_pair, np.int32),
                 "clearance": _b64(fr.self_clearance, np.float32),
                 "names": data.self_pair_names},
        "control_points": cp, "arrow_s": ARROW_S,
        "collisions": [[iv.t0, iv.t1] for iv in data.collisions],
        "self_collisions": [[iv.t0, iv.t1] for iv in data.self_collisions],
        "plot": {"src": "data:image/png;base64," + base64.b64encode(plot.png).decode("ascii"),
                 "x0": plot.x0, "x1": plot.x1, "t0": plot.t0, "t1": plot.t1},
    }


def _headline(data: ReplayData) -> str:
    m, r = data.result.metrics, data.result

    def val(key: str, unit: str, scale: float = 1.0, digits: int = 4) -> str:
        v = m.get(key)
        return f"{v * scale:.{digits}g} {unit}" if v is not None and np.isfinite(v) else "n/a"

    parts = [f"status <b>{html.escape(r.status)}</b>",
             f"collision steps {val('collision_steps', '', digits=6)}",
             f"self-collision steps {val('self_collision_steps', '', digits=6)}",
             f"min clearance {val('min_clearance', 'm')}",
             f"EE error RMS {val('ee_error_rms', 'mm', 1e3)}"]
    if r.error:
        parts.append(f"error: {html.escape(r.error.type)}: {html.escape(r.error.message)}")
    return " · ".join(parts)


def replay_html(data: ReplayData, fps: float = DISPLAY_FPS) -> str:
    """The replay page of ``data`` (one string, everything inlined)."""
    payload = json.dumps(page_data(data, fps), separators=(",", ":"), allow_nan=False
                         ).replace("</", "<\\/")
    title = html.escape(page_title(data))
    legend = (f"<span style='color:{COLLISION}'>&#9632; collision</span> "
              f"<span style='color:{SELF_COLLISION}'>&#9632; self-collision</span> · "
              f"orange arrows: repulsive vectors of the active control points "
              f"({ARROW_S:g} m per m/s), grey: inactive · dashed: reference path, blue: EE "
              f"path · obstacles under {MIN_DRAWN_RADIUS * 100:g} cm drawn at "
              f"{MIN_DRAWN_RADIUS * 100:g} cm")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title} - oacfw replay</title>
<style>{_asset("replay.css")}</style></head>
<body>
<div id="top"><h1>{title}</h1><div id="headline">{_headline(data)}</div>
<pre id="info"></pre></div>
<div id="scene-wrap"><div id="scene"></div></div>
<div id="controls"><button id="play" type="button">play</button>
<select id="speed" aria-label="speed"><option value="0.25">0.25x</option>
<option value="0.5">0.5x</option><option value="1" selected>1x</option>
<option value="2">2x</option></select>
<div id="track"><div id="marks"></div>
<input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="time"></div>
<span id="tlabel"></span></div>
<div id="legend">{legend}</div>
<div id="plot-wrap"><img id="plot" alt="clearance, EE error and commanded-limit ratios"
src="" width="100%"><div id="cursor"></div></div>
<script>{_asset("meshcat/main.min.js")}</script>
<script type="application/json" id="replay-data">{payload}</script>
<script>document.getElementById("plot").src = JSON.parse(
document.getElementById("replay-data").textContent).plot.src;</script>
<script>{_asset("replay.js")}</script>
</body></html>
"""


def write_replay(run_dir: str | Path, out: str | Path | None = None,
                 fps: float = DISPLAY_FPS) -> Path:
    """Write the replay page of the run in ``run_dir`` (to ``run_dir/replay.html`` unless
    ``out``); returns its path.

    Raises:
        OacfwError: no such run, or it has no trace.
    """
    from oacfw.run.files import write_text_atomic

    run_dir = Path(run_dir)
    if not (run_dir / "result.json").is_file():
        raise OacfwError(f"{run_dir}: not a run directory (no result.json)")
    page = replay_html(load_replay(run_dir, fps), fps)
    path = Path(out) if out is not None else run_dir / REPLAY_FILE
    write_text_atomic(path, page)
    return path


def main(argv: list[str] | None = None) -> int:
    """``oacfw-view RUN... [--open] [--fps F] [-o FILE]``."""
    ap = argparse.ArgumentParser(prog="oacfw-view", description=(
        "Write a run's web replay (one offline HTML file, replay.html in the run "
        "directory): the Panda, obstacles, paths, control points and their repulsive "
        "vectors, the closest pair, a time slider and synchronised plots."),
        epilog="exit codes: 0 every page written; 1 a run's files could not be read (the "
        "error names the file; the other runs' pages are written); 2 a usage error or a "
        "path that is not a run directory")
    ap.add_argument("runs", nargs="+", type=Path, help="run directories")
    ap.add_argument("--open", action="store_true", help="open the page in a browser")
    ap.add_argument("--fps", type=number(gt=0.0), default=DISPLAY_FPS,
                    help=f"frames per second of run time (default {DISPLAY_FPS:g})")
    ap.add_argument("-o", "--output", type=Path, default=None,
                    help="where to write the page (one run only; default RUN/replay.html)")
    args = ap.parse_args(argv)
    if args.output is not None and len(args.runs) > 1:
        ap.error("-o/--output names one file: give one run")
    code = 0
    for run in args.runs:
        if not (run / "result.json").is_file():  # as oacfw show and oacfw-replay: a usage error
            print(f"oacfw-view: error: {run} is not a run directory (no result.json)",
                  file=sys.stderr)
            code = 2
            continue
        try:
            path = write_replay(run, args.output, args.fps)
        except OacfwError as exc:
            print(f"oacfw-view: error: {exc}", file=sys.stderr)
            code = max(code, 1)
            continue
        print(f"{run} -> {path} ({path.stat().st_size / 1e6:.2f} MB)")
        if args.open:
            webbrowser.open(path.resolve().as_uri())
    return code


if __name__ == "__main__":
    raise SystemExit(main())
