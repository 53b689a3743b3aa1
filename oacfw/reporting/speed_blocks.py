"""The generated blocks of docs/speed.md: every controller's in-episode step time on DRDO and
on each suite family, and its ratio to the floor measured beside it; the pair controllers'
step beside their peers'; the command-line tools' start-up and a single run's wall time
(issue 24).

``python -m oacfw.reporting.readme RUN docs/speed.md`` with ``RUN`` the directory that
``benchmarks/test_bench_episodes.py`` wrote (one run per controller and scene, and
:data:`FLOOR_FILE`: the floor timed in every plant step of each run, ``beside``, keyed by
the run's directory name, its median ``floor_p50_us``, the floor timed in a tight loop
between the runs, ``hot_floor_p50_us``, and the CPU model).  A file with only
``floor_p50_us`` (the floor timed between the runs, before) divides every run by it.
``benchmarks/test_bench_peers.py`` and ``benchmarks/test_bench_cli.py``, run with the same
``OACFW_SPEED_DIR``, add :data:`PEERS_FILE` and :data:`CLI_FILE` beside them
(``benchmarks/conftest.py::record_speed``: one entry per benchmark, each with its CPU).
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
#: one control step of the peers and of oacfw's pair controllers (test_bench_peers.py):
#: entry -> {median_us [us], cpu}
PEERS_FILE = "peers.json"
#: start-up of the tools and a single run (test_bench_cli.py): entry -> medians [s], cpu
CLI_FILE = "cli.json"
#: oacfw controller -> (its peer's entry, the peer's name, the goal: peer / oacfw at least)
PEER_GOALS = {"cbf": ("pink", "pink's barrier step", 2.0),
              "velocity_damper": ("neo", "NEO's step (robotics-toolbox-python)", 25.0)}
#: suffix of the peer file's entry of a controller's library calls alone (``"cbf " + it``)
LIBRARY_CALLS = "library calls"
#: the single run's entry: what importing scipy.signal adds to the floor [s]
SIGNAL_KEY = "scipy_signal_import_s"
#: the libraries every run imports (the contracts, the model, the QP, Hydra's composition,
#: the jerk metrics' filter; ``tests/test_cli.py`` checks that a run loads each), and the
#: single run's entry: their import alone, in a fresh process [s]
RUN_LIBRARIES = ("numpy", "pydantic", "pluggy", "pinocchio", "piqp", "hydra", "omegaconf",
                 "scipy.signal")
LIBRARIES_KEY = "libraries_import_s"
#: the tools' start-up goal [s]: each command's median wall time at most this
START_GOAL_S = 0.5
#: a single run's goal: its wall time at most this many times its episode's own time
RUN_GOAL = 1.25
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
    tails: dict[str, list[float]] = {}
    for r in sweep.runs:
        res, scene = r.result, scene_of(r.result)
        ct = res.compute_time
        if scene is None or ct is None:
            continue
        name = res.controller.name
        f = float(beside[r.path.name]["p50_us"]) if r.path.name in beside else f50
        cells[name, scene] = f"{ct.p50_us:.0f} / {ct.p99_us:.0f} ({ct.p50_us / f:.1f}×)"
        over[name] = over.get(name, 0) + ct.over_budget_steps
        tails.setdefault(name, []).append(ct.p99_us / ct.p50_us)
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
                f"{len(b50)} runs (median {f50:.1f}){hot_text}; {where}"
                + _tail_text(beside, tails, names))
    samples = floor.get("floor_samples_us") or [f50]
    return (_table(head, rows, right_from=1) + "\n\n"
            f"Each cell: in-episode step p50 / p99 [µs] (p50 / floor). Floor "
            f"(`{test}`, timed between the episodes of the same run): {f50:.1f} µs median "
            f"of {len(samples)} ({min(samples):.1f}–{max(samples):.1f}); {where}")


def _tail_text(beside: dict, tails: dict[str, list[float]], names: list[str]) -> str:
    """The step times' tail, p99 / p50, of the floor beside the runs (the same work every
    step, so its tail is the machine's) and of each controller, over its scenes."""
    floor = [float(b["p99_us"]) / float(b["p50_us"]) for b in beside.values()
             if b.get("p99_us") is not None and float(b["p50_us"]) > 0]
    if not floor:
        return ""
    each = "; ".join(f"`{c}` {min(tails[c]):.1f}–{max(tails[c]):.1f}×" for c in names)
    return (f" Tail, p99 / p50: the floor beside the runs {min(floor):.1f}–{max(floor):.1f}× "
            "(the same work in every step, so its tail is this machine's own spread); "
            f"{each}.")


