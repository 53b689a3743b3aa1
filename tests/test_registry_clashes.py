"""Plugins that clash or register nothing, as real installed distributions (a dist-info
with METADATA and entry_points.txt beside the module, on sys.path): a metric value name
taken twice and a duplicate plugin name make only the clashing names unusable, naming both
distributions; a misspelled entry-point group or a hook without ``@oacfw.hookimpl`` is said
by ``oacfw-plugins list --verbose`` and by the unknown-name error."""

from __future__ import annotations

import textwrap

import pytest

import oacfw.registry
from oacfw.cli.app import main as oacfw_main
from oacfw.cli.plugins import main as plugins
from oacfw.errors import (DuplicatePluginError, PluginDefinitionError, UnknownPluginError,
                          ValueNameClashError)
from oacfw.registry import Registry
from oacfw.testing import check_plugin
from oacfw.run.runner import run

METRIC = '''
import numpy as np
import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec

class MyPath(Metric):
    """The EE path length, again."""
    name = "{name}"
    scalars = (ScalarSpec("path_length", "m", "lower", "mean", "EE path length"),
               ScalarSpec("{name}_extra", "m", "lower", "mean", "another value"))

    def compute(self, run):
        return MetricOutput({{"path_length": -1.0, "{name}_extra": 0.0}})

@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(MyPath)
'''

CONTROLLERS = '''
import oacfw
from oacfw.controller import QPController

class Impostor(QPController):
    """Another 'baseline'."""
    name = "baseline"

class Other(QPController):
    """A controller of the same distribution with a name of its own."""
    name = "{name}"

@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(Impostor)
    register(Other)
'''

UNMARKED = '''
from oacfw.controller import QPController

class Forgotten(QPController):
    """Registered by a hook pluggy never sees."""
    name = "{name}"

def oacfw_register_controllers(register):  # no @oacfw.hookimpl
    register(Forgotten)
'''

MISNAMED_HOOK = '''
import oacfw
from oacfw.controller import QPController

class Singular(QPController):
    """Registered by a hook oacfw never calls."""
    name = "{name}"

@oacfw.hookimpl
def oacfw_register_controller(register):  # singular: not an oacfw hook
    register(Singular)
'''


@pytest.fixture
def install(tmp_path, monkeypatch):
    """``install(dist, group, module_source, name)``: an installed distribution ``dist``
    1.0 declaring ``name = <module>`` in ``group``; the process registry is rebuilt."""
    site = tmp_path / "site"
    site.mkdir()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(oacfw.registry, "_default", None)

    def install(dist: str, group: str, source: str, name: str) -> str:
        module = f"{dist.replace('-', '_')}_{tmp_path.name}"  # unique per test
        (site / f"{module}.py").write_text(textwrap.dedent(source.format(name=name)))
        info = site / f"{dist.replace('-', '_')}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text(f"[{group}]\n{name} = {module}\n")
        monkeypatch.delitem(__import__("sys").modules, module, raising=False)
        monkeypatch.setattr(oacfw.registry, "_default", None)
        return module

    return install


def test_a_metric_value_name_taken_twice_is_an_error_naming_both_plugins(install, capsys):
    install("path-again", "oacfw.metrics", METRIC, "my_path")
    reg = oacfw.registry.default_registry()
    for name in ("my_path", "safety"):  # the built-in that has path_length too
        with pytest.raises(ValueNameClashError) as exc:
            reg.get("metric", name)
        msg = str(exc.value)
        assert "value 'path_length'" in msg and "metric safety" in msg and "metric my_path" in msg
        assert "path-again 1.0" in msg and "oacfw 0.1.0" in msg
    assert "jerk" in reg.names("metric") and not {"my_path", "safety"} & set(reg.names("metric"))
    assert plugins(["check", "my_path"]) == 2
    assert "Two metric plugins produce the value 'path_length'" in capsys.readouterr().err
    assert plugins(["list"]) == 2
    out = capsys.readouterr().out
    assert "metric     my_path      UNUSABLE" in out and "metric     jerk" in out


