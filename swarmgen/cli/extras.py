"""Which optional extra installs a missing module: read from the package's own extras.

pyproject.toml's ``[project.optional-dependencies]`` is the one list of what each extra
installs.  The installed distribution carries it as ``Requires-Dist: NAME; extra == "X"``
metadata (:func:`importlib.metadata.requires`); a checkout that was never installed has
only the file, so it is read there when the metadata is missing.  An extra that names
another (``train = ["swarmgen[data]", ...]``) installs everything of that one too.

Only the spelling of distributions whose import name differs is kept here
(:data:`IMPORT_NAMES`); tests/cli check that each of them is still listed in an extra.
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
import tomllib
from pathlib import Path

DISTRIBUTION = "swarmgen"
PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"

# distribution name (lower case, "-" separated) -> the top-level module it installs, where they differ
IMPORT_NAMES = {"opencv-python-headless": "cv2", "pyopengl": "OpenGL", "pillow": "PIL", "freetype-py": "freetype",
                "torch-geometric": "torch_geometric", "scikit-image": "skimage"}
# pyrender is installed beside its extra without its pins (see main.PYRENDER_HINT), so no extra lists it
UNLISTED = {"pyrender": ("pyrender",)}
# extras for developing swarmgen itself, never the answer to a command's missing module
DEVELOPMENT_EXTRAS = ("test", "docs")

_NAME = re.compile(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?")
_EXTRA_MARKER = re.compile(r"""extra\s*==\s*["']([^"']+)["']""")


def _dist_name(requirement: str) -> tuple[str, tuple[str, ...]]:
    """(normalised distribution name, its requested extras) of a PEP 508 requirement."""
    m = _NAME.match(requirement)
    if m is None:
        raise ValueError(f"not a requirement: {requirement!r}")
    name = re.sub(r"[-_.]+", "-", m[1]).lower()
    return name, tuple(e.strip() for e in (m[2] or "").split(",") if e.strip())


def extras_from_metadata(requires: list[str]) -> dict[str, list[str]]:
    """{extra: [requirements]} of ``Requires-Dist`` strings (``importlib.metadata.requires``),
    in the order the metadata lists them."""
    out: dict[str, list[str]] = {}
    for req in requires:
        spec, _, marker = req.partition(";")
        m = _EXTRA_MARKER.search(marker)
        if m is not None:
            out.setdefault(m[1], []).append(spec.strip())
    return out


def extras_from_pyproject(path: Path = PYPROJECT) -> dict[str, list[str]]:
    """{extra: [requirements]} of a pyproject.toml's ``[project.optional-dependencies]``."""
    project = tomllib.loads(path.read_text())["project"]
    return {k: list(v) for k, v in project.get("optional-dependencies", {}).items()}


@functools.lru_cache(maxsize=1)
def declared_extras() -> dict[str, list[str]]:
    """{extra: [requirements]} of the installed distribution, else of the checkout's pyproject.toml
    ({} when neither is there)."""
    try:
        requires = importlib.metadata.requires(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        requires = None
    if requires:
        return extras_from_metadata(requires)
    if PYPROJECT.is_file():
        return extras_from_pyproject(PYPROJECT)
    return {}


def module_extras(extras: dict[str, list[str]] | None = None) -> dict[str, tuple[str, ...]]:
    """{top-level module: the extras that install it, in declaration order} of ``extras``
    (default: :func:`declared_extras`), nested ``swarmgen[X]`` entries expanded."""
    extras = declared_extras() if extras is None else extras

    def dists(extra: str, seen: tuple[str, ...] = ()) -> list[str]:
        names = []
        for req in extras.get(extra, []):
            name, wanted = _dist_name(req)
            if name == DISTRIBUTION:
                for inner in wanted:
                    if inner not in seen:
                        names += dists(inner, seen + (extra,))
            else:
                names.append(name)
        return names

    out: dict[str, list[str]] = {}
    for extra in extras:
        if extra in DEVELOPMENT_EXTRAS:
            continue
        for name in dists(extra):
            module = IMPORT_NAMES.get(name, name.replace("-", "_"))
            if extra not in out.setdefault(module, []):
                out[module].append(extra)
    return {**{m: tuple(e) for m, e in out.items()}, **UNLISTED}
