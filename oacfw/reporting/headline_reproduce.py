"""The suite headline's reproducibility: what a re-run of a whole suite must give.

A run's metrics are held per run by :func:`oacfw.run.reproduce.compare`, but a numerically
sensitive run's are not (its re-runs on one machine's numerical paths already part).  What
the README reports of them is an aggregate over the seeds, the headline of
:mod:`oacfw.reporting.suite_blocks`; that is what the contract holds for them:

* **exactly:** the controllers ranked, every position and its bootstrap interval, every
  success count per family (``k`` of ``n``);
* **within** :data:`HEADLINE_TOLERANCE`: every mean score (per family and over the families)
  and its interval's bounds, and every ``P(first)``.

``tools/numerical_spread.py`` re-runs every run of the suite digest on three numerical paths
and checks this headline on each; ``docs/reproducibility.md`` shows how far it moved.
"""

from __future__ import annotations

from dataclasses import dataclass

from oacfw.reporting.readme import Sweep
from oacfw.reporting.stats import compute
from oacfw.run.reproduce import Comparison, Mismatch


@dataclass(frozen=True)
class HeadlineTolerance:
    """How far a re-run suite's headline may be from the recorded one (absolute).

    Attributes:
        score: a mean score (per family or over the families) or its interval's bound
            (scores are in [0, 1]).
        p_first: a bootstrap probability of ranking first (in [0, 1]).
    """

    score: float
    p_first: float


#: docs/reproducibility.md: the headline's spread across numerical paths behind it
HEADLINE_TOLERANCE = HeadlineTolerance(score=0.01, p_first=0.005)


def compare_headline(recorded: Sweep, again: Sweep,
                     tol: HeadlineTolerance = HEADLINE_TOLERANCE) -> Comparison:
    """Compare a re-run suite's headline with the recorded one (see the module)."""
    a, b = compute(recorded.leaderboard), compute(again.leaderboard)
    out = Comparison("the suite headline")

    def exact(what, x, y):
        if x != y:
            out.mismatches.append(Mismatch(what, x, y, "exact"))

    def near(what, x, y, abs_tol):
        if abs(x - y) > abs_tol:
            out.mismatches.append(Mismatch(what, x, y, f"abs {abs_tol:g}"))

    exact("families", a.families, b.families)
    exact("controllers ranked", sorted(r.controller for r in a.ranking),
          sorted(r.controller for r in b.ranking))
    if out.mismatches:
        return out
    again_rank = {r.controller: r for r in b.ranking}
    for r in a.ranking:
        s, c = again_rank[r.controller], r.controller
        exact(f"{c}: position", r.position, s.position)
        exact(f"{c}: position interval", tuple(r.position_ci), tuple(s.position_ci))
        near(f"{c}: mean score", r.score, s.score, tol.score)
        for i, bound in enumerate(("low", "high")):
            near(f"{c}: mean score's interval ({bound})", r.score_ci[i], s.score_ci[i],
                 tol.score)
        near(f"{c}: P(first)", r.p_first, s.p_first, tol.p_first)
        for f in a.families:
            near(f"{c} on {f}: mean score", r.per_family[f], s.per_family[f], tol.score)
    again_rates = {(r.family, r.controller, r.kind): r for r in b.rates}
    for r in a.rates:
        s = again_rates.get((r.family, r.controller, r.kind))
        exact(f"{r.controller} on {r.family}: {r.kind}", (r.k, r.n),
              None if s is None else (s.k, s.n))
    return out
