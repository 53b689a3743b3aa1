"""The generated block of docs/speed.md: every controller's in-episode step time on DRDO and
on each suite family, and its ratio to the floor measured beside it (issue 24).

``python -m oacfw.reporting.readme RUN docs/speed.md`` with ``RUN`` the directory that
``benchmarks/test_bench_episodes.py`` wrote (one run per controller and scene, and
:data:`FLOOR_FILE`: the floor timed in every plant step of each run, ``beside``, keyed by
the run's directory name, its median ``floor_p50_us``, the floor timed in a tight loop
between the runs, ``hot_floor_p50_us``, and the CPU model).  A file with only
``floor_p50_us`` (the floor timed between the runs, before) divides every run by it.
"""

from __future__ import annotations

import json
from pathlib import Path

from oacfw.errors import OacfwError
from oacfw.reporting.blocks import _table
from oacfw.reporting.readme import OtherSweep, Sweep, block
from oacfw.reporting.runs import PAPER_CONTROLLERS

#: the floor of the run (written by the benchmark beside the runs)
FLOOR_FILE = "floor.json"
#: scene key -> the run spec's scenario (DRDO, and seed 0 of each suite-v1 family instance)
SCENES = {
    "drdo": {"name": "drdo"},
    "approach": {"name": "approach"},
    "crossing": {"name": "crossing"},
    "crossing_faults": {"name": "crossing", "params": {"perception_faults": True}},
    "pick_place": {"name": "pick_place"},
}
TITLES = {"drdo": "DRDO", "approach": "approach-v1", "crossing": "crossing-v1",
          "crossing_faults": "crossing-v1 + faults", "pick_place": "pick_place-v1"}
ORDER = PAPER_CONTROLLERS + ("velocity_damper", "cbf", "oacfw_ref")


def scene_of(result) -> str | None:
    """The :data:`SCENES` key of a run's scenario (``None``: not one of them)."""
    name, params = result.scenario.name, result.scenario.params
    if name == "crossing" and params.get("perception_faults"):
        return "crossing_faults"
    return name if name in SCENES else None


def floor_of(sweep: Sweep) -> dict:
    """The run's :data:`FLOOR_FILE` (``floor_p50_us`` [us], ``cpu``); :class:`OtherSweep`
    when the sweep has none (it is not a speed run)."""
    path = Path(sweep.root) / FLOOR_FILE
    if not path.is_file():
        raise OtherSweep(f"{sweep.root}: no {FLOOR_FILE} (not a speed run of "
                         "benchmarks/test_bench_episodes.py)")
    try:
        floor = json.loads(path.read_text())
        float(floor["floor_p50_us"])
        for entry in (floor.get("beside") or {}).values():
            float(entry["p50_us"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise OacfwError(f"{path}: not a readable {FLOOR_FILE} ({type(exc).__name__}: {exc}); "
                         "expected JSON with floor_p50_us [us], cpu and, per run directory, "
                         "beside: {p50_us [us], ...}, as benchmarks/test_bench_episodes.py "
                         "writes it") from None
    return floor


@block("controller-speed")
def controller_speed(sweep: Sweep) -> str:
    """Per controller and scene: in-episode step p50 / p99 [us] and p50 / the floor's p50
    beside that run (or the run's one floor)."""
    floor = floor_of(sweep)
    f50 = float(floor["floor_p50_us"])
    beside = floor.get("beside") or {}
    cells: dict[tuple[str, str], str] = {}
    over: dict[str, int] = {}
    for r in sweep.runs:
        res, scene = r.result, scene_of(r.result)
        ct = res.compute_time
        if scene is None or ct is None:
            continue
        name = res.controller.name
        f = float(beside[r.path.name]["p50_us"]) if r.path.name in beside else f50
        cells[name, scene] = f"{ct.p50_us:.0f} / {ct.p99_us:.0f} ({ct.p50_us / f:.1f}×)"
        over[name] = over.get(name, 0) + ct.over_budget_steps
    if not cells:
        raise OtherSweep(f"{sweep.root}: no run of DRDO or a suite family")
    names = sorted({c for c, _ in cells}, key=lambda c: (ORDER.index(c) if c in ORDER
                                                         else len(ORDER), c))
    scenes = [s for s in SCENES if any((c, s) in cells for c in names)]
    rows = [[c, *(cells.get((c, s), "—") for s in scenes), str(over.get(c, 0))]
            for c in names]
    head = ["controller", *(TITLES[s] for s in scenes), "steps over 1 ms"]
    test = floor.get("test", "test_floor_bare_eq1_eq3_step")
    where = f"{floor.get('cpu', 'unknown CPU')}, kinematic plant, seed 0; steps over 1 ms: " \
            "over all scenes of the row."
    if beside:
        b50 = [float(b["p50_us"]) for b in beside.values()]
        hot = floor.get("hot_floor_p50_us")
        hot_text = (f"; timed in a tight loop between the runs instead: {float(hot):.1f} µs"
                    if hot is not None else "")
        return (_table(head, rows, right_from=1) + "\n\n"
                f"Each cell: in-episode step p50 / p99 [µs] (p50 / the floor's p50 beside it). "
                f"Floor (`{test}`) timed once in every plant step of the same run, between two "
                f"controller steps: p50 {min(b50):.1f}–{max(b50):.1f} µs over the "
                f"{len(b50)} runs (median {f50:.1f}){hot_text}; {where}")
    samples = floor.get("floor_samples_us") or [f50]
    return (_table(head, rows, right_from=1) + "\n\n"
            f"Each cell: in-episode step p50 / p99 [µs] (p50 / floor). Floor "
            f"(`{test}`, timed between the episodes of the same run): {f50:.1f} µs median "
            f"of {len(samples)} ({min(samples):.1f}–{max(samples):.1f}); {where}")
