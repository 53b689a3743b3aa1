"""The headline score (``oacfw_plugins.metrics.score``): its factors by hand, and against
planted controllers on every suite family, where it ranks the one that avoids and tracks
first and the clearance ranking does not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from oac_synthetic import make_trace, run_of
from planted_controllers import PLANTED

from oacfw.registry import Registry
from oacfw.reporting.leaderboard import build
from oacfw.reporting.runs import Run
from oacfw.reporting.stats import compute
from oacfw.robot import JERK_MAX
from oacfw.runner import run
from oacfw_plugins.metrics.score import Score

T, DT = 1000, 1e-3


def _line(T: int, speed: float) -> np.ndarray:
    """(T, 3) points along x at ``speed`` [m/s]."""
    return np.c_[np.arange(T) * DT * speed, np.zeros(T), np.zeros(T)]


def test_the_factors_by_hand():
    des = _line(T, 0.2)  # 0.2 m/s for 1 s: L_des = 0.1998 m
    ee = des.copy()
    ee[500:, 1] = 0.05  # 5 cm off for the second half: credit 0.5 there
    qd_cmd = np.zeros((T, 7))
    qd_cmd[700:, 0] = 10 * JERK_MAX[0] * DT**2  # one velocity jump: 10x the jerk limit
    out = Score().compute(run_of(make_trace(T, ee_pos=ee, ee_pos_des=des, qd_cmd=qd_cmd)))
    s = out.scalars
    assert s["success"] == 1.0
    assert s["score_tracking"] == pytest.approx((500 * 1.0 + 500 * 0.5) / T)
    # L = L_des + the 5 cm step (0.2498 m) <= L_des + 0.1 m of slack: no path penalty
    assert s["score_path"] == 1.0
    # the jump is rejected (jerk), and so is the step after it (the jerk back to 0)
    assert s["score_motion"] == pytest.approx(1 - 2 / T)
    assert s["score"] == pytest.approx(s["score_tracking"] * s["score_motion"])
    assert out.series["tracking_credit"][499:501].tolist() == [1.0, 0.5]


def test_a_detour_beyond_the_slack_costs_its_share_of_the_path():
    des = _line(T, 0.2)
    ee = des.copy()
    ee[1::2, 2] = 0.002  # 2 mm up and down every step: 0.004 m of extra path per 2 steps
    L = float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum())
    L_des = float(np.linalg.norm(np.diff(des, axis=0), axis=1).sum())
    s = Score().compute(run_of(make_trace(T, ee_pos=ee, ee_pos_des=des))).scalars
    assert L > L_des + 0.1 and s["score_path"] == pytest.approx((L_des + 0.1) / L)
    assert s["score_task"] == pytest.approx(s["score_path"] * s["score_tracking"])


@pytest.mark.parametrize("column, value", [("clearance", -1e-4), ("in_contact", True),
                                           ("self_clearance", -1e-5),
                                           ("self_clearance", 1.9e-3)])  # < 2 mm
def test_one_collision_or_self_collision_step_gates_the_score_to_0(column, value):
    col = np.array(getattr(make_trace(T), column))
    col[T // 2] = value
    s = Score().compute(run_of(make_trace(T, **{column: col}))).scalars
    assert s["success"] == 0.0 and s["score"] == 0.0
    assert s["score_tracking"] == 1.0  # the task was done: the gate alone decides


def test_self_collision_is_the_ground_truth_definition_not_the_plants_contact_test():
    # PyBullet reports contacts within its collision margin; the ground truth decides
    selfc = np.zeros(T, bool)
    selfc[10] = True
    apart = np.full(T, 2.1e-3)  # hulls 2.1 mm apart: no self-collision
    s = Score().compute(run_of(make_trace(T, self_collision=selfc,
                                          self_clearance=apart))).scalars
    assert s["success"] == 1.0


def test_an_abandoned_task_earns_nothing_past_the_tolerance():
    des = np.zeros((T, 3))
    ee = np.c_[np.linspace(0.0, 0.5, T), np.zeros(T), np.zeros(T)]  # fleeing to 0.5 m
    s = Score().compute(run_of(make_trace(T, ee_pos=ee, ee_pos_des=des))).scalars
    # credit 1 - e/0.1 while e < 0.1 m (the first fifth), linearly: mean 0.1 over the run
    assert s["score_tracking"] == pytest.approx(0.1, abs=2e-3)
    # a 0.5 m path against 0 m of reference: (0 + 0.1) / 0.5
    assert s["score_path"] == pytest.approx(0.2)


FAMILIES = {"approach": {}, "crossing": {}, "crossing_faults": {"perception_faults": True},
            "pick_place": {}}
#: the velocity damper of planted_avoid/planted_flee, wider than NEO's default so that it
#: avoids on these scenes at 200 Hz
DAMPER = {"d_i": 0.5, "d_s": 0.15, "xi": 1.0}
ROLES = {"planted_freeze": {}, "planted_flee": DAMPER, "baseline": {},
         "planted_avoid": DAMPER}


@pytest.fixture(scope="module")
def planted_suite():
    """The four planted roles on every suite family, seed 3, 200 Hz (16 runs of 5 s, about
    20 s of CPU), scored by ``score`` and ``safety``, as one leaderboard's statistics."""
    reg = Registry()
    reg.load_entry_points()
    for cls in PLANTED:
        reg.register("controller", cls)
    runs = []
    for fam, params in FAMILIES.items():
        name = "crossing" if fam == "crossing_faults" else fam
        for c, cp in ROLES.items():
            res = run({"controller": {"name": c, "params": cp},
                       "scenario": {"name": name, "params": params}, "seed": 3,
                       "control_rate_hz": 200.0, "metrics": ["score", "safety"],
                       "save_trace": False}, registry=reg)
            assert res.status == "completed", (c, fam, res.error)
            runs.append(Run(Path(f"/planted/{c}/{fam}"), res))
    return compute(build(runs), reference="baseline", n_boot=200)


def test_the_score_ranks_avoiding_and_tracking_first_on_every_family(planted_suite):
    st = planted_suite
    assert st.rank_metric == "score" and len(st.families) == 4
    by = {r.controller: r for r in st.ranking}
    for fam in st.families:
        mine = by["planted_avoid"].per_family[fam]
        others = {c: by[c].per_family[fam] for c in ROLES if c != "planted_avoid"}
        assert all(mine > v for v in others.values()), (fam, mine, others)
    assert st.ranking[0].controller == "planted_avoid"
    # freezing and ignoring collide (gated to 0); fleeing is safe but does no task
    assert by["baseline"].score == by["planted_freeze"].score == 0.0
    assert by["planted_flee"].score < 0.1 < 0.5 < by["planted_avoid"].score


def test_the_clearance_ranking_would_put_fleeing_first(planted_suite):
    st = planted_suite
    assert st.secondary_metric == "min_clearance"
    by = {r.controller: r for r in st.secondary}
    assert st.secondary[0].controller == "planted_flee"
    for fam in st.families:  # mean rank: lower is better
        assert by["planted_flee"].per_family[fam] < by["planted_avoid"].per_family[fam], fam
    success = {(r.family, r.controller): r.k for r in st.rates if r.kind == "success"}
    assert all(success[f, "planted_flee"] == 1 for f in st.families)  # safe, task abandoned
