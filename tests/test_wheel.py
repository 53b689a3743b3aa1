"""The wheel: built without setuptools warnings from a copy of the source tree, holding the
paper config and oacfw.testing, and working from a fresh venv outside the source tree.

The fresh venv (no system site packages) gets the wheel installed by pip; its dependencies
are not downloaded again: one ``.pth`` file appends this test venv's site-packages (where
``pip install -e ".[test]"`` put them) *after* the venv's own, with the start-up hooks of
its ``.pth`` files (cmeel's, which puts pinocchio on the path) except the editable oacfw
finder's, so the source tree stays invisible; the test checks that oacfw and oacfw_plugins are imported from
the wheel, that nothing comes from the source tree, and that the wheel's requirements are
satisfied there.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
WARNINGS = ("SetuptoolsDeprecationWarning", "_Warning", "is absent from the `packages`",
            "deprecated", "SetuptoolsWarning")


def _sources(dest: Path) -> Path:
    """The committed source files (or, outside git, the tree minus build products)."""
    try:
        files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True,
                               capture_output=True, text=True).stdout.split("\0")
    except (OSError, subprocess.CalledProcessError):
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(
            ".venv", "build", "dist", "*.egg-info", "outputs", "multirun", "paper", ".git"))
        return dest
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)
    return dest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    src = _sources(tmp_path_factory.mktemp("src") / "oacfw")
    dist = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-v", "--no-deps",
                           "--no-build-isolation", "-w", str(dist), str(src)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    (whl,) = dist.glob("oacfw-*.whl")
    return whl, proc.stdout + proc.stderr


def test_the_wheel_builds_without_warnings_and_ships_configs_and_testing(wheel):
    whl, log = wheel
    bad = [ln.strip() for ln in log.splitlines() if any(w in ln for w in WARNINGS)]
    assert not bad, bad
    names = set(zipfile.ZipFile(whl).namelist())
    for f in ("oacfw/conf/config.yaml", "oacfw/conf/experiment/paper.yaml",
              "oacfw/testing/__init__.py", "oacfw/testing/controllers.py",
              "oacfw/cli/plugins.py", "oacfw_plugins/controllers/flacco.py",
              "oacfw/docs/plugins.md", "oacfw/docs/sweeps.md",
              # the web replay's page script and the vendored viewer with its licences
              "oacfw/reporting/assets/replay.js", "oacfw/reporting/assets/meshcat/main.min.js",
              "oacfw/reporting/assets/meshcat/LICENSE",
              "oacfw/reporting/assets/meshcat/main.min.js.THIRD_PARTY_LICENSES.json"):
        assert f in names, f
    meta = zipfile.ZipFile(whl).read(next(n for n in names if n.endswith("METADATA"))).decode()
    assert "License-Expression: BSD-3-Clause" in meta


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """The wheel pip-installed into a fresh venv: ``(venv, site, work, run)``, ``run(*args)``
    running a command in ``work``, a directory outside the source tree."""
    whl, _ = wheel
    tmp_path = tmp_path_factory.mktemp("installed")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "--no-deps", "--no-index", str(whl)], check=True, capture_output=True)
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    deps = Path(sysconfig.get_paths()["purelib"])
    hooks = [f.read_text() for f in sorted(deps.glob("*.pth"))  # e.g. cmeel's (pinocchio)
             if not f.name.startswith("__editable__")]             # never the editable oacfw
    Path(site, "00_test_venv_deps.pth").write_text("\n".join([str(deps), *hooks]) + "\n")
    work = tmp_path / "work"  # outside the source tree
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PYTHONWARNINGS"] = "ignore"

    def run(*args):
        return subprocess.run([str(a) for a in args], cwd=work, env=env, capture_output=True,
                              text=True, timeout=600)

    return venv, site, work, run


def test_what_the_help_points_to_exists_in_the_installed_wheel(installed):
    """``oacfw --help`` and ``oacfw-plugins --help`` name the installed guides (each a file
    in the venv, with the title the help gives) and pydoc pages that work there."""
    venv, site, _, run = installed
    out = run(venv / "bin" / "oacfw", "--help")
    assert out.returncode == 0, out.stderr
    paths = [ln.split()[0] for ln in out.stdout.split("docs (installed", 1)[1].splitlines()
             if ln.strip().startswith("/")]
    assert any(p.endswith("/plugins.md") for p in paths) and len(paths) >= 5
    for p in paths:
        assert p.startswith(site) and Path(p).is_file(), p
    conf = out.stdout.split("top-level keys (", 1)[1].split("):", 1)[0]
    assert conf.startswith(site) and Path(conf).is_file()
    plugins = run(venv / "bin" / "oacfw-plugins", "--help")
    guide = plugins.stdout.split("Writing a plugin (installed with oacfw):", 1)[1].split()[0]
    assert guide.startswith(site) and Path(guide).is_file(), guide
    assert "## Testing with oacfw.testing" in Path(guide).read_text()
    for module, part in (("oacfw.trace", "obs_pos"), ("oacfw.testing", "check_controller")):
        page = run(venv / "bin" / "python", "-m", "pydoc", module)
        assert page.returncode == 0 and part in page.stdout, module


def test_a_fresh_venv_runs_the_paper_experiment_and_checks_flacco(installed):
    venv, site, work, run = installed
    py = venv / "bin" / "python"
    where = run(py, "-c", "import importlib.metadata as md, sys, oacfw, oacfw_plugins\n"
                "from packaging.requirements import Requirement\n"
                "print(oacfw.__file__); print(oacfw_plugins.__file__)\n"
                "for r in map(Requirement, md.requires('oacfw')):\n"
                "    if r.marker is None:\n"
                "        assert r.specifier.contains(md.version(r.name), prereleases=True), r\n"
                f"assert not any(p.startswith({str(ROOT)!r} + '/oacfw') for p in sys.path)\n")
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert line.startswith(site), line
    sweep = work / "paper"
    proc = run(venv / "bin" / "oacfw", "-m", "+experiment=paper", "scenario.duration=1",
               f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert (sweep / "leaderboard.md").is_file() and len(list(sweep.glob("*/result.json"))) == 8
    assert list((sweep / "figures").glob("fig6_*.png"))
    check = run(venv / "bin" / "oacfw-plugins", "check", "flacco")
    assert check.returncode == 0, check.stdout + check.stderr
    assert "controller flacco: conforms" in check.stdout
