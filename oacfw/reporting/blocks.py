"""The generated blocks of README.md and docs/fidelity.md (see :mod:`oacfw.reporting.readme`).

Each function turns the paper run (``oacfw -m +experiment=paper``) into one Markdown block.
"""

from __future__ import annotations

import numpy as np

from oacfw.model.distance import SELF_CONTACT_TOLERANCE
from oacfw.reporting.leaderboard import ARROW
from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.runs import PAPER_CONTROLLERS, SCENARIO_ORDER

#: The README's results table: (metric, column title).
PAPER_COLUMNS = (
    ("min_clearance", "min clearance"), ("collision_time", "time in collision"),
    ("score", "score"), ("ee_error_rms", "EE error RMS"),
    ("manip_jumps", "control-point jumps"), ("cp_chatter", "control-point chatter"),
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
        hit = np.flatnonzero(sc < SELF_CONTACT_TOLERANCE)
        pair = str(tr.self_pair_names[tr.self_pair[hit[0]]]) if hit.size else "—"
        rows.append([s, c, d.result.status, fmt(m["self_collision_steps"]),
                     _first(tr.t, sc < SELF_CONTACT_TOLERANCE),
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
            "cmd jerk / limit", "cmd acc / limit", "rejected commands [steps]",
            "first rejected [s]", "first rejected after 1 s [s]"]
    rows, verdicts = [], []
    i51 = SENSITIVITY_WINDOWS.index(0.051)
    for c, s, _ in _paper_pairs(sweep):
        d = sweep.data(c, s)
        tr, m = d.trace, d.result.metrics
        paper, direct = window_sensitivity(tr.qd, tr.q, tr.dt)
        bad = check_commands(tr.qd_cmd, tr.q, tr.dt, d.robot.qd_max, d.robot.q_lower,
                             d.robot.q_upper).violating
        viol = int(np.count_nonzero(bad))  # any limit: acceleration, jerk, velocity, position
        rows.append([s, c, *(fmt(x) for x in paper), fmt(direct[i51]),
                     fmt(m["cmd_jerk_limit_ratio"]), fmt(m["cmd_acc_limit_ratio"]), fmt(viol),
                     _first(tr.t, bad), _first(tr.t, bad & (tr.t >= 1.0))])
        above = [w for w, x in zip(ms, paper) if x > 1.0]
        where = ("at every window" if len(above) == len(ms) else
                 f"at {', '.join(above)} ms" if above else "at no window")
        first = _first(tr.t, bad)
        if bad.size and bad[0]:
            first += ", its first command after rest"
        verdicts.append(
            f"* {s} / {c}: paper's pipeline above the limit {where}; SG deriv=3 at 51 ms "
            f"{'above' if direct[i51] > 1 else 'below'}; a real Panda "
            + (f"would have rejected the command stream (first at {first} s)"
               if m["cmd_would_abort"] else "would have accepted the command stream") + ".")
    return _table(head, rows) + "\n\n" + "\n".join(verdicts)


def _eq6_fraction_distance(f: float, rho: float, alpha: float) -> float:
    """Distance [m] where eq. (6) is the fraction ``f`` of V_max (inverting the logistic)."""
    return rho / 2.0 * (1.0 + np.log(1.0 / f - 1.0) / alpha)


@block("fig10-shape")
def fig10_shape(sweep: Sweep) -> str:
    """Item 6: Flacco's eq. (6) in the SRDO run against the paper's "sharp rise at 0.3 m",
    and the parameters that would give that shape."""
    from oacfw_plugins.controllers._shapes import repulsion
    from oacfw_plugins.metrics.virtual_constraints import VirtualConstraints

    d = sweep.data("flacco", "srdo")
    par = d.result.controller.params
    vmax, rho, alpha = float(par["v_max"]), float(par["rho"]), float(par["alpha"])
    ser = VirtualConstraints().compute(d).series
    mag, dist, t = ser["vc_magnitude"], ser["vc_distance"], d.trace.t
    ok = np.isfinite(mag) & np.isfinite(dist)

    def first(frac):
        k = np.flatnonzero(ok & (mag >= frac * vmax))
        return (t[k[0]], dist[k[0]]) if k.size else (np.nan, np.nan)

    (t5, d5), (t90, d90) = first(0.05), first(0.90)
    kmax = int(np.nanargmax(np.where(ok, mag, -np.inf)))
    speed = float(d.result.scenario.params["obstacle_speed"])
    lines = [
        f"Run (SRDO, Flacco, V_max = {fmt(vmax)} m/s, rho = {fmt(rho)} m, alpha = {fmt(alpha)}):"
        f" the force at the closest control point first exceeds 5 % of V_max at "
        f"{fmt(d5)} m (t = {fmt(t5)} s) and 90 % at {fmt(d90)} m (t = {fmt(t90)} s), "
        f"{fmt(t90 - t5)} s later; its largest value is {fmt(mag[kmax] / vmax * 100)} % of "
        f"V_max at {fmt(dist[kmax])} m.  Eq. (6) at 0.3 m: {fmt(repulsion(0.3, vmax, rho, alpha))}"
        f" m/s ({fmt(repulsion(0.3, 1.0, rho, alpha) * 100)} % of V_max).", "",
    ]
    head = ["reading of eq. (6)", "rho [m]", "alpha [1]", "v(0.3 m) / V_max",
            "10 % at [m]", "50 % at [m]", "90 % at [m]", "10-90 % width [m]",
            f"fastest 10-90 % rise at {fmt(speed)} m/s [s]"]
    sharp = 0.05  # [m] a "sharp" rise: 10-90 % within 5 cm
    rho6 = 0.6  # the rho that puts the 50 % point at 0.3 m (v(rho/2) = V_max/2)
    readings = [
        ("as published (oacfw's default)", rho, alpha),
        ("50 % point at 0.3 m, published alpha", rho6, alpha),
        ("50 % point at 0.3 m, 10-90 % within 5 cm", rho6, rho6 * np.log(9.0) / sharp),
        ("10 % point at 0.3 m, 10-90 % within 5 cm", None, None),
    ]
    rows = []
    for name, r, a in readings:
        if a is None:  # d10 = 0.3 and width = 5 cm: rho/2 + width/2 = 0.3
            r = 2.0 * (0.3 - sharp / 2.0)
            a = r * np.log(9.0) / sharp
        d10, d50, d90 = (_eq6_fraction_distance(f, r, a) for f in (0.1, 0.5, 0.9))
        rows.append([name, fmt(r), fmt(a), fmt(repulsion(0.3, 1.0, r, a)), fmt(d10), fmt(d50),
                     fmt(d90), fmt(d10 - d90), fmt((d10 - d90) / speed)])
    return "\n".join(lines) + "\n" + _table(head, rows, 1)


def _cp_slot_means(d) -> list[tuple[int, float]]:
    """(link, mean manipulability) of each used control-point slot of a run."""
    from oacfw_plugins.metrics.manipulability import Manipulability

    w = Manipulability().compute(d).series["cp_manipulability"]
    out = []
    for k in range(w.shape[1]):
        used = d.trace.cp_link[:, k] >= 0
        links = np.unique(d.trace.cp_link[used, k])
        if used.any() and links.size == 1:
            out.append((int(links[0]), float(np.nanmean(w[used, k]))))
    return out


@block("findings")
def findings(sweep: Sweep) -> str:
    """The section V findings with the number that decides each, from the paper run.

    The verdict of a finding owned by another item says "see item N" (its section decides).
    """
    m = {(c, s): sweep.data(c, s).result.metrics for c, s, _ in _paper_pairs(sweep)}
    rows = []

    def row(sec, finding, number, verdict, where, item="—"):
        rows.append([sec, finding, number, verdict, where, item])

    fj = [m[("flacco", s)]["manip_jumps"] for s in SCENARIO_ORDER]
    row("V-A", "Flacco's control-point manipulability is smooth",
        f"Flacco `manip_jumps` SRDO / DRDO: {fmt(fj[0])} / {fmt(fj[1])}",
        "reproduced" if max(fj) == 0 else "not", "Fig. 6")
    dj = [m[(c, s)]["manip_jumps"] for c in ("ding", "escobedo") for s in SCENARIO_ORDER]
    row("V-A", "Ding's and Escobedo's control points jump, with sudden manipulability changes",
        "`manip_jumps` Ding SRDO / DRDO, Escobedo SRDO / DRDO: " + " / ".join(map(fmt, dj)),
        "reproduced" if min(dj) > 0 else "partly", "Fig. 6", "3")
    e_d, e_b = m[("ding", "drdo")]["ee_error_max"], m[("baseline", "drdo")]["ee_error_max"]
    row("V-A", "the discontinuity shows in Ding's EE path",
        f"`ee_error_max` DRDO Ding {fmt(e_d)} m vs baseline {fmt(e_b)} m",
        "reproduced" if e_d > 10 * e_b else "not", "Fig. 7")
    slots = _cp_slot_means(sweep.data("flacco", "drdo"))
    proximal = max((v for k, v in slots if k <= 4), default=np.nan)
    distal = min((v for k, v in slots if k >= 6), default=np.nan)
    rising = proximal < distal  # links 3-4 below links 6-7
    row("V-B", "control points near the base have low manipulability",
        "Flacco DRDO mean `w` by link: " + ", ".join(f"{k}: {fmt(v)}" for k, v in slots) + " m³",
        "reproduced" if rising else "partly", "Fig. 6")
    pa = [m[(c, s)]["projection_above_0_9"] for c in ("flacco", "ding", "escobedo")
          for s in SCENARIO_ORDER]
    row("V-B", "the avoidance direction is often along the least-manipulable axis",
        "`projection_above_0_9` Flacco, Ding, Escobedo (SRDO / DRDO): " + " / ".join(map(fmt, pa)),
        "reproduced" if max(pa) > 0 else "not", "Fig. 8")
    try:
        ref = sweep.data("baseline", "drdo [obstacle_enabled=False]").result.metrics
        row("V-C", "the no-obstacle baseline has small, non-zero jerk",
            f"`jerk_peak` {fmt(ref['jerk_peak'])} rad/s³, `jerk_limit_ratio` "
            f"{fmt(ref['jerk_limit_ratio'])}", "reproduced" if 0 < ref["jerk_limit_ratio"] < 0.1
            else "not", "Fig. 9(a)", "7")
    except Exception:  # a sweep without the reference run
        row("V-C", "the no-obstacle baseline has small, non-zero jerk", "no reference run",
            "—", "Fig. 9(a)", "7")
    fc = m[("flacco", "drdo")]
    row("V-C", "Flacco successfully avoids the obstacle",
        f"DRDO `min_clearance` {fmt(fc['min_clearance'])} m, `collision_time` "
        f"{fmt(fc['collision_time'])} s",
        "not: its links are hit between the control points (item 1)"
        if fc["collision_time"] > 0 else "reproduced", "Fig. 9(b)", "1")
    d = sweep.data("ding", "drdo")
    hit = np.flatnonzero(d.trace.self_clearance < SELF_CONTACT_TOLERANCE)
    t0 = float(d.trace.t[hit[0]]) if hit.size else float("nan")
    row("V-C", "Ding runs about 8 s, then self-collides",
        (f"kinematic plant: first self-collision (ground truth) at {fmt(t0)} s, "
         + str(d.trace.self_pair_names[d.trace.self_pair[hit[0]]]) if hit.size else
         "kinematic plant: no self-collision step (ground truth)"),
        "reproduced" if 7.0 <= t0 <= 10.0 else
        "not on the kinematic plant (it rode on the chatter, item 3); on PyBullet see item 4",
        "Fig. 9(c)", "4")
    e = sweep.data("escobedo", "drdo")
    ee = e.trace.ee_pos
    speed = np.r_[np.linalg.norm(np.diff(ee, axis=0), axis=1), 0.0] / e.trace.dt
    late = e.trace.t >= 4.0
    row("V-C", "Escobedo slows to a stop near the obstacle, low jerk after 4 s",
        f"DRDO EE speed after 4 s: min {fmt(float(speed[late][:-1].min()))} m/s",
        "not with eq. 17 from the EE (the authors' code; item 2)", "Fig. 9(d)", "2")
    aborts = [m[(c, s)]["cmd_would_abort"] for c in ("ding", "escobedo") for s in SCENARIO_ORDER]
    ratio = {c: m[(c, "drdo")]["jerk_limit_ratio"] for c in ("flacco", "ding", "escobedo")}
    row("V-C", "Ding's and Escobedo's restrictions are not smooth",
        "`cmd_would_abort` Ding, Escobedo (SRDO / DRDO): " + " / ".join(map(fmt, aborts))
        + "; `jerk_limit_ratio` DRDO " + ", ".join(f"{c} {fmt(v)}" for c, v in ratio.items()),
        "partly (item 5)", "Fig. 9, fig9s", "5")
    q6 = {c: m[(c, "drdo")]["jerk_peak_q6"] for c in ("flacco", "ding", "escobedo")}
    below = [c for c in ("flacco", "ding") if q6["escobedo"] < q6[c]]
    row("V-C", "Escobedo's q6 jerk is less pronounced than Flacco's and Ding's",
        "DRDO `jerk_peak_q6` " + ", ".join(f"{c} {fmt(v)}" for c, v in q6.items()) + " rad/s³",
        "reproduced" if len(below) == 2 else
        f"partly: below {below[0]}'s only" if below else "not", "Fig. 9")
    fl = sweep.data("flacco", "srdo").result.controller.params
    from oacfw_plugins.controllers._shapes import repulsion

    share = repulsion(0.3, 1.0, float(fl["rho"]), float(fl["alpha"]))
    row("V-D", "Flacco's force rises sharply at 0.3 m and quickly reaches its maximum",
        f"eq. (6) at 0.3 m: {fmt(share * 100)} % of V_max", "not" if share < 0.5 else "reproduced",
        "Fig. 10", "6")
    fs = sweep.data("flacco", "srdo").trace
    moved = float(np.linalg.norm(fs.q - fs.q[0], axis=1).max())
    row("V-D", "Flacco's force makes the robot quickly move away from the obstacle (SRDO)",
        "SRDO largest joint displacement from the start "
        + (f"{fmt(moved)} rad" if moved >= 1e-6 else "< 1e-6 rad"),
        "not: the robot never moves (eq. 10 only limits motion towards the obstacle, item 1)"
        if moved < 1e-3 else "see item 1", "Fig. 10", "1")
    vc = {c: m[(c, "srdo")]["vc_magnitude_max"] for c in ("flacco", "escobedo")}
    row("V-D", "Escobedo's force is mitigated by the EE velocity scaling (eq. 17)",
        "SRDO `vc_magnitude_max` " + ", ".join(f"{c} {fmt(v)}" for c, v in vc.items()) + " m/s",
        "see item 2", "Fig. 10", "2")
    return _table(["§", "finding of the paper", "number (paper run)", "oacfw", "figure", "item"],
                  rows, 6)
