"""Plant sensitivity: do a sweep's rankings and conclusions survive a change of simulator?

``python -m oacfw.reporting.sensitivity SWEEP [-o sensitivity.md]`` on a sweep that ran the
same controllers, families and seeds on several plants (``oacfw -m
+experiment=plant-sensitivity-v1``: kinematic, pybullet, mujoco).  Computed per family (a
leaderboard column, e.g. ``crossing-v1``), every statistic scipy.stats':

* **Ranked metric**: the headline score ``score`` (issue 21's metric plugin: in [0, 1],
  higher is better) when the runs have it, else ``min_clearance`` (higher is better).
  Per plant and seed the controllers are ranked on it (1 = best; ties averaged, values
  within the metric's reproducibility tolerance being ties; a run without a value ranks
  last: :func:`oacfw.reporting.stats.rank_scores`), and a
  controller's place on a plant is its mean rank over the seeds.
* **Agreement of the rankings** (:class:`Agreement`), for every pair of plants: Kendall's
  tau-b of the controllers' mean ranks (``scipy.stats.kendalltau``; 1 = the same order,
  -1 = reversed), with a 95 % percentile interval from ``n_boot`` bootstrap resamples of
  the seeds (the same seeds on every plant and for every controller: a seed is one scenario
  instance; a seeded ``numpy.random.Generator``).  Replicates where tau is undefined (all
  controllers tied on a plant) are left out and counted.
* **Per-seed spread across plants** (:class:`Spread`), per controller and headline metric,
  for every plant against the reference plant (``kinematic``): the paired differences
  ``x_seed(plant) - x_seed(reference)`` with their mean, Student's t 95 % interval and
  Wilcoxon test exactly as :func:`oacfw.reporting.stats.paired` computes them against the
  baseline controller, plus the mean over seeds of the range (max - min) across all plants.
* **Conclusions** (:class:`Conclusion`) the board draws, checked on every plant:
  ``order`` -- controller a ranks above b (mean rank), one per pair of controllers;
  ``vs-baseline`` -- a controller's paired verdict against the baseline on the ranked metric
  (better / worse / no difference shown, :class:`oacfw.reporting.stats.Paired`).  A
  conclusion **holds** when it is the same on every plant, **flips** when it is reversed on
  one (a above b on one plant, b above a on another; better on one, worse on another), and
  **changes** otherwise (a tie or "no difference shown" on some plant).
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy import stats as sps

from oacfw.errors import OacfwError
from oacfw.reporting.leaderboard import Group, Leaderboard, fmt
from oacfw.reporting.runs import BASELINE, Run
from oacfw.run.reproduce import TOLERANCES, metric_class
from oacfw.run.files import write_text_atomic
from oacfw.reporting.stats import LEVEL, PAIRED_METRICS, Paired, _by_seed, paired, rank_scores

#: the ranked metric: the headline score when the runs have it, else the clearance
RANK_METRICS = ("score", "min_clearance")
#: metrics whose per-seed spread across plants is reported (those present in the runs)
SPREAD_METRICS = ("score", *PAIRED_METRICS)
#: the order plants are reported in (others follow, by name)
PLANT_ORDER = ("kinematic", "pybullet", "mujoco")
REFERENCE_PLANT = "kinematic"


@dataclass
class Agreement:
    """Kendall's tau of one family's controller ranking between two plants."""

    family: str
    plant_a: str
    plant_b: str
    tau: float  # NaN when undefined (every controller tied on a plant)
    ci_low: float
    ci_high: float
    n_controllers: int
    n_seeds: int
    n_undefined: int = 0  # bootstrap replicates without a tau


@dataclass
class Spread:
    """One controller's metric on ``plant`` against the reference plant, seed by seed."""

    family: str
    controller: str
    metric: str
    plant: str
    reference_plant: str
    paired: Paired
    range_mean: float  # mean over seeds of max - min across every plant (NaN: no seed)


@dataclass
class Conclusion:
    """A conclusion of the board and what it is on each plant."""

    family: str
    kind: str  # "order" | "vs-baseline"
    subject: str  # "flacco / baseline" (order) or "flacco" (vs-baseline)
    per_plant: dict[str, str]  # plant -> "above", "below", "tied" | a Paired verdict
    verdict: str  # "holds" | "flips" | "changes"


