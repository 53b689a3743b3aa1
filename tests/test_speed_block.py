"""docs/speed.md's generated blocks: each controller's in-episode step times on DRDO and the
suite families, divided by the floor of the same run; the pair controllers beside their
peers; the tools' start-up and a single run (oacfw.reporting.speed_blocks)."""

from __future__ import annotations

import json

import pytest

from oacfw.errors import OacfwError
from oacfw.reporting import readme
from oacfw.reporting.speed_blocks import CLI_FILE, FLOOR_FILE, PEERS_FILE, scene_of
from oacfw.runner import run


@pytest.fixture(scope="module")
def speed_run(registry, tmp_path_factory):
    """Short DRDO runs (0.2 s) of two controllers, each also filed as a crossing-with-faults
    run (its result.json with that scenario: a family needs seconds to be feasible), and a
    floor."""
    root = tmp_path_factory.mktemp("speed")
    results = {}
    for name in ("baseline", "cbf"):
        spec = {"controller": {"name": name}, "scenario": {"name": "drdo",
                                                           "params": {"duration": 0.2}},
                "metrics": [], "save_trace": False}
        r = results[name, "drdo"] = run(spec, root / f"{name}_drdo", registry=registry)
        faults = r.model_copy(deep=True)
        faults.scenario.name, faults.scenario.params = "crossing", {"perception_faults": True}
        faults.compute_time.p50_us *= 2.0
        (root / f"{name}_faults").mkdir()
        (root / f"{name}_faults" / "result.json").write_text(faults.model_dump_json())
        results[name, "crossing_faults"] = faults
    (root / FLOOR_FILE).write_text(json.dumps({"floor_p50_us": 40.0, "cpu": "Test CPU",
                                               "floor_samples_us": [38.0, 40.0, 45.0]}))
    return root, results


def test_each_cell_is_p50_p99_and_p50_over_the_runs_floor(speed_run):
    root, results = speed_run
    text = readme.render("<!-- oacfw:controller-speed -->\n<!-- /oacfw:controller-speed -->",
                         readme.Sweep.load(root))
    lines = text.splitlines()
    assert lines[1].startswith("| controller | DRDO | crossing-v1 + faults |")
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in lines if ln.startswith("| ")}
    for (name, scene), r in results.items():
        ct = r.compute_time
        cell = f"{ct.p50_us:.0f} / {ct.p99_us:.0f} ({ct.p50_us / 40.0:.1f}×)"
        assert cell in rows[name], (name, scene, rows[name])
    assert list(rows)[1:] == ["baseline", "cbf"]  # (the header first) the paper's order
    assert "40.0 µs median of 3 (38.0–45.0); Test CPU" in text


def test_a_sweep_without_a_floor_keeps_the_block(speed_run, tmp_path):
    root, results = speed_run
    (tmp_path / "one").mkdir()
    r = results["baseline", "drdo"]
    (tmp_path / "one" / "result.json").write_text(r.model_dump_json())
    kept = "<!-- oacfw:controller-speed -->\nold\n<!-- /oacfw:controller-speed -->"
    assert readme.render(kept, readme.Sweep.load(tmp_path)) == kept


def test_scenes_are_told_apart_by_the_fault_flag(speed_run):
    _, results = speed_run
    assert {scene_of(r) for r in results.values()} == {"drdo", "crossing_faults"}


def test_an_unreadable_floor_file_is_an_error_naming_it(speed_run, tmp_path):
    root, _ = speed_run
    bad = tmp_path / "bad"
    bad.mkdir()
    for d in root.iterdir():
        if d.is_dir():
            (bad / d.name).mkdir()
            (bad / d.name / "result.json").write_text((d / "result.json").read_text())
    block = "<!-- oacfw:controller-speed -->\n<!-- /oacfw:controller-speed -->"
    (bad / FLOOR_FILE).write_text("{not json")
    with pytest.raises(OacfwError, match=FLOOR_FILE):
        readme.render(block, readme.Sweep.load(bad))
    # a floor beside one run without its p50
    (bad / FLOOR_FILE).write_text(json.dumps({"floor_p50_us": 40.0,
                                              "beside": {"cbf_drdo": {"p99_us": 80.0}}}))
    with pytest.raises(OacfwError, match="p50_us"):
        readme.render(block, readme.Sweep.load(bad))


