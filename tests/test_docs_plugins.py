"""docs/plugins.md and the README's plugin example run as written, and their controllers
conform."""

from __future__ import annotations

import re
from pathlib import Path

from oacfw.testing import check_controller

DOC = Path(__file__).resolve().parent.parent / "docs" / "plugins.md"


def _block(marker: str) -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    (found,) = [b for b in blocks if marker in b]
    return found


def test_the_guides_controller_and_notebook_example_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(_block("class MyParams"), ns)
    exec(_block("class MyOAC(QPController)"), ns)
    check_controller(ns["MyOAC"], timing=False)
    exec(_block("registry = Registry()").replace('"duration": 2.0', '"duration": 0.5'), ns)
    assert (tmp_path / "nb_runs" / "my_oac" / "result.json").is_file()
    assert ns["data"].trace.q.shape == (500, 7) and len(ns["runs"]) == 2


def test_the_readmes_plugin_example_conforms():
    text = (DOC.parent.parent / "README.md").read_text().split("## Writing a plugin")[1]
    ns: dict = {}
    exec(re.search(r"```python\n(.*?)```", text, re.S).group(1), ns)
    report = check_controller(ns["MyOAC"], timing=False)
    assert report.conforms and ns["MyOAC"].name == "my_oac"


def _signature(cls) -> str:
    """``Name(field, field=default, ...)`` of a dataclass as the guide writes it."""
    import dataclasses
    import enum

    out = []
    for f in (f for f in dataclasses.fields(cls) if f.init):
        d = f.default
        if d is not dataclasses.MISSING:
            out.append(f"{f.name}={type(d).__name__}.{d.name}" if isinstance(d, enum.Enum)
                       else f"{f.name}={d!r}")
        else:
            out.append(f"{f.name}=..." if f.default_factory is not dataclasses.MISSING
                       else f.name)
    return f"`{cls.__name__}({', '.join(out)})`"


def test_the_guide_gives_each_data_types_constructor_order_and_defaults():
    from oacfw.metric import MetricOutput, ScalarSpec
    from oacfw.types import ControlOutput, Diagnostics, Obstacles, RobotState, TaskReference

    text = DOC.read_text()
    for cls in (RobotState, Obstacles, TaskReference, ControlOutput, Diagnostics,
                MetricOutput, ScalarSpec):
        assert _signature(cls) in text, _signature(cls)


def test_the_guides_start_pose_puts_the_ee_on_the_start(robot):
    from oacfw.robot import Q_READY

    ns: dict = {}
    exec(_block("robot.inverse_kinematics(self.start"), ns)
    robot.update(Q_READY)
    scenario = type("S", (), {"start": robot.ee_position() + [0.05, -0.1, -0.05]})()
    q = ns["initial_configuration"](scenario, robot)
    robot.update(q)
    assert q.shape == (7,) and (robot.q_lower <= q).all() and (q <= robot.q_upper).all()
    assert abs(robot.ee_position() - scenario.start).max() < 1e-6
    assert (scenario.rotation == robot.ee_rotation()).all()
