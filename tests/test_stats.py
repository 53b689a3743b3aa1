"""Paired suite statistics: against textbook values and scipy, a planted difference is found
and a null one is not (at the 5 % level), failed and missing runs stay counted."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from oacfw.reporting.leaderboard import build
from oacfw.reporting.publish import write_leaderboard
from oacfw.reporting.runs import Run
from oacfw.reporting.stats import compute, paired, ranking, wilson
from oacfw.results import ErrorInfo, MetricInfo, PluginInfo, RunResult

INFO = {
    "min_clearance": MetricInfo(metric="safety", unit="m", direction="higher",
                                aggregation="min"),
    "collision_steps": MetricInfo(metric="safety", unit="steps", direction="lower",
                                  aggregation="mean"),
    "ee_error_rms": MetricInfo(metric="safety", unit="m", direction="lower",
                               aggregation="mean"),
}


def fake(controller: str, family: str, seed: int, clearance: float | None,
         status: str = "completed", error: float = 0.01) -> Run:
    """A RunResult as the runner writes it, with chosen metric values."""
    metrics = {} if status in ("failed", "invalid") else {
        "min_clearance": clearance, "collision_steps": float(clearance < 0) * 100.0,
        "ee_error_rms": error}
    res = RunResult(
        oacfw_version="test", created_at="2026-12-15T00:00:00+00:00",
        controller=PluginInfo(kind="controller", name=controller),
        scenario=PluginInfo(kind="scenario", name=family), scenario_id=f"{family}-v1",
        plant=PluginInfo(kind="plant", name="kinematic"), seed=seed, control_rate_hz=1000.0,
        status=status, metrics=metrics, metric_info=INFO if metrics else {},
        error=ErrorInfo(type="RuntimeError", message="x", phase="episode")
        if status == "failed" else None)
    return Run(Path(f"/fake/{controller}/{family}/{seed}"), res)


def test_paired_difference_matches_the_t_interval_and_the_exact_wilcoxon_test():
    x = {s: v for s, v in enumerate([0.31, 0.25, 0.40, 0.28, 0.33, 0.37])}
    ref = {s: v for s, v in enumerate([0.20, 0.21, 0.30, 0.22, 0.30, 0.24])}
    p = paired(x, ref, range(6), family="f", controller="a", reference="b",
               metric="min_clearance", direction="higher")
    d = np.array([x[s] - ref[s] for s in range(6)])
    half = sps.t.ppf(0.975, 5) * d.std(ddof=1) / np.sqrt(6)  # textbook t interval
    assert p.n_pairs == 6 and p.mean_diff == pytest.approx(d.mean())
    assert (p.ci_low, p.ci_high) == pytest.approx((d.mean() - half, d.mean() + half))
    # every difference positive: exact two-sided signed-rank p = 2 / 2^6
    assert p.p_value == pytest.approx(2 / 64) and p.verdict == "better"


def test_wilson_interval_matches_the_textbook_formula():
    k, n, z = 8, 10, sps.norm.ppf(0.975)
    c, h = (k + z * z / 2) / (n + z * z), z * np.sqrt(k * (n - k) / n + z * z / 4) / (n + z * z)
    assert wilson(k, n) == pytest.approx((c - h, c + h))
    assert wilson(0, 5)[0] == pytest.approx(0.0, abs=1e-12)


def test_unpaired_seeds_are_reported_with_their_reason():
    runs = [fake("baseline", "fam", s, 0.1) for s in range(5)]
    runs += [fake("ding", "fam", s, 0.2) for s in (0, 1, 2)]
    runs += [fake("ding", "fam", 3, None, status="failed")]  # seed 4: missing
    st = compute(build(runs), n_boot=200)
    (p,) = [q for q in st.paired if q.metric == "min_clearance"]
    assert p.n_pairs == 3 and p.unpaired == {"controller failed": 1, "controller missing": 1}
    rate = {(r.controller, r.kind): r for r in st.rates}
    # the failed and the missing run count as collisions, never as successes
    assert (rate["ding", "success"].k, rate["ding", "success"].n) == (3, 5)
    assert rate["ding", "collision"].k == 2
    assert rate["ding", "success"].counts == {"missing": 1, "completed": 3, "failed": 1}
    # ...and rank last on their seeds (the clearance view; these runs carry no score)
    assert st.ranking == [] and st.secondary_metric == "min_clearance"
    ranks = {r.controller: r for r in st.secondary}
    assert ranks["ding"].per_family["fam-v1"] == pytest.approx((1 + 1 + 1 + 2 + 2) / 5)


def _planted(rng, shift: float, n: int = 12) -> list[Run]:
    base = rng.normal(0.1, 0.03, n)
    runs = [fake("baseline", "fam", s, float(base[s])) for s in range(n)]
    runs += [fake("other", "fam", s, float(base[s] + shift + rng.normal(0, 0.02)))
             for s in range(n)]
    return runs


def test_a_planted_difference_is_detected_and_a_null_one_is_not():
    rng = np.random.default_rng(5)
    st = compute(build(_planted(rng, 0.04)), n_boot=300)
    (p,) = [q for q in st.paired if q.metric == "min_clearance"]
    assert p.verdict == "better" and p.p_value < 0.01 and p.ci_low > 0
    assert [r.controller for r in st.secondary] == ["other", "baseline"]
    assert st.secondary[0].p_first > 0.95
    # null: identical distributions; over many seeds the test rejects at about its level
    rejected, trials = 0, 400
    for _ in range(trials):
        a, b = rng.normal(0.1, 0.03, 12), rng.normal(0.1, 0.03, 12)
        q = paired(dict(enumerate(a)), dict(enumerate(b)), range(12), family="f",
                   controller="a", reference="b", metric="m", direction="higher")
        rejected += q.p_value < 0.05
    # 5 % level: binomial(400, 0.05) lies in [8, 33] with probability > 0.999
    assert 8 <= rejected <= 33, rejected


def test_the_ranking_averages_family_mean_ranks_and_is_stable_when_clear():
    vals = {"f1": {"a": np.array([3.0, 3, 3]), "b": np.array([2.0, 2, 2]),
                   "c": np.array([1.0, 1, 1])},
            "f2": {"a": np.array([1.0, 1, 1]), "b": np.array([3.0, 3, 3]),
                   "c": np.array([2.0, 2, np.nan])}}
    r = {x.controller: x for x in ranking(vals, "higher", n_boot=200)}
    # f1: a 1, b 2, c 3 on every seed; f2: b 1; c 2, 2, then 3 (NaN ranks last); a 3, 3, 2
    assert r["a"].score == pytest.approx((1 + 8 / 3) / 2) and r["b"].score == pytest.approx(1.5)
    assert r["c"].score == pytest.approx((3 + 7 / 3) / 2)
    assert r["b"].position == 1 and r["b"].position_ci == (1, 1) and r["b"].p_first == 1.0


def test_the_sweep_outputs_carry_the_statistics(tmp_path):
    runs = _planted(np.random.default_rng(1), 0.05, n=5)
    paths = write_leaderboard(build(runs), tmp_path)
    assert "Paired differences to baseline" in paths["stats_md"].read_text()
    assert "## Statistics" in paths["md"].read_text()
    assert "<h2>Statistics</h2>" in paths["html"].read_text()
    import pandas as pd

    df = pd.read_csv(paths["stats_csv"])
    assert set(df.section) == {"ranking_secondary", "rate_success", "rate_collision", "paired"}


def test_the_headline_ranks_on_the_mean_score_and_counts_a_run_without_one_as_0():
    vals = {"f1": {"a": np.array([0.9, 0.8, 0.7]), "b": np.array([0.5, 0.5, np.nan])},
            "f2": {"a": np.array([0.0, 0.0, 0.3]), "b": np.array([0.6, 0.6, 0.6])}}
    r = {x.controller: x for x in ranking(vals, "higher", n_boot=200, by="mean")}
    # a: (0.8 + 0.1) / 2 = 0.45; b: (1/3 + 0.6) / 2 = 0.4667 (its NaN seed counts 0)
    assert r["a"].score == pytest.approx(0.45) and r["b"].score == pytest.approx(0.7 / 1.5)
    assert r["b"].position == 1 and r["a"].position == 2
    assert r["a"].per_family == pytest.approx({"f1": 0.8, "f2": 0.1})
    lo, hi = r["b"].score_ci
    assert lo <= r["b"].score <= hi and 0.0 < r["b"].p_first < 1.0
    with pytest.raises(ValueError, match="by='median'"):
        ranking(vals, "higher", by="median")


def test_a_terminated_run_scores_0_in_the_headline_and_fails_the_success_rate():
    info = {**INFO,
            "score": MetricInfo(metric="score", unit="1", direction="higher", aggregation="mean"),
            "success": MetricInfo(metric="score", unit="1", direction="higher",
                                  aggregation="mean")}
    runs = []
    for s in range(3):
        for c, status, success in (("baseline", "completed", 1.0), ("ding", "terminated", 1.0),
                                   ("cbf", "completed", 0.0)):
            res = RunResult(
                oacfw_version="test", created_at="2026-12-15T00:00:00+00:00",
                controller=PluginInfo(kind="controller", name=c),
                scenario=PluginInfo(kind="scenario", name="fam"), scenario_id="fam-v1",
                plant=PluginInfo(kind="plant", name="kinematic"), seed=s,
                control_rate_hz=1000.0, status=status, metric_info=info,
                metrics={"min_clearance": 0.1, "collision_steps": 0.0, "ee_error_rms": 0.0,
                         "score": 0.5 * success, "success": success})
            runs.append(Run(Path(f"/fake/{c}/{s}"), res))
    st = compute(build(runs), n_boot=100)
    score = {r.controller: r.score for r in st.ranking}
    assert score == pytest.approx({"baseline": 0.5, "ding": 0.0, "cbf": 0.0})
    ok = {r.controller: r.k for r in st.rates if r.kind == "success"}
    # cbf completed without a collision step, but its score's gate saw a plant contact
    assert ok == {"baseline": 3, "ding": 0, "cbf": 0}


def test_values_within_the_reproducibility_tolerance_tie_on_a_seed():
    from oacfw.run.reproduce import TOLERANCES

    length = TOLERANCES["length"]
    # two controllers that act alike (round-off apart) and one clearly apart, on 3 seeds
    alike = np.array([0.05, 0.06, 0.07])
    vals = {"f": {"a": alike, "b": alike + 5e-10, "c": alike - 0.01}}
    strict = ranking(vals, "higher")
    assert [r.controller for r in strict][:2] == ["b", "a"] and strict[0].p_first == 1.0
    tied = {r.controller: r for r in ranking(vals, "higher", tol=length)}
    assert tied["a"].score == tied["b"].score == 1.5 and tied["c"].score == 3.0
    assert tied["a"].position == tied["b"].position == 1 and tied["c"].position == 3


def test_a_tie_does_not_creep_along_a_chain_of_small_steps():
    from oacfw.reporting.stats import tie_within
    from oacfw.run.reproduce import Tolerance

    tol = Tolerance(abs_tol=1.0, rel_tol=0.0)
    # 0, 0.8 agree; 1.6 agrees with 0.8 but not with 0 (the run's first): a new run
    assert tie_within(np.array([1.6, 0.0, 0.8, 3.0]), tol).tolist() == [1.6, 0.0, 0.0, 3.0]
    assert tie_within(np.array([np.inf, 2.0, np.inf]), tol).tolist() == [np.inf, 2.0, np.inf]
