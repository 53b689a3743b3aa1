"""Shared fixtures: the robot model is loaded once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oacfw.registry import default_registry
from oacfw.robot import RobotModel


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """A Panda model (Pinocchio); tests that move it should call ``robot.update`` first."""
    return RobotModel()


@pytest.fixture(scope="session")
def registry():
    """The process registry, loaded from the installed entry points."""
    return default_registry()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_q(robot: RobotModel, rng: np.random.Generator, margin: float = 0.05) -> np.ndarray:
    """A random configuration inside the joint limits (``margin`` [rad] from them)."""
    return rng.uniform(robot.q_lower + margin, robot.q_upper - margin)


@pytest.fixture(scope="session")
def paper_sweep(tmp_path_factory):
    """The paper run as the README documents it, ``oacfw -m +experiment=paper`` at full
    length (8 runs of 10 s, kinematic plant; figures off), made once per session.

    Returns the sweep directory.  About 15 s of CPU.
    """
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("paper") / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "oacfw", "-m", "+experiment=paper", f"hydra.sweep.dir={out}",
         "hydra.callbacks.leaderboard.figures=false"],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return out


TEMPLATE = Path(__file__).resolve().parent.parent / "examples" / "oacfw-plugin-template"


@pytest.fixture(scope="session")
def template_site(tmp_path_factory):
    """The template plugin package (examples/oacfw-plugin-template), pip-installed (built,
    with its dist-info and entry points) into a private site directory: put it on
    PYTHONPATH.  Built from a copy, so the source tree gets no build/ or .egg-info."""
    import shutil
    import subprocess
    import sys

    src = tmp_path_factory.mktemp("template") / "src"
    shutil.copytree(TEMPLATE, src, ignore=shutil.ignore_patterns(
        "build", "*.egg-info", "__pycache__", ".pytest_cache"))
    site = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(src)],
                   check=True, capture_output=True)
    return site
