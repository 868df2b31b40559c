"""Every third-party module evopolctl imports is a distribution that pyproject.toml declares,
as a dependency or in an extra: a plain ``pip install .`` (README's first command) must not
rely on what a test extra happens to bring along (click came only with ray and uvicorn once
typer stopped requiring it)."""

from __future__ import annotations

import ast
import functools
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def _names(requirements: list[str]) -> set[str]:
    return {Requirement(r).name.lower().replace("_", "-") for r in requirements}


def _declared() -> tuple[set[str], dict[str, set[str]]]:
    """The distributions of [project].dependencies, and of each extra."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return _names(project["dependencies"]), {k: _names(v) for k, v in project["optional-dependencies"].items()}


#: Packages of evopolctl that only an extra's command loads: their modules import the extra at the top.
EXTRA_PACKAGES = {"evopolctl/serve": "serve"}


def _imported(module_level_only: bool, under: str = "evopolctl") -> dict[str, str]:
    """Top-level modules imported by evopolctl's code (the files ``under`` a folder), each with
    a place that imports it."""
    found: dict[str, str] = {}
    for path in sorted((ROOT / under).rglob("*.py")):
        if module_level_only and under == "evopolctl" and any(
                path.is_relative_to(ROOT / p) for p in EXTRA_PACKAGES):
            continue
        tree = ast.parse(path.read_text())
        nodes = tree.body if module_level_only else list(ast.walk(tree))
        for node in nodes:
            if isinstance(node, ast.Import):
                tops = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                tops = [node.module.split(".")[0]]
            else:
                continue
            for top in tops:
                found.setdefault(top, f"{path.relative_to(ROOT)}:{node.lineno}")
    return {m: where for m, where in found.items() if m != "evopolctl" and m not in sys.stdlib_module_names}


@functools.cache
def _installed() -> dict[str, list[str]]:
    return packages_distributions()


def _distributions(module: str) -> set[str]:
    return {d.lower().replace("_", "-") for d in _installed().get(module, [module])}


def test_every_module_imported_at_a_modules_top_is_a_declared_dependency():
    required, extras = _declared()
    missing = {m: where for m, where in _imported(module_level_only=True).items() if not _distributions(m) & required}
    assert not missing, f"imported at module level but not in [project].dependencies: {missing}"
    for package, extra in EXTRA_PACKAGES.items():
        missing = {m: where for m, where in _imported(module_level_only=True, under=package).items()
                   if not _distributions(m) & (required | extras[extra])}
        assert not missing, f"imported at module level but neither a dependency nor in the {extra} extra: {missing}"


def test_every_module_imported_anywhere_is_a_dependency_or_in_an_extra():
    required, extras = _declared()
    missing = {m: where for m, where in _imported(module_level_only=False).items()
               if not _distributions(m) & required.union(*extras.values())}
    assert not missing, f"imported but declared nowhere in pyproject.toml: {missing}"
