"""The README's suite headline, generated from a suite run (``oacfw -m +experiment=suite-v1``):
``python -m oacfw.reporting.readme suite-v1/<run> README.md`` (see :mod:`.readme`).

``suite-ranking``: the overall ranking on the mean ``score`` with its bootstrap stability,
each controller's mean score and success rate per family, and its place on the secondary
``min_clearance`` ranking (the statistics of :mod:`oacfw.reporting.stats`, computed as the
sweep's ``stats.md``).
"""

from __future__ import annotations


from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.stats import compute

#: the suite's families (plugin names); a sweep without any is not a suite run
FAMILIES = ("approach", "crossing", "pick_place")


def _suite(sweep: Sweep):
    fams = [s for s in sweep.leaderboard.scenarios
            if s.split("-v", 1)[0] in FAMILIES]
    if not fams:
        raise OtherSweep(f"{sweep.root}: no suite run (families {', '.join(FAMILIES)})")
    plants = {p for _, p in sweep.leaderboard.rows}
    if plants != {"kinematic"}:  # suite-v1 is on the kinematic plant; a sweep on several
        # plants is a plant-sensitivity run, with its own blocks (.sensitivity_blocks)
        raise OtherSweep(f"{sweep.root}: runs on plants {', '.join(sorted(plants))}, not "
                         "a suite-v1 run (kinematic plant)")
    return compute(sweep.leaderboard)


@block("suite-ranking")
def suite_ranking(sweep: Sweep) -> str:
    """Ranking on the mean score (bootstrap intervals), success rates, the clearance rank."""
    st = _suite(sweep)
    short = {f: f.replace(" [perception_faults=True]", " + faults")
             .replace(" [perception_faults=False]", "") for f in st.families}
    head = ["position", "controller", f"mean {st.rank_metric} (95 % CI)", "P(first)",
            *(f"{short[f]}: {st.rank_metric} / success" for f in st.families),
            f"rank on {st.secondary_metric}"]
    rate = {(r.family, r.controller): r for r in st.rates if r.kind == "success"}
    second = {r.controller: r for r in st.secondary}
    rows = []
    for r in st.ranking:
        pos = (f"{r.position}" if r.position_ci[0] == r.position_ci[1]
               else f"{r.position} ({r.position_ci[0]}–{r.position_ci[1]})")
        c = second.get(r.controller)
        rows.append([pos, r.controller,
                     f"{r.score:.2f} [{r.score_ci[0]:.2f}, {r.score_ci[1]:.2f}]",
                     f"{100 * r.p_first:.0f} %",
                     *(f"{r.per_family[f]:.2f} / {rate[f, r.controller].k}/"
                       f"{rate[f, r.controller].n}" for f in st.families),
                     "—" if c is None else f"{c.position} ({c.score:.2f})"])
    lines = ["| " + " | ".join(head) + " |",
             "|---:|---|---:|---:|" + "---:|" * len(st.families) + "---:|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    p = sweep.provenance({s for v in st.seeds.values() for s in v})
    lines += ["", f"{p.runs}, {p.seeds} per family, {p.span}; ranked on the mean "
              f"`{st.rank_metric}` per family, then over "
              f"the families (position: 95 % bootstrap interval, {st.n_boot} resamples of "
              "the seeds); success = completed without a collision or self-collision step "
              f"(the score's safety gate); last column: position (mean rank) on "
              f"`{st.secondary_metric}`, the secondary view. The score's formula: "
              "[docs/suite.md](docs/suite.md#the-headline-score)."]
    return "\n".join(lines)