def test_with_a_floor_beside_each_run_each_cell_is_divided_by_its_own(speed_run, tmp_path):
    """The benchmark times the floor in every plant step of each run (``beside``, keyed by
    the run's directory): each run's ratio uses its own floor, not the run's median."""
    root, results = speed_run
    for d in root.iterdir():
        if d.is_dir():
            (tmp_path / d.name).mkdir()
            (tmp_path / d.name / "result.json").write_text((d / "result.json").read_text())
    dirs = {("baseline", "drdo"): "baseline_drdo", ("baseline", "crossing_faults"):
            "baseline_faults", ("cbf", "drdo"): "cbf_drdo", ("cbf", "crossing_faults"):
            "cbf_faults"}
    floors = {"baseline_drdo": 50.0, "baseline_faults": 80.0, "cbf_drdo": 40.0,
              "cbf_faults": 100.0}
    (tmp_path / FLOOR_FILE).write_text(json.dumps({
        "floor_p50_us": 65.0, "hot_floor_p50_us": 42.0, "cpu": "Test CPU",
        "beside": {k: {"p50_us": v, "p99_us": 2 * v, "n": 200} for k, v in floors.items()}}))
    text = readme.render("<!-- oacfw:controller-speed -->\n<!-- /oacfw:controller-speed -->",
                         readme.Sweep.load(tmp_path))
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in text.splitlines()
            if ln.startswith("| ")}
    for key, r in results.items():
        ct = r.compute_time
        cell = f"{ct.p50_us:.0f} / {ct.p99_us:.0f} ({ct.p50_us / floors[dirs[key]]:.1f}×)"
        assert cell in rows[key[0]], (key, rows[key[0]])
    assert "p50 40.0–100.0 µs over the 4 runs (median 65.0)" in text
    assert "tight loop between the runs instead: 42.0 µs; Test CPU" in text
    # every floor's p99 is twice its p50; each controller's tail over its two runs
    tail = {name: sorted(r.compute_time.p99_us / r.compute_time.p50_us
                         for (n, _), r in results.items() if n == name)
            for name in ("baseline", "cbf")}
    assert ("Tail, p99 / p50: the floor beside the runs 2.0–2.0× (the same work in every "
            "step, so its tail is this machine's own spread); "
            f"`baseline` {tail['baseline'][0]:.1f}–{tail['baseline'][1]:.1f}×; "
            f"`cbf` {tail['cbf'][0]:.1f}–{tail['cbf'][1]:.1f}×.") in text


@pytest.fixture
def one_run(speed_run, tmp_path):
    """A directory with one run (a sweep to render against) and no benchmark file."""
    _, results = speed_run
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "result.json").write_text(results["cbf", "drdo"].model_dump_json())
    return tmp_path


def _rows(text: str) -> dict[str, list[str]]:
    return {c[0]: c for ln in text.splitlines() if ln.startswith("| `")
            for c in [[x.strip() for x in ln.strip("| ").split(" | ")]]}


PEERS = "<!-- oacfw:peer-speed -->\n<!-- /oacfw:peer-speed -->"
CLI = "<!-- oacfw:run-speed -->\n<!-- /oacfw:run-speed -->"


def test_the_peer_table_divides_each_peers_median_by_oacfws_and_says_if_the_goal_is_met(
        one_run):
    (one_run / PEERS_FILE).write_text(json.dumps({
        "cbf": {"median_us": 140.0, "cpu": "Test CPU", "drdo_time_s": 1.4},
        "pink": {"median_us": 350.0, "drdo_time_s": 1.4},
        "velocity_damper": {"median_us": 150.0}, "neo": {"median_us": 1500.0}}))
    text = readme.render(PEERS, readme.Sweep.load(one_run))
    rows = _rows(text)
    assert "one after the other. On DRDO's inputs at t = 1.4 s; Test CPU, unknown CPU." in text
    assert rows["`cbf`"][1:] == ["140", "pink's barrier step", "350", "2.50×", "≥ 2×: met"]
    assert rows["`velocity_damper`"][3:] == ["1500", "10.00×", "≥ 25×: not met"]
    # timed in alternating blocks (benchmarks/test_bench_peers.py's interleaved test)
    data = json.loads((one_run / PEERS_FILE).read_text())
    for name, peer in (("cbf", "pink"), ("velocity_damper", "neo")):
        data[name]["interleaved_with"], data[peer]["interleaved_with"] = peer, name
    (one_run / PEERS_FILE).write_text(json.dumps(data))
    text = readme.render(PEERS, readme.Sweep.load(one_run))
    assert "timed in alternating blocks of the controller's and its peer's calls" in text
    assert "library calls" not in text  # (a run without them: six columns)
    assert len(_rows(text)["`cbf`"]) == 6


def test_the_peer_table_gives_the_ceiling_the_library_calls_leave_and_the_goals_step(one_run):
    (one_run / PEERS_FILE).write_text(json.dumps({
        "velocity_damper": {"median_us": 150.0, "interleaved_with": ["neo"]},
        "neo": {"median_us": 1500.0, "interleaved_with": ["velocity_damper"]},
        "velocity_damper library calls": {"median_us": 40.0, "interleaved_with": ["neo"]}}))
    text = readme.render(PEERS, readme.Sweep.load(one_run))
    row = _rows(text)["`velocity_damper`"]
    # 1500 / 40 = 37.5x at most; the goal's step 1500 / 25 = 60 us, 1.50x the library calls
    assert row[1:] == ["150", "NEO's step (robotics-toolbox-python)", "1500", "10.00×",
                       "≥ 25×: not met", "40", "37.5×", "60 (1.50×)"]
    assert "the step's library calls alone in the same blocks" in text
    # what the step takes beyond its calls, 150 - 40 us, and what the goal leaves, 60 - 40
    assert "each step takes: `velocity_damper` 110 µs (2.8× the calls), where the goal " \
        "leaves 20 µs. On DRDO's" in text
    assert "`cbf`" not in text  # (not in the file: no row)


