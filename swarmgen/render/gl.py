"""Choosing the offscreen OpenGL platform (EGL or OSMesa, both Mesa llvmpipe on a CPU).

The platform must be fixed before MuJoCo or PyOpenGL is imported (they read
``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` at import), so :func:`configure` probes
candidates in a short subprocess and exports the choice for this process and its
workers.
"""

from __future__ import annotations

import os
import subprocess
import sys

from ..config import SwarmgenError

PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 (Debian/Ubuntu: apt-get install ...)"

_PROBE = """
import mujoco
ctx = mujoco.GLContext(16, 16)
ctx.make_current()
from OpenGL import GL
print(GL.glGetString(GL.GL_RENDERER).decode())
ctx.free()
"""


class GLError(SwarmgenError):
    """No working offscreen OpenGL."""


def _env(platform: str) -> dict[str, str]:
    return {"MUJOCO_GL": platform, "PYOPENGL_PLATFORM": platform}


def probe(platform: str, timeout: float = 60.0) -> str | None:
    """The GL renderer string if ``platform`` works in a fresh process, else None."""
    env = dict(os.environ, **_env(platform))
    if platform == "egl":
        env.setdefault("EGL_PLATFORM", "surfaceless")
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                             text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    return out.stdout.strip().splitlines()[-1] if out.returncode == 0 and out.stdout.strip() else None


def configure(requested: str = "auto") -> str:
    """Pick and export the GL platform: ``egl`` first where it works, else ``osmesa``.

    Returns the platform name.  Raises :class:`GLError` naming the packages to
    install when none works.  A choice already made in this process (by an earlier
    call or by the ``SWARMGEN_GL`` variable a parent exported) is reused.
    """
    current = os.environ.get("SWARMGEN_GL")
    if current and requested in ("auto", current):
        os.environ.update(_env(current))
        return current
    if "mujoco" in sys.modules or "OpenGL" in sys.modules:
        fixed = os.environ.get("MUJOCO_GL")
        if fixed and requested in ("auto", fixed):
            os.environ["SWARMGEN_GL"] = fixed
            return fixed
    candidates = ["egl", "osmesa"] if requested == "auto" else [requested]
    for platform in candidates:
        if probe(platform):
            os.environ.update(_env(platform), SWARMGEN_GL=platform)
            if platform == "egl":
                os.environ.setdefault("EGL_PLATFORM", "surfaceless")
            return platform
    which = "EGL nor OSMesa works" if requested == "auto" else f"{requested} does not work"
    raise GLError(f"no offscreen OpenGL: {which}; install {PACKAGES} or choose --gl egl|osmesa")
