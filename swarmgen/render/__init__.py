"""Offscreen rendering of scenes into :class:`View` records (backends load lazily).

``make_renderer(name, scene, camera, shadows)`` returns a :class:`Renderer`; the
backend registry maps names to the module and class that implement it, so nothing
here imports OpenGL until a renderer is made.  Call :func:`gl.configure` first (or
let :func:`make_renderer` do it) so the platform is fixed before GL is loaded.
"""

from __future__ import annotations

import importlib

from ..config import CameraConfig, ConfigError
from .gl import configure
from .view import Renderer, View, ids_to_labels

BACKENDS = {
    "mujoco": ("swarmgen.render.mujoco_backend", "MujocoRenderer"),
    "pyrender": ("swarmgen.render.pyrender_backend", "PyrenderRenderer"),
}


def make_renderer(name: str, scene, camera: CameraConfig, shadows: str = "baked",
                  gl: str = "auto", msaa: int = 0, culling: bool = True) -> Renderer:
    """Build backend ``name`` for ``scene`` (see :data:`BACKENDS`).

    ``culling``: draw per view only what can appear in it (``render.culling``; the
    same arrays either way; the MuJoCo backend's per-view frustum culling, see
    :mod:`.culling`; pyrender's merged meshes have nothing to cull)."""
    if name not in BACKENDS:
        raise ConfigError(f"backend: unknown renderer {name!r}; valid: {', '.join(BACKENDS)}")
    configure(gl)
    module, cls = BACKENDS[name]
    return getattr(importlib.import_module(module), cls)(scene, camera, shadows, msaa, culling=culling)


__all__ = ["BACKENDS", "Renderer", "View", "ids_to_labels", "make_renderer"]