def _bench_file(sweep: Sweep, name: str, writer: str) -> dict:
    """The JSON file ``name`` beside the runs (written by benchmark ``writer``);
    :class:`OtherSweep` when there is none."""
    path = Path(sweep.root) / name
    if not path.is_file():
        raise OtherSweep(f"{sweep.root}: no {name} (written by {writer} with OACFW_SPEED_DIR)")
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise ValueError("not an object of objects")
    except (OSError, ValueError) as exc:
        raise OacfwError(f"{path}: not a readable {name} ({type(exc).__name__}: {exc}); "
                         f"expected one object per benchmark, as {writer} writes it") from None
    return data


def _num(data: dict, entry: str, key: str, path: str) -> float:
    try:
        return float(data[entry][key])
    except (KeyError, TypeError, ValueError):
        raise OacfwError(f"{path}: entry {entry!r} has no number {key!r} (it has "
                         f"{sorted(data.get(entry, {}))}); re-run the benchmark") from None


def _cpus(data: dict) -> str:
    return ", ".join(sorted({str(v.get("cpu", "unknown CPU")) for v in data.values()}))


@block("peer-speed")
def peer_speed(sweep: Sweep) -> str:
    """``cbf`` and ``velocity_damper``'s step beside pink's and NEO's, on the same inputs:
    medians [us] of one run, the peer's over oacfw's, and the goal; with the step's library
    calls alone (``<name> library calls``, when the run timed them), the largest ratio a
    step on those libraries could reach, what the goal leaves the whole step, and what the
    step takes beyond its library calls against what the goal leaves for that."""
    data = _bench_file(sweep, PEERS_FILE, "benchmarks/test_bench_peers.py")
    rows, beyond = [], []
    for name, (peer, title, goal) in PEER_GOALS.items():
        if name not in data or peer not in data:
            continue
        ours = _num(data, name, "median_us", PEERS_FILE)
        theirs = _num(data, peer, "median_us", PEERS_FILE)
        ratio = theirs / ours
        row = [f"`{name}`", f"{ours:.0f}", title, f"{theirs:.0f}", f"{ratio:.2f}×",
               f"≥ {goal:g}×: {'met' if ratio >= goal else 'not met'}", "", "", ""]
        lib = f"{name} {LIBRARY_CALLS}"
        if lib in data:
            calls, allowed = _num(data, lib, "median_us", PEERS_FILE), theirs / goal
            row[6:] = [f"{calls:.0f}", f"{theirs / calls:.1f}×",
                       f"{allowed:.0f} ({allowed / calls:.2f}×)"]
            beyond.append(f"`{name}` {ours - calls:.0f} µs ({(ours - calls) / calls:.1f}× "
                          f"the calls), where the goal leaves {allowed - calls:.0f} µs")
        rows.append(row)
    if not rows:
        raise OacfwError(f"{sweep.root / PEERS_FILE}: no oacfw controller beside its peer "
                         f"(it has {sorted(data)}); run the peers' benchmark in a venv with "
                         "them installed")
    head = ["oacfw", "step [µs]", "peer", "peer's step [µs]", "peer / oacfw", "goal"]
    if beyond:
        head += ["its library calls [µs]", "peer / library calls",
                 "the goal's step [µs] (× library calls)"]
    else:
        rows = [r[:6] for r in rows]
    at = sorted({f"{float(v['drdo_time_s']):g} s" for v in data.values() if "drdo_time_s" in v})
    how = ("Medians of each step's calls, timed in alternating blocks of the controller's "
           "and its peer's calls (one benchmark run)" if all(
               "interleaved_with" in data[k] for k in data if k in PEER_GOALS) else
           "Medians of one benchmark run each, one after the other")
    if beyond:
        how += (", and of the step's library calls alone in the same blocks (Pinocchio's "
                "kinematics, coal's distances, PIQP's update and solve of the step's QP: "
                "`test_bench_peers.py::library_calls`); peer / library calls is the largest "
                "ratio a step on these libraries could reach, and the goal's step is the "
                "peer's over the goal, the time the whole step would have to take. Beyond "
                "its library calls (oacfw's Python around them), each step takes: "
                + "; ".join(beyond))
    return (_table(head, rows, right_from=1) + "\n\n" + how +
            f". On DRDO's inputs at t = {' and '.join(at) or 'an unrecorded time'}; "
            f"{_cpus(data)}.")


