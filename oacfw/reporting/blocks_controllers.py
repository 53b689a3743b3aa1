"""The generated blocks of docs/controllers.md: the board of every controller in a sweep and
the verdict on oacfw_ref's four claims (issue 13).

``python -m oacfw.reporting.readme SWEEP docs/controllers.md`` with ``SWEEP`` a sweep that
ran the new controllers beside the paper's, e.g. ``oacfw -m +experiment=paper
hydra.sweeper.params.+controller=baseline,flacco,ding,escobedo,velocity_damper,cbf,oacfw_ref``.
Every scenario and controller found in the sweep gets a row (kinematic plant, the lowest
seed of each pair, as :meth:`~oacfw.reporting.readme.Sweep.find`).
"""

from __future__ import annotations

from dataclasses import dataclass

from oacfw.reporting.blocks import _table, fmt
from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.runs import PAPER_CONTROLLERS
from oacfw.reporting.suite_blocks import FAMILIES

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
    if not {s.split(" [", 1)[0] for _, s, _ in keys} & {"srdo", "drdo"}:
        raise OtherSweep(f"{sweep.root}: no SRDO/DRDO run (the suite has its own block)")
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


@dataclass
class Claims:
    """oacfw_ref's four claims on one scene (a scenario, or a family instance and seed)."""

    free: bool  # collision-free (obstacles and self) wherever any controller is
    n_free: int  # controllers that were collision-free
    violations: float  # commanded acceleration + jerk violations [steps]
    jumps: float  # control-point jumps [events]
    error: float | None  # oacfw_ref's EE error RMS [m]
    best: float | None  # best EE error RMS of Flacco, Ding, Escobedo [m]
    best_by: str

    @property
    def no_violation(self) -> bool:
        return self.violations == 0

    @property
    def no_jump(self) -> bool:
        return self.jumps == 0

    @property
    def tracking(self) -> bool:
        return self.best is None or (self.error is not None and self.error <= self.best)

    @property
    def verdict(self) -> tuple[bool, bool, bool, bool]:
        return (self.free, self.no_violation, self.no_jump, self.tracking)


def _claims(by_controller: dict[str, dict]) -> Claims:
    """The claims from each controller's metric values on the same scene."""
    v = by_controller[REFERENCE]
    n_free = sum(not _collided(x) for x in by_controller.values())
    paper = [(x["ee_error_rms"], c) for c, x in by_controller.items()
             if c in PAPER_CONTROLLERS[1:] and x.get("ee_error_rms") is not None]
    best, who = min(paper) if paper else (None, "-")
    return Claims(free=not n_free or not _collided(v), n_free=n_free,
                  violations=(v.get("cmd_acc_violations") or 0)
                  + (v.get("cmd_jerk_violations") or 0),
                  jumps=v.get("cp_switches") or 0, error=v.get("ee_error_rms"),
                  best=best, best_by=who)


def _yes(ok: bool) -> str:
    return "yes" if ok else "NO"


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
        c = _claims({c: vals[c, s] for c in ctrls if (c, s) in vals})
        held += sum(c.verdict)
        total += 4
        rows.append([s, f"{_yes(c.free)} ({c.n_free} of {len(ctrls)} free)",
                     f"{_yes(c.no_violation)} ({fmt(c.violations)})",
                     f"{_yes(c.no_jump)} ({fmt(c.jumps)})",
                     f"{_yes(c.tracking)} ({fmt(c.error)} / {fmt(c.best)} {c.best_by})"])
    return (_table(head, rows, 1) + f"\n\n{held} of {total} claims hold on this sweep "
            "(kinematic plant).")


@block("suite-claims")
def suite_claims(sweep: Sweep) -> str:
    """oacfw_ref's four claims on a suite run, counted over the seeds of each family
    instance (kinematic plant): in how many (family, seed) scenes each claim holds."""
    scenes: dict[tuple[str, int], dict[str, dict]] = {}
    for r in sweep.runs:
        c, fam, plant = sweep._keys[id(r)]
        if plant != "kinematic" or fam.split(" [", 1)[0] not in FAMILIES:
            continue
        scenes.setdefault((fam, r.result.seed), {})[c] = (
            r.values if r.result.status in ("completed", "terminated")
            else {"collision_steps": 1})  # a failed run counts as not collision-free
    if not scenes:
        raise OtherSweep(f"{sweep.root}: no suite run (families {', '.join(FAMILIES)})")
    fams = sorted({f for f, _ in scenes})
    head = ["family", "seeds", "collision-free where any is", "no cmd limit violation",
            "no control-point jump", "EE error RMS <= best of the paper's three"]
    rows, held, total = [], [0] * 4, 0
    for f in fams:
        claims = [_claims(by_c) for (g, _), by_c in sorted(scenes.items())
                  if g == f and REFERENCE in by_c]
        counts = [sum(c.verdict[i] for c in claims) for i in range(4)]
        held = [h + k for h, k in zip(held, counts)]
        total += len(claims)
        rows.append([f, str(len(claims)), *(f"{k}/{len(claims)}" for k in counts)])
    rows.append(["all", str(total), *(f"{k}/{total}" for k in held)])
    return _table(head, rows, 2)