@dataclass
class Sensitivity:
    """Everything :func:`compute` found."""

    rank_metric: str
    direction: str
    plants: list[str]
    families: list[str]
    controllers: list[str]
    seeds: dict[str, list[int]]
    n_boot: int
    mean_rank: dict[tuple[str, str], dict[str, float]]  # (family, plant) -> controller -> rank
    agreement: list[Agreement]
    spreads: list[Spread]
    conclusions: list[Conclusion]
    notes: list[str] = field(default_factory=list)

    def held(self, family: str | None = None) -> dict[str, int]:
        """Number of conclusions per verdict (of one family, or all)."""
        out = {"holds": 0, "flips": 0, "changes": 0}
        for c in self.conclusions:
            if family is None or c.family == family:
                out[c.verdict] += 1
        return out


# --- on plain numbers ----------------------------------------------------------------
def kendall(a: np.ndarray, b: np.ndarray) -> float:
    """Kendall's tau-b of two score vectors (NaN when either is constant)."""
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    return float(sps.kendalltau(a, b).statistic)


def agreement(ranks: dict[str, np.ndarray], family: str, n_boot: int, seed: int
              ) -> list[Agreement]:
    """Kendall's tau between every pair of plants with its bootstrap interval.

    Args:
        ranks: plant -> per-seed ranks, shape (controllers, seeds), the same controllers
            and seeds (columns) on every plant.
        family: label of the family.
        n_boot: bootstrap replicates (seeds resampled with replacement, the same for all
            plants).
        seed: seeds the generator.
    """
    plants = list(ranks)
    n_c, n_s = next(iter(ranks.values())).shape
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_s, (n_boot, n_s))
    # (plants, replicates, controllers): every replicate's mean ranks in one call per plant
    boot = {p: ranks[p][:, idx].mean(axis=2).T for p in plants}
    lo, hi = (1 - LEVEL) / 2 * 100, (1 + LEVEL) / 2 * 100
    out = []
    for a, b in combinations(plants, 2):
        tau = kendall(ranks[a].mean(axis=1), ranks[b].mean(axis=1))
        seen: dict[bytes, float] = {}  # few seeds: replicates repeat the same mean ranks
        taus = np.empty(n_boot)
        for k in range(n_boot):
            key = boot[a][k].tobytes() + boot[b][k].tobytes()
            if key not in seen:
                seen[key] = kendall(boot[a][k], boot[b][k])
            taus[k] = seen[key]
        ok = taus[np.isfinite(taus)]
        ci = (float(np.percentile(ok, lo)), float(np.percentile(ok, hi))) if ok.size else (
            math.nan, math.nan)
        out.append(Agreement(family, a, b, tau, *ci, n_c, n_s, int(n_boot - ok.size)))
    return out


def _order(x: float, y: float) -> str:
    return "tied" if x == y else "above" if x < y else "below"


def _verdict(states: list[str], opposite: dict[str, str]) -> str:
    if len(set(states)) == 1:
        return "holds"
    if any(opposite.get(s) in states for s in states):
        return "flips"
    return "changes"


