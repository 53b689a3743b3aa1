"""The package layers: the core never imports reporting, and reporting has no import cycle."""

import ast
from pathlib import Path

import oacfw

ROOT = Path(oacfw.__file__).parent


def _imports(path: Path) -> set[str]:
    """Every ``oacfw...`` module a file imports (top level or inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.startswith("oacfw")}


def test_no_core_module_imports_reporting():
    offenders = {p.name: sorted(m for m in _imports(p) if m.startswith("oacfw.reporting"))
                 for p in ROOT.glob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_reporting_modules_import_each_other_without_a_cycle():
    mods = {f"oacfw.reporting.{p.stem}": p for p in (ROOT / "reporting").glob("*.py")
            if p.stem != "__init__"}
    graph = {m: {i for i in _imports(p) if i in mods} for m, p in mods.items()}
    seen, stack = set(), []

    def visit(m):
        assert m not in stack, f"import cycle: {' -> '.join(stack + [m])}"
        if m in seen:
            return
        stack.append(m)
        for n in graph[m]:
            visit(n)
        stack.pop()
        seen.add(m)

    for m in graph:
        visit(m)
    # loading runs is the bottom layer: runs.py over its results index, which imports
    # nothing of reporting
    assert graph["oacfw.reporting.runs"] <= {"oacfw.reporting.index"}
    assert graph["oacfw.reporting.index"] == set()
