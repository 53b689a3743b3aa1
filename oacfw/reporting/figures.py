"""The paper's figures 6-10 for any set of runs (PNG + SVG, matplotlib's Agg backend).

``oacfw-figures RUN_DIR... -o OUT`` finds every run (``result.json``, recursively) and
writes, per scenario ``<s>`` found:

* ``fig6_manipulability_<s>``: manipulability (eq. 20) vs time at every control point
  and at the EE, one panel per controller (paper Fig. 6, DRDO);
* ``fig7_ee_path_<s>``: EE path in the x-y plane against the reference and the obstacle's
  path (Fig. 7, DRDO);
* ``fig9_jerk_<s>``: maximum |jerk| per 1 s window for each joint, one panel per
  controller including the baseline (Fig. 9, DRDO);
* ``fig9s_jerk_window_sensitivity``: the worst joint's peak jerk over its limit against
  the Savitzky-Golay window, the paper's pipeline and an SG third derivative of the
  positions, beside the limit checks of the commanded velocity (one panel per scenario);
* ``fig10_virtual_constraints_<s>``: virtual-constraint magnitude vs time, closest
  control-point distance vs time, and magnitude vs distance (Fig. 10, SRDO);

and ``fig8_projection``: eq. (19) vs time, one panel per scenario (Fig. 8).

The series come from the installed metric plugins (``manipulability``, ``projection``,
``jerk``, ``virtual_constraints``) recomputed from each run's trace.  Of several seeds of
the same controller, plant and scenario the lowest seed is drawn.  Runs that failed still
have a trace up to the failure and are drawn with their status in the legend; runs
without a trace (invalid configurations) are skipped.  Every controller has the same
colour in every figure (baseline grey, Flacco blue, Ding orange, Escobedo green, others
from the remaining tab10 colours in name order); with several plants, line styles tell
the plants apart.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oacfw.run.files import atomic_path
from oacfw.reporting.runs import load_runs, scenario_key, variant_keys
from oacfw.run.trace import RunData

log = logging.getLogger(__name__)

KNOWN_COLOURS = {"baseline": "#666666", "flacco": "tab:blue", "ding": "tab:orange",
                 "escobedo": "tab:green"}
OTHER_COLOURS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan",
                 "#1b9e77", "#7570b3")
PLANT_STYLES = ("-", "--", ":", "-.")
JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                 "tab:pink")
#: Fig. 9 is drawn on a log axis shared by the panels (the controllers differ by orders of
#: magnitude); values below this floor [rad/s^3] are drawn at it.
JERK_FLOOR = 1e-2
SERIES_METRICS = ("manipulability", "projection", "jerk", "virtual_constraints")


@dataclass
class FigRun:
    """One run prepared for plotting."""

    path: Path
    controller: str
    scenario: str
    plant: str
    seed: int
    status: str
    trace: object
    series: dict[str, np.ndarray]
    label: str = ""
    reference: bool = False  # a sweep's reference run (runs.REFERENCE_DIR)


def colour_map(controllers: Iterable[str]) -> dict[str, str]:
    """Controller -> colour, stable for a given set of names."""
    out = {c: KNOWN_COLOURS[c] for c in controllers if c in KNOWN_COLOURS}
    others = sorted(c for c in set(controllers) if c not in KNOWN_COLOURS)
    for i, c in enumerate(others):
        out[c] = OTHER_COLOURS[i % len(OTHER_COLOURS)]
    return out


def _order(name: str) -> tuple[int, str]:
    order = list(KNOWN_COLOURS)
    base = name.split(" [")[0]
    return (order.index(base), name) if base in order else (len(order), name)


def load_fig_runs(paths: Iterable[str | Path], registry=None) -> list[FigRun]:
    """Load runs, keep the lowest seed per (controller, plant, scenario), compute series."""
    from oacfw.registry import default_registry

    runs, bad = load_runs(paths)
    for p, err in bad:
        log.warning("skipping unreadable %s: %s", p, err)
    # parameter variants of a plugin are told apart as in the leaderboard
    ckey, skey = variant_keys(runs, "controller"), variant_keys(runs, "scenario", False)
    rank = {"completed": 0, "terminated": 0, "failed": 1}
    chosen: dict[tuple[str, str, str], object] = {}
    for r in runs:
        res = r.result
        if res.trace_file is None or not (r.path / res.trace_file).exists():
            continue
        key = (ckey[id(r)], res.plant.name, skey[id(r)])
        old = chosen.get(key)
        score = (rank.get(res.status, 2), res.seed, str(r.path))
        if old is None or score < (rank.get(old.result.status, 2), old.result.seed,
                                   str(old.path)):
            chosen[key] = r
    registry = registry or default_registry()
    metrics = []
    for name in SERIES_METRICS:
        try:
            metrics.append(registry.get("metric", name).cls())
        except Exception as exc:
            warnings.warn(f"oacfw-figures: metric {name} unavailable: {exc}", stacklevel=2)
    out = []
    for (c, p, s), r in sorted(chosen.items(), key=lambda kv: (
            _order(kv[0][0]), kv[0][1], scenario_key(kv[0][2].split(" [")[0]), kv[0][2])):
        try:
            data = RunData.load(r.path)
        except Exception as exc:  # a corrupt trace must not lose the other runs' figures
            warnings.warn(f"oacfw-figures: skipping {r.path}: {exc}", stacklevel=2)
            continue
        series: dict[str, np.ndarray] = {}
        for m in metrics:
            try:
                series.update(m.compute(data).series)
            except Exception as exc:  # one broken metric must not lose every figure
                log.warning("metric %s failed on %s: %s", m.name, r.path, exc)
        out.append(FigRun(r.path, c, s, p, r.result.seed, r.result.status, data.trace, series,
                          reference=r.reference))
    plants = {fr.plant for fr in out}
    for fr in out:
        fr.label = fr.controller + (f" ({fr.plant})" if len(plants) > 1 else "")
        if fr.status not in ("completed",):
            fr.label += f" [{fr.status}]"
    return out


class _Style:
    def __init__(self, runs: Sequence[FigRun]):
        self.colours = colour_map({r.controller for r in runs})
        plants = sorted({r.plant for r in runs})
        self.styles = {p: PLANT_STYLES[i % len(PLANT_STYLES)] for i, p in enumerate(plants)}

    def __call__(self, r: FigRun) -> dict:
        return {"color": self.colours[r.controller], "linestyle": self.styles[r.plant]}


def _figure(ncols: int, nrows: int = 1, width: float = 4.2, height: float = 3.2, **kw):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(width * ncols, 5.0), height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig, out: Path, name: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^A-Za-z0-9_.=+-]+", "_", name).strip("_")  # variant keys in names
    png = out / f"{name}.png"
    with atomic_path(png) as tmp:  # never a torn figure (a kill, a concurrent render)
        fig.savefig(tmp, dpi=110)
    fig.set_layout_engine("none")  # keep the layout just computed: it costs most of a save
    with atomic_path(out / f"{name}.svg") as tmp:
        fig.savefig(tmp)
    return png


def _cp_name(r: FigRun, k: int, links: np.ndarray) -> str:
    """Legend name of control-point slot ``k``: "EE point" when it is the end-effector."""
    tr = r.trace
    used = tr.cp_link[:, k] >= 0
    at_ee = bool(np.allclose(tr.cp_pos[used, k], tr.ee_pos[used], atol=1e-6))
    where = f" (link {links[0]})" if links.size == 1 else ""
    return f"EE point{where}" if at_ee else f"CP {k + 1}{where}"


def fig6_manipulability(runs: Sequence[FigRun], scenario: str):
    """Eq. (20) at the control points (3x7 translational Jacobians: w in m^3) on the top
    row; at the EE (6x7 Jacobian, translational and rotational rows mixed, so its value
    depends on the choice of units and is not comparable to the top row) on the bottom."""
    rs = [r for r in runs if r.scenario == scenario and "ee_manipulability" in r.series]
    if not rs:
        return None
    fig, axes = _figure(len(rs), 2, height=3.0, sharex="col", sharey="row")
    for col, r in enumerate(rs):
        top, bottom = axes[0][col], axes[1][col]
        t = r.trace.t
        w = r.series.get("cp_manipulability", np.zeros((len(t), 0)))
        link = r.trace.cp_link
        for k in range(w.shape[1]):
            used = link[:, k] >= 0
            if not used.any():
                continue
            top.plot(t, w[:, k], lw=1.0, label=_cp_name(r, k, np.unique(link[used, k])))
        bottom.plot(t, r.series["ee_manipulability"], color="black", lw=1.4)
        top.set_title(r.label)
        bottom.set_xlabel("time [s]")
        if top.lines:  # below the panel, never over the curves
            top.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.04),
                       ncol=3, frameon=False)
        else:
            top.text(0.5, 0.5, "no control points", ha="center", transform=top.transAxes)
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("w at control points\n3x7 J_p [m³]")
    axes[1][0].set_ylabel("w at the EE, 6x7 J\n(m and rad rows mixed)")
    fig.suptitle(f"Fig. 6 - manipulability (eq. 20) at the control points and the EE, {scenario}")
    return fig


def fig7_ee_path(runs: Sequence[FigRun], scenario: str, style: _Style):
    rs = [r for r in runs if r.scenario == scenario]
    if not rs:
        return None
    fig, axes = _figure(1, width=5.5, height=5.0)
    ax = axes[0, 0]
    des = rs[0].trace.ee_pos_des
    # drawing order: the OACs, then the baseline as a wide halo (it follows the desired path
    # closely and would hide under it), then the desired path dashed on top of everything
    for r in sorted(rs, key=lambda r: r.controller == "baseline"):
        p = r.trace.ee_pos
        base = r.controller == "baseline"
        ax.plot(p[:, 0], p[:, 1], lw=5.0 if base else 1.3, alpha=0.45 if base else 0.9,
                zorder=2 if base else 3, label=r.label, **style(r))
    ax.plot(des[:, 0], des[:, 1], color="black", ls=(0, (4, 3)), lw=1.1, zorder=5,
            label="desired")
    obs = rs[0].trace.obs_pos
    for i in range(obs.shape[1]):
        ax.plot(obs[:, i, 0], obs[:, i, 1], color="red", ls=":", lw=1.5,
                label="obstacle" if i == 0 else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 7 - EE path (x-y), {scenario}")
    return fig


def fig8_projection(runs: Sequence[FigRun], scenarios: Sequence[str], style: _Style):
    fig, axes = _figure(len(scenarios), sharey=True)
    for ax, s in zip(axes[0], scenarios):
        drawn = 0
        for r in runs:
            pm = r.series.get("projection_max")
            if r.scenario != s or pm is None or not np.isfinite(pm).any():
                continue
            ax.plot(r.trace.t, pm, lw=1.0, label=r.label, **style(r))
            drawn += 1
        if not drawn:
            ax.text(0.5, 0.5, "no active virtual constraint", ha="center",
                    transform=ax.transAxes)
        else:
            ax.legend(fontsize=8)
        ax.set_title(s)
        ax.set_xlabel("time [s]")
        ax.set_ylim(-0.02, 1.05)
        ax.grid(alpha=0.3)
    for ax in axes[0]:
        ax.set_ylabel("|V̂ · v_min| (eq. 19) [1]")
    fig.suptitle("Fig. 8 - projection of the avoidance direction on the least-manipulable axis")
    return fig


def _per_window(t: np.ndarray, wm: np.ndarray, width: float = 1.0):
    b = np.floor((t - t[0]) / width + 1e-9)
    _, first = np.unique(b, return_index=True)
    return t[0] + b[first] * width, wm[first]


def fig9_jerk(runs: Sequence[FigRun], scenario: str, references: Sequence[FigRun] = ()):
    """One panel per controller; first, the reference runs of the same scenario (the
    paper's panel (a): the baseline with no obstacle), titled with their parameters."""
    rs = [r for r in runs if r.scenario == scenario and "jerk_window_max" in r.series]
    if not rs:
        return None
    refs = [r for r in references if r.scenario.split(" [")[0] == scenario
            and "jerk_window_max" in r.series]
    rs = [*refs, *rs]
    fig, axes = _figure(len(rs), sharey=True)
    for i, (ax, r) in enumerate(zip(axes[0], rs)):
        wm = r.series["jerk_window_max"]
        if len(r.trace.t) and np.isfinite(wm).all():
            ts, vals = _per_window(r.trace.t, wm)
            # one step per window, the last one drawn to the end of the run
            ts = np.r_[ts, r.trace.t[-1] + r.trace.dt]
            vals = np.maximum(np.vstack([vals, vals[-1:]]), JERK_FLOOR)
            for j in range(vals.shape[1]):
                ax.step(ts, vals[:, j], where="post", color=JOINT_COLOURS[j % 7], lw=1.1,
                        label=f"q{j + 1}")
        ax.set_yscale("log")
        ref = r.scenario.partition(" [")[2].rstrip("]") if r.reference else ""
        ax.set_title(f"({chr(97 + i)}) {r.label}" + (f"\n{ref}" if ref else ""),
                     fontsize=10)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:  # one legend for every panel (same joint colours), below them
        fig.legend(handles, labels, loc="outside lower center", ncol=7, fontsize=8)
    for ax in axes[0]:
        ax.set_ylabel("max |jerk| per 1 s [rad/s³]")
    fig.suptitle(f"Fig. 9 - maximum joint jerk per 1 s window, {scenario} (log scale; values "
                 f"below {JERK_FLOOR:g} rad/s³ drawn at it)")
    return fig


def fig9s_jerk_window_sensitivity(runs: Sequence[FigRun], scenarios: Sequence[str],
                                   style: _Style):
    """How the paper's jerk-limit ratio depends on the filter window (docs/fidelity.md 5)."""
    from oacfw_plugins.metrics._commanded import check_commands
    from oacfw_plugins.metrics.jerk import SENSITIVITY_WINDOWS, window_sensitivity
    from oacfw.model.robot import RobotModel

    robot = RobotModel()
    fig, axes = _figure(len(scenarios), width=4.6, height=3.8, sharey=True)
    ms = np.array(SENSITIVITY_WINDOWS) * 1e3
    for ax, s in zip(axes[0], scenarios):
        for r in runs:
            tr = r.trace
            if r.scenario != s or len(tr) < 3:
                continue
            paper, direct = window_sensitivity(tr.qd, tr.q, tr.dt)
            cmd = check_commands(tr.qd_cmd, tr.q, tr.dt, robot.qd_max, robot.q_lower,
                                 robot.q_upper).jerk_ratio
            st = style(r)
            ax.plot(ms, np.maximum(paper, JERK_FLOOR * 1e-3), marker="o", lw=1.4,
                    label=f"{r.label}: paper (SG on qd, 2 gradients)", **st)
            ax.plot(ms, np.maximum(direct, JERK_FLOOR * 1e-3), marker="s", lw=1.0, ls="--",
                    color=st["color"], label=f"{r.label}: SG deriv=3 on q")
            ax.plot(ms[-1] * 1.6, max(cmd, JERK_FLOOR * 1e-3), marker="*", ms=11,
                    color=st["color"], ls="none", label=f"{r.label}: commanded (1 kHz diffs)")
        ax.axhline(1.0, color="red", lw=1.0, ls=":", label="the Panda's jerk limit")
        ax.axvline(51, color="#999999", lw=0.8, ls="-.")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks([*ms, ms[-1] * 1.6], [*(f"{m:g}" for m in ms), "cmd"])
        ax.set_xlabel("Savitzky-Golay window [ms] (order 3; 51 = oacfw's default)")
        ax.set_title(s)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("worst joint: peak |jerk| / limit [1]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=7)
    fig.suptitle("Fig. 9 companion - the paper's jerk-limit ratio against the filter window "
                 f"(log scale; values below {JERK_FLOOR * 1e-3:g} drawn at it)")
    return fig


def fig10_virtual_constraints(runs: Sequence[FigRun], scenario: str, style: _Style):
    rs = [r for r in runs if r.scenario == scenario and "vc_magnitude" in r.series
          and np.isfinite(r.series["vc_magnitude"]).any()]
    if not rs:
        return None
    fig, axes = _figure(3)
    a, b, c = axes[0]
    for r in rs:
        t, m, d = r.trace.t, r.series["vc_magnitude"], r.series["vc_distance"]
        st = style(r)
        a.plot(t, m, lw=1.0, label=r.label, **st)
        b.plot(t, d, lw=1.0, label=r.label, **st)
        c.plot(d, m, lw=1.0, label=r.label, **st)
    a.set_xlabel("time [s]")
    a.set_ylabel("virtual-constraint magnitude [m/s]")
    b.set_xlabel("time [s]")
    b.set_ylabel("closest control point to obstacle [m]")
    c.set_xlabel("closest control point to obstacle [m]")
    c.set_ylabel("virtual-constraint magnitude [m/s]")
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 10 - virtual constraints at the closest control point, {scenario}")
    return fig


def render(runs: Sequence[FigRun], out_dir: str | Path) -> list[Path]:
    """Draw every figure for the prepared runs; returns the PNG paths (SVGs beside them)."""
    out = Path(out_dir)
    style = _Style(runs)
    references = [r for r in runs if r.reference]
    runs = [r for r in runs if not r.reference]
    scenarios = sorted({r.scenario for r in runs},
                       key=lambda s: (scenario_key(s.split(" [")[0]), s))
    written: list[Path] = []
    for s in scenarios:
        for name, fig in ((f"fig6_manipulability_{s}", fig6_manipulability(runs, s)),
                          (f"fig7_ee_path_{s}", fig7_ee_path(runs, s, style)),
                          (f"fig9_jerk_{s}", fig9_jerk(runs, s, references)),
                          (f"fig10_virtual_constraints_{s}",
                           fig10_virtual_constraints(runs, s, style))):
            if fig is not None:
                written.append(_save(fig, out, name))
    if scenarios:
        written.append(_save(fig8_projection(runs, scenarios, style), out, "fig8_projection"))
        written.append(_save(fig9s_jerk_window_sensitivity(runs, scenarios, style), out,
                             "fig9s_jerk_window_sensitivity"))
    return sorted(written, key=lambda p: (int(re.match(r"fig(\d+)", p.stem)[1]), p.stem))


def render_figures(paths: Iterable[str | Path], out_dir: str | Path,
                   registry=None) -> list[Path]:
    """Load the runs under ``paths`` and draw every figure into ``out_dir``."""
    return render(load_fig_runs(paths, registry), out_dir)


def main(argv: Sequence[str] | None = None) -> int:
    """``oacfw-figures RUN_DIR... -o OUT``."""
    ap = argparse.ArgumentParser(
        prog="oacfw-figures",
        description="Render the paper's Figs. 6-10 (PNG + SVG) for the runs under RUN_DIR "
        "(result.json, searched recursively).")
    ap.add_argument("dirs", nargs="+", help="run or sweep directories")
    ap.add_argument("-o", "--out", default="figures", help="output directory")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        runs = load_fig_runs(args.dirs)
    except FileNotFoundError as exc:
        print(f"oacfw-figures: error: {exc}", file=sys.stderr)
        return 2
    if not runs:
        print("oacfw-figures: error: no run with a trace found", file=sys.stderr)
        return 2
    for p in render(runs, args.out):
        print(p)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
