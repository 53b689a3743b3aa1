"""The plant-sensitivity blocks of README.md and docs/suite.md, generated from a sweep on
several plants (``oacfw -m +experiment=plant-sensitivity-v1``; committed as its digest
``docs/data/plant-sensitivity-v1.jsonl.gz``)::

    python -m oacfw.reporting.readme docs/data/plant-sensitivity-v1.jsonl.gz README.md docs/suite.md

``plant-sensitivity``: per family, Kendall's tau of the rankings between every pair of plants
with its bootstrap interval, the first-ranked controller on each plant and how many
conclusions hold, flip or change.  ``plant-sensitivity-details``: the conclusions that do not
hold on every plant, and the per-seed differences of the ranked metric between plants
(:mod:`oacfw.reporting.sensitivity`).
"""

from __future__ import annotations


from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.runs import unversioned
from oacfw.reporting.sensitivity import (
    Sensitivity,
    agreement_table,
    compute,
    conclusions_table,
    spread_table,
)


#: the suite's families (plugin names): the blocks read a sweep of these on several plants
FAMILIES = ("approach", "crossing", "pick_place")


def _sensitivity(sweep: Sweep) -> Sensitivity:
    lb = sweep.leaderboard
    plants = {p for _, p in lb.rows}
    if len(plants) < 2 or not any(unversioned(f).split(" [", 1)[0] in FAMILIES
                                  for f in lb.scenarios):
        raise OtherSweep(f"{sweep.root}: not a plant-sensitivity run (the suite's families "
                         "on two or more plants)")
    return compute(lb)


def _footer(sweep: Sweep, s: Sensitivity) -> str:
    p = sweep.provenance({x for v in s.seeds.values() for x in v})
    return (f"{p.runs}, {len(s.controllers)} controllers, {p.seeds} per family and plant, "
            f"{p.span}; ranked on `{s.rank_metric}` "
            f"(mean rank over the seeds); τ = Kendall's tau-b of the controllers' mean "
            f"ranks, 95 % interval from {s.n_boot} bootstrap resamples of the seeds; a "
            "conclusion is the order of a pair of controllers or a controller's verdict "
            "against the baseline.")


@block("plant-sensitivity")
def plant_sensitivity(sweep: Sweep) -> str:
    """Ranking agreement across plants per family, and the conclusions kept."""
    s = _sensitivity(sweep)
    return agreement_table(s) + "\n\n" + _footer(sweep, s)


@block("plant-sensitivity-details")
def plant_sensitivity_details(sweep: Sweep) -> str:
    """The conclusions that flip or change, and the ranked metric's per-seed spread."""
    s = _sensitivity(sweep)
    ref = s.spreads[0].reference_plant if s.spreads else s.plants[0]
    return "\n".join([
        "Conclusions that do not hold on every plant (order: mean rank on "
        f"`{s.rank_metric}`; vs baseline: paired verdict on the same seeds):", "",
        conclusions_table(s), "",
        f"`{s.rank_metric}` per seed on each plant against `{ref}` (mean Δ over the seeds, "
        "95 % Student's t interval; mean range = max − min across the plants, averaged over "
        "the seeds):", "",
        spread_table(s, [s.rank_metric]), "", _footer(sweep, s)])
