"""The suite headline's reproducibility: what a re-run of a whole suite must give.

A run's metrics are held per run by :func:`oacfw.run.reproduce.compare`, but a numerically
sensitive run's are not (its re-runs on one machine's numerical paths already part).  What
the README reports of them is an aggregate over the seeds, the headline of
:mod:`oacfw.reporting.suite_blocks`; that is what the contract holds for them:

* **exactly:** the controllers ranked, every position and its bootstrap interval, every
  success count per family (``k`` of ``n``);
* **within** :data:`HEADLINE_TOLERANCE`: every mean score (per family and over the families)
  and its interval's bounds, and every ``P(first)``.

A plant-sensitivity run's headline (:func:`compare_plant_headline`) is held exactly: its
Kendall taus, the controllers first on each plant and every conclusion's verdict.

``tools/numerical_spread.py`` re-runs every run of the suite digest on three numerical paths
and checks this headline on each; ``docs/reproducibility.md`` shows how far it moved.

A suite re-run elsewhere is checked against the committed one with::

    python -m oacfw.reporting.headline_reproduce docs/data/suite-v1.jsonl.gz <sweep dir> \
        --sensitive docs/data/numerical-spread.json.gz
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import sys
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

from oacfw.errors import OacfwError
from oacfw.reporting.readme import Sweep
from oacfw.reporting.stats import compute
from oacfw.run.reproduce import Comparison, Mismatch, compare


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


class _Checks:
    """A :class:`Comparison` being filled by exact and absolute-tolerance checks."""

    def __init__(self, what: str):
        self.out = Comparison(what)

    def exact(self, what: str, x, y) -> None:
        """``x`` and ``y`` equal (two NaNs are equal)."""
        nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
        if x != y and not nan:
            self.out.mismatches.append(Mismatch(what, x, y, "exact"))

    def near(self, what: str, x: float, y: float, abs_tol: float) -> None:
        """``|x - y| <= abs_tol``."""
        if abs(x - y) > abs_tol:
            self.out.mismatches.append(Mismatch(what, x, y, f"abs {abs_tol:g}"))


def compare_headline(recorded: Sweep, again: Sweep,
                     tol: HeadlineTolerance = HEADLINE_TOLERANCE) -> Comparison:
    """Compare a re-run suite's headline with the recorded one (see the module)."""
    a, b = compute(recorded.leaderboard), compute(again.leaderboard)
    check = _Checks("the suite headline")
    out, exact, near = check.out, check.exact, check.near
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


def compare_plant_headline(recorded: Sweep, again: Sweep) -> Comparison:
    """Compare a re-run plant-sensitivity run's headline (:mod:`.sensitivity`: the README's
    plant-sensitivity block) with the recorded one, exactly: every Kendall tau and its
    interval's bounds (functions of the controllers' mean ranks over the seeds, which a
    score moved within round-off leaves), the controllers first on each plant, and every
    conclusion's state on each plant and its verdict."""
    from oacfw.reporting.sensitivity import compute as sensitivity

    a, b = sensitivity(recorded.leaderboard), sensitivity(again.leaderboard)
    check = _Checks("the plant-sensitivity headline")
    out, exact = check.out, check.exact
    for key in ("plants", "families", "controllers"):
        exact(key, getattr(a, key), getattr(b, key))
    if out.mismatches:
        return out
    tau = {(g.family, g.plant_a, g.plant_b): g for g in b.agreement}
    for g in a.agreement:
        h = tau.get((g.family, g.plant_a, g.plant_b))
        for attr in ("tau", "ci_low", "ci_high"):
            exact(f"{g.family}: {attr} {g.plant_a}–{g.plant_b}", getattr(g, attr),
                  None if h is None else getattr(h, attr))
    for (f, plant), ranks in a.mean_rank.items():
        other = b.mean_rank.get((f, plant), {})
        first = sorted(c for c, r in ranks.items() if r == min(ranks.values()))
        exact(f"{f}: first on {plant}", first,
              sorted(c for c, r in other.items() if other and r == min(other.values())))
    concl = {(c.family, c.kind, c.subject): c for c in b.conclusions}
    for c in a.conclusions:
        d = concl.get((c.family, c.kind, c.subject))
        exact(f"{c.family}: {c.subject} ({c.kind})", (c.per_plant, c.verdict),
              None if d is None else (d.per_plant, d.verdict))
    return out


