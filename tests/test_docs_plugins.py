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
