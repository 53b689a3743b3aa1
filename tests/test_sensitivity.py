"""Plant sensitivity: identical plants agree perfectly, a planted plant that biases one
controller flips the ranking and the report says so, tau and its interval are scipy's, and
the committed blocks are generated from the committed plant-sensitivity run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from pydantic import Field

from oacfw.errors import OacfwError
from oacfw.registry import Registry
from oacfw.reporting import readme
from oacfw.reporting.leaderboard import build
from oacfw.reporting.runs import Run, load_runs
from oacfw.reporting.sensitivity import agreement, compute, kendall, to_markdown
from oacfw.results import MetricInfo, PluginInfo, RunResult
from oacfw.runner import run
from oacfw_plugins.plants.kinematic import KinematicParams, KinematicPlant

ROOT = Path(__file__).resolve().parent.parent
DIGEST = ROOT / "docs" / "data" / "plant-sensitivity-v1.jsonl.gz"
INFO = {
    "min_clearance": MetricInfo(metric="safety", unit="m", direction="higher",
                                aggregation="min"),
    "ee_error_rms": MetricInfo(metric="safety", unit="m", direction="lower",
                               aggregation="mean"),
    "score": MetricInfo(metric="score", unit="1", direction="higher", aggregation="mean"),
}
SEEDS = range(6)
#: min_clearance [m] of three controllers on the kinematic plant, per seed: a > b > baseline
CLEARANCE = {"a": 0.30, "b": 0.20, "baseline": 0.10}


def fake(controller: str, plant: str, seed: int, clearance: float, score: float | None = None,
         family: str = "crossing") -> Run:
    metrics = {"min_clearance": clearance, "ee_error_rms": 0.01 + 0.001 * seed}
    info = {k: INFO[k] for k in metrics}
    if score is not None:
        metrics["score"], info["score"] = score, INFO["score"]
    res = RunResult(
        oacfw_version="test", created_at="2026-12-20T00:00:00+00:00",
        controller=PluginInfo(kind="controller", name=controller),
        scenario=PluginInfo(kind="scenario", name=family), scenario_id=f"{family}-v1",
        plant=PluginInfo(kind="plant", name=plant), seed=seed, control_rate_hz=1000.0,
        status="completed", metrics=metrics, metric_info=info)
    return Run(Path(f"/fake/{controller}/{plant}/{family}/{seed}"), res)


def _noise(controller: str, seed: int) -> float:
    return 0.01 * np.sin(3.0 * seed + len(controller))  # < the 0.1 m gaps: order kept


def sweep(plants: dict[str, dict[str, float]], score: bool = False) -> list[Run]:
    """Runs of the three controllers on each plant; ``plants[p][c]`` is the bias [m] that
    plant adds to controller c's clearance (its tracking pushed it towards the obstacle)."""
    runs = []
    for p, bias in plants.items():
        for c, x in CLEARANCE.items():
            for s in SEEDS:
                v = x + _noise(c, s) + bias.get(c, 0.0)
                runs.append(fake(c, p, s, v, score=(v if score else None)))
    return runs


def test_identical_plants_give_tau_one_and_every_conclusion_holds():
    s = compute(build(sweep({"kinematic": {}, "mujoco": {}})), n_boot=200)
    (ag,) = s.agreement
    assert (ag.plant_a, ag.plant_b) == ("kinematic", "mujoco")
    assert ag.tau == 1.0 and (ag.ci_low, ag.ci_high) == (1.0, 1.0) and ag.n_undefined == 0
    assert s.held() == {"holds": 5, "flips": 0, "changes": 0}  # 3 orders + 2 vs baseline
    for x in s.spreads:
        assert x.paired.mean_diff == 0.0 and x.range_mean == 0.0


