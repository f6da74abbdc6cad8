"""The architecture's import rules: no matplotlib at import time of the core packages, the
estimator never pulls in the finite-element model, `highrate_common`, which every room may
import, imports nothing of theirs, and no module imports itself back through others (at the
top, inside a function or for annotations only)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

FORBIDDEN = {
    "highrate_common": ("matplotlib", "h5py", "numpy", "fem", "reduction", "maps", "estimator",
                        "highrate"),
    "fem": ("matplotlib", "h5py", "estimator", "highrate"),
    "reduction": ("matplotlib", "fem", "skfem", "h5py", "highrate"),
    "maps": ("matplotlib", "fem", "skfem", "h5py", "highrate"),
    "estimator": ("matplotlib", "fem", "skfem", "h5py", "highrate"),
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_importing_a_core_package_loads_nothing_it_must_not(package):
    code = (f"import sys, {package}; "
            f"print(' '.join(m for m in {FORBIDDEN[package]!r} if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.split()
    assert loaded == [], f"import {package} loaded {loaded}"


def test_lazy_names_still_resolve():
    from maps import build_position_map, load_map, sweep_first_mode
    from reduction import reduce_at_sensor

    assert callable(build_position_map) and callable(load_map) and callable(sweep_first_mode)
    assert callable(reduce_at_sensor)


PACKAGES = ("fem", "reduction", "maps", "estimator", "highrate", "highrate_common")
ROOT = Path(__file__).resolve().parents[1]


def _modules() -> dict[str, Path]:
    """Dotted name -> file, for every module of the project's packages."""
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def _imports(path: Path, name: str, modules: dict[str, Path]) -> set[str]:
    """The project's modules that a module imports anywhere: at the top, inside functions and
    under ``TYPE_CHECKING`` alike (a cycle in annotations is a cycle in the design)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                keep = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(keep + ([base] if base else []))
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names]
        else:
            continue
        for target in names:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                targets.add(target)
    return targets


def test_no_module_imports_itself_back_through_others():
    modules = _modules()
    graph = {name: _imports(path, name, modules) for name, path in modules.items()}
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
    assert cycles == [], cycles[:5]
