"""Measure how much the suite's metrics move between numerical paths on this machine.

    python tools/numerical_spread.py [--digest suite-v1|plant-sensitivity-v1] [--per-controller N]
    python tools/numerical_spread.py [--digest ...] --recompute MEASUREMENT

Re-runs a committed digest's runs (:data:`TARGETS`: the suite's,
``docs/data/suite-v1.jsonl.gz``, or the plant-sensitivity run's; all of them by default,
or ``N`` of each controller on different families and seeds) once per numerical path
(:data:`PATHS`: numpy's SIMD dispatch targets, OpenBLAS's kernel and thread count, set
through the environment of a fresh process), and records every metric's value as recorded
and on each path, with its tolerance class (:func:`oacfw.run.reproduce.metric_class`).
From that record (``--recompute`` derives it again from a saved one, without re-running):

* the **numerically sensitive** runs (:func:`sensitive_runs`): those whose paths disagree
  with each other beyond a class's tolerance, so their metrics are no reproducible quantity
  of the run;
* per class, the spread over the other runs against the contract's tolerance;
* the digest's headline on each path against the recorded one
  (:mod:`oacfw.reporting.headline_reproduce`).

``docs/reproducibility.md`` shows all three; ``tests/test_reproducibility.py`` checks them
against the contract.  Exit status 1 when anything is outside the contract.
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
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data"


@dataclass(frozen=True)
class Target:
    """A committed digest, its measurement and the block of docs/reproducibility.md."""

    digest: Path
    measurement: Path
    block: str


#: digest name -> what is measured and where it goes
TARGETS = {
    "suite-v1": Target(DATA / "suite-v1.jsonl.gz", DATA / "numerical-spread.json.gz",
                       "numerical-spread"),
    "plant-sensitivity-v1": Target(DATA / "plant-sensitivity-v1.jsonl.gz",
                                   DATA / "numerical-spread-plant-sensitivity-v1.json.gz",
                                   "numerical-spread-plant-sensitivity"),
}
DIGEST, MEASUREMENT = TARGETS["suite-v1"].digest, TARGETS["suite-v1"].measurement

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


def load(path: Path = MEASUREMENT) -> dict:
    """A measurement written by :func:`main`."""
    with gzip.open(path, "rt") as f:
        return json.load(f)


def label(rec: dict) -> str:
    """A run's name in the measurement: controller, scenario ID, faults, seed, and its plant
    unless it is the kinematic one."""
    plant = rec["plant"]["name"]
    return (f"{rec['controller']['name']} {rec['scenario_id']} "
            f"faults={rec['scenario']['params'].get('perception_faults', False)} "
            f"seed {rec['seed']}" + ("" if plant == "kinematic" else f" on {plant}"))


def sample(records: list[dict], per_controller: int | None) -> list[dict]:
    """``per_controller`` runs of each controller, on different families and seeds
    (``None``: every run)."""
    by: dict[str, list[dict]] = {}
    for r in sorted(records, key=lambda r: (r["scenario_id"], r["scenario"]["params"].get(
            "perception_faults", False), r["seed"], r["plant"]["name"])):
        by.setdefault(r["controller"]["name"], []).append(r)
    out = []
    for i, (_, runs) in enumerate(sorted(by.items())):
        n = len(runs) if per_controller is None else min(per_controller, len(runs))
        step = max(1, len(runs) // n)
        out += [runs[(7 * i + 3 + k * step) % len(runs)] for k in range(n)]
    return out


def spread(recorded: list[dict], by_path: dict[str, list[dict]]) -> dict:
    """Per metric: its class, unit and, per sampled run, its value as recorded and on each
    path (``values[metric][run] = [recorded, path 1, path 2, ...]``); each run's outcome
    as recorded and on each path (``outcomes[run] = [[status, steps, success], ...]``);
    the runs whose outcome changed on some path: status or success, or the steps of a run
    that completed (a run that stopped early stops where its trajectory crosses the stop's
    threshold)."""
    from oacfw.run.reproduce import success
    from oacfw.run.reproduce import metric_class

    metrics: dict[str, dict] = {}
    for i, rec in enumerate(recorded):
        for name, info in rec["metric_info"].items():
            row = metrics.setdefault(name, {"class": metric_class(name, info["unit"]),
                                            "unit": info["unit"], "values": []})
            row["values"].append([rec["metrics"].get(name),
                                  *(rs[i]["metrics"].get(name) for rs in by_path.values())])
    outcomes = [[[r["status"], r["n_steps"], success(r["metrics"])]
                 for r in (rec, *(rs[i] for rs in by_path.values()))]
                for i, rec in enumerate(recorded)]
    other = [label(rec) for rec, out in zip(recorded, outcomes)
             if any(o[0] != out[0][0] or o[2] != out[0][2]
                    or (out[0][0] == "completed" and o[1] != out[0][1]) for o in out[1:])]
    return {"metrics": metrics, "outcomes": outcomes, "runs_with_another_outcome": len(other),
            "runs_with_another_outcome_names": other}


def sensitive_runs(report: dict) -> list[str]:
    """The runs of ``report`` whose values on the numerical paths disagree with each other
    beyond their class's tolerance in some metric, or whose outcomes on them differ:
    numerically sensitive runs, whose metrics the contract does not hold per run
    (:func:`oacfw.run.reproduce.compare`)."""
    from oacfw.run.reproduce import TOLERANCES

    out = {run for run, o in zip(report["runs"], report.get("outcomes", []))
           if any(x[:2] != o[1][:2] for x in o[2:])}
    for row in report["metrics"].values():
        tol = TOLERANCES[row["class"]]
        for run, vals in zip(report["runs"], row["values"]):
            paths = vals[1:]
            if any(not tol.agree(a, b) for i, a in enumerate(paths) for b in paths[i + 1:]):
                out.add(run)
    return [r for r in report["runs"] if r in out]


def stable(report: dict) -> dict:
    """``report`` without its sensitive runs (the runs the per-run contract holds)."""
    sensitive = set(report["sensitive"])
    keep = [i for i, r in enumerate(report["runs"]) if r not in sensitive]
    return {**report, "runs": [report["runs"][i] for i in keep],
            "metrics": {k: {**v, "values": [v["values"][i] for i in keep]}
                        for k, v in report["metrics"].items()}}


def on_path(digest: list[dict], report: dict, path: int) -> list[dict]:
    """The digest's records with every measured run's metrics as re-run on path number
    ``path`` (1 = the first of ``report["paths"]``; outcomes are the recorded ones, which
    every path kept: ``runs_with_another_outcome``)."""
    at = {run: i for i, run in enumerate(report["runs"])}
    out = []
    for rec in digest:
        i = at.get(label(rec))
        if i is not None:
            rec = {**rec, "metrics": {**rec["metrics"], **{
                k: row["values"][i][path] for k, row in report["metrics"].items()
                if k in rec["metrics"]}}}
        out.append(rec)
    return out


def headline(digest: list[dict], report: dict) -> dict:
    """Per path: the suite headline re-run on it against the recorded one
    (:func:`oacfw.reporting.headline_reproduce.compare_headline`), with the largest change
    of a mean score and of a ``P(first)``; ``None`` unless every run was measured."""
    from oacfw.reporting.headline_reproduce import compare_headline
    from oacfw.reporting.readme import Sweep
    from oacfw.reporting.stats import compute
    from oacfw.run.results import RunResult

    if len(report["runs"]) != len(digest):
        return {}

    def sweep(records, name):
        return Sweep.from_results([RunResult.model_validate(r) for r in records], name)

    recorded = sweep(digest, "recorded")
    if len({r["plant"]["name"] for r in digest}) > 1:  # a plant-sensitivity run
        from oacfw.reporting.headline_reproduce import compare_plant_headline

        out = {}
        for p, name in enumerate(report["paths"], start=1):
            c = compare_plant_headline(recorded, sweep(on_path(digest, report, p), name))
            out[name] = {"ok": c.ok, "outside": [str(m) for m in c.mismatches]}
        return out
    base = {r.controller: r for r in compute(recorded.leaderboard).ranking}
    out = {}
    for p, name in enumerate(report["paths"], start=1):
        again = sweep(on_path(digest, report, p), name)
        ranks = compute(again.leaderboard).ranking
        scores = [abs(v - base[r.controller].per_family[f]) for r in ranks
                  for f, v in r.per_family.items()]
        scores += [abs(r.score - base[r.controller].score) for r in ranks]
        c = compare_headline(recorded, again)
        out[name] = {"ok": c.ok, "outside": [str(m) for m in c.mismatches],
                     "score": max(scores),
                     "p_first": max(abs(r.p_first - base[r.controller].p_first)
                                    for r in ranks),
                     "positions_changed": sum(r.position != base[r.controller].position
                                              for r in ranks)}
    return out


def derive(report: dict, digest: list[dict]) -> dict:
    """``report`` with what follows from its values: the sensitive runs, the headline."""
    report = {**report, "sensitive": sensitive_runs(report)}
    report["headline"] = headline(digest, report)
    report["outside"] = outside(report)
    return report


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




def render_table(report: dict) -> str:
    """Per tolerance class, the largest spread measured over the runs the per-run contract
    holds (all but the sensitive ones), and the tolerance."""
    from oacfw.run.reproduce import TOLERANCES

    report = stable(report)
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


def render_sensitive(report: dict) -> str:
    """One row per sensitive run: the metrics its paths disagree on, its score on each."""
    from oacfw.run.reproduce import TOLERANCES

    at = {run: i for i, run in enumerate(report["runs"])}
    rows = ["| run | metrics whose paths disagree (of all) | score: recorded; on the paths |",
            "|---|---:|---|"]
    for run in report["sensitive"]:
        i, moved = at[run], 0
        for row in report["metrics"].values():
            paths, tol = row["values"][i][1:], TOLERANCES[row["class"]]
            moved += any(not tol.agree(a, b) for j, a in enumerate(paths)
                         for b in paths[j + 1:])
        score = report["metrics"]["score"]["values"][i]
        rows.append(f"| {run} | {moved} of {len(report['metrics'])} | {score[0]:.4f}; "
                    f"{', '.join(f'{v:.4f}' for v in score[1:])} |")
    return "\n".join(rows)


def render_headline(report: dict) -> str:
    """One row per path: the headline against the recorded one."""
    from oacfw.reporting.headline_reproduce import HEADLINE_TOLERANCE as tol

    if all("score" not in h for h in report["headline"].values()):  # plant sensitivity
        rows = ["| path | headline the same (taus, firsts, conclusions) |", "|---|---|"]
        rows += [f"| {name} | {'yes' if h['ok'] else 'no: ' + '; '.join(h['outside'])} |"
                 for name, h in report["headline"].items()]
        return "\n".join(rows)
    rows = ["| path | headline within the contract | largest change of a mean score | "
            "of a P(first) | positions changed |", "|---|---|---:|---:|---:|"]
    for name, h in report["headline"].items():
        rows.append(f"| {name} | {'yes' if h['ok'] else 'no: ' + '; '.join(h['outside'])} | "
                    f"{h['score']:.4f} (tolerance {tol.score:g}) | {h['p_first']:.3f} "
                    f"(tolerance {tol.p_first:g}) | {h['positions_changed']} |")
    return "\n".join(rows)


def render_block(report: dict) -> str:
    """The doc's block: what was measured, the per-run table, the sensitive runs and the
    headline on each path."""
    n, k = len(report["runs"]), len(report["sensitive"])
    by: dict[str, int] = {}
    for run in report["sensitive"]:
        by[run.split()[0]] = by.get(run.split()[0], 0) + 1
    who = ", ".join(f"`{c}` {m}" for c, m in sorted(by.items(), key=lambda x: (-x[1], x[0])))
    shifts = [max(abs(x[1] - o[0][1]) for x in o[1:]) for o in report.get("outcomes", [])
              if any(x[1] != o[0][1] for x in o[1:]) and o[0][0] != "completed"]
    parts = [f"{n} runs of the digest re-run on {len(report['paths'])} numerical paths of "
             f"one machine ({report['host']['cpu']}; the digest was recorded on "
             f"{report['digest_host']['cpu']}); runs whose outcome (status, success, the "
             f"steps of a completed run) changed on a path: "
             f"{report['runs_with_another_outcome']}"
             + (f"; runs that stopped early at another step: {len(shifts)}, by up to "
                f"{max(shifts)} steps" if shifts else "")
             + ".",
             "",
             f"**Per run**, over the {n - k} runs whose paths agree with each other:",
             "", render_table(report), "",
             f"**Numerically sensitive runs**: {k} of {n} ({who}), whose paths already "
             "disagree with each other:", "", render_sensitive(report)]
    moved = agreeing_but_moved(report)
    if moved:
        at = {run: i for i, run in enumerate(report["runs"])}
        rows = ["| run | metrics outside their tolerance (of all) | score: recorded; on the "
                "paths |", "|---|---|---|"]
        for run, names in moved.items():
            score = report["metrics"]["score"]["values"][at[run]]
            rows.append(f"| {run} | {len(names)} of {len(report['metrics'])}: "
                        f"{', '.join(f'`{m}`' for m in names)} | {score[0]:.4f}; "
                        f"{', '.join(f'{v:.4f}' for v in score[1:])} |")
        parts += ["", f"**Outside the per-run contract** although this machine's paths agree "
                  f"with each other: {len(moved)} of {n} runs, on "
                  f"{', '.join(sorted({r.rsplit(' on ', 1)[1] if ' on ' in r else 'kinematic' for r in moved}))}"
                  ":", "", "\n".join(rows)]
    if report["headline"]:
        parts += ["", "**The headline** re-computed from every run as re-run on each "
                  "path, against the committed one:", "", render_headline(report)]
    return "\n".join(parts)


def write_doc(report: dict, doc: Path, block: str) -> None:
    """Rewrite the ``<!-- oacfw:BLOCK -->`` block of ``doc``."""
    text = doc.read_text()
    start, end = f"<!-- oacfw:{block} -->", f"<!-- /oacfw:{block} -->"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{start}\n{render_block(report)}\n{end}{tail}")


def agreeing_but_moved(report: dict) -> dict[str, list[str]]:
    """The runs whose paths agree with each other (not sensitive) but whose values on them
    are outside the per-run tolerance of the recorded ones, with those metrics: a
    difference of this machine from the recording one that its numerical paths do not
    vary (e.g. a physics engine's own compiled arithmetic)."""
    from oacfw.run.reproduce import TOLERANCES

    st, out = stable(report), {}
    for name, row in st["metrics"].items():
        for run, vals in zip(st["runs"], row["values"]):
            if not all(TOLERANCES[row["class"]].agree(vals[0], v) for v in vals[1:]):
                out.setdefault(run, []).append(name)
    return {run: out[run] for run in st["runs"] if run in out}


def outside(report: dict) -> list[str]:
    """What of ``report`` is outside the contract: a changed outcome, a value of a run the
    per-run contract holds outside its tolerance, a headline outside its own."""
    from oacfw.run.reproduce import TOLERANCES

    out = [f"{r}: another outcome on a path" for r in report["runs_with_another_outcome_names"]]
    st = stable(report)
    sensitive = set(report["sensitive"])
    out += [f"{run}: recorded {o[0][:2]}, on the paths {[x[:2] for x in o[1:]]}"
            for run, o in zip(report["runs"], report.get("outcomes", []))
            if run not in sensitive and any(x[:2] != o[0][:2] for x in o[1:])]
    for name, row in st["metrics"].items():
        for run, vals in zip(st["runs"], row["values"]):
            if not all(TOLERANCES[row["class"]].agree(vals[0], v) for v in vals[1:]):
                out.append(f"{run}: {name} recorded {vals[0]!r}, on the paths {vals[1:]!r}")
    out += [f"headline on {p}: {m}" for p, h in report["headline"].items()
            for m in h["outside"]]
    return out


def save(report: dict, path: Path) -> None:
    """Write ``report`` (gzip-compressed JSON, the same report gives the same bytes)."""
    text = json.dumps(report, indent=1, sort_keys=True) + "\n"
    path.write_bytes(gzip.compress(text.encode(), mtime=0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--digest", choices=sorted(TARGETS), default="suite-v1")
    ap.add_argument("--per-controller", type=int, default=None,
                    help="runs of each controller (default: every run of the digest)")
    ap.add_argument("--out", type=Path, default=None,
                    help="the measurement (default: the digest's in docs/data)")
    ap.add_argument("--recompute", type=Path, default=None, metavar="MEASUREMENT",
                    help="derive the sensitive runs, the headline and the doc's block again "
                         "from a saved measurement (.json or .json.gz), re-running nothing")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "reproducibility.md")
    args = ap.parse_args(argv)
    target = TARGETS[args.digest]
    args.out = args.out or target.measurement
    digest = load_digest(target.digest)
    if args.recompute is not None:
        raw = args.recompute.read_bytes()
        report = json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
        report.setdefault("runs_with_another_outcome_names", [])
        report.setdefault("digest", args.digest)
        hashes = {label(r): r["config_hash"] for r in digest}
        report.setdefault("config_hashes", [hashes[r] for r in report["runs"]])
    else:
        recorded = sample(digest, args.per_controller)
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
            "digest": args.digest,
            "host": {"cpu": host.cpu, "python": platform.python_version(), **host.packages},
            "digest_host": recorded[0]["host"],
            "paths": PATHS,
            "runs": [label(r) for r in recorded],
            "config_hashes": [r["config_hash"] for r in recorded],
            **spread(recorded, by_path),
        }
    report = derive(report, digest)
    save(report, args.out)
    write_doc(report, args.doc, target.block)
    print(f"wrote {args.out} and {args.doc}'s block", file=sys.stderr)
    bad = outside(report)
    for line in bad:
        print(f"outside the contract: {line}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