def test_a_plant_biasing_one_controller_flips_the_ranking_and_the_report_says_so():
    # the planted plant takes 0.25 m of controller a's clearance: a falls from first to last
    s = compute(build(sweep({"kinematic": {}, "pybullet": {}, "planted": {"a": -0.25}})),
                n_boot=200)
    assert s.plants == ["kinematic", "pybullet", "planted"]
    tau = {(g.plant_a, g.plant_b): g for g in s.agreement}
    assert tau[("kinematic", "pybullet")].tau == 1.0
    # a > b > baseline against b > baseline > a: 1 concordant pair of 3 -> tau = -1/3
    flipped = tau[("kinematic", "planted")]
    assert flipped.tau == pytest.approx(-1 / 3)
    assert flipped.ci_high < 1.0  # every resample keeps the flip: no replicate agrees
    by = {(c.kind, c.subject): c for c in s.conclusions}
    assert s.controllers == ["baseline", "a", "b"]  # the baseline row first
    assert by[("order", "a / b")].verdict == "flips"
    assert by[("order", "baseline / a")].verdict == "flips"
    assert by[("order", "baseline / b")].verdict == "holds"
    vs = by[("vs-baseline", "a")]
    assert vs.per_plant == {"kinematic": "better", "pybullet": "better", "planted": "worse"}
    assert vs.verdict == "flips" and by[("vs-baseline", "b")].verdict == "holds"
    # the paired difference on the planted plant is the planted bias, with a CI around it
    (sp,) = [x for x in s.spreads if (x.controller, x.metric, x.plant) ==
             ("a", "min_clearance", "planted")]
    assert sp.paired.mean_diff == pytest.approx(-0.25)
    assert sp.paired.ci_low <= -0.25 <= sp.paired.ci_high
    assert sp.range_mean == pytest.approx(0.25)
    text = to_markdown(s)
    assert "| crossing-v1 | a above b | above | above | below | flips |" in text
    assert "| crossing-v1 | a vs baseline | better | better | worse | flips |" in text
    assert "| crossing-v1 | baseline above a | below | below | above | flips |" in text
    assert "baseline above b" not in text  # a conclusion that holds is not listed


def test_the_headline_score_is_ranked_when_the_runs_have_it():
    s = compute(build(sweep({"kinematic": {}, "mujoco": {"a": -0.25}}, score=True)),
                n_boot=200)
    assert s.rank_metric == "score" and s.direction == "higher"
    assert s.agreement[0].tau == pytest.approx(-1 / 3)


def test_tau_and_its_interval_are_scipys_on_resampled_seeds():
    rng = np.random.default_rng(1)
    ranks = {p: rng.permutation(np.tile(np.arange(1.0, 5.0), (5, 1)).T.ravel()).reshape(4, 5)
             for p in ("x", "y")}
    (ag,) = agreement(ranks, "f", n_boot=300, seed=4)
    assert ag.tau == pytest.approx(sps.kendalltau(ranks["x"].mean(1), ranks["y"].mean(1))
                                   .statistic)
    idx = np.random.default_rng(4).integers(0, 5, (300, 5))
    taus = [kendall(ranks["x"][:, i].mean(1), ranks["y"][:, i].mean(1)) for i in idx]
    ok = np.array([t for t in taus if np.isfinite(t)])
    assert ag.n_undefined == 300 - ok.size
    assert (ag.ci_low, ag.ci_high) == pytest.approx(tuple(np.percentile(ok, [2.5, 97.5])))


def test_one_plant_or_an_absent_metric_is_a_clear_error():
    with pytest.raises(OacfwError, match="two or more plants"):
        compute(build(sweep({"kinematic": {}})))
    with pytest.raises(OacfwError, match="'jerk_peak' is not in the runs; they have: "
                       "min_clearance, ee_error_rms"):
        compute(build(sweep({"kinematic": {}, "mujoco": {}})), rank_metric="jerk_peak")


# --- a planted plant, in real runs ----------------------------------------------------
class PlantedParams(KinematicParams):
    bias: float = Field(0.0, description="added to joint 1's velocity command [rad/s]")


class PlantedPlant(KinematicPlant):
    """The kinematic plant with a known tracking bias: joint 1 turns ``bias`` faster than
    commanded (a test plant, registered only here)."""

    name = "planted"
    Params = PlantedParams

    def step(self, qd_command, obstacles):
        cmd = np.array(qd_command, float)
        cmd[0] += self.params.bias
        return super().step(cmd, obstacles)


