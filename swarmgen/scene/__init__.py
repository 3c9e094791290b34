"""Procedural scenes as textured meshes with class and instance ids (no renderer here)."""

from .model import Part, Scene
from .registry import GENERATORS, build_scene, generator, names, register

__all__ = ["GENERATORS", "Part", "Scene", "build_scene", "generator", "names", "register"]
