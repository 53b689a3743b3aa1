"""In-episode step time of every built-in controller on DRDO and on each suite family, next
to the floor measured in the same run (issue 24).

Each controller runs DRDO (10 s) and one instance of each suite-v1 family (seed 0, 5 s:
``approach``, ``crossing``, ``crossing`` with perception faults, ``pick_place``) on the
kinematic plant; the runner records each step's wall time (``result.json``'s
``compute_time``: p50, p99).  Between the episodes the floor (:func:`conftest.floor_step`,
the body of ``test_floor_bare_eq1_eq3_step``) is timed in the same process; its median
over the run is the floor the ratios divide by.  The machine is shared: ratios taken in one
run survive the load better than absolute times, so both are written.

Run::

    OACFW_SPEED_DIR=speed-run python -m pytest benchmarks/test_bench_episodes.py \\
        --benchmark-enable -q
    python -m oacfw.reporting.readme speed-run docs/speed.md

The first writes one run directory per (controller, scene) and ``floor.json`` (floor
p50 [us], the CPU model) into ``OACFW_SPEED_DIR`` (default: the test's temporary directory);
the second regenerates the ``<!-- oacfw:controller-speed -->`` block from them
(:mod:`oacfw.reporting.speed_blocks`).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
from conftest import floor_step

from oacfw.reporting.speed_blocks import FLOOR_FILE, SCENES
from oacfw.results import HostInfo
from oacfw.runner import run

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


def test_in_episode_step_times_beside_the_floor(benchmark, registry, tmp_path):
    out = Path(os.environ.get("OACFW_SPEED_DIR") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    step = floor_step(registry)[0]
    floors = [_floor_us(step)]
    results = {}

    def episodes():
        for name in CONTROLLERS:
            for scene, scenario in SCENES.items():
                spec = {"controller": {"name": name}, "scenario": scenario, "metrics": [],
                        "save_trace": False, "seed": 0}
                r = run(spec, out / f"{name}_{scene}", registry=registry)
                assert r.status == "completed", (name, scene, r.error)
                results[name, scene] = r.compute_time
                floors.append(_floor_us(step))

    benchmark.pedantic(episodes, rounds=1, iterations=1)
    floor = float(np.median(floors))
    (out / FLOOR_FILE).write_text(json.dumps({
        "floor_p50_us": floor, "floor_samples_us": floors,
        "cpu": HostInfo.current().cpu, "test": "test_floor_bare_eq1_eq3_step"}, indent=1))
    for (name, scene), ct in results.items():
        benchmark.extra_info[f"{name}/{scene}"] = {
            "p50_us": round(ct.p50_us, 1), "p99_us": round(ct.p99_us, 1),
            "p50_per_floor": round(ct.p50_us / floor, 2)}
    benchmark.extra_info["floor_p50_us"] = round(floor, 1)