def test_a_run_keeps_every_other_metric_when_two_clash_and_refuses_a_clashing_one(
        install, tmp_path):
    install("path-again", "oacfw.metrics", METRIC, "my_path")
    spec = {"controller": {"name": "baseline"},
            "scenario": {"name": "srdo", "params": {"duration": 0.05}}}
    result = run(spec, tmp_path / "run")
    assert result.status == "completed"
    assert "path_length" not in result.metrics and "jerk_peak" in result.metrics
    with pytest.raises(ValueNameClashError, match="metric safety"):
        run({**spec, "metrics": ["my_path"]}, tmp_path / "run2")


def test_registering_a_metric_whose_value_name_is_taken_raises():
    from oacfw_plugins.metrics.safety import Safety
    from oacfw.metric import Metric, MetricOutput, ScalarSpec

    reg = Registry()
    reg.register("metric", Safety)
    other = type("Again", (Metric,), {"name": "again", "compute": lambda s, r: MetricOutput({}),
                                     "scalars": (ScalarSpec("path_length", "m", "lower"),)})
    with pytest.raises(ValueNameClashError, match="value 'path_length': metric safety"):
        reg.register("metric", other)


def test_a_duplicate_name_blocks_only_that_name_and_names_both_distributions(
        install, capsys, tmp_path):
    install("impostor-pkg", "oacfw.controllers", CONTROLLERS, "impostor_other")
    reg = oacfw.registry.default_registry()
    with pytest.raises(DuplicatePluginError) as exc:
        reg.get("controller", "baseline")
    assert "oacfw 0.1.0" in str(exc.value) and "impostor-pkg 1.0" in str(exc.value)
    assert reg.get("controller", "impostor_other").distribution == "impostor-pkg"
    assert reg.get("controller", "flacco").distribution == "oacfw"
    assert plugins(["check", "flacco"]) == 0
    captured = capsys.readouterr()
    assert "controller flacco: conforms" in captured.out
    assert captured.err.count("Two controller plugins are named 'baseline'") == 1
    assert plugins(["show", "baseline"]) == 2
    assert "impostor-pkg 1.0" in capsys.readouterr().err
    scenario = {"name": "srdo", "params": {"duration": 0.05}}
    assert run({"controller": {"name": "flacco"}, "scenario": scenario},
               tmp_path / "r").status == "completed"
    assert oacfw_main(["+controller=baseline", "+scenario=srdo", "scenario.duration=0.05",
                       f"hydra.run.dir={tmp_path / 'cli'}"]) == 2
    assert "Two controller plugins are named 'baseline'" in capsys.readouterr().err


def test_a_misspelled_entry_point_group_is_named_with_the_right_one(install, capsys):
    module = install("typo-pkg", "oacfw.controller", CONTROLLERS, "typo_ctrl")
    assert plugins(["list", "--verbose"]) == 0
    captured = capsys.readouterr()
    line = next(ln for ln in captured.out.splitlines() if "typo_ctrl" in ln)
    assert f"oacfw.controller: typo_ctrl = {module}, typo-pkg 1.0 -> NOTHING" in line
    assert "did you mean 'oacfw.controllers'?" in line
    assert "typo-pkg 1.0" in captured.err  # warned about by every command
    with pytest.raises(UnknownPluginError) as exc:
        oacfw.registry.default_registry().get("controller", "typo_ctrl")
    assert "group 'oacfw.controller' is not one oacfw reads" in str(exc.value)
    assert module not in __import__("sys").modules  # never imported


