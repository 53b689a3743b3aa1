"""In-episode step time of every built-in controller on DRDO and on each suite family, next
to the floor measured beside it, step by step (issue 24).

Each controller runs DRDO (10 s) and one instance of each suite-v1 family (seed 0, 5 s:
``approach``, ``crossing``, ``crossing`` with perception faults, ``pick_place``) on the
kinematic plant; the runner records each step's wall time (``result.json``'s
``compute_time``: p50, p99).  The floor (:func:`conftest.floor_step`, the body of
``test_floor_bare_eq1_eq3_step``) is timed once in every plant step of the same episode
(:class:`FloorBeside`: between two controller steps, outside the controller's timing), so
the two are sampled at the same moments and under the same cache conditions: the ratio
``p50(step) / p50(floor beside it)`` holds while this shared machine's speed drifts by 2x
within a run, which a floor timed only between the episodes does not (its samples were
bimodal and moved every ratio with them).  The floor timed in a tight loop
between the episodes is kept as well (``hot_floor``).

Run::

    OACFW_SPEED_DIR=speed-run python -m pytest benchmarks/test_bench_episodes.py \\
        --benchmark-enable -q
    python -m oacfw.reporting.readme speed-run docs/speed.md

The first writes one run directory per (controller, scene) and ``floor.json`` (the floor
beside each run: p50, p99 [us]; the hot floor; the CPU model) into ``OACFW_SPEED_DIR``
(default: the test's temporary directory); the second regenerates the
``<!-- oacfw:controller-speed -->`` block from them (:mod:`oacfw.reporting.speed_blocks`).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
from conftest import floor_step

from oacfw.registry import Registry
from oacfw.reporting.speed_blocks import FLOOR_FILE, SCENES
from oacfw.results import HostInfo
from oacfw.runner import run
from oacfw_plugins.plants.kinematic import KinematicPlant

CONTROLLERS = ("baseline", "flacco", "ding", "escobedo", "velocity_damper", "cbf",
               "oacfw_ref")


def _floor_us(step, n: int = 2000) -> float:
    """Median wall time of ``n`` calls of ``step`` [us]."""
    t = np.empty(n)
    clock = time.perf_counter_ns
    for k in range(n):
        t0 = clock()
        step()
        t[k] = clock() - t0
    return float(np.median(t)) * 1e-3


class FloorBeside(KinematicPlant):
    """The kinematic plant, timing one floor step (:attr:`floor`) at the start of each of
    its steps into :attr:`samples` [ns]; its motion is the kinematic plant's."""

    name = "kinematic_floor"
    floor = None
    samples: list[int] = []

    def step(self, qd_command, obstacles):
        t0 = time.perf_counter_ns()
        FloorBeside.floor()
        FloorBeside.samples.append(time.perf_counter_ns() - t0)
        return super().step(qd_command, obstacles)


def _registry() -> Registry:
    """The installed plugins and :class:`FloorBeside` (a registry of this test's own)."""
    reg = Registry()
    reg.load_entry_points(strict=False)
    reg.register("plant", FloorBeside)
    return reg


def test_in_episode_step_times_beside_the_floor(benchmark, registry, tmp_path):
    out = Path(os.environ.get("OACFW_SPEED_DIR") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    FloorBeside.floor = step = floor_step(registry)[0]
    reg = _registry()
    hot = [_floor_us(step)]
    results, beside = {}, {}

    def episodes():
        for name in CONTROLLERS:
            for scene, scenario in SCENES.items():
                spec = {"controller": {"name": name}, "scenario": scenario, "metrics": [],
                        "plant": {"name": FloorBeside.name}, "save_trace": False, "seed": 0}
                FloorBeside.samples = []
                r = run(spec, out / f"{name}_{scene}", registry=reg)
                assert r.status == "completed", (name, scene, r.error)
                assert len(FloorBeside.samples) == r.n_steps
                f = np.array(FloorBeside.samples) * 1e-3
                results[name, scene] = r.compute_time
                beside[f"{name}_{scene}"] = {"p50_us": float(np.median(f)),
                                             "p99_us": float(np.percentile(f, 99)),
                                             "n": int(f.size)}
                hot.append(_floor_us(step))

    benchmark.pedantic(episodes, rounds=1, iterations=1)
    floor = float(np.median([b["p50_us"] for b in beside.values()]))
    (out / FLOOR_FILE).write_text(json.dumps({
        "floor_p50_us": floor, "beside": beside, "hot_floor_p50_us": float(np.median(hot)),
        "hot_floor_samples_us": hot, "cpu": HostInfo.current().cpu,
        "test": "test_floor_bare_eq1_eq3_step"}, indent=1))
    for (name, scene), ct in results.items():
        f50 = beside[f"{name}_{scene}"]["p50_us"]
        benchmark.extra_info[f"{name}/{scene}"] = {
            "p50_us": round(ct.p50_us, 1), "p99_us": round(ct.p99_us, 1),
            "floor_beside_p50_us": round(f50, 1), "p50_per_floor": round(ct.p50_us / f50, 2)}
    benchmark.extra_info["floor_p50_us"] = round(floor, 1)
