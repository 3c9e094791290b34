"""The package's import graph, read with ``ast`` (nothing is imported).

Rules the code keeps, so that each room says what it is:

- no module imports another module's private (``_name``) attribute: what two modules
  share is public, in the module where it belongs;
- an import inside a function of another swarmgen module is there only to load a
  heavy optional library late (torch, MuJoCo, OpenGL, matplotlib, ...: the target
  brings one that the importing module does not already load), never to dodge an
  import cycle: a cycle means a shared part lacks a home of its own.  The CLI is the
  one exception: each command imports its library module when it runs, so that a
  core-only install runs `swarmgen verify` without the render stack and a missing
  extra is named for the command that needs it (cli/extras.py);
- the subpackages import one another as shared/reference/architecture.md draws;
- a module over 600 lines says why at its top (a ``# long file:`` comment).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "swarmgen"
HEAVY = {"torch", "torch_geometric", "torchvision", "mujoco", "OpenGL", "pyrender", "matplotlib", "cv2",
         "trimesh", "scipy", "ray", "PIL", "tqdm", "pycocotools", "skimage", "blosc", "imagecorruptions"}
MAX_LINES = 600

# subpackage -> the subpackages it may import (architecture.md; `cli` may import all).  Beyond
# the drawing: data reads campaign manifests (a campaign directory is a dataset root), train's
# `reproduce` renders and corrupts the paper's dataset (pipeline) and eval draws its sheets (tools).
ALLOWED = {
    "config": set(),
    "scene": {"config"},
    "flight": {"config"},
    "render": {"scene", "flight", "config"},
    "store": {"config"},
    "corrupt": {"config"},
    "data": {"store", "corrupt", "flight", "config", "campaign"},
    "models": {"config"},
    "train": {"data", "models", "store", "corrupt", "flight", "config", "campaign", "pipeline", "tools"},
    "pipeline": {"scene", "flight", "render", "store", "corrupt", "config"},
    "tools": {"store", "corrupt", "scene", "flight", "render", "config"},
    "campaign": {"pipeline", "render", "store", "scene", "flight", "config"},
}


def _modules() -> dict[str, Path]:
    mods = {}
    for f in PACKAGE.rglob("*.py"):
        parts = f.relative_to(PACKAGE.parent).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return mods


MODULES = _modules()


def _resolve(node: ast.ImportFrom, module: str) -> str:
    if node.level == 0:
        return node.module or ""
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str):
    """(node, targets, in_function) of every import in ``module``; targets are module names."""
    tree = ast.parse(MODULES[module].read_text())
    in_function = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_function.update(id(n) for n in ast.walk(fn))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = _resolve(node, module)
            targets = [base] + [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        yield node, targets, id(node) in in_function


TOP = {m: {t for _, ts, inner in _imports(m) if not inner for t in ts} for m in MODULES}


def _closure(module: str, seen: set | None = None) -> set:
    """Everything importing ``module`` loads at import time (its packages' __init__ too)."""
    seen = set() if seen is None else seen
    if module in seen:
        return seen
    seen.add(module)
    parts = module.split(".")
    for k in range(1, len(parts)):
        if ".".join(parts[:k]) in MODULES:
            _closure(".".join(parts[:k]), seen)
    for t in TOP.get(module, ()):
        if t in MODULES:
            _closure(t, seen)
        else:
            seen.add(t.split(".")[0])
    return seen


def _heavy(module: str) -> set:
    return {m for m in _closure(module) if m in HEAVY}


def _where(module: str, node) -> str:
    return f"{MODULES[module].relative_to(PACKAGE.parent)}:{node.lineno}"


def test_no_private_names_across_modules():
    bad = []
    for module in MODULES:
        for node, targets, _ in _imports(module):
            if isinstance(node, ast.ImportFrom) and targets[0].startswith("swarmgen") and targets[0] != module:
                bad += [f"{_where(module, node)} imports {a.name} from {targets[0]}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


def test_function_level_imports_only_load_heavy_libraries_late():
    bad = []
    for module in MODULES:
        if module.startswith("swarmgen.cli"):
            continue  # commands load their library on use (module docstring)
        for node, targets, inner in _imports(module):
            local = [t for t in targets if t in MODULES]
            if not inner or not local:
                continue
            if not any(_heavy(t) - _heavy(module) for t in local):
                bad.append(f"{_where(module, node)} imports {local[-1]} inside a function, but it loads no "
                           "heavy library that the module lacks: import it at the top")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: {t for t in TOP[m] if t in MODULES and t != m} for m in MODULES}
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1 and not m.startswith(t + "."):  # a package's own submodules: not a cycle
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    # a package __init__ re-exporting its submodules, which import siblings through the package,
    # is how Python packages work; a cycle between two plain modules is not
    real = [c for c in cycles if not any(part == c.split(" -> ")[0].rsplit(".", 1)[0] for part in c.split(" -> "))]
    assert not real, "import cycles:\n" + "\n".join(real)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.count(".") >= 1))
def test_subpackages_import_as_architecture_draws(module):
    sub = module.split(".")[1]
    if sub == "cli" or sub not in ALLOWED:
        return
    bad = []
    for node, targets, _ in _imports(module):
        for t in targets:
            parts = t.split(".")
            if parts[0] == "swarmgen" and len(parts) > 1 and parts[1] != sub and parts[1] in MODULES.keys() | ALLOWED.keys():
                if parts[1] not in ALLOWED[sub]:
                    bad.append(f"{_where(module, node)}: {sub} imports {parts[1]} ({t})")
    assert not bad, "\n".join(bad)


def test_nothing_imports_the_cli():
    bad = [f"{_where(m, node)} imports {t}" for m in MODULES if not m.startswith("swarmgen.cli")
           for node, targets, _ in _imports(m) for t in targets if t.startswith("swarmgen.cli")]
    assert not bad, "\n".join(bad)


def test_long_files_say_why():
    bad = []
    for _module, path in MODULES.items():
        lines = path.read_text().splitlines()
        if len(lines) > MAX_LINES and not any(line.startswith("# long file:") for line in lines[:40]):
            bad.append(f"{path.relative_to(PACKAGE.parent)}: {len(lines)} lines and no '# long file:' reason")
    assert not bad, "\n".join(bad)
