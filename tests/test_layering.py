"""The package's layers: no module imports from a layer above its own.

Walks every module's imports (top level and inside functions alike) with `ast`,
so a lazy import that runs up the layers fails here as surely as a top-level one.
The README's design section lists the same order.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "rc_testbed"

# Lowest first. A module may import its own subpackage and anything in a lower layer;
# packages that share a layer do not import each other (the base layer excepted).
LAYERS: list[set[str]] = [
    {
        "__init__",
        "errors",
        "atomic",
        "config",
        "logs",
        "paths",
        "gl",
        "interrupts",
        "workers",
        "backends",
        "assets",
        "tasks",
    },
    {"data", "world", "fisheye"},
    {"export"},  # datasets to other tools' formats (and LeRobot exports back to a Dataset)
    {"drivers"},
    {"suite"},
    {"policy"},
    {"collect"},
    {"deploy", "dqn", "teleop"},
    {"pipeline"},
    {"bench"},
    {"cli"},
    {"__main__"},  # `python -m rc_testbed`: the command line
]
LAYER_OF = {name: level for level, names in enumerate(LAYERS) for name in names}


def _part(module: str) -> str:
    """The top-level part of rc_testbed a dotted module name belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names if alias.name.startswith("rc_testbed")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("rc_testbed"):
            if node.module == "rc_testbed":  # `from rc_testbed import suite` names a part
                found += [(node.lineno, f"rc_testbed.{alias.name}") for alias in node.names]
            else:
                found.append((node.lineno, node.module))
    return found


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE.parent).with_suffix("")
        yield path, ".".join(relative.parts)


def test_every_part_of_the_package_has_a_layer():
    parts = {_part(module) for _, module in _modules()}
    assert parts <= set(LAYER_OF), f"give these a layer in LAYERS: {sorted(parts - set(LAYER_OF))}"


def test_no_module_imports_from_a_layer_above_its_own():
    violations = []
    for path, module in _modules():
        own = _part(module)
        for line, imported in _imports(path):
            other = _part(imported)
            if other == own:
                continue
            if LAYER_OF[other] > LAYER_OF[own] or (LAYER_OF[other] == LAYER_OF[own] and LAYER_OF[own] != 0):
                violations.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({own}) imports {imported} ({other})")
    assert not violations, "imports up or across the layers:\n" + "\n".join(violations)
