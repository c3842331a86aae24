"""No import cycles among the package's modules.

:func:`import_graph` reads every ``.py`` file of the package's folders (``pyproject.toml``'s package-dir)
with :mod:`ast` and records, for each module, the package modules it imports: at module level, inside
functions (imports put off until a call), and under ``if TYPE_CHECKING:`` (a type-only import is still a
dependency between the two modules, and the first step of a runtime loop). :func:`import_cycles` returns
the strongly connected components of that graph with more than one module. A parent package's
``__init__`` is not counted as imported by its submodules: Python runs it first, but it is already being
initialised when a submodule imports its siblings, so that edge cannot make a loop.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PACKAGE_DIRS = {
    "snaketrack": "snaketrack",
    "snaketrack.sim": "sim",
    "snaketrack.train": "train",
    "snaketrack.deploy": "deploy",
    "snaketrack.hardware": "hardware",
    "snaketrack.calibration": "calibration",
}
"""Import name -> folder, as ``[tool.setuptools] package-dir`` in pyproject.toml (checked below)."""


def package_modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the package by its import name (a package's ``__init__.py`` as the package)."""
    modules = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in sorted((root / folder).glob("*.py")):
            modules[package if path.stem == "__init__" else f"{package}.{path.stem}"] = path
    return modules


def _imported(node: ast.AST, module: str, is_package: bool, known: set[str]) -> set[str]:
    """The package modules that one import statement ``node`` of ``module`` brings in."""
    found: set[str] = set()
    if isinstance(node, ast.Import):
        for alias in node.names:
            if alias.name in known:
                found.add(alias.name)
    elif isinstance(node, ast.ImportFrom):
        if node.level:  # relative: from . import x, from ..hardware import y
            base = module.split(".") if is_package else module.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module or ""
        for alias in node.names:
            candidate = f"{source}.{alias.name}"
            if candidate in known:  # from snaketrack.hardware import mit_protocol: the submodule
                found.add(candidate)
            elif source in known:  # from snaketrack.hardware.servo_bus import ServoBus: the module
                found.add(source)
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its file (see the module docstring)."""
    modules = package_modules(root)
    known = set(modules)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        is_package = path.stem == "__init__"
        edges: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                edges |= _imported(node, name, is_package, known)
        edges.discard(name)
        graph[name] = edges
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan), each sorted;
    sorted by their first module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(components)


def cycles_touching(prefixes: tuple[str, ...], graph: dict[str, set[str]] | None = None) -> list[list[str]]:
    """The import cycles with a module whose name starts with one of ``prefixes``."""
    graph = import_graph() if graph is None else graph
    return [c for c in import_cycles(graph) if any(m.startswith(prefixes) for m in c)]


CORE = tuple(
    f"snaketrack.{p.stem}" for p in sorted((ROOT / "snaketrack").glob("*.py")) if p.stem != "__init__"
)
"""The top-level modules (snaketrack/*.py)."""

LAYERS = {
    "hardware": ("snaketrack.hardware",),
    "deploy": ("snaketrack.deploy",),
    "calibration": ("snaketrack.calibration",),
    "core": CORE,
}


@pytest.mark.parametrize("layer", list(LAYERS))
def test_no_import_cycle_touches_the_layer(layer: str) -> None:
    cycles = cycles_touching(LAYERS[layer])
    assert cycles == [], f"import cycles through {layer}: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_import_cycle_in_the_package() -> None:
    cycles = import_cycles(import_graph())
    text = "; ".join(" <-> ".join(c) for c in cycles)
    assert cycles == [], f"import cycles: {text}"


def test_the_walk_finds_every_kind_of_import(tmp_path: Path) -> None:
    # a module-level, a nested and a TYPE_CHECKING import, absolute and relative: three two-module loops
    for folder in PACKAGE_DIRS.values():
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "hardware" / "a.py").write_text("from snaketrack.hardware import b\n")
    (tmp_path / "hardware" / "b.py").write_text("def f():\n    from .a import f\n")
    (tmp_path / "deploy" / "c.py").write_text("import snaketrack.deploy.d\n")
    (tmp_path / "deploy" / "d.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from snaketrack.deploy.c import X\n"
    )
    (tmp_path / "deploy" / "e.py").write_text("from snaketrack.hardware.a import y\n")  # no loop
    (tmp_path / "deploy" / "f.py").write_text("from ..hardware import a\n")  # a relative walk up
    graph = import_graph(tmp_path)
    assert graph["snaketrack.deploy.e"] == {"snaketrack.hardware.a"}
    assert graph["snaketrack.deploy.f"] == {"snaketrack.hardware.a"}
    assert import_cycles(graph) == [
        ["snaketrack.deploy.c", "snaketrack.deploy.d"],
        ["snaketrack.hardware.a", "snaketrack.hardware.b"],
    ]


def test_the_package_dirs_are_pyprojects() -> None:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert pyproject["tool"]["setuptools"]["package-dir"] == PACKAGE_DIRS
