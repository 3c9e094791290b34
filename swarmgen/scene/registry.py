"""Registry of scene generators, so configs, CLI help and errors list valid names."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..config import ConfigError, SceneConfig
from .model import Scene

GENERATORS: dict[str, Callable[[SceneConfig, np.random.Generator], Scene]] = {}


def register(name: str):
    def deco(fn):
        GENERATORS[name] = fn
        return fn
    return deco


def names() -> list[str]:
    """The registered generator names, sorted (the built-in generator modules imported:
    each registers itself)."""
    from . import downtown, mixed, neighborhood, rural  # noqa: F401

    return sorted(GENERATORS)


def build_scene(cfg: SceneConfig, rng: np.random.Generator) -> Scene:
    """Generate the scene described by ``cfg``, drawing all randomness from ``rng``."""
    if cfg.generator not in names():
        raise ConfigError(f"generator: unknown scene generator {cfg.generator!r}; "
                          f"valid: {', '.join(names())}")
    return GENERATORS[cfg.generator](cfg, rng)
