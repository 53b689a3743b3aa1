"""The leaderboard: one row per controller (and plant), columns scenario x metric.

Built from any set of run directories (``result.json`` files, found recursively); the
metric values, units, directions and aggregations are read from the results themselves
(``RunResult.metric_info``), so no plugin needs to be installed to rebuild a table.

Runs of the same plugin with different parameters are different rows (or scenario columns)
labelled with the differing parameters, e.g. ``flacco [rho=0.3]`` (:func:`variant_keys`).
Scenario columns are versioned IDs (``drdo-v1``): versions are never mixed in one column
(a result from before versions is its own column, under the bare name).
Aggregation across runs of the same controller, plant and scenario (different seeds)
follows each scalar's declared ``aggregation``: ``mean`` shows mean ± the half-width of
the 95 % confidence interval of the mean from Student's t distribution
(``t_{0.975, n-1} s / sqrt(n)``, none for n = 1); ``max``/``min``/``sum`` show the worst,
best or total value.  ``n`` is the number of runs that contributed.

Run status is never hidden: ``completed`` and ``terminated`` runs (the plant ended the
episode, e.g. on a self-collision, which is a legitimate benchmark outcome) contribute
their metrics, and a terminated run is flagged in the status column; ``failed`` runs (an
exception; their metrics cover a partial episode) and ``invalid`` runs (rejected
configuration) contribute nothing and are counted in the status column; a cell with no
contributing run shows the statuses instead of a value.  Expected but absent
combinations (e.g. a paper controller that is not installed) appear as ``missing``.

Controller compute time is read from ``RunResult.compute_time`` (it is deliberately not a
metric: it is not deterministic), as ``compute_p50_us``, ``compute_p99_us``,
``compute_p99_budget`` (p99 over the control period; the budget is 1 ms at 1 kHz) and
``compute_over_budget`` (fraction of steps slower than the control period).

Outputs (:func:`write_leaderboard`): ``leaderboard.md``, ``leaderboard.csv`` (the table,
numbers only, one row per controller), ``metrics.csv`` (unit, direction, aggregation of
every column), ``runs.csv`` (one row per run, every metric) and ``leaderboard.html`` (a
self-contained page with a sortable table and the figures embedded, built by
:mod:`oacfw.reporting.html`); :mod:`oacfw.reporting.publish` writes them all.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from oacfw.reporting.runs import (Run, base_name, find_results, load_runs, one_per_experiment,
                                  row_order, scenario_key, scenario_label, unversioned,
                                  variant_keys)
from oacfw.run.results import MetricInfo

log = logging.getLogger(__name__)

#: Columns shown in the Markdown table and by default in the HTML page (when present);
#: the CSV files and the HTML page's "all metrics" view carry every metric.
HEADLINE = (
    "min_clearance", "collision_time", "max_penetration", "ee_error_rms", "ee_error_max",
    "path_length_error", "time_stopped", "cp_manip_min", "ee_manip_min", "manip_jumps",
    "projection_mean", "projection_above_0_9", "jerk_peak", "jerk_rms", "jerk_limit_ratio",
    "vc_magnitude_max", "joint_limit_hits", "self_collision_steps", "qp_fallbacks",
    "compute_p99_us",
)

#: Pseudo-metrics from ``RunResult.compute_time``.
TIMING_INFO = {
    "compute_p50_us": MetricInfo(metric="(runner)", unit="us", direction="lower",
                                 aggregation="mean", description="median controller step time"),
    "compute_p99_us": MetricInfo(metric="(runner)", unit="us", direction="lower",
                                 aggregation="mean",
                                 description="99th percentile controller step time"),
    "compute_p99_budget": MetricInfo(metric="(runner)", unit="1", direction="lower",
                                     aggregation="mean",
                                     description="99th percentile step time / control period "
                                     "(1 = the 1 ms budget at 1 kHz)"),
    "compute_over_budget": MetricInfo(metric="(runner)", unit="1", direction="lower",
                                      aggregation="mean",
                                      description="fraction of steps over the control period"),
}

USABLE = ("completed", "terminated")
ARROW = {"lower": "↓", "higher": "↑"}


@dataclass
class Cell:
    """The aggregate of one metric over the runs of one row and scenario."""

    value: float | None = None
    ci95: float | None = None
    n: int = 0
    text: str = "n/a"  # what a reader sees


@dataclass
class Group:
    """The runs of one (controller, plant, scenario)."""

    runs: list[Run] = field(default_factory=list)
    expected: bool = False
    _usable: tuple[int, list[Run]] = field(default=(-1, []), repr=False, compare=False)

    @property
    def statuses(self) -> Counter:
        return Counter(r.result.status for r in self.runs)

    @property
    def usable(self) -> list[Run]:
        """The completed and terminated runs (recomputed only when runs were added: every
        metric's cell asks, 10^4 runs x 20 metrics)."""
        n, runs = self._usable
        if n != len(self.runs):
            runs = [r for r in self.runs if r.result.status in USABLE]
            self._usable = (len(self.runs), runs)
        return runs

    def status_text(self) -> str:
        if not self.runs:
            return "missing" if self.expected else "—"
        parts = []
        for st in ("completed", "terminated", "failed", "invalid"):
            k = self.statuses.get(st, 0)
            if not k:
                continue
            txt = f"{k} {st}"
            if st == "terminated":
                why = Counter(r.result.termination or "?" for r in self.runs
                              if r.result.status == st)
                txt += " (" + ", ".join(sorted(why)) + ")"
            if st in ("failed", "invalid"):
                why = Counter(r.result.error.type if r.result.error else "?" for r in self.runs
                              if r.result.status == st)
                txt += " (" + ", ".join(sorted(why)) + ")"
            parts.append(txt)
        return ", ".join(parts)


def t_ci95(values: Sequence[float]) -> float | None:
    """Half-width of the 95 % confidence interval of the mean (Student's t); None if n < 2."""
    n = len(values)
    if n < 2:
        return None
    from scipy.stats import t as student_t

    mean = sum(values) / n
    s = math.sqrt(sum((x - mean) ** 2 for x in values) / (n - 1))
    return float(student_t.ppf(0.975, n - 1) * s / math.sqrt(n))


def fmt(x: float | None) -> str:
    if x is None:
        return "n/a"
    if x == 0:
        return "0"
    ax = abs(x)
    if 1e-3 <= ax < 1e5:
        return f"{x:.4g}"
    return f"{x:.3e}"


def aggregate(group: Group, key: str, info: MetricInfo) -> Cell:
    """Aggregate one metric over a group's usable runs (see the module docstring)."""
    usable = group.usable
    if not usable:
        return Cell(text=group.status_text() if group.runs or group.expected else "—")
    vals = [v for r in usable if (v := r.values.get(key)) is not None
            and math.isfinite(v)]
    if not vals:
        return Cell(n=0, text="n/a")
    n = len(vals)
    agg = info.aggregation
    ci = None
    if agg == "mean":
        value = sum(vals) / n
        ci = t_ci95(vals)
    elif agg == "max":
        value = max(vals)
    elif agg == "min":
        value = min(vals)
    else:
        value = sum(vals)
    text = fmt(value)
    if ci is not None:
        text += f" ± {fmt(ci)}"
    if n > 1 or len(group.runs) > 1:
        text += f" (n={n})"
    return Cell(value=value, ci95=ci, n=n, text=text)


@dataclass
class Leaderboard:
    """The aggregated table (see :func:`build`)."""

    rows: list[tuple[str, str]]  # (controller, plant)
    scenarios: list[str]
    metrics: list[str]  # every metric key, declared order
    info: dict[str, MetricInfo]
    groups: dict[tuple[str, str, str], Group]
    runs: list[Run]
    unreadable: list[tuple[Path, str]]
    show_plant: bool
    _cells: dict = field(default_factory=dict, repr=False, compare=False)  # cell() cache

    def row_label(self, row: tuple[str, str]) -> str:
        return f"{row[0]} ({row[1]})" if self.show_plant else row[0]

    def cell(self, row: tuple[str, str], scenario: str, key: str) -> Cell:
        """The aggregated cell (computed once: every output format asks for it)."""
        at = (row, scenario, key)
        if at not in self._cells:
            g = self.groups.get((*row, scenario), Group())
            self._cells[at] = aggregate(g, key, self.info[key])
        return self._cells[at]

    def status(self, row: tuple[str, str], scenario: str) -> str:
        return self.groups.get((*row, scenario), Group()).status_text()

    def n_runs(self, row: tuple[str, str], scenario: str) -> int:
        return len(self.groups.get((*row, scenario), Group()).runs)

    def headline(self) -> list[str]:
        return [m for m in HEADLINE if m in self.info] or list(self.metrics)

    def ordered_metrics(self) -> list[str]:
        """The headline metrics in :data:`HEADLINE` order, then the others as declared."""
        head = self.headline()
        return head + [m for m in self.metrics if m not in head]

    def header(self, scenario: str, key: str) -> str:
        info = self.info[key]
        return f"{scenario} · {key} [{info.unit}] {ARROW[info.direction]}"


def build(runs: list[Run], unreadable: list[tuple[Path, str]] | None = None,
          expected_controllers: Sequence[str] = (),
          expected_scenarios: Sequence[str] = ()) -> Leaderboard:
    """Aggregate runs into a :class:`Leaderboard`, each experiment once
    (:func:`~oacfw.reporting.runs.one_per_experiment`: a repeat is listed with what could
    not be counted, never averaged in as new evidence).

    Args:
        expected_controllers, expected_scenarios: combinations that must appear even
            without a run (shown as ``missing``), e.g. the paper's matrix.
    """
    runs, repeats = one_per_experiment(runs)
    unreadable = [*(unreadable or []), *repeats]
    groups: dict[tuple[str, str, str], Group] = {}
    info: dict[str, MetricInfo] = {}
    order: list[str] = []
    ckey, skey = variant_keys(runs, "controller"), variant_keys(runs, "scenario")
    pkey = variant_keys(runs, "plant")  # a plant's parameter sweep: rows of its own
    for r in runs:
        key = (ckey[id(r)], pkey[id(r)], skey[id(r)])
        groups.setdefault(key, Group()).runs.append(r)
        for k, mi in r.result.metric_info.items():
            if k not in info:
                info[k] = mi
                order.append(k)
    for k, mi in TIMING_INFO.items():
        if any(k in r.values for r in runs):
            info[k] = mi
            order.append(k)
    plants = sorted({k[1] for k in groups}) or ["kinematic"]
    have_s = {base_name(k[2]) for k in groups} | {unversioned(k[2]) for k in groups}
    scenarios = sorted({k[2] for k in groups} | (set(expected_scenarios) - have_s),
                       key=lambda s: (scenario_key(base_name(s)), s))
    have_c = {base_name(k[0]) for k in groups}
    absent = set(expected_controllers) - have_c
    rows = sorted({k[:2] for k in groups} | {(c, p) for c in absent for p in plants},
                  key=lambda cp: (*row_order(cp[0]), cp[1]))
    for c, p in rows:
        for s in scenarios:
            g = groups.setdefault((c, p, s), Group())
            g.expected = (base_name(c) in expected_controllers
                          and (base_name(s) in (expected_scenarios or scenarios)
                               or unversioned(s) in expected_scenarios))
    return Leaderboard(rows, scenarios, order, info, groups, runs, list(unreadable or []),
                       len(plants) > 1)


# --- writers -------------------------------------------------------------------------
def md_text(text: object) -> str:
    """Plugin-supplied ``text`` (names, parameter values, termination reasons, error
    messages, units: anyone can write a result file) made inert in Markdown, as
    :func:`html.escape` makes it in the HTML page: ``&``, ``<``, ``>`` as entities (a
    Markdown viewer renders raw HTML), ``|`` as ``\\|`` (it ends a table cell), line breaks
    as spaces."""
    import html

    out = html.escape(str(text), quote=False).replace("|", "\\|")
    return " ".join(out.splitlines()) if ("\n" in out or "\r" in out) else out


def to_markdown(lb: Leaderboard, metrics: Sequence[str] | None = None, level: int = 3,
                notes: bool = True) -> str:
    """One table per scenario (a ``level`` heading each): controller, status, ``metrics``
    (the headline ones by default); the notes below unless ``notes=False``."""
    metrics = list(metrics or lb.headline())
    lines = []
    for s in lb.scenarios:
        head = ["controller", "status", *(f"{m} [{lb.info[m].unit}] {ARROW[lb.info[m].direction]}"
                                          for m in metrics)]
        lines += [f"{'#' * level} {md_text(s)}", "",
                  "| " + " | ".join(map(md_text, head)) + " |",
                  "|" + "|".join(["---"] * 2 + ["---:"] * len(metrics)) + "|"]
        for row in lb.rows:
            cells = [lb.row_label(row), lb.status(row, s),
                     *(lb.cell(row, s, m).text for m in metrics)]
            lines.append("| " + " | ".join(map(md_text, cells)) + " |")
        lines.append("")
    if notes and (text := _notes(lb)):
        lines += ["", *map(md_text, text)]
    return "\n".join(lines) + "\n"


def _notes(lb: Leaderboard) -> list[str]:
    notes = [f"{len(lb.runs)} runs; mean ± 95 % CI (Student's t) where a metric aggregates by "
             "mean over several runs, else the worst/best value; n = contributing runs. "
             "↑ higher is better, ↓ lower is better. Failed and invalid runs contribute no "
             "values and are counted in the status column."]
    for path, err in lb.unreadable:
        what = "unreadable result" if path.name == "result.json" else "not counted:"
        notes.append(f"{what} {path}: {err}")
    return notes


def write_csv(lb: Leaderboard, path: Path) -> None:
    """The table with numbers only: ``<scenario>/<metric>``, ``.../ci95``, ``.../n``."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        head = ["controller", "plant"]
        for s in lb.scenarios:
            head += [f"{s}/status", f"{s}/runs"]
            for m in lb.ordered_metrics():
                head += [f"{s}/{m}", f"{s}/{m}/ci95", f"{s}/{m}/n"]
        w.writerow(head)
        for row in lb.rows:
            line: list = [row[0], row[1]]
            for s in lb.scenarios:
                line += [lb.status(row, s), lb.n_runs(row, s)]
                for m in lb.ordered_metrics():
                    c = lb.cell(row, s, m)
                    line += ["" if c.value is None else repr(c.value),
                             "" if c.ci95 is None else repr(c.ci95), c.n]
            w.writerow(line)


def write_metrics_csv(lb: Leaderboard, path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric", "unit", "direction", "aggregation", "plugin", "description"])
        for m in lb.metrics:
            i = lb.info[m]
            w.writerow([m, i.unit, i.direction, i.aggregation, i.metric, i.description])


def write_runs_csv(lb: Leaderboard, path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run_dir", "controller", "plant", "scenario", "scenario_id", "seed", "status",
                    "termination", "error", *lb.metrics])
        for r in sorted(lb.runs, key=lambda r: (r.result.controller.name, r.result.scenario.name,
                                                r.result.seed, str(r.path))):
            res, vals = r.result, r.values
            err = f"{res.error.type}: {res.error.message}" if res.error else ""
            w.writerow([str(r.path), res.controller.name, res.plant.name, res.scenario.name,
                        scenario_label(res), res.seed, res.status, res.termination or "", err,
                        *("" if vals.get(m) is None else repr(vals[m]) for m in lb.metrics)])


__all__ = ["Leaderboard", "build", "t_ci95", "to_markdown", "write_csv",
           "write_metrics_csv", "write_runs_csv"]
