"""The import graph of docs/architecture.md: nothing below the CLI imports the CLI, and the
execution module (imported by the store's domain and the robot's wire format) stays free of
MuJoCo."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "evopolctl"


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_nothing_below_the_cli_imports_the_cli():
    below = [p for p in PACKAGE.rglob("*.py") if p.name != "cli.py" and "commands" not in p.relative_to(PACKAGE).parts]
    offenders = {str(p.relative_to(PACKAGE)): sorted(n for n in _imports(p)
                                                    if n == "evopolctl.cli" or n.startswith("evopolctl.commands"))
                 for p in below}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_the_execution_module_and_the_store_domain_load_without_mujoco():
    code = ("import sys, evopolctl.execution, evopolctl.store.domain; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'mujoco'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_graph() -> dict[str, set[str]]:
    """evopolctl's modules -> the evopolctl modules each imports, anywhere in it (a function's
    import too: a circle through a lazy import is still a circle). ``from pkg import sub``
    imports the submodule; ``from pkg import name`` the package."""
    modules = {_module(p): p for p in PACKAGE.rglob("*.py") if "migrations" not in p.parts}
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                edges |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                edges |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
                          for a in node.names}
        graph[name] = {m for m in edges if m in modules and m != name}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_circles_in_the_package():
    graph = _module_graph()
    assert "evopolctl.pool" in graph["evopolctl.ray_backend"] and "evopolctl.ray_backend" in graph["evopolctl.workers"]
    assert _circles(graph) == []


def test_the_circle_finder_finds_a_circle_through_a_lazy_import():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_each_public_class_name_means_one_thing():
    """No two modules define a public class of the same name (two ``Standing`` classes and two
    ``Fault`` classes were one word for two things)."""
    where: dict[str, list[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        if "migrations" not in path.parts:
            for node in ast.parse(path.read_text()).body:
                if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                    where.setdefault(node.name, []).append(_module(path))
    assert {name: modules for name, modules in where.items() if len(modules) > 1} == {}


def test_evopolctl_compare_is_the_api_function_whatever_was_imported():
    code = ("import evopolctl, evopolctl.comparison, evopolctl.api; from evopolctl import compare; "
            "print(evopolctl.compare is evopolctl.api.compare is compare, hasattr(evopolctl, '_Package'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "False"]
