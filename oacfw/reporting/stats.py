"""Paired statistics of a suite: every controller ran on the same seeds, so compare pairs.

Computed from a :class:`~oacfw.reporting.leaderboard.Leaderboard` (its groups of runs per
controller row, plant and scenario column; columns are versioned family instances such as
``crossing-v1 [perception_faults=true]``, so versions are never mixed).  Every test and
interval is scipy.stats'.

**Seeds of a family** are the union of the seeds run by any controller on it.  A seed a
controller has no run for is *missing*; a run that ``failed`` or is ``invalid`` has no
metrics.  Nothing of these is dropped silently:

* **Paired differences** (:func:`paired`), per family, controller and metric: ``d_i =
  x_i(controller) - x_i(reference)`` over the seeds where both have a value (the
  reference is the ``baseline`` row by default).  Reported: the number of pairs ``n``, the
  seeds without a partner and why (missing / failed / invalid / no value), the mean of
  ``d``, its 95 % confidence interval from Student's t (``scipy.stats.ttest_rel(...)
  .confidence_interval(0.95)``; none for n < 2 or when every ``d_i`` is equal), and the
  two-sided Wilcoxon signed-rank test of ``d`` (``scipy.stats.wilcoxon``, exact for small n
  without ties; none when every ``d_i`` is 0).  Whether a difference is "better" follows
  the metric's declared direction.
* **Rates** (:func:`rates`), per family and controller, over *all* seeds of the family:
  ``success`` = a ``completed`` run with no robot-obstacle collision step and no
  self-collision step (and ``success`` = 1 where the ``score`` metric recorded its safety
  gate, which also counts plant-reported contacts); ``collision`` = a run with a collision step, **or** a run that
  failed, is invalid or missing (counted as a collision: the benchmark cannot vouch for
  it), so the two rates are worst-case.  The counts of failed, invalid, missing and
  terminated runs are given with them.  95 % Wilson score intervals
  (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``).
* **Ranking** (:func:`ranking`), the headline: on the mean of the ``score`` metric
  (``oacfw_plugins.metrics.score``, in [0, 1], higher is better) over the seeds of a
  family, averaged over the families (each family weighs the same); a run without a score
  (failed, invalid, missing: nothing to vouch for) counts 0, and so does a run that did not
  complete (``terminated``).  The overall position orders those means (1 = best).
* **Secondary ranking** on one metric's ranks (``min_clearance``): per family and seed,
  controllers are ranked (average ranks for ties, ``scipy.stats.rankdata``; values within
  the metric's reproducibility tolerance, ``oacfw.run.reproduce.TOLERANCES``, are ties:
  round-off between two controllers that act alike is no order); a run without
  a value ranks last on that seed; a controller's value is its mean rank over the seeds of
  a family, averaged over the families.  It is a view, not the headline: a controller that
  abandons its task and flees maximises it (``tests/test_score.py``).
* Stability of both: ``n_boot`` bootstrap replicates resample, within each family, the
  seeds with replacement (the same seeds for every controller, so pairs stay pairs; a
  seeded ``numpy.random.Generator``); reported are the 95 % percentile interval of the
  value and of the position, and the fraction of replicates in which the controller ranks
  first.
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats as sps

from oacfw.reporting.leaderboard import USABLE, Group, Leaderboard, fmt, md_text
from oacfw.reporting.runs import BASELINE, Run, base_name
from oacfw.run.reproduce import TOLERANCES, Tolerance, metric_class

#: metrics compared in pairs (those present in the runs are used)
PAIRED_METRICS = ("score", "min_clearance", "collision_time", "ee_error_rms", "jerk_peak",
                  "time_stopped")
#: the headline: ranked on its mean per family (a run without it counts 0)
RANK_METRIC = "score"
#: the secondary view: ranked on its ranks per family and seed
SECONDARY_METRIC = "min_clearance"
LEVEL = 0.95


@dataclass
class Paired:
    """The paired comparison of one controller with the reference on one family."""

    family: str
    controller: str
    reference: str
    metric: str
    direction: str
    n_pairs: int
    unpaired: dict[str, int] = field(default_factory=dict)  # reason -> seeds
    mean_diff: float | None = None
    ci_low: float | None = None
    ci_high: float | None = None
    wilcoxon_stat: float | None = None
    p_value: float | None = None
    note: str = ""

    @property
    def verdict(self) -> str:
        """``better``/``worse`` (CI excludes 0 and p < 0.05), else ``no difference shown``."""
        if (self.p_value is None or self.ci_low is None or self.p_value >= 1 - LEVEL
                or self.ci_low <= 0.0 <= self.ci_high):
            return "no difference shown"
        lower = self.mean_diff < 0
        return "better" if lower == (self.direction == "lower") else "worse"


@dataclass
class Rate:
    """A success or collision rate of one controller on one family."""

    family: str
    controller: str
    kind: str  # "success" | "collision"
    k: int
    n: int
    ci_low: float
    ci_high: float
    counts: dict[str, int] = field(default_factory=dict)  # status -> runs (incl. missing)

    @property
    def rate(self) -> float:
        return self.k / self.n if self.n else math.nan


@dataclass
class Rank:
    """One controller's place in the overall ranking."""

    controller: str
    score: float  # mean over families of the mean (by="mean") or mean rank (by="rank")
    position: int
    score_ci: tuple[float, float]
    position_ci: tuple[int, int]
    p_first: float
    per_family: dict[str, float] = field(default_factory=dict)


