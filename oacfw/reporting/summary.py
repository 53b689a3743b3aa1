"""The leaderboard read first: controllers x scenarios (families) with the success rate and
the headline score, then the metrics in their groups (:mod:`oacfw.metric_groups`).

Success of a run: ``completed``, and the ``success`` scalar of the ``score`` metric plugin
when the run has it, else no collision or self-collision step (``collision_steps``,
``self_collision_steps``), as the suite statistics count it; a failed, invalid or
terminated run is counted, as no success (a failed run's partial trace may hold no contact).
The rate's interval is Wilson's 95 % score interval (:func:`oacfw.reporting.stats.wilson`).
The score (``score`` in [0, 1], higher is better) is the mean over the row's runs, a failed
or invalid run scoring 0 as in the suite's ranking, with its 95 % Student's t interval,
shown when the runs have it.

The Markdown (``leaderboard.md``) is the summary, then one section per group holding a
narrow table per scenario: it reads on a phone-sized page.  The HTML page shows the same
summary first and each group as a section that expands (:mod:`oacfw.reporting.html`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from oacfw.metric_groups import group_of, group_order
from oacfw.reporting.leaderboard import (USABLE, Leaderboard, _notes, fmt, md_text, t_ci95,
                                         to_markdown)
from oacfw.reporting.runs import Run
from oacfw.reporting.stats import wilson

_PER_JOINT = re.compile(r"_q[1-7]$")


@dataclass(frozen=True)
class SummaryCell:
    """Success and score of one controller on one scenario.

    Attributes:
        runs: runs counted (every status); successes: of them.
        lo, hi: Wilson 95 % interval of the success rate (``None`` without runs).
        score: mean headline score of the usable runs (``None`` without the metric).
        score_ci: half-width of its 95 % t interval (``None`` for fewer than 2).
    """

    runs: int = 0
    successes: int = 0
    lo: float | None = None
    hi: float | None = None
    score: float | None = None
    score_ci: float | None = None

    @property
    def text(self) -> str:
        if not self.runs:
            return "—"
        out = f"{self.successes}/{self.runs} [{self.lo:.2f}, {self.hi:.2f}]"
        if self.score is not None:
            ci = f" ± {fmt(self.score_ci)}" if self.score_ci is not None else ""
            out = f"score {fmt(self.score)}{ci} · {out}"
        return out


def succeeded(run: Run) -> bool:
    """Whether a run counts as a success (see the module docstring)."""
    v = run.values
    if run.result.status != "completed":  # a failed run's partial trace may have no contact
        return False
    s = v.get("success")
    if s is not None and math.isfinite(s):
        return s >= 0.5
    return not (v.get("collision_steps") or 0) > 0 and not (v.get("self_collision_steps")
                                                            or 0) > 0


def summary_cell(lb: Leaderboard, row: tuple[str, str], scenario: str) -> SummaryCell:
    g = lb.groups.get((*row, scenario))
    if g is None or not g.runs:
        return SummaryCell()
    n = len(g.runs)
    k = sum(succeeded(r) for r in g.runs)
    lo, hi = wilson(k, n)
    scores = [s for r in g.runs if r.result.status in USABLE
              and (s := r.values.get("score")) is not None and math.isfinite(s)]
    if scores:  # a run that failed or was invalid scores 0, as in the suite's ranking
        scores += [0.0] * sum(r.result.status not in USABLE for r in g.runs)
    score = sum(scores) / len(scores) if scores else None
    return SummaryCell(n, k, lo, hi, score, t_ci95(scores) if scores else None)


def groups(lb: Leaderboard, metrics: Sequence[str] | None = None) -> dict[str, list[str]]:
    """Group -> its metric keys shown (every metric but the per-joint ones, plugin metrics
    included, or ``metrics`` when given), in display order."""
    keys = list(metrics) if metrics else [m for m in lb.ordered_metrics()
                                          if not _PER_JOINT.search(m)]
    out: dict[str, list[str]] = {}
    for m in keys:
        out.setdefault(group_of(m, lb.info[m].metric), []).append(m)
    return {g: out[g] for g in group_order(set(out))}


def summary_markdown(lb: Leaderboard) -> str:
    head = ["controller", *lb.scenarios]
    lines = ["| " + " | ".join(map(md_text, head)) + " |", "|---|" + "---:|" * len(lb.scenarios)]
    for row in lb.rows:
        cells = [lb.row_label(row), *(summary_cell(lb, row, s).text for s in lb.scenarios)]
        lines.append("| " + " | ".join(map(md_text, cells)) + " |")
    has_score = any(summary_cell(lb, row, s).score is not None for row in lb.rows
                    for s in lb.scenarios)
    lines += ["", "successes/runs [Wilson 95 % interval]" + (
        "; score: mean ± 95 % t interval (higher is better)" if has_score else "") +
        "; success = completed without a collision or self-collision step (or the score "
        "plugin's `success`); failed and invalid runs are counted as runs."]
    return "\n".join(lines) + "\n"


def board_markdown(lb: Leaderboard, metrics: Sequence[str] | None = None) -> str:
    """``leaderboard.md``'s body: the summary, then each group's tables (``metrics``: only
    these columns)."""
    parts = ["## Summary", "", summary_markdown(lb)]
    for group, keys in groups(lb, metrics).items():
        body = to_markdown(lb, keys, level=3, notes=False)
        parts += [f"## {md_text(group)}", "", body]
    parts += [*map(md_text, _notes(lb)), ""]
    return "\n".join(parts)


def expand_metrics(lb: Leaderboard, names: Sequence[str]) -> tuple[list[str], list[str]]:
    """``--metrics`` names as ``metrics=[...]`` takes them (metric plugins, e.g. ``jerk``)
    or single keys (``jerk_peak``), as metric keys; returns (keys, unknown names)."""
    keys: list[str] = []
    unknown = []
    for name in names:
        found = [m for m in lb.metrics if lb.info[m].metric == name] or (
            [name] if name in lb.info else [])
        if not found:
            unknown.append(name)
        keys += [m for m in found if m not in keys]
    return keys, unknown
