"""Figures 6-10 for the fixture runs: files, axes, lines, labels with units, colours."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.colors as mcolors
import numpy as np
import pytest
from oac_fixture_runs import fixture_runs, registry

from oacfw.reporting import figures as F


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return F.load_fig_runs([fixture_runs(tmp_path_factory)], registry())


def _by(runs, scenario):
    return [r for r in runs if r.scenario == scenario]


def _units(ax):
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert re.search(r"\[.+\]", label), f"no unit in {label!r}"


def test_run_selection(runs):
    keys = [(r.controller, r.scenario, r.seed, r.status) for r in runs]
    # the lowest seed of baseline/srdo; the failed run keeps its partial trace; the
    # invalid run has none and is skipped; the paper's order, then other names
    assert keys == [("baseline", "srdo", 0, "completed"), ("baseline", "drdo", 0, "completed"),
                    ("ding", "srdo", 0, "completed"), ("ding", "drdo", 0, "completed"),
                    ("crashing", "drdo", 0, "failed")]
    assert runs[-1].label == "crashing [failed]"
    assert len(runs[-1].trace) == 500


def test_fig6_control_points_and_ee_on_separate_rows_with_their_units(runs):
    fig = F.fig6_manipulability(runs, "drdo")
    axes = fig.get_axes()
    rs = _by(runs, "drdo")
    n = len(rs)
    assert len(axes) == 2 * n == 6
    top, bottom = axes[:n], axes[n:]
    for ax_t, ax_b, r in zip(top, bottom, rs):
        used_slots = int(np.count_nonzero((r.trace.cp_link >= 0).any(axis=0)))
        assert len(ax_t.get_lines()) == used_slots
        assert ax_t.get_title() == r.label
        (ee,) = ax_b.get_lines()
        np.testing.assert_allclose(ee.get_ydata(), r.series["ee_manipulability"])
        legend = ax_t.get_legend()
        if used_slots:  # below the panel: its top edge under the axes' bottom
            assert legend is not None
            fig.canvas.draw()
            box = legend.get_window_extent()
            assert box.y1 <= ax_t.get_window_extent().y0 + 1
    assert len(top[0].get_lines()) == 0 and "no control points" in top[0].texts[0].get_text()
    assert len(top[1].get_lines()) >= 1  # ding has at least one
    assert "3x7" in top[0].get_ylabel() and "[m³]" in top[0].get_ylabel()
    assert "6x7" in bottom[0].get_ylabel() and "mixed" in bottom[0].get_ylabel()
    assert "m³" not in bottom[0].get_ylabel()  # a mixed-unit Jacobian has no clean unit


def test_cp_slot_at_the_ee_is_named_ee_point():
    from oac_synthetic import make_trace

    T = 5
    ee = np.tile([0.5, 0.0, 0.3], (T, 1))
    cp_pos = np.stack([ee, ee + [0.0, 0.0, 0.2]], axis=1)
    tr = make_trace(T, K=2, ee_pos=ee, cp_pos=cp_pos, cp_link=np.tile([7, 5], (T, 1)))
    r = F.FigRun(None, "flacco", "drdo", "kinematic", 0, "completed", tr, {})
    assert F._cp_name(r, 0, np.array([7])) == "EE point (link 7)"
    assert F._cp_name(r, 1, np.array([5])) == "CP 2 (link 5)"


def test_fig7_desired_path_on_top_and_baseline_not_hidden(runs):
    fig = F.fig7_ee_path(runs, "drdo", F._Style(runs))
    (ax,) = fig.get_axes()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert list(lines) == ["ding", "crashing [failed]", "baseline", "desired", "obstacle"]
    ding = lines["ding"]
    assert mcolors.same_color(ding.get_color(), "tab:orange")
    np.testing.assert_allclose(ding.get_xdata(), _by(runs, "drdo")[1].trace.ee_pos[:, 0])
    # the desired path is drawn above every run; the baseline, which follows it, is a band
    # wider than the others' lines, so both stay visible
    assert lines["desired"].get_zorder() > max(ln.get_zorder() for k, ln in lines.items()
                                               if k not in ("desired", "obstacle"))
    assert lines["baseline"].get_linewidth() > 2 * ding.get_linewidth()
    _units(ax)


def test_fig8_one_panel_per_scenario(runs):
    fig = F.fig8_projection(runs, ["srdo", "drdo"], F._Style(runs))
    axes = fig.get_axes()
    assert [a.get_title() for a in axes] == ["srdo", "drdo"]
    for ax, s in zip(axes, ("srdo", "drdo")):
        expect = [r.label for r in _by(runs, s) if np.isfinite(r.series["projection_max"]).any()]
        assert [ln.get_label() for ln in ax.get_lines()] == expect
        _units(ax)
    assert any(len(a.get_lines()) for a in axes)  # ding's constraints acted somewhere


def test_fig9_seven_joints_per_controller(runs):
    fig = F.fig9_jerk(runs, "drdo")
    axes = fig.get_axes()
    assert len(axes) == 3
    for ax, r in zip(axes, _by(runs, "drdo")):
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == [f"q{i}" for i in range(1, 8)]
        n_windows = int(np.floor(r.trace.t[-1])) + 1
        assert len(lines[0].get_xdata()) == n_windows + 1  # one step per second + the end
        expect = np.maximum(r.series["jerk_window_max"][0], F.JERK_FLOOR)
        np.testing.assert_allclose([ln.get_ydata()[0] for ln in lines], expect)
        assert ax.get_yscale() == "log"
        _units(ax)


def test_fig10_three_panels(runs):
    fig = F.fig10_virtual_constraints(runs, "srdo", F._Style(runs))
    axes = fig.get_axes()
    assert len(axes) == 3
    with_cp = [r for r in _by(runs, "srdo") if np.isfinite(r.series["vc_magnitude"]).any()]
    assert [r.controller for r in with_cp] == ["ding"]
    for ax in axes:
        assert [ln.get_label() for ln in ax.get_lines()] == ["ding"]
        assert mcolors.same_color(ax.get_lines()[0].get_color(), "tab:orange")
        _units(ax)
    m_vs_d = axes[2].get_lines()[0]
    np.testing.assert_allclose(m_vs_d.get_xdata(), with_cp[0].series["vc_distance"])


def test_colours_are_stable():
    c = F.colour_map(["zeta", "flacco", "alpha", "baseline"])
    assert c["flacco"] == "tab:blue" and c["baseline"] == "#666666"
    assert c["alpha"] == F.OTHER_COLOURS[0] and c["zeta"] == F.OTHER_COLOURS[1]


def test_command_writes_png_and_svg(tmp_path_factory, tmp_path, capsys):
    root = fixture_runs(tmp_path_factory)
    assert F.main([str(root), "-o", str(tmp_path)]) == 0
    pngs = [tmp_path / p for p in capsys.readouterr().out.split()]
    assert all(p.parent == tmp_path and p.suffix == ".png" for p in pngs)
    names = sorted(p.stem for p in pngs)
    assert names == sorted([
        "fig6_manipulability_srdo", "fig6_manipulability_drdo", "fig7_ee_path_srdo",
        "fig7_ee_path_drdo", "fig8_projection", "fig9_jerk_srdo", "fig9_jerk_drdo",
        "fig9s_jerk_window_sensitivity",
        "fig10_virtual_constraints_srdo", "fig10_virtual_constraints_drdo"])
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.with_suffix(".svg").read_text().lstrip().startswith("<?xml")


def test_corrupt_trace_is_skipped_with_a_warning(tmp_path_factory, tmp_path):
    import shutil

    root = fixture_runs(tmp_path_factory)
    for name in ("0_baseline_srdo", "2_ding_srdo"):
        shutil.copytree(root / name, tmp_path / name)
    (tmp_path / "2_ding_srdo" / "trace.npz").write_bytes(b"not a zip")
    with pytest.warns(UserWarning, match="skipping"):
        runs = F.load_fig_runs([tmp_path], registry())
    assert [r.controller for r in runs] == ["baseline"]


def test_parameter_variants_are_drawn_apart(tmp_path_factory, tmp_path):
    import shutil

    from oacfw.results import RunResult

    root = fixture_runs(tmp_path_factory)
    for i, rho in enumerate((0.25, 0.3)):
        d = tmp_path / f"v{i}"
        shutil.copytree(root / "3_ding_drdo", d)
        res = RunResult.load(d / "result.json")
        info = res.controller.model_copy(update={"params": {**res.controller.params,
                                                            "grad_rho": rho}})
        res.model_copy(update={"controller": info}).save(d / "result.json")
    runs = F.load_fig_runs([tmp_path], registry())
    assert [r.label for r in runs] == ["ding [grad_rho=0.25]", "ding [grad_rho=0.3]"]
    fig = F.fig7_ee_path(runs, "drdo", F._Style(runs))
    colours = [ln.get_color() for ln in fig.get_axes()[0].get_lines()[1:3]]
    assert colours[0] != colours[1]


def test_reference_run_is_fig9_panel_a_and_relabels_nothing(tmp_path_factory, tmp_path):
    import shutil

    from oacfw.results import RunResult

    root = fixture_runs(tmp_path_factory)
    for name in ("1_baseline_drdo", "3_ding_drdo"):
        shutil.copytree(root / name, tmp_path / name)
    ref = tmp_path / "reference" / "baseline_no_obstacle"
    shutil.copytree(root / "1_baseline_drdo", ref)
    res = RunResult.load(ref / "result.json")
    sc = res.scenario.model_copy(update={"params": {**res.scenario.params,
                                                    "obstacle_enabled": False}})
    res.model_copy(update={"scenario": sc}).save(ref / "result.json")
    runs = F.load_fig_runs([tmp_path], registry())
    assert sorted((r.controller, r.scenario, r.reference) for r in runs) == [
        ("baseline", "drdo", False), ("baseline", "drdo [obstacle_enabled=False]", True),
        ("ding", "drdo", False)]
    main = [r for r in runs if not r.reference]
    fig = F.fig9_jerk(main, "drdo", [r for r in runs if r.reference])
    titles = [a.get_title() for a in fig.get_axes()]
    assert titles == ["(a) baseline\nobstacle_enabled=False", "(b) baseline", "(c) ding"]
    pngs = F.render(runs, tmp_path / "figs")
    assert not any("obstacle_enabled" in p.name for p in pngs)  # drawn only as panel (a)


def test_a_figure_save_that_fails_half_way_leaves_the_old_file_and_no_temporary(tmp_path):
    """A killed or failing render (or two renders into one directory) never leaves a torn
    PNG or SVG where a figure was."""
    from oacfw.reporting.figures import _figure, _save

    fig, _ = _figure(1)
    png = _save(fig, tmp_path, "fig_x")
    before = png.read_bytes()

    class Torn(type(fig)):
        def savefig(self, fname, **kw):
            Path(fname).write_bytes(b"half a png")
            raise OSError("disk full")

    fig.__class__ = Torn
    with pytest.raises(OSError, match="disk full"):
        _save(fig, tmp_path, "fig_x")
    assert png.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig_x.png", "fig_x.svg"]
