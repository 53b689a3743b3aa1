"""Leaderboard: rows, columns, directions, CIs, statuses, CSV, sweep callback, HTML page."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from chromium import CHROMIUM, Browser
from oac_fixture_runs import ci95, fixture_runs

from oacfw.reporting.callback import LeaderboardCallback
from oacfw.cli.resolvers import installed
from oacfw.reporting.leaderboard import build, to_markdown
from oacfw.reporting.publish import main, write_leaderboard
from oacfw.reporting.runs import load_runs
from oacfw.reporting.html import to_html
from oacfw.results import RunResult


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    return fixture_runs(tmp_path_factory)


@pytest.fixture(scope="module")
def board(runs_dir):
    runs, bad = load_runs([runs_dir])
    return build(runs, bad)


def test_rows_scenarios_and_statuses(board):
    # the rejected configuration (ding with d_r=-1) is counted in ding's row, never a row
    # of its own
    assert board.rows == [("baseline", "kinematic"), ("ding", "kinematic"),
                          ("crashing", "kinematic")]
    assert board.scenarios == ["srdo-v1", "drdo-v1"]  # the paper's order
    assert not board.show_plant
    # seed 1 of baseline/srdo repeats seed 0 (SRDO draws nothing from its seed): counted once
    assert board.status(("baseline", "kinematic"), "srdo-v1") == "1 completed"
    assert [p.name for p, why in board.unreadable if "repeats run" in why] == [
        "4_baseline_srdo_s1"]
    assert board.status(("ding", "kinematic"), "srdo-v1") == "1 completed, 1 invalid (ValueError)"
    assert board.status(("ding", "kinematic"), "drdo-v1") == "1 completed"
    assert board.status(("crashing", "kinematic"), "drdo-v1") == "1 failed (RuntimeError)"
    assert board.status(("crashing", "kinematic"), "srdo-v1") == "—"
    assert len(board.runs) == 6


def test_failed_run_is_shown_not_dropped(board):
    cell = board.cell(("crashing", "kinematic"), "drdo-v1", "ee_error_rms")
    assert cell.value is None and cell.n == 0 and "failed" in cell.text
    md = to_markdown(board)
    row = next(line for line in md.splitlines() if line.startswith("| crashing")
               and "failed" in line)
    assert row.count("1 failed (RuntimeError)") >= 2  # status column and value cells
    c = board.cell(("ding", "kinematic"), "srdo-v1", "ee_error_rms")
    assert c.n == 1 and c.text.endswith("(n=1)")  # the completed run's value, of 2 runs


def test_columns_carry_units_and_directions(board):
    md = to_markdown(board)
    head = next(line for line in md.splitlines() if line.startswith("| controller"))
    for col in ("min_clearance [m] ↑", "ee_error_rms [m] ↓", "jerk_peak [rad/s^3] ↓",
                "cp_manip_min [m^3] ↑", "compute_p99_us [us] ↓", "projection_mean [1] ↓"):
        assert col in head
    assert md.count("### ") == 2
    assert board.info["min_clearance"].direction == "higher"
    assert board.info["collision_time"].direction == "lower"
    # every declared scalar of every run is a column
    run = RunResult.load(next(iter(sorted(Path(board.runs[0].path).glob("result.json")))))
    assert set(run.metric_info) <= set(board.metrics)


def _seeded_copies(runs_dir: Path, tmp: Path, values: dict[str, list[float]]) -> Path:
    """Three seeds of ding/srdo whose metrics are replaced by ``values``."""
    src = RunResult.load(runs_dir / "2_ding_srdo" / "result.json")
    for seed in range(3):
        m = dict(src.metrics)
        m.update({k: v[seed] for k, v in values.items()})
        d = tmp / f"ding_srdo_s{seed}"
        d.mkdir(parents=True)
        src.model_copy(update={"seed": seed, "metrics": m}).save(d / "result.json")
    return tmp


def test_mean_ci_and_other_aggregations(runs_dir, tmp_path):
    vals = {"ee_error_rms": [1.0, 2.0, 4.0], "min_clearance": [0.3, 0.1, 0.2],
            "jerk_peak": [5.0, 9.0, 7.0], "collision_time": [0.0, 0.0, 0.0]}
    runs, bad = load_runs([_seeded_copies(runs_dir, tmp_path, vals)])
    lb = build(runs, bad)
    row = ("ding", "kinematic")
    c = lb.cell(row, "srdo-v1", "ee_error_rms")  # aggregation mean -> mean ± t CI
    assert c.value == pytest.approx(7.0 / 3.0)
    assert c.ci95 == pytest.approx(ci95([1.0, 2.0, 4.0]))
    assert c.ci95 == pytest.approx(3.7946, rel=1e-4)
    assert c.n == 3 and "±" in c.text and "(n=3)" in c.text
    c = lb.cell(row, "srdo-v1", "min_clearance")  # aggregation min -> the worst seed
    assert c.value == 0.1 and c.ci95 is None and c.n == 3
    c = lb.cell(row, "srdo-v1", "jerk_peak")  # aggregation max
    assert c.value == 9.0 and c.ci95 is None
    c = lb.cell(row, "srdo-v1", "collision_time")
    assert c.value == 0.0 and c.ci95 == 0.0


def test_csv_files_load_in_pandas(board, tmp_path):
    pd = pytest.importorskip("pandas")
    paths = write_leaderboard(board, tmp_path)
    df = pd.read_csv(paths["csv"])
    assert list(df["controller"]) == ["baseline", "ding", "crashing"]
    assert df.loc[0, "srdo-v1/runs"] == 1 and df.loc[0, "srdo-v1/ee_error_rms/n"] == 1
    assert pd.isna(df.loc[2, "drdo-v1/ee_error_rms"]) and df.loc[2, "drdo-v1/status"].startswith(
        "1 failed")
    meta = pd.read_csv(paths["metrics_csv"]).set_index("metric")
    assert meta.loc["min_clearance", "direction"] == "higher"
    assert meta.loc["jerk_peak", "unit"] == "rad/s^3"
    assert meta.loc["compute_p99_us", "plugin"] == "(runner)"
    per_run = pd.read_csv(paths["runs_csv"])
    assert len(per_run) == 6  # (the repeat of baseline/srdo is not counted)
    assert set(per_run["status"]) == {"completed", "failed", "invalid"}
    assert per_run.loc[per_run.status == "failed", "error"].str.contains("crash").all()


def test_expected_combinations_appear_as_missing(runs_dir):
    runs, bad = load_runs([runs_dir])
    lb = build(runs, bad, expected_controllers=["baseline", "flacco"],
               expected_scenarios=["srdo", "drdo"])
    assert ("flacco", "kinematic") in lb.rows
    assert lb.status(("flacco", "kinematic"), "drdo-v1") == "missing"
    assert lb.cell(("flacco", "kinematic"), "srdo-v1", "ee_error_rms").text == "missing"


def test_unreadable_result_is_reported(runs_dir, tmp_path):
    shutil.copytree(runs_dir / "0_baseline_srdo", tmp_path / "ok")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "result.json").write_text("{not json")
    runs, bad = load_runs([tmp_path])
    assert len(runs) == 1 and len(bad) == 1
    assert "unreadable result" in to_markdown(build(runs, bad))


def test_command_line(runs_dir, tmp_path, capsys):
    out = tmp_path / "lb"
    assert main([str(runs_dir), "-o", str(out)]) == 0
    for f in ("leaderboard.md", "leaderboard.csv", "leaderboard.html", "metrics.csv",
              "runs.csv"):
        assert (out / f).stat().st_size > 0
    out, err = capsys.readouterr()
    assert "| baseline | 1 completed |" in out and "4_baseline_srdo_s1: repeats run" in err
    assert main([str(tmp_path / "nowhere"), "-o", str(out)]) == 2


def test_callback_writes_into_the_sweep_dir(runs_dir, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(runs_dir, sweep)
    paths = LeaderboardCallback(expected_controllers=["baseline"]).write(sweep)
    assert paths["md"] == sweep / "leaderboard.md" and paths["html"].exists()


def test_installed_resolver_keeps_only_installed_plugins():
    assert installed("controller", "baseline", "no_such_oac") == "baseline"
    with pytest.raises(ValueError):
        installed("controller", "no_such_oac")


@pytest.mark.slow
def test_multirun_sweep_writes_the_leaderboard(tmp_path):
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+controller=baseline", "+scenario=srdo,drdo",
         "scenario.duration=0.3", f"hydra.sweep.dir={sweep}", "view=true"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    md = (sweep / "leaderboard.md").read_text()
    assert "| baseline | 1 completed |" in md and "### srdo" in md and "### drdo" in md
    assert (sweep / "leaderboard.html").exists() and (sweep / "runs.csv").exists()
    # view=true: every run got its replay in its own directory, and the page links both
    pages = sorted(sweep.glob("*/replay.html"))
    assert [p.parent.name.split("_")[2] for p in pages] == ["srdo", "drdo"]
    page = (sweep / "leaderboard.html").read_text()
    assert all(f'href="{p.parent.name}/replay.html"' in page for p in pages)


ROWS = "Array.from(document.querySelectorAll('#lb tbody tr')).map(r => r.cells[0].textContent)"


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                    "(apt-get install chromium); .ci/run installs it")
def test_html_sorts_in_headless_chromium(runs_dir, tmp_path):
    runs, bad = load_runs([runs_dir])
    html_path = tmp_path / "leaderboard.html"
    png = tmp_path / "fig.png"
    png.write_bytes(bytes.fromhex(
        "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
        "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082"))
    html_path.write_text(to_html(build(runs, bad), [png]))
    b = Browser(tmp_path / "profile")
    try:
        b.open(html_path.as_uri())
        assert b.eval("document.body.getAttribute('data-ready')") == "1"
        assert b.eval(ROWS) == ["baseline", "ding", "crashing"]
        before = b.eval("document.querySelectorAll('#lb tbody tr').length")
        # ee_error_rms (lower is better): a first click sorts ascending, best first;
        # rows without a drdo value go last
        key = "ee_error_rms"
        vals = {r.result.controller.name: r.result.metrics.get(key) for r in runs
                if r.result.scenario.name == "drdo" and r.result.status == "completed"}
        best_first = sorted(vals, key=vals.get)
        assert len(set(vals.values())) == 2  # distinct, so one of the two orders reorders
        b.eval(f"document.querySelector('th[data-id=\"drdo-v1/{key}\"]').click()")
        empty = ["crashing"]  # no drdo value: last
        assert b.eval(ROWS) == [*best_first, *empty]
        assert b.eval("document.body.getAttribute('data-sorted')") == f"drdo-v1/{key}:asc"
        b.eval(f"document.querySelector('th[data-id=\"drdo-v1/{key}\"]').click()")
        assert b.eval(ROWS) == [*best_first[::-1], *empty]  # toggled; empty still last
        # min_clearance is higher-better: a first click puts the largest first
        b.eval("document.querySelector('th[data-id=\"srdo-v1/min_clearance\"]').click()")
        mc = {r.result.controller.name: r.result.metrics["min_clearance"] for r in runs
              if r.result.scenario.name == "srdo" and r.result.status == "completed"}
        assert b.eval(ROWS)[:2] == sorted(mc, key=mc.get, reverse=True)
        assert b.eval("document.querySelectorAll('#lb tbody tr').length") == before
        # the URL parameter sorts on load, through the same click handler
        b.navigate(html_path.as_uri() + f"?sort=drdo-v1/{key}&dir=desc")
        assert b.eval(ROWS) == [*best_first[::-1], *empty]
        # "show all metrics" reveals the extra columns
        hidden = "Array.from(document.querySelectorAll('th.extra')).filter(" \
                 "t => getComputedStyle(t).display === 'none').length"
        assert b.eval(hidden) > 0
        b.eval("var c = document.getElementById('all'); c.click();")
        assert b.eval(hidden) == 0
        assert b.eval("document.querySelectorAll('.figs img').length") == 1
        assert b.errors() == []
    finally:
        b.close()


def test_html_embeds_figures_and_links_their_svg(board, tmp_path):
    figs = tmp_path / "figures"
    figs.mkdir()
    png = figs / "fig7_ee_path_drdo.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\nfake")
    (figs / "fig7_ee_path_drdo.svg").write_text("<svg/>")
    page = write_leaderboard(board, tmp_path, [png])["html"].read_text()
    assert 'src="data:image/png;base64,iVBORw0KGgpmYWtl"' in page
    assert 'href="figures/fig7_ee_path_drdo.svg"' in page
    assert "<script" in page and "src=\"http" not in page  # self-contained


@pytest.mark.slow
def test_paper_experiment_writes_leaderboard_and_figures(tmp_path):
    from oacfw.registry import default_registry

    sweep = tmp_path / "paper"
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+experiment=paper", "scenario.duration=0.05",
         f"hydra.sweep.dir={sweep}"], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    have = set(default_registry().names("controller"))
    paper = ["baseline", "flacco", "ding", "escobedo"]
    runs = sorted(p.name for p in sweep.iterdir() if (p / "result.json").exists())
    assert len(runs) == 2 * len([c for c in paper if c in have])
    md = (sweep / "leaderboard.md").read_text()
    assert md.index("## Summary") < md.index("## safety") < md.index("## motion")
    safety = md.split("## safety", 1)[1].split("\n## ", 1)[0]
    for c in paper:  # every paper controller has a row: run, or "missing"
        expect = f"| {c} | 1 completed |" if c in have else f"| {c} | missing |"
        # the baseline also has Fig. 9(a)'s reference run, a column of its own
        assert safety.count(expect) == 2 + (c == "baseline"), (c, md)
    assert (sweep / "reference" / "baseline_drdo_no_obstacle" / "result.json").exists()
    assert re.search(r"### drdo(-v1)? \[obstacle_enabled=False\]", md), md
    figs = {p.name for p in (sweep / "figures").iterdir()}
    for stem in ("fig6_manipulability_drdo", "fig7_ee_path_drdo", "fig8_projection",
                 "fig9_jerk_drdo", "fig10_virtual_constraints_srdo"):
        assert {f"{stem}.png", f"{stem}.svg"} <= figs
    assert "data:image/png;base64" in (sweep / "leaderboard.html").read_text()


def test_one_row_per_controller_and_plant_when_several(runs_dir, tmp_path):
    for plant in ("kinematic", "pybullet"):
        src = RunResult.load(runs_dir / "0_baseline_srdo" / "result.json")
        info = src.plant.model_copy(update={"name": plant})
        d = tmp_path / plant
        d.mkdir()
        src.model_copy(update={"plant": info}).save(d / "result.json")
    runs, bad = load_runs([tmp_path])
    lb = build(runs, bad)
    assert lb.show_plant and lb.rows == [("baseline", "kinematic"), ("baseline", "pybullet")]
    md = to_markdown(lb)
    assert "| baseline (kinematic) | 1 completed |" in md
    assert "| baseline (pybullet) | 1 completed |" in md


def test_command_line_metric_selection(runs_dir, tmp_path, capsys):
    assert main([str(runs_dir), "-o", str(tmp_path), "--metrics", "jerk_peak,min_clearance"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("| controller | srdo-v1 | drdo-v1 |")  # the summary first
    head = next(line for line in out.splitlines() if line.startswith("| controller | status"))
    assert head == ("| controller | status | jerk_peak [rad/s^3] ↓ | min_clearance [m] ↑ |")
    # a metric plugin's name, as metrics=[...] takes it: its scalars
    assert main([str(runs_dir), "-o", str(tmp_path), "--metrics", "virtual_constraints"]) == 0
    head = next(line for line in capsys.readouterr().out.splitlines()
                if line.startswith("| controller | status"))
    assert head == ("| controller | status | vc_magnitude_max [m/s] ↓ | vc_magnitude_rate_max "
                    "[m/s^2] ↓ | vc_min_distance [m] ↑ |")
    assert main([str(runs_dir), "-o", str(tmp_path), "--metrics", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown metric(s) nope" in err and "the metric plugins jerk, manipulability" in err
    assert "did you mean" not in err  # nothing is close to 'nope'
    assert main([str(runs_dir), "-o", str(tmp_path), "--metrics", "min_clearence"]) == 2
    assert "did you mean 'min_clearance' for 'min_clearence'?" in capsys.readouterr().err


def test_an_expected_name_without_a_run_is_warned_with_the_closest_name(runs_dir, tmp_path,
                                                                      capsys):
    """A typo in --expect-controllers adds an empty 'missing' row: the command says so."""
    assert main([str(runs_dir), "-o", str(tmp_path), "--expect-controllers", "baselin,ding",
                 "--expect-scenarios", "srdo,drdp"]) == 0
    err = capsys.readouterr().err
    assert "expected controller 'baselin' has no run: its cells are 'missing'. Did you mean " \
        "'baseline'?" in err
    assert "expected scenario 'drdp' has no run" in err and "Did you mean 'drdo'?" in err
    assert "'ding'" not in err and "'srdo'" not in err  # they have runs


def test_callback_failure_is_logged_not_raised(tmp_path, caplog):
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "nowhere")}}})
    with caplog.at_level("ERROR", logger="oacfw.reporting.callback"):
        LeaderboardCallback().on_multirun_end(config=cfg)
    assert "oacfw-leaderboard" in caplog.text and not (tmp_path / "nowhere").exists()


def test_terminated_run_contributes_and_is_flagged(runs_dir, tmp_path):
    src = RunResult.load(runs_dir / "3_ding_drdo" / "result.json")
    d = tmp_path / "t"
    d.mkdir()
    src.model_copy(update={"status": "terminated", "termination": "self_collision"}).save(
        d / "result.json")
    runs, bad = load_runs([tmp_path])
    lb = build(runs, bad)
    row = ("ding", "kinematic")
    assert lb.status(row, "drdo-v1") == "1 terminated (self_collision)"
    assert lb.cell(row, "drdo-v1", "ee_error_rms").value == src.metrics["ee_error_rms"]
    assert "1 terminated (self_collision)" in to_markdown(lb)


def test_parameter_variants_are_separate_rows(runs_dir, tmp_path):
    src = RunResult.load(runs_dir / "0_baseline_srdo" / "result.json")
    for i, lam in enumerate((0.0, 0.1, 0.1)):
        info = src.controller.model_copy(
            update={"params": {**src.controller.params, "lambda0": lam}})
        d = tmp_path / f"r{i}"
        d.mkdir()
        src.model_copy(update={"controller": info, "seed": i}).save(d / "result.json")
    lb = build(*load_runs([tmp_path]), expected_controllers=["baseline"])
    assert sorted(lb.rows) == [("baseline [lambda0=0.1]", "kinematic"),
                               ("baseline [lambda0=0]", "kinematic")]  # not "missing" either
    assert lb.cell(("baseline [lambda0=0.1]", "kinematic"), "srdo-v1", "ee_error_rms").n == 2
    assert lb.cell(("baseline [lambda0=0]", "kinematic"), "srdo-v1", "ee_error_rms").n == 1


def test_plant_parameter_variants_are_separate_rows(runs_dir, tmp_path):
    """``plant=pybullet plant.solver_iterations=10,100`` is two plants, never one row."""
    src = RunResult.load(runs_dir / "0_baseline_srdo" / "result.json")
    for i, iterations in enumerate((10, 100)):
        info = src.plant.model_copy(update={"params": {**src.plant.params,
                                                       "solver_iterations": iterations}})
        d = tmp_path / f"r{i}"
        d.mkdir()
        src.model_copy(update={"plant": info, "run_id": f"{i:032x}",
                               "config_hash": f"{i:016x}"}).save(d / "result.json")
    lb = build(*load_runs([tmp_path]))
    assert set(lb.rows) == {("baseline", "kinematic [solver_iterations=10]"),
                            ("baseline", "kinematic [solver_iterations=100]")}
    assert all(lb.cell(row, "srdo-v1", "ee_error_rms").n == 1 for row in lb.rows)


def test_two_versions_of_a_controller_are_two_rows_never_averaged(runs_dir, tmp_path):
    """A lab's next release of its controller, read with the runs of the one before."""
    src = RunResult.load(runs_dir / "0_baseline_srdo" / "result.json")
    for i, version in enumerate(("1.0.0", "1.1.0", "1.1.0")):
        info = src.controller.model_copy(update={"distribution": "mylab-oac",
                                                 "version": version})
        d = tmp_path / f"r{i}"
        d.mkdir()
        src.model_copy(update={"controller": info, "seed": i, "seed_used": True,  # (seeds
                               "run_id": f"{i:032x}", "config_hash": f"{i:016x}"}  # differ)
                              ).save(d / "result.json")
    lb = build(*load_runs([tmp_path]))
    assert sorted(lb.rows) == [("baseline [version=1.0.0]", "kinematic"),
                               ("baseline [version=1.1.0]", "kinematic")]
    assert lb.cell(("baseline [version=1.1.0]", "kinematic"), "srdo-v1", "ee_error_rms").n == 2
    # one version only: no label
    lb = build(*load_runs([tmp_path / "r1", tmp_path / "r2"]))
    assert lb.rows == [("baseline", "kinematic")]
    # a remote controller: its client's version (oacfw's remote plugin is the same)
    for i, version in enumerate(("2.0", "2.1")):
        info = src.controller.model_copy(update={
            "name": "remote", "provenance": {"client_name": "dls_cpp", "client_version": version}})
        d = tmp_path / "remote" / f"r{i}"
        d.mkdir(parents=True)
        src.model_copy(update={"controller": info, "seed": i, "seed_used": True,
                               "run_id": f"{9 + i:032x}",
                               "config_hash": f"{9 + i:016x}"}).save(d / "result.json")
    lb = build(*load_runs([tmp_path / "remote"]))
    assert sorted(lb.rows) == [("remote:dls_cpp [version=2.0]", "kinematic"),
                               ("remote:dls_cpp [version=2.1]", "kinematic")]