@block("run-speed")
def run_speed(sweep: Sweep) -> str:
    """The tools' start-up against the floor started beside them, and a single run's wall
    time against its own episode (medians [s] of one benchmark run)."""
    data = _bench_file(sweep, CLI_FILE, "benchmarks/test_bench_cli.py")
    rows, split = [], []
    for cmd in ("oacfw --help", "oacfw-plugins list"):
        if cmd in data:
            med, floor = (_num(data, cmd, k, CLI_FILE) for k in ("median_s", "floor_median_s"))
            if "module_median_s" in data[cmd]:  # the command's module imported alone
                imported = _num(data, cmd, "module_median_s", CLI_FILE)
                split.append(f"`{cmd}` {imported - floor:.2f} s importing "
                             f"`{data[cmd].get('module', '(its module)')}` and "
                             f"{med - imported:.2f} s loading the plugins and answering")
            # a median that rounds to the goal is shown to the millisecond, so that the
            # verdict beside it reads true
            shown = f"{med:.3f}" if f"{med:.2f}" == f"{START_GOAL_S:.2f}" else f"{med:.2f}"
            rows.append([f"`{cmd}`", f"{shown} s", f"{med / floor:.1f}× the floor "
                         f"({floor:.2f} s)", f"≤ {START_GOAL_S:g} s: "
                         f"{'met' if med <= START_GOAL_S else 'not met'}"])
    single = data.get("single run")
    text = ""
    if split:
        text = ("\n\nBeyond the floor, each command's median goes to: " + "; ".join(split)
                + " (the module imported alone in a fresh process, started between the "
                "floor and the command in each round: oacfw's contracts and what they "
                "import, pydantic's model machinery among them, before any plugin).")
    if single is not None:
        wall, ep = (_num(data, "single run", k, CLI_FILE) for k in ("wall_s", "episode_s"))
        ratio = wall / ep
        met = "met" if ratio <= RUN_GOAL else "not met"
        rows.append([f"`oacfw {single.get('command', '(unknown)')}`",
                     f"{wall:.2f} s", f"{ratio:.2f}× its episode ({ep:.2f} s)",
                     f"≤ {RUN_GOAL:g}× the episode: {met}"])
        parts = [(k.removesuffix("_s").replace("_", " "), float(v)) for k, v in single.items()
                 if k.endswith("_s") and k not in ("wall_s", "episode_s", SIGNAL_KEY,
                                                   LIBRARIES_KEY)]
        text += ("\n\nThe single run's wall time, apart from its episode: "
                + ", ".join(f"{k} {v:.2f} s" for k, v in parts) + ".")
        if SIGNAL_KEY in single:
            text += (f" Importing `scipy.signal` (the jerk metrics' Savitzky–Golay filter) "
                     f"adds {_num(data, 'single run', SIGNAL_KEY, CLI_FILE):.2f} s to the "
                     "floor, a part of the metrics' time.")
        if LIBRARIES_KEY in single:
            budget = (RUN_GOAL - 1.0) * ep
            lib = _num(data, "single run", LIBRARIES_KEY, CLI_FILE)
            names = ", ".join(f"`{m}`" for m in RUN_LIBRARIES)
            text += (f" The goal leaves {budget:.2f} s outside the episode; a fresh process "
                     f"that only imports the libraries every run imports ({names}) takes "
                     f"{lib:.2f} s, {lib / budget:.1f}× that.")
    if not rows:
        raise OacfwError(f"{sweep.root / CLI_FILE}: no command timed (it has {sorted(data)})")
    head = ["command", "wall time (median)", "against", "goal"]
    return (_table(head, rows, right_from=1) + text + "\n\n"
            "Each command started as a user starts it, a fresh process each time, after one "
            "start that wrote the bytecode; the floor, `python -c \"import numpy, pydantic\"`, "
            f"started before it in each round; {_cpus(data)}.")
