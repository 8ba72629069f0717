"""The house's layering, read from the imports: env -> agents -> experiments -> scripts.

Each package may import only from the layers below it (at module level or inside functions,
type-checking imports included): ``gp_overtake_env`` from none of ours, ``agents`` from the env,
``experiments`` from both. A room stays readable: no module over ``MAX_LINES`` lines.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("gp_overtake_env", "agents", "experiments")
MAX_LINES = 450


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and ":" in node.value:
            # registry targets such as "agents.sb3:PPOAgent" are imports by name
            head = node.value.split(":")[0]
            if head.replace(".", "").replace("_", "").isalnum() and "." in head:
                names.add(head.split(".")[0])
    return names


@pytest.mark.parametrize("layer", LAYERS)
def test_no_package_imports_a_layer_above_it(layer):
    above = set(LAYERS[LAYERS.index(layer) + 1 :])
    offenders = {
        str(path.relative_to(ROOT)): sorted(_imported_packages(path) & above) for path in _modules(layer)
    }
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, f"{layer} must not import {sorted(above)}: {offenders}"


def test_no_module_is_a_mansion():
    too_long = {
        str(path.relative_to(ROOT)): n
        for layer in (*LAYERS, "scripts")
        for path in _modules(layer)
        if (n := len(path.read_text().splitlines())) > MAX_LINES
    }
    assert not too_long, f"split these modules (> {MAX_LINES} lines): {too_long}"
