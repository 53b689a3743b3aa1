"""Measure how much the suite's metrics move between numerical paths on this machine.

    python tools/numerical_spread.py [--per-controller 2] [--out docs/data/numerical-spread.json]

Re-runs a sample of the suite digest's runs (``docs/data/suite-v1.jsonl.gz``; the same
families and seeds for every controller) once per numerical path (:data:`PATHS`: numpy's
SIMD dispatch targets, OpenBLAS's kernel and thread count, set through the environment of a
fresh process), and records for every metric the largest absolute and relative difference
from the digest's recorded value and between the paths, with its tolerance class
(:func:`oacfw.run.reproduce.metric_class`).  ``docs/reproducibility.md`` shows the result
next to the contract's tolerances; ``tests/test_reproducibility.py`` checks that every
measured spread lies within its class's tolerance.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "docs" / "data" / "suite-v1.jsonl.gz"

#: name -> environment of the process that re-runs the sample
PATHS = {
    "default": {},
    "no-avx2-dispatch+sandybridge-blas": {"NPY_DISABLE_CPU_FEATURES": "X86_V3",
                                          "OPENBLAS_CORETYPE": "Sandybridge"},
    "prescott-blas+1-thread": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1",
                               "OMP_NUM_THREADS": "1"},
}


def load_digest(path: Path = DIGEST) -> list[dict]:
    with gzip.open(path, "rt") as f:
        return [json.loads(line) for line in f]


def sample(records: list[dict], per_controller: int) -> list[dict]:
    """``per_controller`` runs of each controller, on different families and seeds."""
    by: dict[str, list[dict]] = {}
    for r in sorted(records, key=lambda r: (r["scenario_id"], r["scenario"]["params"].get(
            "perception_faults", False), r["seed"])):
        by.setdefault(r["controller"]["name"], []).append(r)
    out = []
    for i, (_, runs) in enumerate(sorted(by.items())):
        step = max(1, len(runs) // per_controller)
        out += [runs[(7 * i + 3 + k * step) % len(runs)] for k in range(per_controller)]
    return out


def spread(recorded: list[dict], by_path: dict[str, list[dict]]) -> dict:
    """Per metric: its class, unit and, per sampled run, its value as recorded and on each
    path (``values[metric][run] = [recorded, path 1, path 2, ...]``)."""
    from oacfw.run.reproduce import metric_class

    metrics: dict[str, dict] = {}
    for i, rec in enumerate(recorded):
        for name, info in rec["metric_info"].items():
            row = metrics.setdefault(name, {"class": metric_class(name, info["unit"]),
                                            "unit": info["unit"], "values": []})
            row["values"].append([rec["metrics"].get(name),
                                  *(rs[i]["metrics"].get(name) for rs in by_path.values())])
    outcomes = sum(any(rs[i]["status"] != rec["status"] or rs[i]["n_steps"] != rec["n_steps"]
                       for rs in by_path.values()) for i, rec in enumerate(recorded))
    return {"metrics": metrics, "runs_with_another_outcome": outcomes}


def differences(row: dict) -> tuple[float, float, int]:
    """Largest absolute and relative difference among a metric's values, and how many
    runs' values are not all equal."""
    big, rel, differing = 0.0, 0.0, 0
    for vals in row["values"]:
        finite = [v for v in vals if isinstance(v, (int, float)) and v == v]
        if len(finite) < len(vals) or not finite:
            continue
        d = max(finite) - min(finite)
        scale = max(abs(v) for v in finite)
        big, rel = max(big, d), max(rel, d / scale if scale else 0.0)
        differing += d != 0
    return big, rel, differing


def needed_rel(report: dict, cls: str, abs_tol: float) -> tuple[float, str]:
    """The smallest relative tolerance with which every measured value of class ``cls``
    agrees with its recorded one, given ``abs_tol``, and the metric that needs it."""
    need, who = 0.0, ""
    for name, row in report["metrics"].items():
        if row["class"] != cls:
            continue
        for vals in row["values"]:
            if any(not isinstance(v, (int, float)) or v != v for v in vals):
                continue
            for v in vals[1:]:
                d, scale = abs(v - vals[0]), max(abs(v), abs(vals[0]))
                if d > abs_tol and (d - abs_tol) / scale > need:
                    need, who = (d - abs_tol) / scale, name
    return need, who


BLOCK = "numerical-spread"


def render_table(report: dict) -> str:
    """The doc's table: per tolerance class, the largest spread measured and the tolerance."""
    from oacfw.run.reproduce import TOLERANCES

    rows = ["| class | metrics | runs differing (most of any metric) | largest difference "
            "(metric) | largest relative difference (metric) | relative tolerance needed at "
            "the class's abs (metric) | tolerance: abs + rel · value, floor |",
            "|---|---:|---:|---|---|---|---|"]
    for cls, tol in TOLERANCES.items():
        ms = {k: v for k, v in report["metrics"].items() if v["class"] == cls}
        if not ms:
            rows.append(f"| {cls} | 0 | | | | | {tol.abs_tol:g} + {tol.rel_tol:g}, "
                        f"{tol.floor:g} |")
            continue
        d = {k: differences(v) for k, v in ms.items()}
        a = max(d, key=lambda k: d[k][0])
        r = max(d, key=lambda k: d[k][1])
        differing = max(v[2] for v in d.values())
        need, who = needed_rel(report, cls, tol.abs_tol)
        rows.append(f"| {cls} | {len(ms)} | {differing} of {len(report['runs'])} | "
                    f"{d[a][0]:.3g} {ms[a]['unit']} (`{a}`) | {d[r][1]:.3g} (`{r}`) | "
                    f"{need:.3g} (`{who}`) | "
                    f"{tol.abs_tol:g} + {tol.rel_tol:g}, {tol.floor:g} |")
    return "\n".join(rows)


def write_doc(report: dict, doc: Path) -> None:
    """Rewrite the ``<!-- oacfw:numerical-spread -->`` block of ``doc``."""
    text = doc.read_text()
    start, end = f"<!-- oacfw:{BLOCK} -->", f"<!-- /oacfw:{BLOCK} -->"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{start}\n{render_table(report)}\n{end}{tail}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-controller", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "data" /
                    "numerical-spread.json")
    args = ap.parse_args(argv)
    recorded = sample(load_digest(), args.per_controller)
    by_path = {}
    with tempfile.TemporaryDirectory() as tmp:
        sample_file = Path(tmp) / "sample.jsonl"
        sample_file.write_text("".join(json.dumps(r) + "\n" for r in recorded))
        for name, env in PATHS.items():
            out = Path(tmp) / f"{name}.jsonl"
            print(f"{name}: re-running {len(recorded)} runs", file=sys.stderr)
            subprocess.run([sys.executable, "-m", "oacfw.run.reproduce", str(sample_file),
                            str(out)], env={**os.environ, **env}, check=True)
            by_path[name] = [json.loads(line) for line in out.read_text().splitlines()]
    from oacfw.run.results import HostInfo

    host = HostInfo.current()
    report = {
        "host": {"cpu": host.cpu, "python": platform.python_version(), **host.packages},
        "digest_host": recorded[0]["host"],
        "paths": PATHS,
        "runs": [f"{r['controller']['name']} {r['scenario_id']} "
                 f"faults={r['scenario']['params'].get('perception_faults', False)} "
                 f"seed {r['seed']}" for r in recorded],
        **spread(recorded, by_path),
    }
    args.out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    write_doc(report, ROOT / "docs" / "reproducibility.md")
    print(f"wrote {args.out} and docs/reproducibility.md's table", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