# --- from a leaderboard --------------------------------------------------------------
def compute(lb: Leaderboard, reference_plant: str = REFERENCE_PLANT,
            reference: str = BASELINE, n_boot: int = 2000, seed: int = 0,
            rank_metric: str | None = None) -> Sensitivity:
    """The plant sensitivity of every family of ``lb`` (see the module docstring).

    Args:
        rank_metric: the metric to rank on; default ``score`` when the runs have it, else
            ``min_clearance``.

    Raises:
        OacfwError: if the runs are on fewer than two plants, or lack the ranked metric.
    """
    metric = rank_metric or next((m for m in RANK_METRICS if m in lb.info), None)
    if metric is None or metric not in lb.info:
        raise OacfwError(f"rank metric {metric or ' or '.join(RANK_METRICS)!r} is not in the "
                         f"runs; they have: {', '.join(lb.info) or 'no metrics'}")
    direction = lb.info[metric].direction
    tol = TOLERANCES[metric_class(metric, lb.info[metric].unit)]  # ties: within a re-run's
    found = {p for _, p in lb.rows}
    plants = [p for p in PLANT_ORDER if p in found] + sorted(found - set(PLANT_ORDER))
    if len(plants) < 2:
        raise OacfwError(f"runs on {len(plants)} plant(s) ({', '.join(plants)}): plant "
                         "sensitivity needs the same runs on two or more plants")
    controllers = list(dict.fromkeys(c for c, _ in lb.rows))
    if reference_plant not in plants:
        reference_plant = plants[0]

    def group(c: str, p: str, f: str) -> list[Run]:
        return lb.groups.get((c, p, f), Group()).runs

    families = [f for f in lb.scenarios
                if all(any(group(c, p, f) for c in controllers) for p in plants)]
    notes = []
    skipped = [f for f in lb.scenarios if f not in families]
    if skipped:
        notes.append(f"not run on every plant (left out): {', '.join(skipped)}")
    seeds = {f: sorted({r.result.seed for c in controllers for p in plants
                        for r in group(c, p, f)}) for f in families}

    def values(c: str, p: str, f: str, m: str) -> tuple[dict, dict]:
        v, why, _ = _by_seed(group(c, p, f), m)
        why.update({s: "missing" for s in seeds[f] if s not in v})
        return v, why

    def array(v: dict, f: str) -> np.ndarray:
        return np.array([np.nan if v.get(s) is None else v[s] for s in seeds[f]], float)

    mean_rank, agree, spreads, conclusions = {}, [], [], []
    for f in families:
        per_plant = {p: {c: array(values(c, p, f, metric)[0], f) for c in controllers}
                     for p in plants}
        ranks = rank_scores(per_plant, direction, tol)  # plant -> controller -> seed ranks
        R = {p: np.array([ranks[p][c] for c in controllers]) for p in plants}
        for p in plants:
            mean_rank[(f, p)] = {c: float(R[p][i].mean()) for i, c in enumerate(controllers)}
        agree += agreement(R, f, n_boot, seed)
        # conclusions: the order of every pair of controllers, each one's verdict vs baseline
        for a, b in combinations(controllers, 2):
            states = {p: _order(mean_rank[(f, p)][a], mean_rank[(f, p)][b]) for p in plants}
            conclusions.append(Conclusion(f, "order", f"{a} / {b}", states, _verdict(
                list(states.values()), {"above": "below", "below": "above"})))
        if reference in controllers:
            for c in controllers:
                if c == reference:
                    continue
                states = {}
                for p in plants:
                    (x, xw), (y, yw) = values(c, p, f, metric), values(reference, p, f, metric)
                    states[p] = paired(x, y, seeds[f], xw, yw, family=f, controller=c,
                                       reference=reference, metric=metric,
                                       direction=direction).verdict
                conclusions.append(Conclusion(f, "vs-baseline", c, states, _verdict(
                    list(states.values()), {"better": "worse", "worse": "better"})))
        # per-seed spread of each headline metric across plants
        for m in (m for m in SPREAD_METRICS if m in lb.info):
            for c in controllers:
                vals = {p: values(c, p, f, m) for p in plants}
                stack = np.array([array(vals[p][0], f) for p in plants])
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # seeds without a value on any plant
                    rng = np.nanmax(stack, axis=0) - np.nanmin(stack, axis=0)
                rng = rng[np.isfinite(stack).all(axis=0)]
                r_mean = float(rng.mean()) if rng.size else math.nan
                (y, yw) = vals[reference_plant]
                for p in plants:
                    if p == reference_plant:
                        continue
                    x, xw = vals[p]
                    pr = paired(x, y, seeds[f], xw, yw, family=f, controller=c,
                                reference=f"{c} on {reference_plant}", metric=m,
                                direction=lb.info[m].direction)
                    spreads.append(Spread(f, c, m, p, reference_plant, pr, r_mean))
    return Sensitivity(metric, direction, plants, families, controllers, seeds, n_boot,
                       mean_rank, agree, spreads, conclusions, notes)


# --- writers -------------------------------------------------------------------------
def _num(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.2f}"


def agreement_table(s: Sensitivity) -> str:
    """Per family: tau of every plant pair with its interval, and the conclusions kept."""
    pairs = list(combinations(s.plants, 2))
    head = ["family", *(f"τ {a}–{b} (95 % CI)" for a, b in pairs),
            "first on " + " / ".join(s.plants), "conclusions held / flipped / changed"]
    by = {(a.family, a.plant_a, a.plant_b): a for a in s.agreement}
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * len(pairs) + "---|---:|"]
    for f in s.families:
        cells = []
        for a, b in pairs:
            g = by[(f, a, b)]
            cells.append(f"{_num(g.tau)} [{_num(g.ci_low)}, {_num(g.ci_high)}]")
        firsts = []
        for p in s.plants:
            mr = s.mean_rank[(f, p)]
            best = min(mr.values())
            firsts.append(", ".join(c for c in s.controllers if mr[c] == best))
        h = s.held(f)
        lines.append("| " + " | ".join([f, *cells, " / ".join(firsts),
                                        f"{h['holds']} / {h['flips']} / {h['changes']}"]) + " |")
    return "\n".join(lines)


