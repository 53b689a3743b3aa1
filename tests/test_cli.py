"""The ``oacfw`` command: runs, sweeps and its error messages (as a user sees them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml
from fresh import run_fresh


def oacfw(*args, cwd=None):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "oacfw", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def test_single_run_writes_a_run_directory(tmp_path):
    proc = oacfw("+controller=baseline", "+scenario=srdo", "scenario.duration=0.2",
                 f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr
    assert "baseline on srdo (kinematic): completed" in proc.stdout
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "completed" and result["n_steps"] == 200
    assert (tmp_path / "trace.npz").is_file()
    cfg = yaml.safe_load((tmp_path / ".hydra" / "config.yaml").read_text())
    assert cfg["controller"]["name"] == "baseline" and cfg["scenario"]["duration"] == 0.2


def test_multirun_sweeps_scenarios_with_the_basic_launcher(tmp_path):
    proc = oacfw("-m", "+controller=baseline", "+scenario=srdo,drdo", "scenario.duration=0.05",
                 "hydra/launcher=basic", f"hydra.sweep.dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr
    runs = sorted(p.parent.name for p in tmp_path.glob("*/result.json"))
    assert runs == ["0_baseline_srdo_kinematic_s0", "1_baseline_drdo_kinematic_s0"]


def test_unknown_controller_lists_known_ones_and_suggests(tmp_path):
    proc = oacfw("+controller=basline", "+scenario=drdo", f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "Unknown controller 'basline'" in err and "Did you mean 'baseline'?" in err
    assert "Known controllers:" in err and "baseline" in err
    assert "Traceback" not in err and len(err.splitlines()) == 1  # one paragraph


def test_missing_scenario_is_explained():
    proc = oacfw("+controller=baseline")
    assert proc.returncode == 2 and "No scenario chosen" in proc.stderr and "drdo" in proc.stderr


@pytest.mark.parametrize("override, expected", [
    ("controller.mu=-1", ["controller.mu=-1", "greater than or equal to 0"]),
    ("controller.lambda0=fast", ["controller.lambda0='fast'", "valid number"]),
    ("scenario.obstacle_speeed=1", ["scenario.obstacle_speeed=1", "did you mean 'obstacle_speed'"]),
])
def test_bad_parameters_name_field_value_and_allowed(tmp_path, override, expected):
    proc = oacfw("+controller=baseline", "+scenario=drdo", override, f"hydra.run.dir={tmp_path}")
    assert proc.returncode == 2
    for part in expected:
        assert part in proc.stderr
    assert "Traceback" not in proc.stderr
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["status"] == "invalid" and result["error"]["phase"] == "config"


def test_plugins_command_lists_every_plugin_with_origin_and_parameters(capsys):
    from oacfw.cli.app import plugins_main

    assert plugins_main([]) == 0
    out = capsys.readouterr().out
    assert "controller baseline" in out and "(from oacfw " in out
    assert "scenario   drdo" in out and "circle_radius = 0.25" in out


def test_a_run_loads_every_library_the_start_up_benchmark_imports_as_its_bound(tmp_path):
    """docs/speed.md bounds a single run's fixed cost by importing ``RUN_LIBRARIES`` alone
    (benchmarks/test_bench_cli.py): each of them is loaded by any run."""
    from oacfw.reporting.speed_blocks import RUN_LIBRARIES

    out = run_fresh("import contextlib, io\n"
                    "from oacfw.cli.app import main\n"
                    "with contextlib.redirect_stdout(io.StringIO()):\n"
                    "    code = main(['+controller=baseline', '+scenario=srdo', "
                    f"'scenario.duration=0.05', 'hydra.run.dir={tmp_path}'])\n"
                    f"print(code, *[bool(loaded(m)) for m in {RUN_LIBRARIES!r}])\n")
    code, *seen = out.split()
    assert code == "0", out
    assert dict(zip(RUN_LIBRARIES, seen)) == {m: "True" for m in RUN_LIBRARIES}


@pytest.mark.parametrize("argv", [["oacfw", "--help"], ["oacfw-plugins", "list"]])
def test_the_help_and_the_plugin_list_import_no_pinocchio_hydra_or_scipy(argv):
    """The tools answer without the heavy libraries a run needs (docs/speed.md's start-up
    section): the registry and every plugin's parameter model, but no Pinocchio, coal,
    Hydra, OmegaConf or SciPy loaded (``oacfw._lazy`` may have put Pinocchio's and coal's
    module objects in ``sys.modules``, to be loaded at their first use: not loaded)."""
    entry = "main(argv[1:])" if argv[0] == "oacfw" else "plugins_main(argv[1:])"
    out = run_fresh("import contextlib, io\n"
                    "from oacfw.cli.app import main, plugins_main\n"
                    f"argv = {argv!r}\n"
                    "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
                    f"    code = {entry}\n"
                    "print(code, len(out.getvalue()), "
                    "loaded('pinocchio', 'coal', 'hydra', 'omegaconf', 'scipy'))\n")
    code, n_chars, heavy = out.split(" ", 2)
    assert code == "0" and int(n_chars) > 200, out  # it answered
    assert heavy.strip() == "[]", heavy