@dataclass
class SuiteStats:
    """Everything :func:`compute` found."""

    reference: str | None
    rank_metric: str | None
    n_boot: int
    families: list[str]
    seeds: dict[str, list[int]]
    paired: list[Paired]
    rates: list[Rate]
    ranking: list[Rank]
    notes: list[str]
    secondary_metric: str | None = None
    secondary: list[Rank] = field(default_factory=list)


# --- the three analyses on plain numbers ---------------------------------------------
def paired(x: dict[int, float | None], ref: dict[int, float | None], seeds: Sequence[int],
           reasons: dict[int, str] | None = None, ref_reasons: dict[int, str] | None = None,
           **labels) -> Paired:
    """Paired difference ``x - ref`` over ``seeds`` (see the module docstring).

    Args:
        x, ref: seed -> value (``None``/absent = no value).
        seeds: the family's seeds.
        reasons, ref_reasons: seed -> why that side has no value (``missing``, ``failed``,
            ``invalid`` or ``no value``).
        labels: family, controller, reference, metric, direction.
    """
    reasons, ref_reasons = reasons or {}, ref_reasons or {}
    a, b, unpaired = [], [], {}
    for s in seeds:
        xa, xb = x.get(s), ref.get(s)
        if xa is None or xb is None:
            why = (f"controller {reasons.get(s, 'no value')}" if xa is None
                   else f"reference {ref_reasons.get(s, 'no value')}")
            unpaired[why] = unpaired.get(why, 0) + 1
            continue
        a.append(xa)
        b.append(xb)
    out = Paired(n_pairs=len(a), unpaired=unpaired, **labels)
    if not a:
        out.note = "no pairs"
        return out
    d = np.subtract(a, b)
    out.mean_diff = float(d.mean())
    if len(d) >= 2 and np.ptp(d) > 0:
        ci = sps.ttest_rel(a, b).confidence_interval(LEVEL)
        out.ci_low, out.ci_high = float(ci.low), float(ci.high)
    elif len(d) >= 2:
        out.note = "every difference equal"
        out.ci_low = out.ci_high = out.mean_diff
    if np.any(d != 0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy warns on ties / small n, answers anyway
            w = sps.wilcoxon(d)
        out.wilcoxon_stat, out.p_value = float(w.statistic), float(w.pvalue)
    else:
        out.note = "every difference is 0"
    return out


def wilson(k: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of k successes in n trials (scipy.stats.binomtest)."""
    if n == 0:
        return math.nan, math.nan
    ci = sps.binomtest(k, n).proportion_ci(confidence_level=LEVEL, method="wilson")
    return float(ci.low), float(ci.high)


def rank_scores(values: dict[str, dict[str, np.ndarray]], direction: str,
                tol: Tolerance | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Per family, controller -> its rank on each seed (1 = best; NaN = no value ranks last,
    ties averaged, ``scipy.stats.rankdata``).  ``values[family][controller]`` are aligned
    arrays over the family's seeds.  With ``tol`` (the metric's reproducibility tolerance,
    :data:`oacfw.run.reproduce.TOLERANCES`), values of one seed that agree within it are
    a tie (:func:`tie_within`): a re-run may move them that much, so their order is not a
    result (two controllers that act alike would otherwise rank 1 and 2 on every seed by
    their round-off)."""
    out = {}
    for fam, per in values.items():
        names = list(per)
        m = np.array([per[c] for c in names], float)  # (controllers, seeds)
        oriented = -m if direction == "higher" else m.copy()
        oriented[np.isnan(oriented)] = np.inf  # no value: last
        if tol is not None:
            oriented = np.column_stack([tie_within(col, tol) for col in oriented.T]) \
                if oriented.size else oriented
        r = sps.rankdata(oriented, axis=0, method="average")
        out[fam] = {c: r[i] for i, c in enumerate(names)}
    return out


def tie_within(col: np.ndarray, tol: Tolerance) -> np.ndarray:
    """``col`` (C,) with each value that agrees within ``tol`` with the smallest of a run of
    sorted values set to it (so that ``rankdata`` ties them): in ascending order, a value
    joins the current run when it agrees with the run's first value, else starts a run.
    Comparing with the run's first value, not the previous one, keeps a run from creeping
    along a chain of small steps."""
    out = col.copy()
    first = None
    for i in np.argsort(col, kind="stable").tolist():
        if first is not None and tol.agree(float(col[first]), float(col[i])):
            out[i] = col[first]
        else:
            first = i
    return out


def ranking(values: dict[str, dict[str, np.ndarray]], direction: str, n_boot: int = 2000,
            seed: int = 0, by: str = "rank", tol: Tolerance | None = None) -> list[Rank]:
    """Overall ranking with bootstrap stability (see the module docstring).

    Args:
        values: family -> controller -> values over the family's seeds (NaN = no value);
            every family has the same controllers.
        direction: ``"lower"`` or ``"higher"`` is better.
        n_boot: bootstrap replicates.
        seed: seeds the resampling generator.
        by: ``"rank"``: on the mean rank per family (NaN ranks last; ``Rank.score`` is a
            mean rank, lower is better); ``"mean"``: on the mean value per family (NaN
            counts 0; ``Rank.score`` is that mean, better in ``direction``).
        tol: with ``by="rank"``, values of a seed within it are a tie (:func:`rank_scores`).
    """
    if by not in ("rank", "mean"):
        raise ValueError(f"by={by!r}: expected 'rank' or 'mean'")
    fams = list(values)
    if by == "rank":
        ranks = rank_scores(values, direction, tol)
    else:
        ranks = {f: {c: np.nan_to_num(np.asarray(v, float), nan=0.0) for c, v in per.items()}
                 for f, per in values.items()}
    names = list(ranks[fams[0]]) if fams else []
    if not names:
        return []
    R = {f: np.array([ranks[f][c] for c in names]) for f in fams}  # (controllers, seeds)
    sign = -1.0 if by == "mean" and direction == "higher" else 1.0  # positions: low = best

    def scores(idx: dict[str, np.ndarray] | None) -> np.ndarray:
        return np.mean([(R[f] if idx is None else R[f][:, idx[f]]).mean(axis=1)
                        for f in fams], axis=0)

    def positions(s: np.ndarray) -> np.ndarray:
        """Competition ranks (1 = best) along the last axis: (..., controllers)."""
        return sps.rankdata(sign * s, axis=-1, method="min").astype(int)

    base = scores(None)
    rng = np.random.default_rng(seed)
    boot_s = np.empty((n_boot, len(names)))
    for b in range(n_boot):
        idx = {f: rng.integers(0, R[f].shape[1], R[f].shape[1]) for f in fams}
        boot_s[b] = scores(idx)
    boot_p = positions(boot_s)  # every replicate in one call
    lo, hi = (1 - LEVEL) / 2 * 100, (1 + LEVEL) / 2 * 100
    pos = positions(base)
    out = []
    for i, c in enumerate(names):
        out.append(Rank(
            controller=c, score=float(base[i]), position=int(pos[i]),
            score_ci=(float(np.percentile(boot_s[:, i], lo)),
                      float(np.percentile(boot_s[:, i], hi))),
            position_ci=(int(np.percentile(boot_p[:, i], lo, method="lower")),
                         int(np.percentile(boot_p[:, i], hi, method="higher"))),
            p_first=float(np.mean(boot_p[:, i] == 1)),
            per_family={f: float(R[f][i].mean()) for f in fams}))
    return sorted(out, key=lambda r: (r.position, r.controller))


# --- from a leaderboard --------------------------------------------------------------
def _by_seed(runs: list[Run], key: str | None) -> tuple[dict[int, float | None], dict[int, str],
                                                        dict[int, Run]]:
    """seed -> value, seed -> why there is none, seed -> the run (first of duplicates)."""
    vals, why, first = {}, {}, {}
    for r in sorted(runs, key=lambda r: str(r.path)):
        s = r.result.seed
        if s in first:
            continue
        first[s] = r
        st = r.result.status
        v = r.values.get(key) if key else None
        if st not in USABLE:
            why[s] = st
            v = None
        elif key and (v is None or not math.isfinite(v)):
            why[s], v = "no value", None
        vals[s] = v
    return vals, why, first


def compute(lb: Leaderboard, reference: str = BASELINE, metrics: Sequence[str] | None = None,
            rank_metric: str = RANK_METRIC, n_boot: int = 2000, seed: int = 0,
            secondary_metric: str | None = SECONDARY_METRIC) -> SuiteStats:
    """Paired differences, rates and the rankings of every family of ``lb``: the headline
    on the mean of ``rank_metric``, the secondary view on the ranks of
    ``secondary_metric`` (``None``: none)."""
    metrics = [m for m in (metrics or PAIRED_METRICS) if m in lb.info]
    notes: list[str] = []

    def group(row, f) -> list[Run]:
        return lb.groups.get((*row, f), Group()).runs

    fams = [s for s in lb.scenarios if any(group(r, s) for r in lb.rows)]
    seeds = {f: sorted({r.result.seed for row in lb.rows for r in group(row, f)})
             for f in fams}
    rows = [row for row in lb.rows if any(group(row, f) for f in fams)]
    absent = [lb.row_label(r) for r in lb.rows if r not in rows]
    if absent:
        notes.append(f"not run on any family (not ranked): {', '.join(absent)}")

    # rates
    rates = []
    for f in fams:
        for row in rows:
            _, why, first = _by_seed(group(row, f), None)
            counts = {"missing": sum(s not in first for s in seeds[f])}
            ok = coll = 0
            for s in seeds[f]:
                r = first.get(s)
                if r is None:
                    coll += 1
                    continue
                st = r.result.status
                counts[st] = counts.get(st, 0) + 1
                v = r.values
                hit = (v.get("collision_steps") or 0) > 0
                self_hit = (v.get("self_collision_steps") or 0) > 0
                if st not in USABLE or hit:
                    coll += 1
                gate = v.get("success")  # the score's safety gate, where recorded
                gated = gate is not None and gate < 1  # e.g. a plant-reported contact
                if st == "completed" and not hit and not self_hit and not gated:
                    ok += 1
            n = len(seeds[f])
            label = lb.row_label(row)
            counts = {k: c for k, c in counts.items() if c}
            rates.append(Rate(f, label, "success", ok, n, *wilson(ok, n), counts))
            rates.append(Rate(f, label, "collision", coll, n, *wilson(coll, n), counts))
    # paired differences
    pairs = []
    refs = [row for row in rows if base_name(row[0]) == reference]
    if not refs:
        notes.append(f"no {reference!r} runs: no paired differences")
    for f in fams:
        for ref_row in refs:
            for row in rows:
                if row == ref_row or row[1] != ref_row[1]:
                    continue
                for m in metrics:
                    x, xw, _ = _by_seed(group(row, f), m)
                    y, yw, _ = _by_seed(group(ref_row, f), m)
                    xw.update({s: "missing" for s in seeds[f] if s not in x})
                    yw.update({s: "missing" for s in seeds[f] if s not in y})
                    pairs.append(paired(x, y, seeds[f], xw, yw, family=f,
                                        controller=lb.row_label(row),
                                        reference=lb.row_label(ref_row), metric=m,
                                        direction=lb.info[m].direction))
    # rankings
    def rank_on(metric: str, by: str) -> list[Rank]:
        if metric not in lb.info or not fams or not rows:
            notes.append(f"rank metric {metric!r} not in the runs: no ranking on it")
            return []
        values = {}
        for f in fams:
            values[f] = {}
            for row in rows:
                v, _, first = _by_seed(group(row, f), metric)
                if by == "mean":  # only a completed run earns its score
                    v = {s: (x if first[s].result.status == "completed" else None)
                         for s, x in v.items()}
                values[f][lb.row_label(row)] = np.array(
                    [np.nan if v.get(s) is None else v[s] for s in seeds[f]], float)
        info = lb.info[metric]
        return ranking(values, info.direction, n_boot, seed, by=by,
                       tol=TOLERANCES[metric_class(metric, info.unit)])

    ranks = rank_on(rank_metric, "mean")
    second = rank_on(secondary_metric, "rank") if secondary_metric else []
    return SuiteStats(reference if refs else None, rank_metric if ranks else None, n_boot,
                      fams, seeds, pairs, rates, ranks, notes,
                      secondary_metric if second else None, second)


# --- writers -------------------------------------------------------------------------
def _ci(lo, hi) -> str:
    return "—" if lo is None else f"[{fmt(lo)}, {fmt(hi)}]"


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


@dataclass
class Section:
    """One table of the report: rendered to Markdown and to HTML from the same cells."""

    title: str
    intro: str
    header: list[str]
    right: list[bool]  # right-aligned (numeric) columns
    rows: list[list[str]]


def sections(st: SuiteStats) -> list[Section]:
    """The ranking, the rates and the paired differences as tables."""
    out = []

    def table(ranks: list[Rank]) -> list[list[str]]:
        rows = []
        for r in ranks:
            pci = (f"{r.position_ci[0]}" if r.position_ci[0] == r.position_ci[1]
                   else f"{r.position_ci[0]}–{r.position_ci[1]}")
            rows.append([str(r.position), r.controller, f"{r.score:.2f}",
                         f"[{r.score_ci[0]:.2f}, {r.score_ci[1]:.2f}]", pci, _pct(r.p_first),
                         *(f"{r.per_family[f]:.2f}" for f in st.families)])
        return rows

    right = [True, False, True, True, True, True, *([True] * len(st.families))]
    boot = (f"95 % intervals and P(first) from {st.n_boot} bootstrap resamples of the seeds "
            "within each family.")
    if st.ranking:
        out.append(Section(
            "Ranking",
            f"Mean `{st.rank_metric}` over the seeds of each family (a failed, invalid, "
            "missing or terminated run counts 0), then over the families (each family "
            f"weighs the same); higher is better. {boot}",
            ["position", "controller", f"mean {st.rank_metric}", "95 % CI", "position 95 % CI",
             "P(first)", *st.families], right, table(st.ranking)))
    if st.secondary:
        out.append(Section(
            f"Ranking on {st.secondary_metric} (secondary view)",
            f"Rank on `{st.secondary_metric}` per family and seed (1 = best; values within "
            "the metric's reproducibility tolerance tie; a failed, invalid or missing run "
            "ranks last), mean over the seeds, then over the families. "
            f"Not the headline: fleeing from the task maximises it. {boot}",
            ["position", "controller", "mean rank", "95 % CI", "position 95 % CI", "P(first)",
             *st.families], right, table(st.secondary)))
    if st.rates:
        by = {(r.family, r.controller, r.kind): r for r in st.rates}
        rows = []
        for f in st.families:
            for c in dict.fromkeys(r.controller for r in st.rates if r.family == f):
                ok, hit = by[(f, c, "success")], by[(f, c, "collision")]
                rows.append([f, c, f"{ok.k}/{ok.n} ({_pct(ok.rate)})",
                             f"[{_pct(ok.ci_low)}, {_pct(ok.ci_high)}]",
                             f"{hit.k}/{hit.n} ({_pct(hit.rate)})",
                             f"[{_pct(hit.ci_low)}, {_pct(hit.ci_high)}]",
                             ", ".join(f"{n} {w}" for w, n in ok.counts.items())])
        out.append(Section(
            "Success and collision rates",
            "Over every seed of the family: success = completed without a collision or "
            "self-collision step (the score's safety gate); collision = a collision step, or a failed, invalid or "
            "missing run (worst case). 95 % Wilson intervals.",
            ["family", "controller", "success", "95 % CI", "collision", "95 % CI", "runs"],
            [False, False, True, True, True, True, False], rows))
    if st.paired:
        rows = []
        for p in st.paired:
            rows.append([p.family, p.controller,
                         f"{p.metric} {'↓' if p.direction == 'lower' else '↑'}",
                         str(p.n_pairs), "—" if p.mean_diff is None else fmt(p.mean_diff),
                         _ci(p.ci_low, p.ci_high),
                         "—" if p.p_value is None else f"{p.p_value:.3g}",
                         p.verdict + (f" ({p.note})" if p.note else ""),
                         ", ".join(f"{n} {w}" for w, n in p.unpaired.items()) or "—"])
        out.append(Section(
            f"Paired differences to {st.reference}",
            "Δ = controller − reference on the same seed: mean Δ with its 95 % CI (Student's "
            "t), two-sided Wilcoxon signed-rank p, n pairs; seeds without a partner are "
            "listed. Verdict: better/worse when the CI excludes 0 and p < 0.05 (in the "
            "metric's direction), else no difference shown.",
            ["family", "controller", "metric", "n", "mean Δ", "95 % CI", "Wilcoxon p",
             "verdict", "unpaired"],
            [False, False, False, True, True, True, True, False, False], rows))
    return out


def to_markdown(st: SuiteStats, level: int = 2) -> str:
    """:func:`sections` as Markdown under a ``Statistics`` heading of ``level``."""
    h = "#" * level
    out = [f"{h} Statistics", ""]
    for sec in sections(st):  # intros are oacfw's text (`metric` in code spans)
        out += [f"{h}# {md_text(sec.title)}", "", sec.intro, "",
                "| " + " | ".join(map(md_text, sec.header)) + " |",
                "|" + "|".join("---:" if r else "---" for r in sec.right) + "|",
                *("| " + " | ".join(map(md_text, row)) + " |" for row in sec.rows), ""]
    out += [f"_{md_text(n)}_" for n in st.notes]
    return "\n".join(out) + "\n"


def to_html(st: SuiteStats) -> str:
    """:func:`sections` as an HTML fragment (for the leaderboard page)."""
    import html

    e = html.escape
    out = ["<h2>Statistics</h2>"]
    for sec in sections(st):
        def cell(tag, text, right):
            cls = ' class="num"' if right else ""
            return f"<{tag}{cls}>{e(text)}</{tag}>"
        head = "".join(cell("th", h, r) for h, r in zip(sec.header, sec.right))
        body = "".join("<tr>" + "".join(cell("td", c, r) for c, r in zip(row, sec.right))
                       + "</tr>" for row in sec.rows)
        out.append(f"<h3>{e(sec.title)}</h3><p><small>{e(sec.intro)}</small></p>"
                   f'<div class="wrap"><table><thead><tr>{head}</tr></thead>'
                   f"<tbody>{body}</tbody></table></div>")
    out += [f"<p><small>{e(n)}</small></p>" for n in st.notes]
    return "\n".join(out)


def write_csv(st: SuiteStats, path: Path) -> None:
    """One long table: ``section`` = ranking, rate or paired; empty cells = not defined."""
    cols = ["section", "family", "controller", "reference", "metric", "estimate", "ci_low",
            "ci_high", "n", "k", "statistic", "p_value", "position", "position_ci_low",
            "position_ci_high", "p_first", "detail"]
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        for section, metric, ranks in (("ranking", st.rank_metric, st.ranking),
                                       ("ranking_secondary", st.secondary_metric, st.secondary)):
            for r in ranks:
                w.writerow(dict(section=section, controller=r.controller, metric=metric,
                                estimate=r.score, ci_low=r.score_ci[0], ci_high=r.score_ci[1],
                                position=r.position, position_ci_low=r.position_ci[0],
                                position_ci_high=r.position_ci[1], p_first=r.p_first,
                                detail="; ".join(f"{f}={v!r}" for f, v in r.per_family.items())))
        for r in st.rates:
            w.writerow(dict(section=f"rate_{r.kind}", family=r.family, controller=r.controller,
                            estimate=r.rate, ci_low=r.ci_low, ci_high=r.ci_high, n=r.n, k=r.k,
                            detail="; ".join(f"{k}={v}" for k, v in r.counts.items())))
        for p in st.paired:
            w.writerow(dict(section="paired", family=p.family, controller=p.controller,
                            reference=p.reference, metric=p.metric, estimate=p.mean_diff,
                            ci_low=p.ci_low, ci_high=p.ci_high, n=p.n_pairs,
                            statistic=p.wilcoxon_stat, p_value=p.p_value,
                            detail="; ".join([*(f"{k}={v}" for k, v in p.unpaired.items()),
                                              *([p.note] if p.note else [])])))


__all__ = ["PAIRED_METRICS", "RANK_METRIC", "SECONDARY_METRIC", "Paired", "Rank", "Rate", "Section", "SuiteStats", "compute",
           "paired", "ranking", "rank_scores", "sections", "to_html", "to_markdown", "wilson",
           "write_csv"]
