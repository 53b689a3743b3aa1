"""Writing a leaderboard: every output format, and the ``oacfw-leaderboard`` command.

Sits on top of :mod:`oacfw.reporting.leaderboard` (the table), :mod:`oacfw.reporting.html`
(its page), :mod:`oacfw.reporting.stats` (the paired statistics: ``stats.{md,csv}`` and a
section of ``leaderboard.{md,html}``) and :mod:`oacfw.reporting.figures` (Figs. 6-10,
rendered on request).
"""

from __future__ import annotations

import argparse
import difflib
import logging
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from oacfw.run.files import atomic_path, write_text_atomic
from oacfw.reporting.figures import render_figures
from oacfw.reporting.html import to_html
from oacfw.reporting.leaderboard import (Leaderboard, build, to_markdown, write_csv,
                                         write_metrics_csv, write_runs_csv)
from oacfw.reporting.runs import Run, load_runs
from oacfw.reporting.stats import compute as compute_stats
from oacfw.reporting.stats import to_html as stats_html
from oacfw.reporting.stats import to_markdown as stats_markdown
from oacfw.reporting.stats import write_csv as write_stats_csv
from oacfw.reporting.summary import board_markdown, expand_metrics, summary_markdown

log = logging.getLogger(__name__)


def write_leaderboard(lb: Leaderboard, out_dir: str | Path, figures: Sequence[Path] = (),
                      title: str = "oacfw leaderboard") -> dict[str, Path]:
    """Write every output format into ``out_dir``; returns format -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / "leaderboard.md", "csv": out / "leaderboard.csv",
             "metrics_csv": out / "metrics.csv", "runs_csv": out / "runs.csv",
             "html": out / "leaderboard.html"}
    st_md, st_html = "", ""
    try:  # the statistics must never cost the table
        st = compute_stats(lb)
    except Exception as exc:
        log.exception("oacfw: the statistics failed")
        st_md = st_html = f"Statistics failed: {type(exc).__name__}: {exc}\n"
    else:
        st_md, st_html = stats_markdown(st), stats_html(st)
        paths["stats_md"], paths["stats_csv"] = out / "stats.md", out / "stats.csv"
        write_text_atomic(paths["stats_md"], f"# {title}: statistics\n\n" + st_md)
        with atomic_path(paths["stats_csv"]) as tmp:
            write_stats_csv(st, tmp)
    write_text_atomic(paths["md"], f"# {title}\n\n" + board_markdown(lb) + "\n" + st_md)
    if len({p for _, p in lb.rows}) > 1:  # the same runs on several plants
        _write_sensitivity(lb, out / "sensitivity.md", title, paths)
    for key, writer in (("csv", write_csv), ("metrics_csv", write_metrics_csv),
                        ("runs_csv", write_runs_csv)):
        with atomic_path(paths[key]) as tmp:
            writer(lb, tmp)
    pngs = [Path(f) for f in figures if str(f).endswith(".png")]
    write_text_atomic(paths["html"], to_html(lb, pngs, title, base=out, sections=[st_html]))
    return paths


def _write_sensitivity(lb: Leaderboard, path: Path, title: str,
                       paths: dict[str, Path]) -> None:
    """The plant sensitivity (:mod:`.sensitivity`) of a sweep on several plants."""
    from oacfw.errors import OacfwError
    from oacfw.reporting.sensitivity import compute, to_markdown as sensitivity_markdown

    try:  # never at the cost of the table
        text = sensitivity_markdown(compute(lb))
    except OacfwError as exc:  # e.g. no ranked metric in the runs
        log.info("oacfw: no plant sensitivity: %s", exc)
        return
    except Exception:
        log.exception("oacfw: the plant sensitivity failed")
        return
    write_text_atomic(path, f"# {title}\n\n" + text)
    paths["sensitivity_md"] = path


def make_leaderboard(paths: Iterable[str | Path], out_dir: str | Path,
                     figures: Sequence[Path] = (), expected_controllers: Sequence[str] = (),
                     expected_scenarios: Sequence[str] = (),
                     title: str = "oacfw leaderboard") -> dict[str, Path]:
    """Find runs under ``paths``, aggregate them and write the leaderboard to ``out_dir``."""
    runs, bad = load_runs(paths)
    lb = build(runs, bad, expected_controllers, expected_scenarios)
    return write_leaderboard(lb, out_dir, figures, title)


def main(argv: Sequence[str] | None = None) -> int:
    """``oacfw-leaderboard DIR... [-o OUT] [--figures]``."""
    ap = argparse.ArgumentParser(
        prog="oacfw-leaderboard",
        description="Aggregate run directories (result.json, searched recursively) into a "
        "leaderboard: leaderboard.md, leaderboard.csv, metrics.csv, runs.csv and a "
        "self-contained leaderboard.html.")
    ap.add_argument("dirs", nargs="+", help="run or sweep directories")
    ap.add_argument("-o", "--out", default="leaderboard", help="output directory")
    ap.add_argument("--figures", action="store_true",
                    help="also render the paper's figures (oacfw-figures) into OUT/figures and "
                    "embed them")
    ap.add_argument("--expect-controllers", default="",
                    help="comma-separated controllers that must appear (missing if absent)")
    ap.add_argument("--expect-scenarios", default="",
                    help="comma-separated scenarios that must appear")
    ap.add_argument("--metrics", default="",
                    help="comma-separated metrics for the printed Markdown table, named as "
                    "metrics=[...] names them (a metric plugin: jerk, safety, ...) or by key "
                    "(jerk_peak), or 'all' (default: the headline metrics; the files always "
                    "carry every metric)")
    ap.add_argument("--title", default="oacfw leaderboard")
    args = ap.parse_args(argv)
    try:
        runs, bad = load_runs(args.dirs)
    except FileNotFoundError as exc:
        print(f"oacfw-leaderboard: error: {exc}", file=sys.stderr)
        return 2
    if not runs and not bad:
        print(f"oacfw-leaderboard: error: no result.json under {' '.join(args.dirs)}",
              file=sys.stderr)
        return 2
    if not runs:
        print(f"oacfw-leaderboard: error: no readable run under {' '.join(args.dirs)}: "
              f"{len(bad)} result(s) could not be counted; no leaderboard written",
              file=sys.stderr)
        for path, err in bad:
            print(f"  {path}: {err}", file=sys.stderr)
        return 1
    figures: list[Path] = []
    split = lambda s: [x for x in s.split(",") if x]  # noqa: E731
    lb = build(runs, bad, split(args.expect_controllers), split(args.expect_scenarios))
    try:
        if args.figures:
            figures = render_figures([r.path for r in runs], Path(args.out) / "figures")
        paths = write_leaderboard(lb, args.out, figures, args.title)
    except OSError as exc:  # a read-only or full output directory: say so, no traceback
        where = exc.filename or args.out
        print(f"oacfw-leaderboard: error: cannot write the leaderboard into {args.out} "
              f"({where}: {exc.strerror or exc}); the {len(runs)} runs read are untouched. "
              f"Choose another output directory with -o DIR.", file=sys.stderr)
        return 1
    if args.metrics == "all":
        shown = lb.metrics
    else:
        shown, unknown = expand_metrics(lb, split(args.metrics))
        if unknown:
            plugins = sorted({lb.info[m].metric for m in lb.metrics} - {"(runner)"})
            near = [f"did you mean {m[0]!r} for {u!r}? " for u in unknown
                    if (m := difflib.get_close_matches(u, [*plugins, *lb.metrics], 1))]
            print(f"oacfw-leaderboard: error: unknown metric(s) {', '.join(unknown)}; "
                  f"{''.join(near)}known: "
                  f"the metric plugins {', '.join(plugins)} (as in metrics=[...]) or their "
                  f"keys {', '.join(lb.metrics)}", file=sys.stderr)
            return 2
    print(summary_markdown(lb))
    print(to_markdown(lb, shown or None), end="")
    print(f"-> {paths['html']}")
    for path, err in lb.unreadable:  # (and the repeats of an experiment the board left out)
        print(f"oacfw-leaderboard: warning: not counted {path}: {err}", file=sys.stderr)
    for kind, expected in (("controller", split(args.expect_controllers)),
                           ("scenario", split(args.expect_scenarios))):
        for line in _absent(kind, expected, runs):
            print(f"oacfw-leaderboard: warning: {line}", file=sys.stderr)
    return 0


def _absent(kind: str, expected: Sequence[str], runs: Sequence[Run]) -> list[str]:
    """One line per expected ``kind`` name that no run has (shown as missing), with the
    closest name the runs have: a typo in ``--expect-controllers`` adds an empty row."""
    have = sorted({getattr(r.result, kind).name for r in runs} |
                  {r.result.scenario_id for r in runs if kind == "scenario" and
                   r.result.scenario_id})
    lines = []
    for name in expected:
        if name in have or (kind == "scenario" and any(h.startswith(f"{name}-v") for h in have)):
            continue
        near = difflib.get_close_matches(name, have, 1)
        lines.append(f"expected {kind} {name!r} has no run: its cells are 'missing'."
                     + (f" Did you mean {near[0]!r}?" if near else "")
                     + f" The runs' {kind}s: {', '.join(have)}")
    return lines


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["main", "make_leaderboard", "write_leaderboard"]
