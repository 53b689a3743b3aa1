"""The plots under the web replay's scene: clearance, EE error and commanded-limit ratios.

One PNG (matplotlib's Agg backend) with three stacked axes over the run's time, collisions
shaded red and self-collisions purple on each.  The page moves a cursor over it: the axes
share one x range, whose left and right edges in the image are returned with it.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from oacfw.reporting.replay_data import ReplayData

COLLISION = "#d62728"
SELF_COLLISION = "#9467bd"


@dataclass(frozen=True)
class PlotImage:
    """The plots as a PNG and where time runs across it.

    Attributes:
        png: the image bytes.
        width, height: its size [px].
        x0, x1: left and right edge of the axes (time ``t0`` and ``t1``) as fractions of
            the image width.
        t0, t1: the time range [s].
    """

    png: bytes
    width: int
    height: int
    x0: float
    x1: float
    t0: float
    t1: float


def plot_series(data: ReplayData, width_px: int = 1100, dpi: int = 100) -> PlotImage:
    """Draw the per-step curves of ``data`` (every recorded step, not the frames)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    s = data.series
    t0 = float(s.t[0])
    t1 = float(s.t[-1] + data.dt)
    fig = Figure(figsize=(width_px / dpi, 3.9), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    fig.subplots_adjust(left=0.075, right=0.985, top=0.97, bottom=0.1, hspace=0.12)
    ax_c, ax_e, ax_r = axes
    ax_c.plot(s.t, s.clearance, color="#1f77b4", lw=1.0)
    ax_c.axhline(0.0, color="k", lw=0.6)
    ax_c.set_ylabel("clearance [m]", fontsize=8)
    ax_e.plot(s.t, s.ee_error * 1e3, color="#2ca02c", lw=1.0)
    ax_e.set_ylabel("EE error [mm]", fontsize=8)
    floor = 1e-3
    for name, y, c in (("velocity", s.vel_ratio, "#1f77b4"), ("acceleration", s.acc_ratio,
                       "#ff7f0e"), ("jerk", s.jerk_ratio, "#8c564b")):
        ax_r.plot(s.t, np.maximum(y, floor), color=c, lw=0.9, label=name)
    ax_r.axhline(1.0, color="k", lw=0.6, ls="--")
    ax_r.set_yscale("log")
    ax_r.set_ylim(bottom=floor)
    ax_r.set_ylabel("cmd / limit [1]", fontsize=8)
    ax_r.legend(fontsize=7, loc="upper right", ncol=3, frameon=False)
    ax_r.set_xlabel("t [s]", fontsize=8)
    for ax in axes:
        for iv in data.collisions:
            ax.axvspan(iv.t0, iv.t1, color=COLLISION, alpha=0.25, lw=0)
        for iv in data.self_collisions:
            ax.axvspan(iv.t0, iv.t1, color=SELF_COLLISION, alpha=0.25, lw=0)
        ax.set_xlim(t0, t1)
        ax.margins(x=0)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, lw=0.5)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    box = ax_r.get_position()
    w, h = fig.canvas.get_width_height()
    return PlotImage(png=buf.getvalue(), width=w, height=h, x0=float(box.x0),
                     x1=float(box.x1), t0=t0, t1=t1)