@dataclass
class SuiteCheck:
    """A re-run suite against the recorded one: each run (paired by config hash) and the
    headline.

    Attributes:
        runs: one comparison per run found in both.
        missing: config hashes recorded but not re-run, and re-run but not recorded.
        headline: the headline's comparison.
    """

    runs: list[Comparison]
    missing: list[str]
    headline: Comparison

    @property
    def ok(self) -> bool:  # noqa: D102
        return self.headline.ok and not self.missing and all(c.ok for c in self.runs)

    def __str__(self) -> str:
        sens = [c for c in self.runs if c.sensitive]
        lines = [f"{sum(c.ok for c in self.runs)} of {len(self.runs)} runs within the "
                 f"reproducibility contract ({len(sens)} compared as numerically sensitive: "
                 "outcome only)"]
        lines += [str(c) for c in self.runs if not c.ok or c.moved]
        lines += [f"not in both: {m}" for m in self.missing]
        lines.append(str(self.headline))
        lines.append("within the contract" if self.ok else "outside the contract")
        return "\n".join(lines)


def check_suite(recorded: Sweep, again: Sweep, sensitive: Collection[str] = ()) -> SuiteCheck:
    """Compare every run of ``again`` with the run of ``recorded`` of its config hash
    (:func:`oacfw.run.reproduce.compare`, ``sensitive``: the config hashes of numerically
    sensitive runs) and the two headlines (:func:`compare_headline`, or
    :func:`compare_plant_headline` for runs on several plants)."""
    a = {r.result.config_hash: r.result for r in recorded.runs}
    b = {r.result.config_hash: r.result for r in again.runs}
    missing = ([f"{h} ({a[h].controller.name} on {a[h].scenario_id} seed {a[h].seed}): "
                "recorded, not re-run" for h in a if h not in b]
               + [f"{h} ({b[h].controller.name} on {b[h].scenario_id} seed {b[h].seed}): "
                  "re-run, not recorded" for h in b if h not in a])
    runs = [compare(a[h], b[h], sensitive=h in sensitive) for h in a if h in b]
    plants = {r.result.plant.name for r in recorded.runs}
    headline = (compare_plant_headline if len(plants) > 1 else compare_headline)
    return SuiteCheck(runs, missing, headline(recorded, again))


def sensitive_hashes(measurement: str | Path) -> set[str]:
    """The config hashes of the runs a measurement of ``tools/numerical_spread.py`` names
    numerically sensitive (a ``.json`` or ``.json.gz`` file)."""
    raw = Path(measurement).read_bytes()
    try:
        report = json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
        at = dict(zip(report["runs"], report["config_hashes"]))
        return {at[run] for run in report["sensitive"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise OacfwError(f"{measurement}: not a measurement of tools/numerical_spread.py "
                         f"(runs, config_hashes, sensitive): {type(exc).__name__}: {exc}")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m oacfw.reporting.headline_reproduce RECORDED AGAIN [--sensitive M]``."""
    ap = argparse.ArgumentParser(
        prog="python -m oacfw.reporting.headline_reproduce",
        description="Check a re-run suite against a recorded one under oacfw's "
                    "reproducibility contract: every run (paired by config hash) and the "
                    "suite headline. Exit status 1 when anything is outside it.")
    ap.add_argument("recorded", help="the recorded suite: a sweep directory or a digest "
                                     "(e.g. docs/data/suite-v1.jsonl.gz)")
    ap.add_argument("again", help="the re-run suite: a sweep directory or a digest")
    ap.add_argument("--sensitive", metavar="MEASUREMENT", default=None,
                    help="the runs to compare by their outcome only: a measurement of "
                         "tools/numerical_spread.py (docs/data/numerical-spread.json.gz)")
    args = ap.parse_args(argv)
    try:
        sensitive = sensitive_hashes(args.sensitive) if args.sensitive else set()
        result = check_suite(Sweep.load(args.recorded), Sweep.load(args.again), sensitive)
    except (OacfwError, OSError) as exc:  # OSError: a path that is not there or unreadable
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(result)
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
