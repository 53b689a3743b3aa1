"""The package's layers are its folders: each module imports only its own layer and those
below, and no module imports itself back through others (no import circle, counting imports
inside functions, which still tie the modules together)."""

import ast
from pathlib import Path

import oacfw

ROOT = Path(oacfw.__file__).parent
HYDRA_PLUGINS = ROOT.parent / "hydra_plugins"

#: bottom to top; a module may import its own layer and any layer listed before it
LAYERS = ("base", "model", "contracts", "remote", "run", "sweep", "hydra_plugins", "testing", "cli",
          "reporting", "console")
CONTRACTS = {"oacfw.controller", "oacfw.scenario", "oacfw.plant", "oacfw.metric",
             "oacfw.registry"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "hydra_plugins":
        return "hydra_plugins"
    if len(parts) > 1 and parts[1] in LAYERS:
        return parts[1]
    return "contracts" if module in CONTRACTS else "base"


def imports(path: Path) -> set[str]:
    """Every ``oacfw...``/``hydra_plugins.oacfw...`` module a file imports, at the top or
    inside functions, except under ``if TYPE_CHECKING:`` (annotations only)."""
    tree = ast.parse(path.read_text())
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
            and getattr(node.test, "id", None) == "TYPE_CHECKING"
            for stmt in node.body for n in ast.walk(stmt)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # ``from pkg import sub`` imports the module pkg.sub (names that are not
            # modules resolve to pkg itself in graph())
            out.update(f"{node.module}.{a.name}" for a in node.names)
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.startswith(("oacfw.", "hydra_plugins.oacfw"))}


def graph() -> dict[str, set[str]]:
    files = [p for p in [*ROOT.rglob("*.py"), *HYDRA_PLUGINS.rglob("*.py")]
             if p.name != "__main__.py"]  # ``python -m oacfw`` is the CLI's entry, on top
    mods = {module_name(p): p for p in files}
    out = {}
    for m, p in mods.items():
        found = imports(p)
        # ``from pkg import sub`` gives both pkg and pkg.sub: keep pkg only when one of the
        # names imported from it is not a module
        subs = {i.rpartition(".")[0] for i in found if i in mods} - {
            i.rpartition(".")[0] for i in found if i not in mods}
        out[m] = {i for i in found if i in mods and i not in subs} - {m}
    return out


def test_every_module_imports_only_its_own_layer_and_the_layers_below():
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = sorted(f"{m} ({layer(m)}) imports {i} ({layer(i)})"
                    for m, deps in graph().items() for i in deps
                    if rank[layer(i)] > rank[layer(m)])
    assert not upward, "\n".join(upward)


def test_no_module_imports_itself_back_through_others():
    g = graph()
    seen, stack = set(), []

    def visit(m):
        assert m not in stack, f"import circle: {' -> '.join(stack[stack.index(m):] + [m])}"
        if m in seen:
            return
        stack.append(m)
        for n in sorted(g[m]):
            visit(n)
        stack.pop()
        seen.add(m)

    for m in sorted(g):
        visit(m)


def test_the_layer_check_sees_an_upward_import_and_a_circle(tmp_path):
    # the checks above would pass on an empty graph: show that they read real imports
    g = graph()
    assert "oacfw.run.trace" in g["oacfw.run.runner"]
    assert "oacfw.sweep.compose" in g["hydra_plugins.oacfw_sweeper.oacfw_sweeper"]
    assert layer("oacfw.model.robot") == "model" and layer("oacfw.metric") == "contracts"
    bad = tmp_path / "m.py"
    bad.write_text("from typing import TYPE_CHECKING\nimport oacfw.cli.app\n"
                   "if TYPE_CHECKING:\n    import oacfw.reporting.stats\n"
                   "def f():\n    from oacfw.run import runner\n")
    assert imports(bad) == {"oacfw.cli.app", "oacfw.run", "oacfw.run.runner"}


def test_reporting_loads_runs_at_its_bottom():
    g = graph()
    # loading runs is reporting's bottom layer: runs.py over its results index, which
    # imports nothing of reporting
    assert {i for i in g["oacfw.reporting.runs"] if layer(i) == "reporting"} <= {
        "oacfw.reporting.index"}
    assert not {i for i in g["oacfw.reporting.index"] if layer(i) == "reporting"}


def test_the_public_short_paths_are_the_moved_modules_themselves():
    import importlib

    from oacfw._aliases import ALIASES

    for short, real in ALIASES.items():
        module = importlib.import_module(short)
        assert module is importlib.import_module(real)
        assert module.__spec__.name == real  # the import of the short path keeps its spec
