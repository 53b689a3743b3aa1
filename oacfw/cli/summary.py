"""What a finished run prints: a headline block read in five seconds, and ``oacfw show``.

:func:`headline` is what ``oacfw`` prints after a single run: the status, collisions and
self-collisions, the smallest clearance, the EE error, whether a real Panda would have
accepted the command stream (libfranka's limits, ``cmd_would_abort``), the controller's
step time against its budget, and the run directory.  :func:`details` is ``oacfw show
RUN``: every metric of ``result.json``, grouped (:mod:`oacfw.metric_groups`), with its unit,
direction and description.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from oacfw.errors import OacfwError
from oacfw.metric_groups import group_of, group_order
from oacfw.run.results import RunResult

ARROW = {"lower": "↓ lower is better", "higher": "↑ higher is better"}


def _num(v: float | None, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}g}"


def title(result: RunResult) -> str:
    """``flacco on drdo (kinematic): completed`` (and the error of a failed run)."""
    head = (f"{result.controller.name} on {result.scenario.name} ({result.plant.name}): "
            f"{result.status}")
    if result.termination:
        head += f" ({result.termination})"
    if result.error:
        head += f": {result.error.type}: {result.error.message}"
    return head


def _steps(m: dict, steps: str, extra: str = "") -> str:
    n = m.get(steps)
    if n is None or math.isnan(n):
        return "n/a (not computed)"
    return "none" if n == 0 else f"{n:.0f} steps{extra}"


def headline(result: RunResult, run_dir: str | Path) -> str:
    """The block ``oacfw`` prints after a single run (see the module docstring)."""
    m = result.metrics
    rows: list[tuple[str, str]] = []
    if "score" in m:
        rows.append(("score", f"{_num(m['score'])} (success {_num(m.get('success'))})"))
    deepest = m.get("max_penetration")
    rows.append(("collisions", _steps(m, "collision_steps", (
        f" ({_num(m.get('collision_time'))} s), deepest {_num(deepest * 1e3)} mm"
        if deepest is not None and not math.isnan(deepest) else ""))))
    rows.append(("self-collisions", _steps(m, "self_collision_steps")))
    rows.append(("min clearance", f"{_num(m.get('min_clearance'))} m"
                 if m.get("min_clearance") is not None else "n/a (not computed)"))
    if m.get("ee_error_rms") is not None:
        rows.append(("EE error", f"RMS {_num(m['ee_error_rms'] * 1e3)} mm, max "
                                 f"{_num(m.get('ee_error_max', math.nan) * 1e3)} mm"))
    abort = m.get("cmd_would_abort")
    if abort is None or math.isnan(abort):
        rows.append(("real Panda", "n/a (jerk metric not computed)"))
    elif abort:
        rows.append(("real Panda", f"would ABORT the command stream at t = "
                                   f"{_num(m.get('cmd_time_to_abort'))} s (commanded accel "
                                   f"{_num(m.get('cmd_acc_limit_ratio'))}x, jerk "
                                   f"{_num(m.get('cmd_jerk_limit_ratio'))}x its limits)"))
    else:
        rows.append(("real Panda", "would accept the command stream (within libfranka's "
                                   "limits)"))
    ct = result.compute_time
    if ct is not None:
        over = f"{ct.over_budget_steps} of {result.n_steps} steps over" \
            if ct.over_budget_steps else "no step over"
        rows.append(("step time", f"p50 {ct.p50_us:.0f} us, p99 {ct.p99_us:.0f} us; budget "
                                  f"{ct.budget_us:.0f} us, {over}"))
    lines = [title(result)] + [f"  {k:16s} {v}" for k, v in rows]
    lines += [f"  warning: {w}" for w in result.warnings]
    lines.append(f"  -> {run_dir}")
    lines.append(f"  all {len(m)} metrics: oacfw show {run_dir}")
    return "\n".join(lines)


def details(result: RunResult, run_dir: str | Path) -> str:
    """Every metric of the run, grouped, with units, directions and descriptions."""
    by_group: dict[str, list[str]] = {}
    for key in result.metrics:
        info = result.metric_info.get(key)
        by_group.setdefault(group_of(key, info.metric if info else None), []).append(key)
    lines = [title(result), f"  run {result.run_id}, {result.created_at}, seed {result.seed}, "
             f"{result.n_steps} steps of {1e3 / result.control_rate_hz:g} ms, wall "
             f"{result.wall_time_s:.2f} s", f"  {run_dir}"]
    ct = result.compute_time
    if ct is not None:
        by_group.setdefault("compute", [])
    width = max((len(k) for k in result.metrics), default=10)
    for group in group_order(set(by_group)):
        lines += ["", group]
        if group == "compute" and ct is not None:
            for key, val in (("step p50", ct.p50_us), ("step p99", ct.p99_us),
                             ("step max", ct.max_us), ("step mean", ct.mean_us),
                             ("budget", ct.budget_us)):
                lines.append(f"  {key:{width}s} {val:>12.1f} us")
            lines.append(f"  {'over budget':{width}s} {ct.over_budget_steps:>12d} steps")
        for key in by_group[group]:
            info = result.metric_info.get(key)
            unit = info.unit if info else ""
            how = f"{ARROW[info.direction]}; {info.description}" if info else ""
            lines.append(f"  {key:{width}s} {_num(result.metrics[key], 6):>12s} "
                         f"{unit:8s} {how}".rstrip())
    for key, why in result.metric_errors.items():
        lines.append(f"  metric {key} failed: {why}")
    lines += [f"  warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def show_main(argv: Sequence[str]) -> int:
    """``oacfw show RUN...``: :func:`details` of each run; exit 2 for a path that is not a
    run directory (the others are still shown) and for an unknown option (nothing shown)."""
    parser = argparse.ArgumentParser(
        prog="oacfw show", description="Every metric of each run directory's result.json, "
        "grouped (safety, task, motion, kinematics, virtual constraints, compute, then plugin "
        "metrics), with units, directions and descriptions.")
    parser.add_argument("runs", nargs="+", metavar="RUN",
                        help="a run directory (or its result.json)")
    try:
        argv = parser.parse_args(argv).runs
    except SystemExit as exc:  # --help (0), or usage and the error on stderr (2)
        return int(exc.code or 0)
    code = 0
    for i, arg in enumerate(argv):
        path = Path(arg)
        result_file = path / "result.json" if path.is_dir() else path
        if not result_file.is_file():
            print(f"oacfw show: error: {arg} is not a run directory (no result.json)",
                  file=sys.stderr)
            code = 2
            continue
        try:
            result = RunResult.load(result_file)
        except OacfwError as exc:  # a torn or foreign file: it says which
            print(f"oacfw show: error: {exc}", file=sys.stderr)
            code = 2
            continue
        print(("\n" if i else "") + details(result, result_file.parent))
    return code
