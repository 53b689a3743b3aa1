"""Plugin discovery, registration rules and lookup errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types

import pydantic
import pytest

import oacfw
from oacfw.controller import QPController
from oacfw.errors import DuplicatePluginError, PluginDefinitionError, UnknownPluginError
from oacfw.registry import Registry


def test_builtins_are_discovered_through_entry_points(registry):
    for kind, name in [("controller", "baseline"), ("scenario", "srdo"), ("scenario", "drdo"),
                       ("plant", "kinematic"), ("metric", "safety")]:
        spec = registry.get(kind, name)
        assert spec.distribution == "oacfw" and spec.version == oacfw.__version__


def test_unknown_name_lists_known_ones_and_suggests_the_nearest(registry):
    with pytest.raises(UnknownPluginError) as exc:
        registry.get("controller", "baselin")
    err = exc.value
    assert err.suggestions[0] == "baseline" and "baseline" in err.known
    assert "Did you mean 'baseline'?" in str(err) and "Known controllers:" in str(err)


def _module(name, **hooks):
    mod = types.ModuleType(name)
    for k, v in hooks.items():
        setattr(mod, k, oacfw.hookimpl(v))
    return mod


def _controller(name):
    return type(f"C_{name}", (QPController,), {"name": name})


def test_duplicate_names_are_rejected_with_both_origins():
    reg = Registry()
    reg.add_module(_module("a", oacfw_register_controllers=lambda register: register(_controller("x"))))
    with pytest.raises(DuplicatePluginError, match="Two controller plugins are named 'x'"):
        reg.add_module(_module("b", oacfw_register_controllers=lambda register: register(_controller("x"))))


@pytest.mark.parametrize("cls, match", [
    (type("NoName", (QPController,), {}), "needs a class attribute `name`"),
    (type("BadName", (QPController,), {"name": "Bad-Name"}), "needs a class attribute `name`"),
    (int, "is not a subclass"),
])
def test_malformed_plugins_are_rejected(cls, match):
    with pytest.raises(PluginDefinitionError, match=match):
        Registry().register("controller", cls)


def _with_params(name, **fields):
    params = type("Params", (QPController.Params,), {
        "__annotations__": {k: float for k in fields}, **fields})
    return type(f"C_{name}", (QPController,), {"name": name, "Params": params})


def test_a_parameter_without_default_is_rejected_at_registration():
    with pytest.raises(PluginDefinitionError,
                       match="controller nodefault: Params\\(\\) without arguments fails: "
                             "no default for gain"):
        Registry().register("controller", _with_params("nodefault", gain=pydantic.Field(gt=0)))


def test_a_default_that_fails_its_own_bounds_is_refused_when_the_plugin_is_looked_up():
    reg = Registry()
    reg.register("controller", _with_params("badbound", gain=pydantic.Field(-1.0, gt=0)))
    assert reg.names("controller") == ["badbound"]  # listed: nothing validated to list it
    for _ in range(2):  # refused each time, not only the first
        with pytest.raises(PluginDefinitionError,
                           match="(?s)controller badbound: Params\\(\\) without arguments "
                                 "fails: .*gain.*greater than 0"):
            reg.get("controller", "badbound")


def test_listing_the_installed_plugins_builds_no_parameter_validator():
    from tests.fresh import run_fresh

    built = run_fresh(
        "from oacfw.registry import default_registry\n"
        "reg = default_registry()\n"
        "print(sum(s.cls.Params.__pydantic_complete__ for s in reg), len(list(reg)))")
    complete, total = map(int, built.split())
    assert total >= 20 and complete == 0


def test_a_broken_entry_point_is_reported_not_fatal(monkeypatch):
    import importlib.metadata as md

    good = md.EntryPoint("tiny", "oacfw_plugins.controllers.baseline", "oacfw.controllers")
    bad = md.EntryPoint("broken", "no_such_module_xyz", "oacfw.controllers")

    def fake(**select):
        every = md.EntryPoints([good, bad])
        return every.select(**select) if select else every

    monkeypatch.setattr(md, "entry_points", fake)
    reg = Registry()
    with pytest.warns(UserWarning, match="broken = no_such_module_xyz"):
        reg.load_entry_points()
    assert reg.names("controller") == ["baseline"]
    with pytest.raises(UnknownPluginError, match="failed to load.*no_such_module_xyz"):
        reg.get("controller", "broken")


def _python(site, code, **kw):
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-W", "ignore", "-c", code], env=env,
                          capture_output=True, text=True, **kw)


def test_installed_third_party_plugin_is_discovered_and_runs(template_site, tmp_path):
    out = tmp_path / "run"
    code = (
        "import json, sys\n"
        "from oacfw.registry import default_registry\n"
        "from oacfw.runner import run\n"
        "spec = default_registry().get('controller', 'template_damper')\n"
        f"r = run({{'controller': {{'name': 'template_damper', 'params': {{'gain': 0.25}}}},"
        f" 'scenario': {{'name': 'srdo', 'params': {{'duration': 0.05}}}}}}, {str(out)!r})\n"
        "print(json.dumps([spec.distribution, spec.version, r.status, r.controller.params]))\n"
    )
    proc = _python(template_site, code)
    assert proc.returncode == 0, proc.stderr
    dist, version, status, params = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (dist, version, status) == ("oacfw-plugin-template", "0.1.0", "completed")
    assert params["gain"] == 0.25
    assert (out / "result.json").is_file()


def test_installed_plugin_is_addressable_from_the_cli_without_yaml(template_site, tmp_path):
    code = ("import sys; from oacfw.cli.app import main; sys.exit(main(sys.argv[1:]))")
    env_args = ["+controller=template_damper", "+scenario=srdo", "scenario.duration=0.02",
                "controller.gain=9.0", f"hydra.run.dir={tmp_path}"]
    env = {**os.environ, "PYTHONPATH": str(template_site)}
    proc = subprocess.run([sys.executable, "-W", "ignore", "-c", code, *env_args], env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "controller.gain=9.0 is invalid" in proc.stderr and "<= 5.0" in proc.stderr
