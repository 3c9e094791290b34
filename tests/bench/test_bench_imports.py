"""Every name a bench script imports from swarmgen (at the top or inside a function) exists,
so a refactor that removes one breaks this test rather than the next ``make bench``."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("swarmgen") and node.level == 0:
            for alias in node.names:
                yield node.module, alias.name, node.lineno


@pytest.mark.parametrize("script", sorted(p.name for p in BENCH.glob("*.py")))
def test_bench_script_imports_resolve(script):
    missing = []
    for module, name, line in _imports(BENCH / script):
        mod = importlib.import_module(module)
        if not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ImportError:
                missing.append(f"{script}:{line}: {module}.{name}")
    assert not missing, "bench imports names swarmgen no longer has: " + ", ".join(missing)
