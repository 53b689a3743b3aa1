"""Conformance checks of a :class:`~oacfw.metric.Metric` plugin.

* ``declaration``: ``scalars`` declares at least one :class:`~oacfw.metric.ScalarSpec`,
  each with a unique name, a unit, a direction (lower/higher) and an aggregation.
* ``recorded_trace``: ``compute`` works on the two recorded probe runs of
  :mod:`oacfw.testing.probes` (one with control points and obstacle contact, one with
  neither) and returns exactly the declared scalars, each a float (NaN when undefined),
  and series over the trace's time axis.
* ``determinism``: computing twice gives the same values.
"""

from __future__ import annotations

import math
import typing
from typing import Any


from oacfw.metric import Aggregation, Direction, MetricOutput, ScalarSpec
from oacfw.params import PluginParams
from oacfw.testing.params import start
from oacfw.testing.probes import probe_runs
from oacfw.testing.report import Report

_DIRECTIONS = typing.get_args(Direction)
_AGGREGATIONS = typing.get_args(Aggregation)


def _check_declaration(report: Report, cls: type) -> list[str] | None:
    specs = getattr(cls, "scalars", ())
    if not specs:
        report.fail("declaration", "declare the scalars the metric produces: "
                    "scalars = (ScalarSpec(name, unit, direction, aggregation, description),)")
        return None
    names = []
    for s in specs:
        if not isinstance(s, ScalarSpec):
            report.fail("declaration", f"scalars holds {s!r}; use oacfw.metric.ScalarSpec")
            return None
        if not s.name or s.name in names:
            report.fail("declaration", f"scalar name {s.name!r} is empty or declared twice")
        if not (isinstance(s.unit, str) and s.unit.strip()):
            report.fail("declaration", f"scalar {s.name!r} declares no unit; give its SI "
                        "unit (\"m\", \"m/s\", \"s\", \"steps\", \"1\" if dimensionless)")
        if s.direction not in _DIRECTIONS:
            report.fail("declaration", f"scalar {s.name!r}: direction {s.direction!r}; use "
                        f"one of {', '.join(_DIRECTIONS)} (which is better)")
        if s.aggregation not in _AGGREGATIONS:
            report.fail("declaration", f"scalar {s.name!r}: aggregation {s.aggregation!r}; "
                        f"use one of {', '.join(_AGGREGATIONS)} (how seeds combine)")
        if not s.description:
            report.warn("declaration", f"scalar {s.name!r} has no description (shown in "
                        "tables and docs)")
        names.append(s.name)
    report.ok("declaration")
    return names


def _check_output(report: Report, out: Any, names: list[str], T: int, label: str) -> dict:
    if not isinstance(out, MetricOutput):
        report.fail("recorded_trace", f"compute() returned {type(out).__name__} on {label}; "
                    "return oacfw.metric.MetricOutput(scalars, series)")
        return {}
    keys = set(out.scalars)
    missing, extra = [n for n in names if n not in keys], sorted(keys - set(names))
    if missing:
        report.fail("recorded_trace", f"on {label}, compute() did not return the declared "
                    f"scalars {missing}; return NaN for a value undefined for a run")
    if extra:
        report.fail("recorded_trace", f"on {label}, compute() returned undeclared scalars "
                    f"{extra}; declare them in `scalars` (unit, direction, aggregation)")
    values = {}
    for key, v in out.scalars.items():
        try:
            values[key] = float(v)
        except (TypeError, ValueError):
            report.fail("recorded_trace", f"scalar {key!r} on {label} is {v!r}; return a "
                        "float (NaN when undefined)")
            continue
        if math.isinf(values[key]):
            report.fail("recorded_trace", f"scalar {key!r} on {label} is infinite; return "
                        "NaN when undefined")
    for key, arr in (out.series or {}).items():
        shape = getattr(arr, "shape", None)
        if not shape or shape[0] != T:
            report.fail("recorded_trace", f"series {key!r} on {label} has shape {shape}; a "
                        f"series runs along the trace's time axis: ({T},) or ({T}, k)")
    return values


def check_metric(cls: type, params: PluginParams | dict[str, Any] | None = None) -> Report:
    """Run every metric check on ``cls`` and return the report.

    Args:
        cls: the Metric subclass.
        params: parameters to check with (default: the defaults).
    """
    report, params = start("metric", cls, params)
    names = _check_declaration(report, cls) if params is not None else None
    if names is None:
        return report
    runs = probe_runs()
    labels = ("a run with control points and contact", "a run with no obstacle and no "
              "control points (K = 0, N = 0)")
    for run, label in zip(runs, labels):
        results = []
        for _ in range(2):
            try:
                out = cls(params).compute(run)
            except Exception as exc:
                report.fail("recorded_trace", f"compute() raised {type(exc).__name__}: {exc} "
                            f"on {label}; a metric must handle every trace (return NaN for "
                            "what is undefined, e.g. control-point metrics when K = 0)")
                break
            results.append(_check_output(report, out, names, len(run.trace), label))
        if len(results) == 2:
            a, b = results
            if any(not (a[k] == b.get(k) or (math.isnan(a[k]) and math.isnan(b.get(k, 0.0))))
                   for k in a):
                report.fail("determinism", f"two computations on {label} differ; a metric "
                            "is a pure function of the trace")
    report.ok("recorded_trace")
    report.ok("determinism")
    return report
