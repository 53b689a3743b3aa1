"""The README's suite headline against its suite run.

A suite-v1 run takes minutes, so the README's suite blocks are committed with the run's
digest (``docs/data/suite-v1.jsonl.gz``, every ``result.json`` of the run, written by
``python -m oacfw.reporting.readme <suite run> README.md docs/controllers.md --digest
docs/data/suite-v1.jsonl.gz``).
Here the committed blocks must equal the generator's output on the digest, and a sample of
the digest's runs, one per controller, re-run now must give its recorded results within
oacfw's reproducibility contract (:mod:`oacfw.run.reproduce`, docs/reproducibility.md): on
any machine of this kind, in this process and in a fresh one on another numerical path
(numpy's SIMD dispatch lowered, another OpenBLAS kernel), so a machine-dependent assertion
shows up on the machine that lands it.  A run the measurement names numerically sensitive
(docs/data/numerical-spread.json.gz) is held to its outcome only.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from oacfw.reporting import readme
from oacfw.reporting.headline_reproduce import sensitive_hashes
from oacfw.results import RunResult
from oacfw.run.reproduce import compare, rerun

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "docs" / "data" / "suite-v1.jsonl.gz"
MEASUREMENT = ROOT / "docs" / "data" / "numerical-spread.json.gz"


@pytest.fixture(scope="module")
def suite():
    return readme.Sweep.load(DIGEST)


@pytest.mark.parametrize("doc, block", [("README.md", "suite-ranking"),
                                        ("docs/controllers.md", "suite-claims")])
def test_the_suite_blocks_are_generated_from_the_committed_suite_run(suite, doc, block):
    text = (ROOT / doc).read_text()
    assert f"<!-- oacfw:{block} -->" in text
    assert readme.render(text, suite, doc) == text, (
        f"{doc}'s suite blocks are not those of docs/data/suite-v1.jsonl.gz: regenerate "
        "both from one suite run (see this module's docstring)")


def test_the_digest_is_a_complete_suite_v1_run(suite):
    keys = {(r.result.controller.name, r.result.scenario_id,
             r.result.scenario.params["perception_faults"], r.result.seed) for r in suite.runs}
    controllers = {c for c, _, _, _ in keys}
    assert len(keys) == len(suite.runs) == len(controllers) * 4 * 6
    assert {(s, f) for _, s, f, _ in keys} == {
        ("approach-v1", False), ("crossing-v1", False), ("crossing-v1", True),
        ("pick_place-v1", False)}
    assert all(r.result.complete for r in suite.runs)


def test_the_slowest_step_of_the_suite_is_oacfw_refs_as_docs_suite_md_says(suite):
    steps: dict[str, list[float]] = {}
    for r in suite.runs:
        steps.setdefault(r.result.controller.name, []).append(r.result.compute_time.p50_us)
    median = {c: sorted(v)[len(v) // 2] for c, v in steps.items()}
    assert max(median, key=median.get) == "oacfw_ref", median
    assert "Its longest runs are `oacfw_ref`'s, whose step is the slowest" in " ".join(
        (ROOT / "docs" / "suite.md").read_text().split())


def _sample(suite) -> list:
    by_controller: dict[str, list] = {}
    for r in sorted(suite.runs, key=lambda r: (r.result.scenario.name, r.result.seed)):
        by_controller.setdefault(r.result.controller.name, []).append(r)
    # a different family and seed for each controller, fixed by its position
    return [runs[(7 * i + 3) % len(runs)] for i, (_, runs) in
            enumerate(sorted(by_controller.items()))]


#: numerical paths of this machine: name -> environment of a fresh process (None: this one)
PATHS = {
    "this-process": None,
    "no-avx2-dispatch+sandybridge-blas": {"NPY_DISABLE_CPU_FEATURES": "X86_V3",
                                          "OPENBLAS_CORETYPE": "Sandybridge"},
}


@pytest.mark.slow
@pytest.mark.parametrize("path", PATHS)
def test_runs_of_the_digest_rerun_now_give_their_recorded_results_within_the_contract(
        suite, tmp_path, path):
    recorded = [r.result for r in _sample(suite)]
    env = PATHS[path]
    if env is None:
        again = [rerun(rec, tmp_path / str(i)) for i, rec in enumerate(recorded)]
    else:
        records, out = tmp_path / "records.jsonl", tmp_path / "again.jsonl"
        records.write_text("".join(r.model_dump_json() + "\n" for r in recorded))
        subprocess.run([sys.executable, "-m", "oacfw.run.reproduce", str(records), str(out)],
                       env={**os.environ, **env}, check=True, timeout=900)
        again = [RunResult.model_validate(json.loads(line))
                 for line in out.read_text().splitlines()]
    sensitive = sensitive_hashes(MEASUREMENT)
    outside = [str(c) for rec, a in zip(recorded, again)
               if not (c := compare(rec, a, sensitive=rec.config_hash in sensitive)).ok]
    assert not outside, "\n".join(outside)


def test_a_digest_is_written_deterministically(suite, tmp_path):
    suite.write_digest(tmp_path / "again.jsonl.gz")
    assert (tmp_path / "again.jsonl.gz").read_bytes() == DIGEST.read_bytes()
