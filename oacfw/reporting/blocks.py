"""The generated blocks of README.md and docs/fidelity.md (see :mod:`oacfw.reporting.readme`).

Each function turns the paper run (``oacfw -m +experiment=paper``) into one Markdown block.
"""

from __future__ import annotations

import numpy as np

from oacfw.reporting.leaderboard import ARROW
from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.runs import PAPER_CONTROLLERS, SCENARIO_ORDER

#: The README's results table: (metric, column title).
PAPER_COLUMNS = (
    ("min_clearance", "min clearance"), ("collision_time", "time in collision"),
    ("ee_error_rms", "EE error RMS"), ("manip_jumps", "control-point jumps"),
    ("projection_mean", "projection mean"), ("jerk_limit_ratio", "peak jerk / limit"),
    ("cmd_jerk_limit_ratio", "commanded jerk / limit"),
    ("self_collision_steps", "self-collision steps"), ("qp_fallbacks", "QP fallbacks"),
)


#: Values below this magnitude are round-off: shown as such, so that a block does not
#: depend on the last bits of a CPU's floating-point kernels.
ROUND_OFF = 1e-9


def fmt(x: float | None) -> str:
    """Three significant digits; counts as integers; round-off as ``< 1e-9``."""
    if x is None or not np.isfinite(x):
        return "n/a"
    if x == 0 or x == int(x) and abs(x) < 1e9:
        return f"{int(x)}"
    if abs(x) < ROUND_OFF:
        return "< 1e-9"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.3g}"
    return f"{x:.2e}"


def _table(head: list[str], rows: list[list[str]], right_from: int = 2) -> str:
    align = ["---"] * right_from + ["---:"] * (len(head) - right_from)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _paper_pairs(sweep: Sweep):
    """(controller, scenario, leaderboard column) of the paper matrix: the paper's
    scenarios as defined by the paper, i.e. version 1 (``srdo-v1``)."""
    lb = sweep.leaderboard
    pairs = [(c, s, f"{s}-v1") for s in SCENARIO_ORDER for c in PAPER_CONTROLLERS
             if lb.groups.get((c, "kinematic", f"{s}-v1")) and
             lb.groups[(c, "kinematic", f"{s}-v1")].runs]
    if not pairs:
        raise OtherSweep(f"{sweep.root}: no paper run (srdo-v1/drdo-v1 on the kinematic plant)")
    return pairs


@block("paper-table")
def paper_table(sweep: Sweep) -> str:
    """The README's headline: the paper matrix on the kinematic plant, one row per run."""
    lb = sweep.leaderboard
    cols = [(k, t) for k, t in PAPER_COLUMNS if k in lb.info]
    head = ["scenario", "controller", "status",
            *(f"{t} [{lb.info[k].unit}] {ARROW[lb.info[k].direction]}" for k, t in cols)]
    rows = []
    for c, s, key in _paper_pairs(sweep):
        row = (c, "kinematic")
        rows.append([s, c, lb.status(row, key).removeprefix("1 "),
                     *(fmt(lb.cell(row, key, k).value) for k, _ in cols)])
    return _table(head, rows, 3)


def _first(t: np.ndarray, mask: np.ndarray) -> str:
    k = np.flatnonzero(mask)
    return f"{t[k[0]]:.3f}" if k.size else "—"


@block("self-collision")
def self_collision(sweep: Sweep) -> str:
    """Item 4: the ground-truth self-collision of every paper run, the capsule model's
    verdict and the plant's own report beside it."""
    head = ["scenario", "controller", "status", "self-collision steps", "first [s]",
            "pair", "deepest [m]", "capsule-model steps", "capsules first [s]",
            "plant-reported steps"]
    rows = []
    for c, s, _ in _paper_pairs(sweep):
        d = sweep.data(c, s)
        tr, m = d.trace, d.result.metrics
        sc = tr.self_clearance
        hit = np.flatnonzero(sc < 0)
        pair = str(tr.self_pair_names[tr.self_pair[hit[0]]]) if hit.size else "—"
        rows.append([s, c, d.result.status, fmt(m["self_collision_steps"]), _first(tr.t, sc < 0),
                     pair, fmt(m["max_self_penetration"]), fmt(m["self_collision_steps_capsule"]),
                     _first(tr.t, tr.self_clearance_capsule < 0),
                     fmt(m["plant_self_collision_steps"])])
    return _table(head, rows, 3)


@block("jerk-limits")
def jerk_limits(sweep: Sweep) -> str:
    """Item 5: the paper's jerk ratio over SG windows, the SG-on-q alternative and the
    commanded-motion checks, with the conclusion each supports."""
    from oacfw_plugins.metrics._commanded import check_commands
    from oacfw_plugins.metrics.jerk import SENSITIVITY_WINDOWS, window_sensitivity

    ms = [f"{w * 1e3:g}" for w in SENSITIVITY_WINDOWS]
    head = ["scenario", "controller", *(f"paper {m} ms" for m in ms), "SG deriv=3, 51 ms",
            "cmd jerk / limit", "cmd acc / limit", "cmd violations [steps]",
            "first rejected [s]", "first rejected after 1 s [s]"]
    rows, verdicts = [], []
    i51 = SENSITIVITY_WINDOWS.index(0.051)
    for c, s, _ in _paper_pairs(sweep):
        d = sweep.data(c, s)
        tr, m = d.trace, d.result.metrics
        paper, direct = window_sensitivity(tr.qd, tr.q, tr.dt)
        bad = check_commands(tr.qd_cmd, tr.q, tr.dt, d.robot.qd_max, d.robot.q_lower,
                             d.robot.q_upper).violating
        viol = int(max(m["cmd_acc_violations"], m["cmd_jerk_violations"]))
        rows.append([s, c, *(fmt(x) for x in paper), fmt(direct[i51]),
                     fmt(m["cmd_jerk_limit_ratio"]), fmt(m["cmd_acc_limit_ratio"]), fmt(viol),
                     _first(tr.t, bad), _first(tr.t, bad & (tr.t >= 1.0))])
        above = [w for w, x in zip(ms, paper) if x > 1.0]
        where = ("at every window" if len(above) == len(ms) else
                 f"at {', '.join(above)} ms" if above else "at no window")
        first = _first(tr.t, bad)
        verdicts.append(
            f"* {s} / {c}: paper's pipeline above the limit {where}; SG deriv=3 at 51 ms "
            f"{'above' if direct[i51] > 1 else 'below'}; a real Panda "
            + (f"would have rejected the command stream (first at {first} s)"
               if m["cmd_would_abort"] else "would have accepted the command stream") + ".")
    return _table(head, rows) + "\n\n" + "\n".join(verdicts)
