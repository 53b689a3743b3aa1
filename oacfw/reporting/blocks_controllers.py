"""The generated blocks of docs/controllers.md: the board of every controller in a sweep and
the verdict on oacfw_ref's four claims (issue 13).

``python -m oacfw.reporting.readme SWEEP docs/controllers.md`` with ``SWEEP`` a sweep that
ran the new controllers beside the paper's, e.g. ``oacfw -m +experiment=paper
hydra.sweeper.params.+controller=baseline,flacco,ding,escobedo,velocity_damper,cbf,oacfw_ref``.
Every scenario and controller found in the sweep gets a row (kinematic plant, the lowest
seed of each pair, as :meth:`~oacfw.reporting.readme.Sweep.find`).
"""

from __future__ import annotations

from oacfw.reporting.blocks import _table, fmt
from oacfw.reporting.readme import Sweep, block
from oacfw.reporting.runs import PAPER_CONTROLLERS

#: the controllers of issue 13, after the paper's
NEW_CONTROLLERS = ("velocity_damper", "cbf", "oacfw_ref")
REFERENCE = "oacfw_ref"
#: (metric key of :attr:`Run.values`, column title)
BOARD_COLUMNS = (
    ("min_clearance", "min clearance [m]"), ("collision_steps", "collision steps"),
    ("self_collision_steps", "self-collision steps"), ("ee_error_rms", "EE error RMS [m]"),
    ("ee_error_max", "EE error max [m]"), ("cp_switches", "control-point jumps"),
    ("cmd_acc_violations", "cmd acc violations"), ("cmd_jerk_violations", "cmd jerk violations"),
    ("cmd_jerk_limit_ratio", "cmd jerk / limit"), ("jerk_limit_ratio", "paper jerk / limit"),
    ("qp_fallbacks", "QP fallbacks"), ("compute_p50_us", "step p50 [us]"),
)


def _pairs(sweep: Sweep) -> tuple[list[str], list[str], dict]:
    keys = {sweep._keys[id(r)] for r in sweep.runs if sweep._keys[id(r)][2] == "kinematic"}
    order = PAPER_CONTROLLERS + NEW_CONTROLLERS
    ctrls = sorted({c for c, _, _ in keys}, key=lambda c: (order.index(c) if c in order
                                                             else len(order), c))
    scens = sorted({s for _, s, _ in keys})
    vals = {}
    for c, s, _ in keys:
        run = sweep.find(c, s)
        v = run.values
        v["qp_fallbacks"] = run.result.qp_fallbacks
        vals[c, s] = v
    return ctrls, scens, vals


def _collided(v: dict) -> bool:
    return bool((v.get("collision_steps") or 0) > 0 or (v.get("self_collision_steps") or 0) > 0)


@block("controllers-board")
def controllers_board(sweep: Sweep) -> str:
    """One row per (scenario, controller) of the sweep, kinematic plant."""
    ctrls, scens, vals = _pairs(sweep)
    rows = []
    for s in scens:
        for c in ctrls:
            if (c, s) in vals:
                v = vals[c, s]
                rows.append([s, c, *(fmt(v.get(k)) for k, _ in BOARD_COLUMNS)])
    return _table(["scenario", "controller", *(t for _, t in BOARD_COLUMNS)], rows)


@block("reference-claims")
def reference_claims(sweep: Sweep) -> str:
    """oacfw_ref against its four claims, per scenario: collision-free (obstacles and self)
    wherever any controller is, zero commanded-limit violations, no control-point jumps,
    EE error RMS no worse than the best of the paper's three (Flacco, Ding, Escobedo)."""
    ctrls, scens, vals = _pairs(sweep)
    head = ["scenario", "collision-free where any is", "cmd limit violations",
            "control-point jumps", f"EE error RMS: {REFERENCE} / best of the paper's three"]
    rows, held, total = [], 0, 0
    for s in scens:
        if (REFERENCE, s) not in vals:
            continue
        v = vals[REFERENCE, s]
        free = [c for c in ctrls if (c, s) in vals and not _collided(vals[c, s])]
        ok_free = not free or not _collided(v)
        viol = (v.get("cmd_acc_violations") or 0) + (v.get("cmd_jerk_violations") or 0)
        jumps = v.get("cp_switches") or 0
        paper = [(vals[c, s]["ee_error_rms"], c) for c in PAPER_CONTROLLERS[1:]
                 if (c, s) in vals and vals[c, s].get("ee_error_rms") is not None]
        best, who = min(paper) if paper else (None, "-")
        mine = v.get("ee_error_rms")
        ok_err = best is None or (mine is not None and mine <= best)
        verdict = [ok_free, viol == 0, jumps == 0, ok_err]
        held += sum(verdict)
        total += 4
        rows.append([s, f"{'yes' if ok_free else 'NO'} ({len(free)} of {len(ctrls)} free)",
                     f"{'yes' if viol == 0 else 'NO'} ({fmt(viol)})",
                     f"{'yes' if jumps == 0 else 'NO'} ({fmt(jumps)})",
                     f"{'yes' if ok_err else 'NO'} ({fmt(mine)} / {fmt(best)} {who})"])
    return (_table(head, rows, 1) + f"\n\n{held} of {total} claims hold on this sweep "
            "(kinematic plant).")