def test_a_planted_tracking_bias_on_one_controller_flips_its_ranking_in_real_runs(tmp_path):
    """DRDO's first 3 s: on the kinematic plant the baseline tracks better than Flacco
    (ee_error_rms ~0 vs ~1e-3 m); on the planted plant the baseline's joint 1 runs 0.5
    rad/s off (~0.1 m of error), Flacco's runs are unbiased: the order flips, tau = -1.
    The same runs under a second plant name (identical plants) give tau = 1."""
    reg = Registry()
    reg.load_entry_points()
    reg.register("plant", PlantedPlant)
    for c in ("baseline", "flacco"):
        for plant, bias in (("kinematic", None), ("planted", 0.5 if c == "baseline" else 0.0)):
            params = {} if bias is None else {"bias": bias}
            run({"controller": {"name": c},
                 "scenario": {"name": "drdo", "params": {"duration": 3.0}},
                 "plant": {"name": plant, "params": params}, "save_trace": False},
                tmp_path / f"{c}-{plant}", registry=reg)
    runs, _ = load_runs([tmp_path])
    # one planted plant that biases only the baseline: its per-run bias is this test's
    # device, not a parameter the board should compare (runs of a plant with other
    # parameters are other plants, rows of their own)
    runs = [Run(r.path, r.result.model_copy(update={"plant": PluginInfo(
        kind="plant", name="planted")})) if r.result.plant.name == "planted" else r
        for r in runs]
    s = compute(build(runs), rank_metric="ee_error_rms", n_boot=50)
    (ag,) = s.agreement
    assert ag.tau == -1.0
    (order,) = [c for c in s.conclusions if c.kind == "order"]
    assert order.per_plant == {"kinematic": "above", "planted": "below"}
    assert order.verdict == "flips"
    assert "| drdo-v1 | baseline above flacco | above | below | flips |" in to_markdown(s)
    # identical plants: the kinematic runs again, as a plant of another name
    same = [r for r in runs if r.result.plant.name == "kinematic"]
    for r in runs:
        if r.result.plant.name == "kinematic":
            twin = r.result.model_copy(update={"plant": PluginInfo(kind="plant", name="twin")})
            same.append(Run(r.path.with_name(r.path.name + "-twin"), twin))
    (twin_ag,) = compute(build(same), rank_metric="ee_error_rms", n_boot=50).agreement
    assert twin_ag.tau == 1.0


# --- the committed run -----------------------------------------------------------------
@pytest.fixture(scope="module")
def committed():
    return readme.Sweep.load(DIGEST)


@pytest.mark.parametrize("doc", ["README.md", "docs/suite.md"])
def test_the_blocks_are_generated_from_the_committed_plant_sensitivity_run(committed, doc):
    text = (ROOT / doc).read_text()
    assert "<!-- oacfw:plant-sensitivity" in text
    assert readme.render(text, committed, doc) == text, (
        f"{doc}'s plant-sensitivity blocks are not those of {DIGEST.name}: regenerate with "
        "python -m oacfw.reporting.readme docs/data/plant-sensitivity-v1.jsonl.gz README.md "
        "docs/suite.md (from one oacfw -m +experiment=plant-sensitivity-v1 run)")


def test_the_digest_is_a_complete_plant_sensitivity_v1_run(committed):
    keys = {(r.result.controller.name, r.result.scenario_id, r.result.plant.name,
             r.result.seed) for r in committed.runs}
    assert len(keys) == len(committed.runs) == 4 * 3 * 3 * 3
    assert {p for _, _, p, _ in keys} == {"kinematic", "pybullet", "mujoco"}
    assert {s for _, s, _, _ in keys} == {"approach-v1", "crossing-v1", "pick_place-v1"}
    assert {s for _, _, _, s in keys} == {0, 1, 2}
    assert {c for c, _, _, _ in keys} == {"baseline", "flacco", "ding", "escobedo"}
    assert all(r.result.complete for r in committed.runs)


def test_a_sweep_on_several_plants_writes_its_sensitivity_next_to_the_leaderboard(tmp_path):
    from oacfw.reporting.publish import write_leaderboard

    paths = write_leaderboard(build(sweep({"kinematic": {}, "mujoco": {"a": -0.25}})),
                              tmp_path, title="t")
    text = paths["sensitivity_md"].read_text()
    assert paths["sensitivity_md"] == tmp_path / "sensitivity.md"
    assert "## Plant sensitivity" in text and "| crossing-v1 | a above b | above | below |" in text
    one = write_leaderboard(build(sweep({"kinematic": {}})), tmp_path / "one", title="t")
    assert "sensitivity_md" not in one and not (tmp_path / "one" / "sensitivity.md").exists()
