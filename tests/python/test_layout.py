"""The package's layout: its import graph read from the sources (nothing is imported).

The layers, bottom to top: the compiled core and the plain utilities (``_core``, ``checks``,
``fmu``, ``io``, ``records``) and the controllers' registry (``controllers``); the rod models
(``model``); the analysis (``analysis``); what users run (``scenarios``); identification
(``identification``); sweeps (``sweep``); the command line (``commands``, ``cli``). A module
imports only from its own layer or below, the graph has no cycle, no module imports another's
private name, and no import of phrod hides inside a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "phrod"

LAYERS = [
    {"phrod._core", "phrod.checks", "phrod.fmu", "phrod.io", "phrod.records", "phrod.threads",
     "phrod.version"},
    {"phrod.controllers", "phrod.robot"},
    {"phrod.model"},
    {"phrod.analysis"},
    {"phrod.scenarios"},
    {"phrod.identification"},
    {"phrod.sweep"},
    {"phrod.desk"},
    {"phrod.commands", "phrod.cli"},
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict:
    return {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


KNOWN = set(modules()) | {"phrod._core"}


def resolve(current: str, is_package: bool, node: ast.ImportFrom) -> list:
    """The phrod modules an ``import from`` statement loads (a name that is a submodule
    counts as that module)."""
    if node.level:
        base = current.split(".")
        if not is_package:
            base = base[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if not target.startswith("phrod"):
        return []
    loaded = []
    for alias in node.names:
        candidate = f"{target}.{alias.name}"
        loaded.append(candidate if candidate in KNOWN else target)
    return loaded


def imports(name: str, path: Path):
    """(imported module, imported name, line, inside a function) for each phrod import."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_package = path.name == "__init__.py"
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.ImportFrom):
                for alias, target in zip(child.names, resolve(name, is_package, child)):
                    found.append((target, alias.name, child.lineno, in_function))
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.startswith("phrod"):
                        found.append((alias.name, alias.name, child.lineno, in_function))
            visit(child, nested)

    visit(tree, False)
    return found


def layer_of(name: str) -> int:
    for index, layer in enumerate(LAYERS):
        if any(name == top or name.startswith(top + ".") for top in layer):
            return index
    if name == "phrod":
        return len(LAYERS)  # the package's own __init__ may re-export from any layer
    raise AssertionError(f"{name} belongs to no layer: add it to LAYERS in {__file__}")


def graph() -> dict:
    return {name: {target for target, _, _, _ in imports(name, path) if target != name}
            for name, path in modules().items()}


def find_cycle(edges: dict):
    """A cycle of the directed graph as a list of nodes, or None (depth-first search)."""
    state = {}
    stack = []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target in sorted(edges.get(node, ())):
            if state.get(target) == "open":
                return stack[stack.index(target):] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(edges):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return None


def test_the_cycle_finder_finds_a_cycle_and_accepts_a_tree():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_import_graph_has_no_cycle():
    assert find_cycle(graph()) is None


@pytest.mark.parametrize("name", sorted(modules()))
def test_a_module_imports_only_its_own_layer_or_below(name):
    own = layer_of(name)
    upward = [(target, line) for target, _, line, _ in imports(name, modules()[name])
              if layer_of(target) > own]
    assert not upward, f"{name} imports from a layer above it: {upward}"


@pytest.mark.parametrize("name", sorted(modules()))
def test_no_private_name_is_imported_across_modules(name):
    private = [(target, imported, line) for target, imported, line, _ in
               imports(name, modules()[name])
               if imported.startswith("_") and imported not in ("_core", "__all__")]
    assert not private, f"{name} imports private names: {private}"


@pytest.mark.parametrize("name", sorted(modules()))
def test_no_import_of_phrod_hides_in_a_function(name):
    hidden = [(target, line) for target, _, line, in_function in imports(name, modules()[name])
              if in_function]
    assert not hidden, f"{name} imports phrod inside a function: {hidden}"


def test_the_checks_see_a_violation(tmp_path):
    # The reader run on a module written here, as if it were phrod.model.probe, so that the
    # checks above can fail.
    source = "from ..scenarios.scan import _private\n\ndef f():\n    from .. import sweep\n"
    scratch = tmp_path / "probe.py"
    scratch.write_text(source, encoding="utf-8")
    found = imports("phrod.model._layout_probe", scratch)
    assert ("phrod.scenarios.scan", "_private", 1, False) in found
    assert ("phrod.sweep", "sweep", 4, True) in found
    assert layer_of("phrod.scenarios.scan") > layer_of("phrod.model._layout_probe")
