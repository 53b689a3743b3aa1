"""The web replay of a run: its frames, marks, meshes, the page in headless Chromium and
``oacfw-view``."""

from __future__ import annotations

import base64
import io
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from chromium import CHROMIUM, MISSING, Browser
from oac_fixture_runs import DURATION, fixture_runs

from omegaconf import OmegaConf

from oacfw.errors import OacfwError
from oacfw.reporting.callback import LeaderboardCallback
from oacfw.reporting.leaderboard import build
from oacfw.reporting.publish import write_leaderboard
from oacfw.reporting.runs import load_runs
from oacfw.reporting.replay import REPLAY_FILE, main, write_replay
from oacfw.reporting.replay_data import frame_steps, intervals, load_replay
from oacfw.reporting.replay_meshes import MAX_TRIANGLES, _visual_model, body_poses, panda_meshes
from oacfw.results import RunResult


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory) -> Path:
    return fixture_runs(tmp_path_factory)


@pytest.fixture(scope="module")
def board_dir(runs_dir, tmp_path_factory) -> Path:
    """A copy of the fixture runs where ding's srdo run got its replay as a run with
    ``view=true`` gets it: from the sweep callback at the end of its job."""
    board = tmp_path_factory.mktemp("board") / "runs"
    shutil.copytree(runs_dir, board)
    cfg = OmegaConf.create({"view": True, "hydra": {"runtime": {
        "output_dir": str(board / "2_ding_srdo")}}})
    LeaderboardCallback().on_job_end(cfg, None)
    return board


def test_frames_are_taken_at_the_display_rate_with_both_ends():
    t = np.arange(10000) * 1e-3
    steps = frame_steps(t, 30.0)
    assert steps[0] == 0 and steps[-1] == 9999
    assert len(steps) == 301  # 0, 1/30, ..., 9.9667 s and the last step
    assert np.allclose(np.diff(t[steps][:-1]), 1 / 30, atol=1e-3)
    with pytest.raises(OacfwError, match="fps=0"):
        frame_steps(t, 0.0)


def test_intervals_are_the_maximal_runs_of_flagged_steps():
    t = np.arange(8) * 0.5
    iv = intervals(t, np.array([0, 1, 1, 0, 0, 1, 0, 1], bool), 0.5)
    assert [(i.t0, i.t1) for i in iv] == [(0.5, 1.5), (2.5, 3.0), (3.5, 4.0)]
    assert intervals(t, np.zeros(8, bool), 0.5) == []


def test_body_poses_follow_the_metrics_robot_model(robot, rng):
    meshes = panda_meshes()
    q = rng.uniform(robot.q_lower, robot.q_upper, size=(3, 7))
    poses = body_poses(meshes, q)
    for k, qk in enumerate(q):
        robot.update(qk)
        for j, m in enumerate(meshes):
            if m.name.startswith("panda_link"):  # a link's mesh sits at its joint
                link = int(m.name.removeprefix("panda_link").split("_")[0])
                assert np.allclose(poses[k, j, :3, 3], robot.joint_origin(link), atol=1e-9)
        hand = next(j for j, m in enumerate(meshes) if m.name.startswith("panda_hand"))
        frame = robot.data.oMf[robot.model.getFrameId("panda_hand")]
        assert np.allclose(poses[k, hand], frame.homogeneous, atol=1e-9)


def test_decimated_meshes_keep_the_links_extent():
    _, visual = _visual_model()
    meshes = panda_meshes()
    assert len(meshes) == len(visual.geometryObjects) == 11
    for m, g in zip(meshes, visual.geometryObjects):
        full = np.asarray(g.geometry.vertices())
        assert 100 < len(m.triangles) <= MAX_TRIANGLES
        assert m.triangles.max() < len(m.vertices)
        # quadric decimation moves vertices, but not the body's outline by more than 3 mm
        assert np.allclose(m.vertices.min(0), full.min(0), atol=3e-3), m.name
        assert np.allclose(m.vertices.max(0), full.max(0), atol=3e-3), m.name


def test_marks_count_the_safety_metrics_steps(runs_dir):
    found = 0
    for run in sorted(p for p in runs_dir.iterdir() if (p / "trace.npz").exists()):
        data = load_replay(run)
        m = data.result.metrics
        for ivs, key in ((data.collisions, "collision_steps"),
                         (data.self_collisions, "self_collision_steps")):
            steps = round(sum(iv.t1 - iv.t0 for iv in ivs) / data.dt)
            assert steps == m[key], (run.name, key)
            found += steps
        assert data.frames.t[0] == 0.0 and len(data.frames.t) == len(data.ee_path)
    assert found > 0  # the fixture's obstacles do hit a robot


def test_replay_needs_a_trace(runs_dir, tmp_path, capsys):
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(runs_dir / "0_baseline_srdo" / "result.json", bare / "result.json")
    with pytest.raises(OacfwError, match="save_trace=true"):
        write_replay(bare)
    assert main([str(bare)]) == 1  # a run whose files cannot be read
    assert "no trace" in capsys.readouterr().err
    # a path that is no run directory is a usage error, as in oacfw show and oacfw-replay
    assert main([str(bare), str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert "no trace" in err and "nothing is not a run directory (no result.json)" in err


def _png(b64: str) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(base64.b64decode(b64))).convert("RGB"), int)