LABELS = """Array.from(document.querySelectorAll('#lb th.scen span')).map(s => {
  const r = s.getBoundingClientRect(), th = s.parentElement.getBoundingClientRect();
  return [s.textContent, r.left, r.right, th.left, th.right]; })"""


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                    "(apt-get install chromium); .ci/run installs it")
def test_scenario_labels_stay_in_view_at_1400_px(runs_dir, tmp_path):
    # issue 14 item 7: each scenario's label was centred over its ~21 columns, out of view
    runs, bad = load_runs([runs_dir])
    html_path = tmp_path / "leaderboard.html"
    html_path.write_text(to_html(build(runs, bad)))
    b = Browser(tmp_path / "profile")
    try:
        b.open("about:blank")
        b.send("Emulation.setDeviceMetricsOverride", width=1400, height=900,
               deviceScaleFactor=1, mobile=False)
        b.navigate(html_path.as_uri() + "?all=1")  # every metric: the widest table
        lead = b.eval("document.querySelector('#lb th').getBoundingClientRect().right")
        wrap = b.eval("document.querySelector('.wrap').getBoundingClientRect().right")
        assert b.eval("document.querySelector('#lb').scrollWidth") > 3 * wrap  # it scrolls
        labels = b.eval(LABELS)
        assert [x[0] for x in labels] == ["srdo-v1", "drdo-v1"]
        srdo = labels[0]
        assert lead - 1 <= srdo[1] < lead + 20 and srdo[2] < wrap  # at the left, in view
        # scroll into the middle of the drdo columns: its label follows
        b.eval("(() => { const w = document.querySelector('.wrap');"
               " const th = document.querySelectorAll('#lb th.scen')[1];"
               " w.scrollLeft = th.offsetLeft + 600; })()")
        drdo = b.eval(LABELS)[1]
        assert drdo[3] < lead < drdo[4]  # its span starts off to the left ...
        assert lead - 1 <= drdo[1] < lead + 20 and drdo[2] < wrap  # ... the label is shown
        png = b.send("Page.captureScreenshot", format="png")["data"]
        (tmp_path / "scrolled.png").write_bytes(__import__("base64").b64decode(png))
        assert b.errors() == []
    finally:
        b.close()
