"""oacfw's own CLI: ``oacfw --help``/``--version``, ``oacfw-plugins list|show|check``, hints
that work when followed, and broken or clashing plugins reported once, never a traceback."""

from __future__ import annotations

import importlib.metadata as md
import types

import pytest

import oacfw
import oacfw.registry
from oacfw.cli.app import main
from oacfw.controller import QPController
from oacfw.cli.plugins import main as plugins
from oacfw.testing.probes import ProbeScenario


def _ep(name, value, group, dist="some-dist"):
    return md.EntryPoint(name, value, group)._for(types.SimpleNamespace(name=dist,
                                                                          version="9.9"))


@pytest.fixture
def installed(monkeypatch):
    """Replace the installed entry points by the given ones (the real built-ins plus
    ``extra``) for the process registry and fresh ones."""
    real = md.entry_points

    def install(*extra):
        def fake(**select):
            found = real()
            every = md.EntryPoints([*(e for g in found.groups for e in found.select(group=g)),
                                    *extra])
            return every.select(**select) if select else every

        monkeypatch.setattr(md, "entry_points", fake)
        monkeypatch.setattr(oacfw.registry, "_default", None)

    yield install


@pytest.fixture
def clash_module(monkeypatch):
    """An importable module registering a second controller named 'baseline'."""
    mod = types.ModuleType("clash_mod")
    cls = type("OtherBaseline", (QPController,), {"name": "baseline"})
    mod.oacfw_register_controllers = oacfw.hookimpl(lambda register: register(cls))
    monkeypatch.setitem(__import__("sys").modules, "clash_mod", mod)
    return mod


def test_help_is_oacfws_own_and_lists_groups_keys_examples_exit_codes(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "powered by Hydra" not in out
    for part in ("A run:", "+controller=<name>", "plant=<name>", "kinematic (default)",
                 "flacco", "+experiment=<name>", "seed=0", "control_rate_hz=1000.0",
                 "examples:", "exit codes:", "--hydra-help"):
        assert part in out, part


def test_hydra_help_is_still_reachable(capsys):
    assert main(["--hydra-help"]) == 0
    assert "Hydra (" in capsys.readouterr().out


def test_version_names_oacfw_and_the_plugin_distributions(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"oacfw {oacfw.__version__}") and "No controller" not in out


@pytest.mark.parametrize("argv, expected", [
    (["+controller=flacco", "+scenario=drdo", "plant=pybullt"],
     "Did you mean 'pybullet'? Use plant=pybullet."),
    (["controller=flacco", "+scenario=drdo"], "add it with '+': +controller=flacco"),
    (["+controller=flacco", "+scenario=drdo", "+plant=pybullet"],
     "change it without '+': plant=pybullet"),
    (["-m", "+experiment=papr"], "Did you mean +experiment=paper?"),
    (["+controller=ding", "+scenario=drdo", "controller.d_r=0.3"],
     "controller.d_r=0.3, controller.d_0l=0.22, controller.d_0u=0.25, controller.d_a=0.3 are "
     "invalid together"),
])
def test_a_hint_names_the_override_that_works(capsys, tmp_path, argv, expected):
    assert main([*argv, f"hydra.run.dir={tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "{'" not in err  # never the whole parameter dict


def test_a_followed_hint_passes_the_checks():
    """plant=pybullet, what the hint says, gets past the syntax and name checks."""
    from oacfw.cli.overrides import check_overrides

    check_overrides(["+controller=flacco", "+scenario=drdo", "plant=pybullet"],
                    oacfw.registry.default_registry())


def test_plugins_help_and_subcommand_help(capsys):
    for argv in (["--help"], ["check", "--help"], ["show", "--help"]):
        with pytest.raises(SystemExit) as exc:
            plugins(argv)
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "exit codes" in out and "KEY=VALUE" in out


def test_plugins_show_gives_docs_bounds_units_and_the_override(capsys):
    assert plugins(["show", "flacco"]) == 0
    out = capsys.readouterr().out
    assert "choose with +controller=flacco" in out and "(> 0.0 and <= 5.0)" in out
    assert "[m/s]" in out and "distribution: oacfw" in out
    assert plugins(["show", "safety"]) == 0
    assert "min_clearance  [m]  higher  min" in capsys.readouterr().out


def test_plugins_show_and_list_give_factory_defaults_and_full_types(capsys):
    """A field with a ``default_factory`` shows the value it gets, not pydantic's
    ``PydanticUndefined``; tuples and Literals show their items, not only ``tuple``."""
    assert plugins(["show", "remote"]) == 0
    out = capsys.readouterr().out
    assert "PydanticUndefined" not in out and "params: dict[str, Any] = {}" in out
    assert plugins(["show", "drdo"]) == 0
    out = capsys.readouterr().out
    assert "obstacle_start: tuple[float, float, float] = (0.45, -0.5, 0.45)" in out
    assert "task_space: Literal['position', 'pose'] = 'position'" in out
    assert plugins(["list"]) == 0
    out = capsys.readouterr().out
    assert "PydanticUndefined" not in out and "params = {}" in out


def test_plugins_check_reports_and_sets_the_exit_code(capsys):
    assert plugins(["check", "srdo", "-p", "duration=2"]) == 0
    assert "scenario srdo: conforms" in capsys.readouterr().out
    assert plugins(["check", "flaco"]) == 2
    assert "Did you mean 'flacco'? Use oacfw-plugins check flacco." in capsys.readouterr().err


def test_plugins_check_fails_a_nonconforming_installed_plugin(installed, capsys, monkeypatch):
    mod = types.ModuleType("bad_scn")
    bad = type("Bad", (ProbeScenario,), {"name": "bad_scn", "__doc__": "x",
                                         "initial_configuration": lambda s, r: [0.0] * 6})
    mod.oacfw_register_scenarios = oacfw.hookimpl(lambda register: register(bad))
    monkeypatch.setitem(__import__("sys").modules, "bad_scn", mod)
    installed(_ep("bad_scn", "bad_scn", "oacfw.scenarios"))
    assert plugins(["check", "bad_scn"]) == 1
    assert "FAIL [shape] initial_configuration returned shape (6,)" in capsys.readouterr().out


def test_a_plugin_that_fails_to_import_is_reported_once_by_every_command(installed, capsys):
    installed(_ep("broken", "no_such_module_xyz", "oacfw.controllers", "broken-dist"))
    for call in (lambda: plugins([]), lambda: plugins(["show", "flacco"]),
                 lambda: main(["--help"])):
        assert call() == 0
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if "no_such_module_xyz" in ln]
        assert len(lines) == 1, err
        assert "broken = no_such_module_xyz" in lines[0] and "broken-dist 9.9" in lines[0]
        assert "failed to load and is skipped: ModuleNotFoundError" in lines[0]
        assert "Traceback" not in err and "UserWarning" not in err


def test_a_duplicate_name_is_reported_with_both_origins_never_a_traceback(
        installed, clash_module, capsys):
    installed(_ep("clash", "clash_mod", "oacfw.controllers", "clash-dist"))
    assert plugins(["list"]) == 2
    captured = capsys.readouterr()
    assert "controller flacco" in captured.out  # the rest is still listed
    err = captured.err
    assert err.count("Two controller plugins are named 'baseline'") == 1
    assert "clash-dist 9.9" in err and "oacfw 0.1.0" in err and "Traceback" not in err
    assert main(["+controller=baseline", "+scenario=srdo"]) == 2
    assert "Two controller plugins are named 'baseline'" in capsys.readouterr().err
