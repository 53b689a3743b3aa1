"""Figures 6-10 for the fixture runs: files, axes, lines, labels with units, colours."""

from __future__ import annotations

import re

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


def test_fig6_one_panel_per_controller_lines_per_control_point(runs):
    fig = F.fig6_manipulability(runs, "drdo")
    axes = fig.get_axes()
    rs = _by(runs, "drdo")
    assert len(axes) == len(rs) == 3
    for ax, r in zip(axes, rs):
        used_slots = int(np.count_nonzero((r.trace.cp_link >= 0).any(axis=0)))
        assert len(ax.get_lines()) == 1 + used_slots
        assert ax.get_title() == r.label
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(),
                                   r.series["ee_manipulability"])
    assert len(axes[0].get_lines()) == 1  # the baseline has no control point
    assert len(axes[1].get_lines()) >= 2  # ding has at least one
    _units(axes[0])


def test_fig7_paths(runs):
    fig = F.fig7_ee_path(runs, "drdo", F._Style(runs))
    (ax,) = fig.get_axes()
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels == ["desired", "baseline", "ding", "crashing [failed]", "obstacle"]
    ding = ax.get_lines()[2]
    assert mcolors.same_color(ding.get_color(), "tab:orange")
    np.testing.assert_allclose(ding.get_xdata(), _by(runs, "drdo")[1].trace.ee_pos[:, 0])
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
