"""Choosing the offscreen OpenGL platform (EGL or OSMesa, both Mesa llvmpipe on a CPU).

The platform must be fixed before MuJoCo or PyOpenGL is imported (they read
``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` at import), so :func:`configure` probes
candidates in a short subprocess and exports the choice for this process and its
workers.

Loading order (:func:`preload_bundled_llvm`): Mesa puts its LLVM into the process's
*global* symbol scope.  EGL: Mesa's driver loader opens ``swrast_dri.so`` (which links
``libLLVM-15.so``) with ``RTLD_NOW | RTLD_GLOBAL``; OSMesa: PyOpenGL opens
``libOSMesa.so`` (which links it too) with ``RTLD_GLOBAL``.  triton's
``libtriton.so`` (loaded by ``import torch_geometric`` through ``torch._dynamo``)
carries its own, newer LLVM, statically linked but with its ~24k LLVM symbols
exported and bound through the dynamic linker, so a libtriton loaded after Mesa binds
~16k of its LLVM references to Mesa's copy, and its first static constructor
(``PassBuilder.cpp``'s ``DebugCounter`` registration) corrupts the heap: a segfault
in ``free`` during ``import torch_geometric``.  Loaded *before* Mesa (with
``RTLD_LOCAL``), libtriton binds to itself and stays out of the global scope, so
Mesa's LLVM binds to itself too; Python's later ``import triton`` reuses that copy.
Every renderer calls :func:`preload_bundled_llvm` before it opens a GL context.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import subprocess
import sys
import warnings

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


#: (Python package, library inside it) of extensions that carry their own LLVM with
#: exported symbols; each must be loaded before Mesa's LLVM (see the module doc).
#: Only triton's among the packages ``make install`` puts in the venv.
LLVM_BUNDLES = (("triton", os.path.join("_C", "libtriton.so")),)

_preloaded = False


def _package_file(package: str, relpath: str) -> str | None:
    """Path of ``relpath`` inside installed ``package`` (not imported), else None."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        path = os.path.join(root, relpath)
        if os.path.isfile(path):
            return path
    return None


def _loaded(path: str) -> bool:
    try:
        ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
    except OSError:
        return False
    return True


def llvm_in_global_scope() -> bool:
    """Whether an LLVM (Mesa's, once a GL context was opened) is in the process's
    global symbol scope, where later-loaded libraries would bind to it."""
    return hasattr(ctypes.CDLL(None), "LLVMContextCreate")


def preload_bundled_llvm() -> list[str]:
    """Load the :data:`LLVM_BUNDLES` that are installed, before Mesa is (module doc).

    Idempotent and cheap after the first call (first call: ~30 ms and ~2 MB of
    private memory for libtriton; its ~90 MB of touched pages are clean, shared file
    pages).  Loads nothing but the shared libraries (no Python module is imported).
    Returns the paths loaded by this call.  If Mesa's LLVM is already in the global
    scope (a GL context was opened before swarmgen's first renderer), loading them
    would itself crash: then it loads nothing and warns once.
    """
    global _preloaded
    if _preloaded or not hasattr(os, "RTLD_NOLOAD"):
        return []
    _preloaded = True
    pending = [p for p in (_package_file(pkg, rel) for pkg, rel in LLVM_BUNDLES)
               if p is not None and not _loaded(p)]
    if not pending:
        return []
    if llvm_in_global_scope():
        warnings.warn(f"an LLVM was loaded into this process's global scope (OpenGL was used before "
                      f"swarmgen's first renderer); importing {', '.join(map(os.path.basename, pending))} "
                      f"later (e.g. torch_geometric through torch._dynamo) will crash: create a swarmgen "
                      f"renderer (or call swarmgen.render.gl.preload_bundled_llvm) before other OpenGL use",
                      RuntimeWarning, stacklevel=2)
        return []
    for path in pending:
        ctypes.CDLL(path, mode=os.RTLD_LOCAL)
    return pending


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
    First calls :func:`preload_bundled_llvm` (nothing here has loaded GL yet).
    """
    import importlib.util

    for module in ("mujoco", "OpenGL"):  # a missing Python package, not missing Mesa: say which
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f"No module named {module!r}", name=module)
    preload_bundled_llvm()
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
