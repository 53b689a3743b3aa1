"""Speed of the MuJoCo plant next to PyBullet's, measured in the same run.

* ``test_plant_step``: one control period of each physics plant at DRDO's start (MuJoCo:
  3 substeps of 1/3 ms by default; PyBullet: one 1 ms step, self-collision on).
* ``test_drdo_episode_10s_on_three_plants``: a whole 10 s DRDO run through the runner (set-up
  included, no metrics, no trace file) on kinematic, pybullet and mujoco, each the best of
  2 rounds, interleaved so a load change on the shared machine hits all three alike;
  ``extra_info`` holds each plant's real-time factor and the ratios mujoco/pybullet and
  physics/kinematic.

Run with ``pytest benchmarks/test_bench_mujoco.py --benchmark-enable -s``.
"""

from __future__ import annotations

import importlib.util
import time
import warnings

import numpy as np
import pytest

if importlib.util.find_spec("mujoco") is None or importlib.util.find_spec("pybullet") is None:
    pytest.skip("needs mujoco and pybullet (pip install 'oacfw[mujoco,pybullet]')",
                allow_module_level=True)

from oacfw.robot import RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw_plugins.plants.mujoco import MuJoCoParams, MuJoCoPlant  # noqa: E402
from oacfw_plugins.plants.pybullet import PyBulletParams, PyBulletPlant  # noqa: E402
from oacfw_plugins.scenarios.drdo import DRDO, DRDOParams  # noqa: E402

PLANTS = {"mujoco": (MuJoCoPlant, MuJoCoParams), "pybullet": (PyBulletPlant, PyBulletParams)}


@pytest.mark.parametrize("plant_name", list(PLANTS))
def test_plant_step(benchmark, plant_name):
    cls, params = PLANTS[plant_name]
    sc = DRDO(DRDOParams())
    q0 = sc.initial_configuration(RobotModel())
    plant = cls(params(), RobotModel(), 1e-3)
    obs = sc.obstacles(2.0)
    plant.reset(q0, obs)
    cmd = np.array([0.05, -0.05, 0.05, 0.05, -0.05, 0.05, 0.05])
    try:
        state = benchmark(plant.step, cmd, obs)
    finally:
        plant.close()
    assert np.all(np.isfinite(state.q))


@pytest.mark.parametrize("controller", ["baseline", "flacco"])
def test_drdo_episode_10s_on_three_plants(benchmark, controller):
    from oacfw.registry import default_registry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reg = default_registry()
    spec = {"controller": {"name": controller}, "scenario": {"name": "drdo"},
            "metrics": [], "save_trace": False}
    best = {p: np.inf for p in ("kinematic", "pybullet", "mujoco")}
    results = {}

    def rounds():
        for plant in best:
            t0 = time.perf_counter()
            results[plant] = run(dict(spec, plant={"name": plant}), registry=reg)
            best[plant] = min(best[plant], time.perf_counter() - t0)

    benchmark.pedantic(rounds, rounds=2, iterations=1)
    rtf = {}
    for plant, result in results.items():
        assert result.status in ("completed", "terminated"), result.error
        rtf[plant] = result.n_steps * 1e-3 / best[plant]
    benchmark.extra_info.update(
        {f"{p}_episode_s": best[p] for p in best}
        | {f"{p}_real_time_factor": rtf[p] for p in rtf}
        | {f"{p}_status": results[p].status for p in results}
        | {"mujoco_over_pybullet_time": best["mujoco"] / best["pybullet"],
           "mujoco_over_kinematic_time": best["mujoco"] / best["kinematic"],
           "pybullet_over_kinematic_time": best["pybullet"] / best["kinematic"]})
    print(f"\n{controller}: " + ", ".join(
        f"{p} {best[p]:.2f} s ({rtf[p]:.1f}x real time, {results[p].status})" for p in best)
        + f"; mujoco/pybullet time {best['mujoco'] / best['pybullet']:.2f}")
