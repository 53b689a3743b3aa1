"""The README's suite headline against its suite run.

A suite-v1 run takes minutes, so the README's suite blocks are committed with the run's
digest (``docs/data/suite-v1.jsonl.gz``, every ``result.json`` of the run, written by
``python -m oacfw.reporting.readme <suite run> README.md docs/controllers.md --digest
docs/data/suite-v1.jsonl.gz``).
Here the committed blocks must equal the generator's output on the digest, and a sample of
the digest's runs, one per controller, re-run now must give its recorded results: exactly
on the digest's CPU model and numerical stack (``result.host``); elsewhere the same success
and the ranked metric (``min_clearance``) to 0.1 mm.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from oacfw.reporting import readme
from oacfw.runner import run

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "docs" / "data" / "suite-v1.jsonl.gz"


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


def _sample(suite) -> list:
    by_controller: dict[str, list] = {}
    for r in sorted(suite.runs, key=lambda r: (r.result.scenario.name, r.result.seed)):
        by_controller.setdefault(r.result.controller.name, []).append(r)
    # a different family and seed for each controller, fixed by its position
    return [runs[(7 * i + 3) % len(runs)] for i, (_, runs) in
            enumerate(sorted(by_controller.items()))]


@pytest.mark.slow
def test_runs_of_the_digest_rerun_now_give_exactly_their_recorded_results(suite, tmp_path):
    for i, recorded in enumerate(r.result for r in _sample(suite)):
        spec = {kind: {"name": info.name, "params": info.params} for kind, info in
                (("controller", recorded.controller), ("scenario", recorded.scenario),
                 ("plant", recorded.plant))}
        # scored from the trace as stored, as the suite's runs were (compact layout)
        again = run({**spec, "seed": recorded.seed,
                     "control_rate_hz": recorded.control_rate_hz}, tmp_path / str(i))
        what = f"{recorded.controller.name} on {recorded.scenario.name} seed {recorded.seed}"
        assert (again.status, again.scenario_id, again.n_steps) == (
            recorded.status, recorded.scenario_id, recorded.n_steps), what
        assert again.config_hash == recorded.config_hash, what
        if again.host == recorded.host:  # same CPU model and numerical stack: bit-identical
            assert again.metrics == recorded.metrics, what
        else:  # another CPU rounds differently in the last bits (oacfw.results.HostInfo),
            # which 1 kHz closed loops and third differences (jerk) amplify: what the
            # headline is made of must hold, its ranked metric to 0.1 mm
            assert set(again.metrics) == set(recorded.metrics), what
            assert success(again.metrics) == success(recorded.metrics), what
            assert again.metrics["min_clearance"] == pytest.approx(
                recorded.metrics["min_clearance"], abs=1e-4), what


def success(metrics: dict) -> bool:
    """The headline's success: no collision and no self-collision step."""
    return metrics["collision_steps"] == 0 and metrics["self_collision_steps"] == 0


def test_a_digest_is_written_deterministically(suite, tmp_path):
    suite.write_digest(tmp_path / "again.jsonl.gz")
    assert (tmp_path / "again.jsonl.gz").read_bytes() == DIGEST.read_bytes()
