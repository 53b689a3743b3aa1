"""README's design section names the tree as it is: every module of every layer, and every
built-in plugin registered through the entry points."""

import importlib.metadata
import re
from pathlib import Path

import oacfw

ROOT = Path(oacfw.__file__).parent
README = ROOT.parent / "README.md"


def design_rows() -> dict[str, set[str]]:
    """Layer folder -> module names listed in its rows of the design table."""
    text = README.read_text().split("## Design", 1)[1].split("Choices worth knowing", 1)[0]
    rows, folder = {}, None
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[1].startswith("`"):
            continue
        found = re.search(r"\(`(oacfw/[\w/]*)`\)", cells[0])
        folder = found.group(1).rstrip("/") if found else folder
        rows.setdefault(folder, set()).update(re.findall(r"`(\w+)`", cells[1]))
    return rows


def test_the_design_table_names_every_module_of_every_layer_and_no_other():
    rows = design_rows()
    tree = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent)
        if path.name in {"__init__.py", "__main__.py"} or path.stem.startswith("_"):
            continue
        tree.setdefault(str(rel.parent), set()).add(path.stem)
    assert rows == tree


def test_the_design_section_names_every_built_in_plugin():
    text = README.read_text().split("## Design", 1)[1].split("Choices worth knowing", 1)[0]
    from oacfw.registry import default_registry

    registry = default_registry()
    for kind in ("controller", "scenario", "plant"):
        for name in registry.names(kind):
            if registry.get(kind, name).distribution == "oacfw":
                assert f"`{name}`" in text, (kind, name)
    groups = {ep.group for ep in importlib.metadata.distribution("oacfw").entry_points
              if ep.value.startswith("oacfw_plugins.") and ep.group != "console_scripts"}
    assert groups == {"oacfw.controllers", "oacfw.scenarios", "oacfw.plants", "oacfw.metrics"}
