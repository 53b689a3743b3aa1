"""Speed of the PyBullet plant: one step, and a whole 10 s DRDO episode per controller.

Target (issue 5): the 10 s episode at >= 5x real time (<= 2 s) on this 2-core machine.
PyBullet's own ``stepSimulation`` costs 65-75 us here with self-collision on.  Each
episode benchmark stores ``real_time_factor`` and the plant's share in ``extra_info``.
Run with ``pytest benchmarks/test_bench_pybullet.py --benchmark-enable``.
"""

from __future__ import annotations

import importlib.util
import time
import warnings

import numpy as np
import pytest

if importlib.util.find_spec("pybullet") is None:  # not importorskip: that prints the banner
    pytest.skip("pybullet is not installed (pip install 'oacfw[pybullet]')",
                allow_module_level=True)

from oacfw.robot import RobotModel  # noqa: E402
from oacfw.runner import run  # noqa: E402
from oacfw_plugins.plants.pybullet import PyBulletParams, PyBulletPlant  # noqa: E402
from oacfw_plugins.scenarios.drdo import DRDO, DRDOParams  # noqa: E402

OACS = ("baseline", "flacco", "ding", "escobedo")


def _installed() -> list[str]:
    from oacfw.registry import default_registry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        names = default_registry().names("controller")
    return [c for c in OACS if c in names]


@pytest.fixture
def drdo_plant(request):
    """A PyBullet plant at DRDO's start with its obstacle, and a small joint command."""
    sc = DRDO(DRDOParams())
    q0 = sc.initial_configuration(RobotModel())
    plant = PyBulletPlant(PyBulletParams(**getattr(request, "param", {})), RobotModel(), 1e-3)
    obs = sc.obstacles(2.0)
    plant.reset(q0, obs)
    yield plant, obs
    plant.close()


@pytest.mark.parametrize("drdo_plant", [{}, {"self_collision": False}],
                         ids=["self_collision", "no_self_collision"], indirect=True)
def test_pybullet_plant_step(benchmark, drdo_plant):
    plant, obs = drdo_plant
    cmd = np.array([0.05, -0.05, 0.05, 0.05, -0.05, 0.05, 0.05])
    state = benchmark(plant.step, cmd, obs)
    assert np.all(np.isfinite(state.q))


def test_pybullet_step_simulation_only(benchmark, drdo_plant):
    """The floor: PyBullet's ``stepSimulation`` alone on the same scene."""
    plant, _ = drdo_plant
    benchmark(plant.sim.pb.stepSimulation, physicsClientId=plant.sim.cid)


def test_pybullet_plant_reset(benchmark):
    """Set-up of a run: connect, load the URDF, filter pairs, add the obstacle."""
    sc = DRDO(DRDOParams())
    q0 = sc.initial_configuration(RobotModel())

    def build():
        plant = PyBulletPlant(PyBulletParams(), RobotModel(), 1e-3)
        plant.reset(q0, sc.obstacles(0.0))
        plant.close()

    benchmark.pedantic(build, rounds=3, iterations=1)


@pytest.mark.parametrize("controller", _installed())
def test_pybullet_drdo_episode_10s(benchmark, controller):
    """A whole run through the runner (set-up included, no metrics, no trace file)."""
    from oacfw.registry import default_registry

    reg = default_registry()
    spec = {"controller": {"name": controller}, "scenario": {"name": "drdo"},
            "plant": {"name": "pybullet"}, "metrics": [], "save_trace": False}
    result = benchmark.pedantic(run, args=(spec,), kwargs={"registry": reg}, rounds=2,
                                iterations=1)
    assert result.status in ("completed", "terminated"), result.error
    kin = dict(spec, plant={"name": "kinematic"})
    kinematic_s = np.inf
    for _ in range(2):  # the same episode on the kinematic plant, for the plant's share
        t0 = time.perf_counter()
        run(kin, registry=reg)
        kinematic_s = min(kinematic_s, time.perf_counter() - t0)
    stats = getattr(getattr(benchmark, "stats", None), "stats", None)
    # the least disturbed round (shared 2-core machine); under --benchmark-disable there are
    # no rounds, only the one run, whose own wall time stands in
    mean = stats.min if stats is not None else result.wall_time_s
    assert result.n_steps == 10_000 or result.status == "terminated", result.n_steps
    simulated = result.n_steps * 1e-3
    benchmark.extra_info.update(
        status=result.status, termination=result.termination, simulated_s=simulated,
        real_time_factor=simulated / mean, kinematic_episode_s=kinematic_s,
        pybullet_extra_s=mean - kinematic_s,
        controller_p50_us=result.compute_time.p50_us if result.compute_time else None)
    print(f"\n{controller}: {result.status} after {simulated:.2f} s simulated, best episode "
          f"{mean:.2f} s ({simulated / mean:.1f}x real time; kinematic plant {kinematic_s:.2f} s)")