@pytest.mark.parametrize("source, why", [
    (UNMARKED, "it defines oacfw_register_controllers without the @oacfw.hookimpl decorator"),
    (MISNAMED_HOOK, "oacfw_register_controller (did you mean oacfw_register_controllers?) "
                    "is not an oacfw hook"),
])
def test_a_module_that_registers_nothing_says_why(install, capsys, source, why):
    install("quiet-pkg", "oacfw.controllers", source, "quiet_ctrl")
    assert plugins(["list", "-v"]) == 0
    captured = capsys.readouterr()
    line = next(ln for ln in captured.out.splitlines() if "quiet_ctrl" in ln)
    assert "quiet-pkg 1.0 -> NOTHING" in line and why in line
    assert why in captured.err
    with pytest.raises(UnknownPluginError) as exc:
        oacfw.registry.default_registry().get("controller", "quiet_ctrl")
    assert "registered nothing" in str(exc.value) and why in str(exc.value)
    assert oacfw_main(["+controller=quiet_ctrl", "+scenario=srdo"]) == 2
    assert why in capsys.readouterr().err


BAD_DEFAULT = '''
from pydantic import Field

import oacfw
from oacfw.controller import QPController

class BadDefault(QPController):
    """A gain whose default breaks its own bound."""
    name = "{name}"

    class Params(QPController.Params):
        gain: float = Field(-1.0, gt=0.0, description="a gain [1/s]")

@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(BadDefault)
'''


def test_a_default_outside_its_bounds_refuses_that_plugin_only(install, capsys, tmp_path):
    install("bad-default", "oacfw.controllers", BAD_DEFAULT, "bad_default")
    why = "controller bad_default: Params() without arguments fails"
    assert plugins(["list"]) == 0  # listing validates no defaults
    assert "bad_default" in capsys.readouterr().out
    assert oacfw_main(["+controller=flacco", "+scenario=srdo", "scenario.duration=0.05",
                       f"hydra.run.dir={tmp_path / 'ok'}"]) == 0  # the others work
    err = capsys.readouterr().err
    assert err.count(why) == 1 and "skipped" in err  # said once, as a warning
    assert oacfw_main(["+controller=bad_default", "+scenario=srdo",
                       f"hydra.run.dir={tmp_path / 'bad'}"]) == 2
    err = capsys.readouterr().err
    assert why in err and "gain" in err and "greater than 0" in err
    assert not (tmp_path / "bad").exists()
    assert plugins(["show", "bad_default"]) == 2
    assert why in capsys.readouterr().err
    assert plugins(["check", "bad_default"]) == 1  # the conformance check's own finding
    out = capsys.readouterr().out
    assert "Params() without arguments fails" in out and "greater than 0" in out
    report = check_plugin("bad_default", "controller", raise_on_failure=False)[0]
    assert not report.conforms


BAD_METRIC = '''
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams

class BadWindow(Metric):
    """A window whose default breaks its own bound."""
    name = "{name}"
    scalars = (ScalarSpec("{name}_value", "m", "lower", "mean", "a value"),)

    class Params(PluginParams):
        window: float = Field(0.0, gt=0.0, description="a window [s]")

    def compute(self, run):
        return MetricOutput({{"{name}_value": 1.0}})

@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(BadWindow)
'''


def test_a_metric_whose_default_fails_is_that_metric_error_and_the_others_are_computed(
        install, tmp_path):
    install("bad-metric", "oacfw.metrics", BAD_METRIC, "bad_window")
    spec = {"controller": {"name": "baseline"},
            "scenario": {"name": "srdo", "params": {"duration": 0.05}}}
    result = run(spec, tmp_path / "run")  # every installed metric
    assert result.status == "completed" and result.metrics["jerk_peak"] is not None
    why = result.metric_errors["bad_window"]
    assert "Params() without arguments fails" in why and "window=0.0" in why
    assert result.metrics["bad_window_value"] is None
    with pytest.raises(PluginDefinitionError, match="metric bad_window"):  # chosen: refused
        run({**spec, "metrics": ["bad_window"]}, tmp_path / "run2")
    assert not (tmp_path / "run2").exists()
