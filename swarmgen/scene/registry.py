"""Registry of scene generators, so configs, CLI help and errors list valid names.

The built-in districts are named in :data:`BUILT_IN` (name -> module, function) and
imported when first asked for, as the render backends are (``render.BACKENDS``): a
generator pulls in its mesh and raster libraries (trimesh, OpenCV, the render extra),
while this module, and with it ``swarmgen.scene``'s records that the shard reader
uses, needs only NumPy.  A generator module imports nothing from here.  Other
generators are added with :func:`register`.
"""

from __future__ import annotations

import importlib
from typing import Callable

import numpy as np

from ..config import ConfigError, SceneConfig
from .model import Scene

Generator = Callable[[SceneConfig, np.random.Generator], Scene]

#: the built-in generators: name -> (module, function)
BUILT_IN: dict[str, tuple[str, str]] = {
    "downtown": ("swarmgen.scene.downtown", "generate_downtown"),
    "mixed": ("swarmgen.scene.mixed", "generate_mixed"),
    "neighborhood": ("swarmgen.scene.neighborhood", "generate_neighborhood"),
    "rural": ("swarmgen.scene.rural", "generate_rural"),
}
#: generators added with :func:`register` (they take precedence over a built-in of the same name)
GENERATORS: dict[str, Generator] = {}


def register(name: str):
    """Decorator adding a generator ``fn(cfg, rng) -> Scene`` under ``name``."""
    def deco(fn):
        GENERATORS[name] = fn
        return fn
    return deco


def names() -> list[str]:
    """The generator names, sorted."""
    return sorted(set(BUILT_IN) | set(GENERATORS))


def generator(name: str) -> Generator:
    """The generator registered as ``name`` (a built-in one imported on first use)."""
    if name in GENERATORS:
        return GENERATORS[name]
    if name not in BUILT_IN:
        raise ConfigError(f"generator: unknown scene generator {name!r}; valid: {', '.join(names())}")
    module, fn = BUILT_IN[name]
    return getattr(importlib.import_module(module), fn)


def build_scene(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Generate the scene described by ``cfg``, drawing all randomness from ``rng``."""
    return generator(cfg.generator)(cfg, rng)
