"""Real fixture runs for the leaderboard and figure tests, made once per test process.

{baseline, ding} x {srdo, drdo}, 1.5 s each (ding: the obstacle starts moving at 1 s, so
its 1.5 s are shortened by an earlier obstacle start), a second seed of baseline/srdo (SRDO
draws nothing from its seed: a repeat of the first, which a leaderboard counts once), a
run that fails half-way (a controller raising at t = 0.5 s) and a rejected configuration
(an ``invalid`` result), all below one directory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oacfw.registry import Registry
from oacfw.runner import invalid_result, run
from oacfw_plugins.controllers.baseline import Baseline

_CACHE: dict[str, Path] = {}
DURATION = 1.5


class Crashing(Baseline):
    """The baseline, except that it raises at t = 0.5 s (to produce a ``failed`` run)."""

    name = "crashing"

    def step(self, state, obstacles, reference):
        if state.t >= 0.5:
            raise RuntimeError("simulated controller crash")
        return super().step(state, obstacles, reference)


def registry() -> Registry:
    reg = Registry()
    reg.load_entry_points()
    reg.register("controller", Crashing)
    return reg


def scenario(name: str) -> dict:
    # the obstacle starts at once (delay 0) and fast, so it reaches the robot in 1.5 s
    return {"name": name, "params": {"duration": DURATION, "obstacle_delay": 0.0,
                                     "obstacle_speed": 0.4}}


def fixture_runs(tmp_path_factory) -> Path:
    """The directory holding every fixture run (created on first use)."""
    if "root" in _CACHE:
        return _CACHE["root"]
    root = tmp_path_factory.mktemp("fixture_runs")
    reg = registry()
    k = 0
    for c in ("baseline", "ding"):
        for s in ("srdo", "drdo"):
            run({"controller": {"name": c}, "scenario": scenario(s)}, root / f"{k}_{c}_{s}",
                registry=reg)
            k += 1
    run({"controller": {"name": "baseline"}, "scenario": scenario("srdo"), "seed": 1},
        root / f"{k}_baseline_srdo_s1", registry=reg)
    res = run({"controller": {"name": "crashing"}, "scenario": scenario("drdo")},
              root / "failed_crashing_drdo", registry=reg)
    assert res.status == "failed"
    spec = {"controller": {"name": "ding", "params": {"d_r": -1}}, "scenario": {"name": "srdo"},
            "plant": {"name": "kinematic"}}
    bad = root / "invalid_ding_srdo"
    bad.mkdir()
    invalid_result(spec, ValueError("d_r: must be >= 0")).save(bad / "result.json")
    _CACHE["root"] = root
    return root


def ci95(values) -> float:
    """Reference: half-width of the t-based 95 % CI of the mean, tabulated t values."""
    t975 = {2: 12.706204736174707, 3: 4.302652729749464, 4: 3.182446305284263}
    v = np.asarray(values, float)
    return t975[v.size] * v.std(ddof=1) / np.sqrt(v.size)