def conclusions_table(s: Sensitivity, only: Sequence[str] = ("flips", "changes")) -> str:
    """The conclusions that do not hold on every plant, what each is on each plant."""
    head = ["family", "conclusion", *s.plants, "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---|" * len(s.plants) + "---|"]
    for c in s.conclusions:
        if c.verdict not in only:
            continue
        what = (c.subject.replace(" / ", " above ") if c.kind == "order"
                else f"{c.subject} vs {BASELINE}")
        cells = [c.per_plant[p] for p in s.plants]
        lines.append("| " + " | ".join([c.family, what, *cells, c.verdict]) + " |")
    if len(lines) == 2:
        lines.append("| " + " | ".join(["—"] * len(head)) + " |")
    return "\n".join(lines)


def spread_table(s: Sensitivity, metrics: Sequence[str] | None = None) -> str:
    """Per family, controller and metric: mean Δ (plant − reference) [95 % CI] per plant,
    and the mean range across all plants."""
    metrics = list(metrics or dict.fromkeys(x.metric for x in s.spreads))
    others = [p for p in s.plants if s.spreads and p != s.spreads[0].reference_plant]
    ref = s.spreads[0].reference_plant if s.spreads else s.plants[0]
    head = ["family", "controller", "metric", *(f"Δ {p} − {ref} (95 % CI)" for p in others),
            "mean range"]
    by = {(x.family, x.controller, x.metric, x.plant): x for x in s.spreads}
    lines = ["| " + " | ".join(head) + " |", "|---|---|---|" + "---:|" * (len(others) + 1)]
    for f in s.families:
        for c in s.controllers:
            for m in metrics:
                row = [by.get((f, c, m, p)) for p in others]
                if not any(row):
                    continue
                cells = []
                for x in row:
                    pr = x.paired
                    if pr.mean_diff is None:
                        cells.append("—")
                        continue
                    ci = "" if pr.ci_low is None else f" [{fmt(pr.ci_low)}, {fmt(pr.ci_high)}]"
                    cells.append(f"{fmt(pr.mean_diff)}{ci}")
                rng = next(x.range_mean for x in row if x is not None)
                lines.append("| " + " | ".join([f, c, m, *cells,
                                                fmt(rng) if math.isfinite(rng) else "n/a"])
                             + " |")
    return "\n".join(lines)


def to_markdown(s: Sensitivity, level: int = 2) -> str:
    """The whole report as Markdown under a ``Plant sensitivity`` heading of ``level``."""
    h = "#" * level
    n = {f: len(v) for f, v in s.seeds.items()}
    out = [f"{h} Plant sensitivity", "",
           f"Plants {', '.join(s.plants)}; ranked on `{s.rank_metric}`; seeds per family: "
           + ", ".join(f"{f} {k}" for f, k in n.items())
           + f"; intervals from {s.n_boot} bootstrap resamples of the seeds.", "",
           f"{h}# Agreement of the rankings", "", agreement_table(s), "",
           f"{h}# Conclusions that do not hold on every plant", "", conclusions_table(s), "",
           f"{h}# Per-seed spread across plants", "", spread_table(s), ""]
    out += [f"_{x}_" for x in s.notes]
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m oacfw.reporting.sensitivity SWEEP [-o FILE]``."""
    from oacfw.reporting.readme import Sweep

    ap = argparse.ArgumentParser(
        prog="python -m oacfw.reporting.sensitivity",
        description="Plant sensitivity of a sweep run on several plants (e.g. oacfw -m "
        "+experiment=plant-sensitivity-v1): ranking agreement, per-seed spreads, "
        "conclusions that hold or flip.")
    ap.add_argument("sweep", help="sweep directory or digest (.jsonl.gz)")
    ap.add_argument("-o", "--out", help="write the Markdown report here (default: stdout)")
    ap.add_argument("--rank-metric", help="metric to rank on (default: score if the runs "
                    "have it, else min_clearance)")
    args = ap.parse_args(argv)
    try:
        text = to_markdown(compute(Sweep.load(args.sweep).leaderboard,
                                   rank_metric=args.rank_metric))
    except (OacfwError, FileNotFoundError) as exc:
        print(f"oacfw.reporting.sensitivity: error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        write_text_atomic(args.out, text)
        print(f"plant sensitivity -> {args.out}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["Agreement", "Conclusion", "Sensitivity", "Spread", "agreement", "compute",
           "kendall", "main", "to_markdown"]
