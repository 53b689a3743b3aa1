"""The console scripts (``oacfw.console``): every installed command goes through them, a
closed output pipe ends a command quietly with the shell's code, and each command imports
only its own module."""

from __future__ import annotations

import importlib.metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from oacfw import console
from oacfw.cli.help import main_help
from oacfw.registry import Registry

README = Path(console.__file__).resolve().parents[1] / "README.md"


def _scripts() -> dict[str, str]:
    eps = importlib.metadata.distribution("oacfw").entry_points
    return {ep.name: ep.value for ep in eps if ep.group == "console_scripts"}


def test_every_installed_command_is_a_console_function_that_loads():
    scripts = _scripts()
    assert {"oacfw", "oacfw-plugins", "oacfw-leaderboard", "oacfw-view"} <= set(scripts)
    for name, value in scripts.items():
        module, _, func = value.partition(":")
        assert module == "oacfw.console", (name, value)
        assert callable(getattr(console, func)), (name, value)


def _with_closed_stdout(code: str, unbuffered: bool = False) -> subprocess.CompletedProcess:
    """Run ``python -c code`` with stdout a pipe whose reader is already gone, stdout
    block-buffered (a user's default for a pipe) or not (``PYTHONUNBUFFERED``)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    r, w = os.pipe()
    os.close(r)  # (before the child starts: its first write finds no reader)
    try:
        return subprocess.run([sys.executable, "-c", code], stdout=w, stderr=subprocess.PIPE,
                              text=True, timeout=120, env=env)
    finally:
        os.close(w)


def _command(name: str, argv: list[str]) -> str:
    return f"import sys; sys.argv = ['x', *{argv!r}]; from oacfw.console import {name}; {name}()"


@pytest.mark.parametrize("command,argv", [("oacfw", ["--help"]), ("plugins", ["list"]),
                                          ("leaderboard", ["--help"])])
def test_a_reader_that_stopped_reading_ends_the_command_quietly_with_141(command, argv):
    proc = _with_closed_stdout(_command(command, argv))
    assert proc.returncode == console.BROKEN_PIPE == 141, proc.stderr
    assert proc.stderr == ""  # (no traceback, no "Exception ignored")


@pytest.mark.parametrize("command,argv", [("oacfw", ["--help"]), ("plugins", ["list"])])
def test_unbuffered_the_first_write_ends_the_command_as_quietly(command, argv):
    proc = _with_closed_stdout(_command(command, argv), unbuffered=True)
    assert proc.returncode == console.BROKEN_PIPE and proc.stderr == "", proc.stderr


def test_python_dash_m_oacfw_is_the_oacfw_command():
    proc = subprocess.run([sys.executable, "-m", "oacfw", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("oacfw "), proc.stderr


def test_importing_the_console_imports_no_command():
    code = ("import sys, oacfw.console; print(sorted(m for m in sys.modules if "
            "m.startswith(('oacfw.cli', 'oacfw.reporting', 'oacfw_plugins'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert proc.stdout.strip() == "['oacfw.cli', 'oacfw.cli.pipe']"


def test_the_help_and_the_docs_state_the_broken_pipe_code():
    assert f"  {console.BROKEN_PIPE}  the output's reader stopped reading" in main_help(
        Registry())
    readme = " ".join(README.read_text().split())
    assert f"with the shell's code for it, {console.BROKEN_PIPE} |" in readme  # design
    assert f"{console.BROKEN_PIPE} the output's reader stopped reading" in readme  # exits
    reliability = " ".join((README.parent / "docs" / "reliability.md").read_text().split())
    assert f"{console.BROKEN_PIPE} the output's reader stopped reading" in reliability
    assert reliability.count(f"exit {console.BROKEN_PIPE}") == 2  # (the matrix's rows)


@pytest.mark.parametrize("sweep", [False, True])
def test_a_run_or_sweep_whose_reader_went_away_finishes_silenced_and_exits_141(tmp_path,
                                                                               sweep):
    """The headline is printed after result.json is written; with no reader, the run (and
    every run of a sweep, and its leaderboard) is still complete, nothing is reported as an
    error, and the command exits 141."""
    out = tmp_path / "out"
    argv = (["-m", "+controller=baseline,flacco", f"hydra.sweep.dir={out}"] if sweep else
            ["+controller=baseline", f"hydra.run.dir={out}"])
    proc = _with_closed_stdout(_command("oacfw", [*argv, "+scenario=drdo",
                                                  "scenario.duration=0.05"]))
    assert proc.returncode == console.BROKEN_PIPE, proc.stderr
    assert "Traceback" not in proc.stderr and "Error executing job" not in proc.stderr
    results = sorted(out.rglob("result.json"))
    assert len(results) == (2 if sweep else 1)
    assert all(json.loads(r.read_text())["status"] == "completed" for r in results)
    assert (out / "leaderboard.md").is_file() == sweep

