"""The numbers of docs/fidelity.md, items 1-3 (controllers): each paper scenario under each
reading, switched by the controllers' Params.

Usage (from the repository root)::

    python tools/fidelity_controllers.py [--pybullet] [--write docs/fidelity.md]

Prints four markdown tables (kinematic plant; ``--pybullet`` adds Escobedo SRDO on the
PyBullet plant to item 3); ``--write`` replaces the blocks between
``<!-- fidelity-controllers:itemN -->`` and ``<!-- /fidelity-controllers:itemN -->`` in the
given file with them.  Runs go to a temporary directory.
"""

from __future__ import annotations

import argparse
import io
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np

from oacfw.runner import run
from oacfw.trace import Trace

METRICS = ["safety", "manipulability", "jerk", "projection", "virtual_constraints", "score"]


def _go(tmp: Path, controller: str, scenario: str, plant: str = "kinematic", **params):
    out = tmp / f"{len(list(tmp.iterdir()))}"
    r = run({"controller": {"name": controller, "params": params}, "scenario": {"name": scenario},
             "plant": {"name": plant}, "metrics": METRICS}, out_dir=out)
    return r, Trace.load(out / "trace.npz")


def _row(*cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def item1(tmp: Path) -> None:
    print("Item 1 -- Flacco, DRDO: link surfaces vs control points\n")
    print(_row("control points", "eq. 9", "min capsule clearance [m]", "time in collision [s]",
               "links hit", "min obstacle-to-static-point [m]", "min obstacle-to-EE [m]",
               "EE error RMS [m]"))
    print(_row(*["---"] * 8))
    for cps in ("paper", "authors"):
        for eq9 in ("transpose", "pinv"):
            r, tr = _go(tmp, "flacco", "drdo", control_points=cps, eq9=eq9)
            m, K = r.metrics, tr.cp_dist.shape[1] - 1
            hit = sorted(set(tr.closest_link[tr.clearance[:, 0] < 0, 0].tolist()))
            print(_row(cps, eq9, f"{m['min_clearance']:.3f}", f"{m['collision_time']:.2f}",
                       ", ".join(map(str, hit)), f"{np.nanmin(tr.cp_dist[:, :K]):.3f}",
                       f"{np.nanmin(tr.cp_dist[:, K]):.3f}", f"{m['ee_error_rms']:.3f}"))
    print()


def item2(tmp: Path) -> None:
    print("Item 2 -- Escobedo, DRDO: which distance eq. 17 uses\n")
    print(_row("eq. 17 law", "d_lowest from", "EE speed 4-10 s min / mean [m/s]",
               "min EE-obstacle [m]", "min eq. 17 factor", "min capsule clearance [m]",
               "jerk RMS [rad/s^3]", "EE error RMS [m]"))
    print(_row(*["---"] * 8))
    for law, frm in (("paper", "ee"), ("paper", "closest_point"), ("authors", "ee")):
        r, tr = _go(tmp, "escobedo", "drdo", ee_scale_law=law, ee_scale_distance=frm)
        m = r.metrics
        v = np.linalg.norm(np.gradient(tr.ee_pos, tr.t, axis=0), axis=1)[tr.t >= 4.0]
        d_ee = np.linalg.norm(tr.ee_pos - tr.obs_pos[:, 0], axis=1) - tr.obs_radius[0]
        d_low = d_ee if frm == "ee" else np.nanmin(tr.cp_dist, axis=1)
        if law == "paper":
            factor = min(1.0, float(np.clip(np.nanmin(d_low), 0, None)) / 0.5)
        else:
            c = float(np.linalg.norm(tr.ee_pos - tr.obs_pos[:, 0], axis=1).min())
            factor = 0.0 if c < 0.08 else (min(1.0, c / 0.8) if c <= 0.5 else 1.0)
        print(_row(law, frm, f"{v.min():.3f} / {v.mean():.3f}", f"{d_ee.min():.3f}",
                   f"{factor:.2f}", f"{m['min_clearance']:.3f}", f"{m['jerk_rms']:.0f}",
                   f"{m['ee_error_rms']:.3f}"))
    print()


def _switches(tr: Trace) -> int:
    link = tr.cp_link[:, 0]
    both = (link[1:] >= 0) & (link[:-1] >= 0)
    return int(np.sum((link[1:] != link[:-1]) & both))


def item3(tmp: Path, pybullet: bool) -> None:
    print("Item 3 -- closest-point switches: capsules vs skeleton, with and without hysteresis\n")
    print(_row("controller", "scenario", "plant", "distances", "hysteresis [m]",
               "control-point switches", "genuine jumps", "chatter", "q6 flips > 1 rad/s",
               "min capsule clearance [m]", "time in collision [s]", "self-collision steps",
               "peak jerk / limit", "max EE error [m]"))
    print(_row(*["---"] * 14))
    runs = [(c, s, "kinematic", g, h) for c, s in (("escobedo", "srdo"), ("ding", "drdo"))
            for g in ("capsules", "skeleton") for h in (0.0, 0.01)]
    runs[5:5] = [("ding", "drdo", "kinematic", "capsules", h) for h in (0.002, 0.005)]
    if pybullet:
        runs += [("escobedo", "srdo", "pybullet", "capsules", h) for h in (0.0, 0.01)]
    for c, s, plant, g, h in runs:
        r, tr = _go(tmp, c, s, plant, distance_geometry=g, switch_hysteresis=h)
        m = r.metrics
        flips = int(np.sum(np.abs(np.diff(tr.qd_cmd[:, 5])) > 1.0))
        drift = float(np.linalg.norm(tr.ee_pos - tr.ee_pos_des, axis=1).max())
        print(_row(c, s, plant, g, h, _switches(tr), f"{m['cp_switches']:.0f}",
                   f"{m['cp_chatter']:.0f}", flips, f"{m['min_clearance']:.3f}",
                   f"{m['collision_time']:.2f}", f"{m['self_collision_steps']:.0f}",
                   f"{m['jerk_limit_ratio']:.1f}", f"{drift:.3f}"))
    print()


def hysteresis(tmp: Path) -> None:
    """Every section V number that Ding's or Escobedo's switch hysteresis can move, under
    the memoryless rule (0) and the default (1 cm); kinematic plant, paper scenarios."""
    print("Item 3 -- the findings of Ding and Escobedo under both switch rules\n")
    cols = (("manip_jumps", "manip. jumps (Fig. 6)", "{:.0f}"),
            ("cp_chatter", "chatter", "{:.0f}"),
            ("ee_error_max", "max EE error [m] (Fig. 7)", "{:.4f}"),
            ("projection_above_0_9", "projection > 0.9 (Fig. 8)", "{:.3f}"),
            ("self_collision_steps", "self-collision steps (Fig. 9c)", "{:.0f}"),
            ("jerk_limit_ratio", "peak jerk / limit (Fig. 9)", "{:.1f}"),
            ("jerk_peak_q6", "q6 peak jerk [rad/s^3] (Fig. 9)", "{:.0f}"),
            ("cmd_would_abort", "cmd would abort", "{:.0f}"),
            ("vc_magnitude_max", "max force [m/s] (Fig. 10)", "{:.3f}"),
            ("min_clearance", "min clearance [m]", "{:.3f}"),
            ("score", "score", "{:.3f}"))
    print(_row("controller", "scenario", "hysteresis [m]", *(t for _, t, _ in cols)))
    print(_row(*["---"] * (3 + len(cols))))
    for c in ("ding", "escobedo"):
        for s in ("srdo", "drdo"):
            for h in (0.0, 0.01):
                r, _ = _go(tmp, c, s, switch_hysteresis=h)
                m = r.metrics
                print(_row(c, s, h, *(f.format(m[k]) for k, _, f in cols)))
    print()


def _captured(fn, *args) -> str:
    buf = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(buf):
        fn(*args)
    text = buf.getvalue()
    print(text, end="")
    return "\n".join(line for line in text.splitlines() if line.startswith("|"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pybullet", action="store_true", help="add PyBullet runs to item 3")
    ap.add_argument("--write", type=Path, help="rewrite the marked blocks of this file")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        tables = {"item1": _captured(item1, tmp), "item2": _captured(item2, tmp),
                  "item3": _captured(item3, tmp, args.pybullet),
                  "hysteresis": _captured(hysteresis, tmp)}
    if args.write:
        text = args.write.read_text()
        for name, table in tables.items():
            tag = f"fidelity-controllers:{name}"
            text, n = re.subn(rf"(<!-- {tag} -->\n)(?:.*?\n)?(<!-- /{tag} -->)",
                              lambda mo: mo.group(1) + table + "\n" + mo.group(2), text,
                              flags=re.S)
            if n != 1:
                raise SystemExit(f"{args.write}: no block <!-- {tag} --> ... <!-- /{tag} -->")
        args.write.write_text(text)
        print(f"updated {args.write}")


if __name__ == "__main__":
    main()
