"""Shared test setup.

The OpenGL platform is fixed here, before any test module imports MuJoCo or
PyOpenGL (both read ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` once, at import).  Where no
offscreen GL works at all, ``GL_ERROR`` says why and GL tests skip with it.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.render.gl import GLError, configure
from tests.support import needs

try:
    GL_PLATFORM, GL_ERROR = configure("auto"), None
except GLError as exc:  # no EGL and no OSMesa on this machine
    GL_PLATFORM, GL_ERROR = None, str(exc)


@pytest.fixture(scope="session")
def gl_platform() -> str:
    """The chosen GL platform (``egl`` / ``osmesa``); skips when none works."""
    if GL_PLATFORM is None:
        pytest.skip(needs("offscreen OpenGL (EGL or OSMesa)", GL_ERROR))
    return GL_PLATFORM


@pytest.fixture(scope="session")
def small_scene():
    """A real neighbourhood on a 240 m map (~1 s to build, ~20k triangles)."""
    from swarmgen.config import NeighborhoodConfig, SceneConfig
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)))
    return build_scene(cfg, np.random.default_rng(0))


@pytest.fixture(scope="session")
def small_flight():
    """The default 16-drone flight, 50 frames, its figure-8 shrunk to fit the 240 m map."""
    from swarmgen.config import PathConfig, TrajectoryConfig
    from swarmgen.flight import plan_flight

    cfg = TrajectoryConfig(frames=50, path=PathConfig(amplitude=(60.0, 60.0)))
    return plan_flight(cfg, np.random.default_rng(1))
