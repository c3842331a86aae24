"""The package's layers import one way: every import of ours, at module level or inside a function, is an
edge of the allowed graph below (the README's layout section says the same).

    core (snaketrack/)   -> nothing of ours
    hardware             -> core
    calibration          -> core
    sim                  -> core, hardware, calibration
    train                -> core, sim, calibration, hardware
    deploy               -> core, hardware, calibration; sim only on the ``--bus sim`` path

The ``--bus sim`` path is an import nested in an ``if`` whose condition is ``<something>.bus == "sim"``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYER_FOLDERS = {"core": "snaketrack", "hardware": "hardware", "calibration": "calibration", "sim": "sim",
                 "train": "train", "deploy": "deploy"}  # fmt: skip
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "hardware": {"core"},
    "calibration": {"core"},
    "sim": {"core", "hardware", "calibration"},
    "train": {"core", "sim", "calibration", "hardware"},
    "deploy": {"core", "hardware", "calibration"},
}
"""Layer -> the layers of ours it may import (besides itself)."""
SIM_BUS_ONLY = {"deploy": "sim"}
"""Edges allowed only inside an ``if ... .bus == "sim":`` block."""


def layer_of_module(name: str) -> str | None:
    """The layer of an imported module name, or None when it is not ours."""
    parts = name.split(".")
    if parts[0] != "snaketrack":
        return None
    if len(parts) > 1 and parts[1] in LAYER_FOLDERS.values() and parts[1] != "snaketrack":
        return parts[1]
    return "core"


def _is_sim_bus_test(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Compare)
        and isinstance(node.left, ast.Attribute)
        and node.left.attr == "bus"
        and len(node.ops) == 1
        and isinstance(node.ops[0], ast.Eq)
        and isinstance(node.comparators[0], ast.Constant)
        and node.comparators[0].value == "sim"
    )


def imports_of(source: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside an ``if .bus == "sim"`` block) for every import in `source`,
    module level and nested alike; ``from snaketrack import x`` counts as ``snaketrack.x``."""
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_sim_bus: bool) -> None:
        if isinstance(node, ast.Import):
            found.extend((alias.name, node.lineno, in_sim_bus) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "snaketrack":
                found.extend((f"snaketrack.{a.name}", node.lineno, in_sim_bus) for a in node.names)
            else:
                found.append((node.module, node.lineno, in_sim_bus))
        for child in ast.iter_child_nodes(node):
            nested = in_sim_bus or (
                isinstance(node, ast.If) and _is_sim_bus_test(node.test) and child in node.body
            )
            visit(child, nested)

    visit(ast.parse(source), False)
    return found


def violations(layer: str, source: str, where: str) -> list[str]:
    """Every import in `source` (a module of `layer`) that leaves the allowed graph, as readable lines."""
    out = []
    for module, line, in_sim_bus in imports_of(source):
        target = layer_of_module(module)
        if target is None or target == layer or target in ALLOWED[layer]:
            continue
        if SIM_BUS_ONLY.get(layer) == target and in_sim_bus:
            continue
        out.append(f"{where}:{line}: {layer} imports {module} ({target})")
    return out


def package_modules() -> list[tuple[str, Path]]:
    return [
        (layer, path)
        for layer, folder in LAYER_FOLDERS.items()
        for path in sorted((ROOT / folder).rglob("*.py"))
    ]


def test_every_layer_folder_has_modules():
    counts = {layer: sum(1 for lay, _ in package_modules() if lay == layer) for layer in LAYER_FOLDERS}
    assert all(n > 0 for n in counts.values()), counts


def test_imports_follow_the_layer_graph():
    found = []
    for layer, path in package_modules():
        found += violations(layer, path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert not found, "imports outside the layer graph:\n" + "\n".join(found)


SYNTHETIC = {
    "deploy into train, inside a function": (
        "deploy",
        "def f():\n    from snaketrack.train.metrics import ate\n",
        ["snaketrack.train.metrics"],
    ),
    "train into deploy, at module level": (
        "train",
        "import snaketrack.deploy.loop\n",
        ["snaketrack.deploy.loop"],
    ),
    "core into calibration, as from-import": (
        "core",
        "from snaketrack import calibration\n",
        ["snaketrack.calibration"],
    ),
    "hardware into sim": (
        "hardware",
        "from snaketrack.sim.robot import SimRobot\n",
        ["snaketrack.sim.robot"],
    ),
    "deploy into sim outside the --bus sim path": (
        "deploy",
        "def f(args):\n    if args.bus == 'virtual':\n        from snaketrack.sim.backend import SimBackend\n",
        ["snaketrack.sim.backend"],
    ),
    "deploy into sim on the --bus sim path": (
        "deploy",
        "def f(args):\n    if args.bus == 'sim':\n        from snaketrack.sim.backend import SimBackend\n",
        [],
    ),
    "sim into calibration and hardware": (
        "sim",
        "from snaketrack.calibration import fit\nimport snaketrack.hardware.servo_bus\nimport numpy\n",
        [],
    ),
}


@pytest.mark.parametrize("case", sorted(SYNTHETIC))
def test_the_check_catches_edges_outside_the_graph(case):
    layer, source, expected = SYNTHETIC[case]
    found = violations(layer, source, "<synthetic>")
    assert [line.split(" imports ")[1].split(" ")[0] for line in found] == expected


# -- string imports: the dispatcher's command table and the gym entry point ----------------------------------
ENTRY_LAYERS = {"deploy", "hardware", "calibration", "train"}
"""The layers whose modules the dispatcher (``snaketrack/cli.py``) may name: it sits above every layer."""
ROBOT_VERBS = {"deploy", "inspect", "calibrate", "servos"}
"""Verbs the robot-side install runs: they must not live in ``train`` (torch, stable-baselines3)."""


def string_imports() -> list[tuple[str, str, str]]:
    """(where, module, attribute or "") for every module our code imports by name at run time: the
    dispatcher's COMMANDS and the gym entry point that ``import snaketrack`` registers."""
    from snaketrack import ENV_ID, cli

    found = [(f"cli.COMMANDS[{verb!r}]", module, "main") for verb, (module, _) in cli.COMMANDS.items()]
    source = (ROOT / "snaketrack" / "__init__.py").read_text(encoding="utf-8")
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.keyword) and node.arg == "entry_point":
            module, _, attr = node.value.value.partition(":")
            found.append((f"gym entry point of {ENV_ID}", module, attr))
    return found


def test_string_imports_are_read_and_name_real_modules_in_the_right_layers():
    import importlib.util

    found = string_imports()
    assert any(where.startswith("gym entry point") for where, _, _ in found)
    assert len(found) >= 9
    for where, module, attr in found:
        layer = layer_of_module(module)
        assert layer in ENTRY_LAYERS, f"{where}: {module} is in layer {layer}"
        assert importlib.util.find_spec(module) is not None, f"{where}: no module {module}"
        if attr:
            assert f"def {attr}" in Path(importlib.util.find_spec(module).origin).read_text() or \
                f"class {attr}" in Path(importlib.util.find_spec(module).origin).read_text(), (where, attr)  # fmt: skip
    gym = [module for where, module, _ in found if where.startswith("gym entry point")]
    assert [layer_of_module(m) for m in gym] == ["train"]


def test_robot_side_verbs_live_outside_train():
    from snaketrack import cli

    for verb in ROBOT_VERBS:
        assert layer_of_module(cli.COMMANDS[verb][0]) != "train", verb


# -- the lab ------------------------------------------------------------------------------------------------------
def test_the_package_never_imports_the_lab():
    found = []
    for layer, path in package_modules():
        for module, line, _ in imports_of(path.read_text(encoding="utf-8")):
            if module == "lab" or module.startswith("lab."):
                found.append(f"{path.relative_to(ROOT)}:{line}: {layer} imports {module}")
    assert not found, found
    assert (ROOT / "lab" / "README.md").is_file()


def test_the_lab_check_catches_an_import_of_the_lab():
    assert [m for m, _, _ in imports_of("def f():\n    import lab.paced_search\n")] == ["lab.paced_search"]
