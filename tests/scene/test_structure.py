"""The import rules of swarmgen/scene, read from the sources with ``ast``: no module
imports (or reaches through a module for) another swarmgen module's private
``_name``, no import of a swarmgen module inside a function (an import cycle is
broken by moving code, not by deferring the import), function-level imports only
of the optional heavy libraries named in LAZY, and no module longer than
MAX_LINES without its reason stated in the docstring."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SCENE = Path(__file__).resolve().parents[2] / "swarmgen" / "scene"
MODULES = sorted(SCENE.glob("*.py"))
#: function-level imports allowed, (module file, top-level package imported): libraries of
#: the render extra that modules the shard reader imports (model.py) or a viewer-only
#: export (export.py) load when called, so `swarmgen[data]` reads shards without them
LAZY = {("model.py", "trimesh"), ("export.py", "trimesh"), ("export.py", "PIL")}
#: longest module, lines; a longer one says why at the top of its docstring ("Length: ...")
MAX_LINES = 600


def _package(path: Path) -> str:
    return "swarmgen.scene." + path.stem if path.stem != "__init__" else "swarmgen.scene"


def _resolve(module: str | None, level: int, path: Path) -> str:
    """The absolute dotted name of an ``ImportFrom`` in ``path``."""
    if level == 0:
        return module or ""
    base = _package(path).split(".")
    if path.stem != "__init__":
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _imports(path: Path):
    """(node, absolute module, names, inside a function) for every import in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    out = []

    def walk(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.ImportFrom):
                out.append((child, _resolve(child.module, child.level, path), [a.name for a in child.names],
                            in_function))
            elif isinstance(child, ast.Import):
                for a in child.names:
                    out.append((child, a.name, [], in_function))
            walk(child, inner)

    walk(tree, False)
    return tree, out


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_no_private_import_across_modules(path):
    _, imports = _imports(path)
    bad = [f"line {n.lineno}: from {mod} import {name}" for n, mod, names, _ in imports
           if mod.startswith("swarmgen") for name in names if name.startswith("_") and name != "__future__"]
    assert not bad, f"{path.name} imports private names of other modules: {bad}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_no_private_attribute_of_another_module(path):
    """``module._name`` where ``module`` was imported from swarmgen (``from . import x``)."""
    tree, imports = _imports(path)
    aliases = set()
    for node, mod, _names, _ in imports:
        if not mod.startswith("swarmgen"):
            continue
        if isinstance(node, ast.ImportFrom):
            aliases |= {a.asname or a.name for a in node.names}
        else:
            aliases |= {a.asname or a.name.split(".")[0] for a in node.names}
    bad = [f"line {n.lineno}: {n.value.id}.{n.attr}" for n in ast.walk(tree)
           if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases
           and n.attr.startswith("_") and not n.attr.startswith("__")]
    assert not bad, f"{path.name} reaches into other modules' private names: {bad}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_no_function_level_import(path):
    _, imports = _imports(path)
    bad = [f"line {n.lineno}: {mod}" for n, mod, _, inner in imports
           if inner and (mod.startswith("swarmgen") or (path.name, mod.split(".")[0]) not in LAZY)]
    assert not bad, (f"{path.name} imports inside a function (move it to the top; only the optional "
                     f"libraries in LAZY may load lazily): {bad}")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_module_length(path):
    n = len(path.read_text().splitlines())
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert n <= MAX_LINES or "Length:" in doc, f"{path.name} has {n} lines and states no reason ('Length: ...')"


def test_the_checks_see_what_they_forbid(tmp_path):
    """The scanners flag each kind of violation in a module written to break them."""
    bad = tmp_path / "bad.py"
    bad.write_text("from .neighborhood import _Builder\nfrom . import downtown as dt\n"
                   "x = dt._street_lines\n\ndef f():\n    from .roads import finish_scene\n    import trimesh\n")
    _, imports = _imports(bad)
    private = [(mod, name) for _, mod, names, _ in imports for name in names if name.startswith("_")]
    assert private == [("swarmgen.scene.neighborhood", "_Builder")]  # resolved as if it lay in swarmgen/scene
    inner = [mod for _, mod, _, f in imports if f]
    assert inner == ["swarmgen.scene.roads", "trimesh"]
    tree = ast.parse(bad.read_text())
    assert [n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)] == ["_street_lines"]