@pytest.mark.skipif(CHROMIUM is None, reason=MISSING)
def test_replay_page_draws_the_robot_and_follows_the_slider(board_dir, tmp_path):
    run = board_dir / "2_ding_srdo"
    page = run / REPLAY_FILE
    assert page.stat().st_size < 3e6  # 1.5 s here; the mesh and viewer share is fixed
    result = RunResult.load(run / "result.json")
    b = Browser(tmp_path / "profile")
    try:
        b.open("about:blank")
        b.send("Emulation.setDeviceMetricsOverride", width=1200, height=900,
               deviceScaleFactor=1, mobile=False)
        b.navigate(page.as_uri())
        assert b.eval("document.body.getAttribute('data-ready')") == "1"
        n = b.eval("oacfwReplay.nFrames")
        assert n == len(load_replay(run).frames.t) and n > 30
        assert b.eval("oacfwReplay.frame()") == 0

        def shot(name: str) -> np.ndarray:
            b.eval("oacfwReplay.viewer.render()")
            png = b.send("Page.captureScreenshot", format="png")["data"]
            (tmp_path / f"{name}.png").write_bytes(base64.b64decode(png))
            return _png(png)

        shown = shot("t0")
        b.eval("oacfwReplay.setVisible('robot', false)")
        hidden = shot("t0_no_robot")
        b.eval("oacfwReplay.setVisible('robot', true)")
        # the robot is drawn: pixels change at the projected origin of every moving body
        pixels = b.eval("oacfwReplay.bodyPixels()")
        assert len(pixels) == 11
        diff = np.abs(shown - hidden).sum(axis=2) > 30
        assert diff.sum() > 5000
        for x, y in pixels[1:]:
            x, y = int(round(x)), int(round(y))
            assert diff[y - 6:y + 7, x - 6:x + 7].any(), (x, y)
        # the slider sets the frame: a later time, the arm elsewhere
        b.eval(f"(() => {{ const s = document.getElementById('slider'); s.value = {n - 1};"
               " s.dispatchEvent(new Event('input')); })()")
        assert b.eval("oacfwReplay.frame()") == n - 1
        assert b.eval("document.getElementById('tlabel').textContent").startswith(
            f"t = {DURATION - result.control_rate_hz ** -1:.3f} s")
        later = shot("t_end")
        moved = np.abs(later - shown).sum(axis=2) > 30
        scene_rows = slice(0, int(0.5 * shown.shape[0]))  # the 3-D view, not the cursor
        assert moved[scene_rows].sum() > 500
        # the plot cursor sits at the end of the time axis
        left = b.eval("parseFloat(document.getElementById('cursor').style.left)")
        width = b.eval("document.getElementById('plot').clientWidth")
        assert 0.9 * width < left < width
        # collisions are marked on the timeline (ding's run on srdo collides)
        marks = b.eval("document.querySelectorAll('#marks .mark.collision').length")
        assert marks == len(load_replay(run).collisions)
        # play starts over from the end and advances the frames on its own
        b.eval("document.getElementById('speed').value = '0.25'; oacfwReplay.play()")
        assert b.eval("oacfwReplay.playing()")
        assert b.eval("oacfwReplay.frame()") < n - 1
        deadline = time.monotonic() + 20
        while b.eval("oacfwReplay.frame()") < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert b.eval("oacfwReplay.frame()") >= 3
        # the button toggles (read and clicked in one go: playback may have reached the end)
        was, now = b.eval("(() => { const was = oacfwReplay.playing();"
                          " document.getElementById('play').click();"
                          " return [was, oacfwReplay.playing()]; })()")
        assert now is not was
        assert b.errors() == []
    finally:
        b.close()


@pytest.mark.skipif(CHROMIUM is None, reason=MISSING)
def test_the_leaderboard_links_each_run_to_its_replay(board_dir, tmp_path, capsys):
    other = board_dir / "0_baseline_srdo"
    assert main([str(other)]) == 0
    assert f"{other / REPLAY_FILE} (" in capsys.readouterr().out
    paths = write_leaderboard(build(*load_runs([board_dir])), board_dir)
    b = Browser(tmp_path / "profile")
    try:
        b.open(paths["html"].as_uri())
        rows = b.eval("Array.from(document.querySelectorAll('#runs tbody tr')).map(r =>"
                      " [r.cells[0].textContent, r.cells[1].textContent, r.cells[3].textContent,"
                      " r.cells[4].textContent, r.querySelector('a.replay') ?"
                      " r.querySelector('a.replay').href : null])")
        assert len(rows) == 6  # every counted run, the failed and the invalid one included
        linked = {(r[0], r[1]): r[4] for r in rows if r[4]}
        assert linked == {("baseline", "srdo-v1"): (other / REPLAY_FILE).as_uri(),
                          ("ding", "srdo-v1"): (board_dir / "2_ding_srdo" / REPLAY_FILE).as_uri()}
        invalid = next(r for r in rows if r[2].startswith("invalid"))
        assert invalid[3] == "no trace"
        failed = next(r for r in rows if r[2].startswith("failed"))
        assert failed[3].startswith("oacfw-view ")  # it has a trace: the command to draw it
        b.eval("document.querySelector('#runs a.replay').click()")
        b.wait_event("Page.loadEventFired")
        assert b.eval("document.body.getAttribute('data-ready')") == "1"
        assert b.eval("oacfwReplay.nFrames") > 30
        assert b.errors() == []
    finally:
        b.close()