def test_the_start_up_table_gives_each_command_against_its_floor_and_the_run_its_parts(
        one_run):
    (one_run / CLI_FILE).write_text(json.dumps({
        "oacfw --help": {"median_s": 0.42, "floor_median_s": 0.14, "cpu": "Test CPU"},
        "oacfw-plugins list": {"median_s": 0.6, "floor_median_s": 0.2},
        "single run": {"command": "+controller=flacco +scenario=drdo", "wall_s": 4.0,
                       "episode_s": 1.6, "metrics_s": 1.25, "outside_run_s": 1.1,
                       "scipy_signal_import_s": 0.9, "libraries_import_s": 1.2}}))
    text = readme.render(CLI, readme.Sweep.load(one_run))
    rows = _rows(text)
    assert rows["`oacfw --help`"][1:] == ["0.42 s", "3.0× the floor (0.14 s)", "≤ 0.5 s: met"]
    assert rows["`oacfw-plugins list`"][3] == "≤ 0.5 s: not met"
    # a median that rounds to the goal is shown to the millisecond
    data = json.loads((one_run / CLI_FILE).read_text())
    data["oacfw --help"]["median_s"] = 0.5013
    (one_run / CLI_FILE).write_text(json.dumps(data))
    rows = _rows(readme.render(CLI, readme.Sweep.load(one_run)))
    assert rows["`oacfw --help`"][1] == "0.501 s" and rows["`oacfw --help`"][3].endswith("not met")
    run = rows["`oacfw +controller=flacco +scenario=drdo`"]
    assert run[1:] == ["4.00 s", "2.50× its episode (1.60 s)", "≤ 1.25× the episode: not met"]
    assert "apart from its episode: metrics 1.25 s, outside run 1.10 s. Importing" in text
    assert "adds 0.90 s to the floor" in text
    # the libraries' import against what the goal leaves outside the episode, 0.25 x 1.6 s
    assert "The goal leaves 0.40 s outside the episode" in text
    assert "(`numpy`, `pydantic`, `pluggy`, `pinocchio`" in text
    assert "takes 1.20 s, 3.0× that." in text
    assert "goes to" not in text  # (no command's module timed alone)
    # with each command's module timed alone: what it adds to the floor, and the rest
    data["oacfw --help"].update(module="oacfw.cli.app", module_median_s=0.3013)
    (one_run / CLI_FILE).write_text(json.dumps(data))
    text = readme.render(CLI, readme.Sweep.load(one_run))
    assert ("each command's median goes to: `oacfw --help` 0.16 s importing "
            "`oacfw.cli.app` and 0.20 s loading the plugins and answering (the") in text
    assert "`oacfw-plugins list` 0." not in text  # (its module not timed)


def test_without_a_benchmark_file_the_blocks_are_kept_and_a_bad_one_is_named(one_run):
    for block, name in ((PEERS, PEERS_FILE), (CLI, CLI_FILE)):
        kept = block.replace("\n<", "\nold\n<")
        assert readme.render(kept, readme.Sweep.load(one_run)) == kept
        (one_run / name).write_text("[1, 2]")
        with pytest.raises(OacfwError, match=name):
            readme.render(block, readme.Sweep.load(one_run))
    (one_run / PEERS_FILE).write_text(json.dumps({"cbf": {"median": 1.0}, "pink": {}}))
    with pytest.raises(OacfwError, match="'cbf' has no number 'median_us'"):
        readme.render(PEERS, readme.Sweep.load(one_run))


def test_the_docs_prose_on_neos_goal_holds_for_the_run_in_the_table():
    """docs/speed.md says of NEO's goal: the library calls alone fit in the step it leaves,
    and the Python around them takes more than the goal leaves for it; both read from the
    committed peer table (the run that generated it)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "speed.md").read_text()
    block = text.split("<!-- oacfw:peer-speed -->")[1].split("<!-- /oacfw:peer-speed -->")[0]
    row = _rows(block)["`velocity_damper`"]
    assert row[5] == "≥ 25×: not met"
    step, calls = float(row[1]), float(row[6])
    allowed, ratio = float(row[8].split()[0]), float(row[8].split("(")[1].rstrip("×)"))
    assert ratio > 1.0 and allowed > calls  # "its library calls alone fit in it"
    assert step - calls > allowed - calls  # "a fraction of what it takes"
    assert "Its library\ncalls alone fit in it" in text
