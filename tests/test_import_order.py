"""No import order crashes: PyG (triton's LLVM) after an in-process Mesa render.

Mesa puts its LLVM into the process's global symbol scope; triton's libtriton.so,
loaded later by ``import torch_geometric`` (through ``torch._dynamo``), then bound its
own LLVM references to Mesa's copy and segfaulted in a static constructor.
``swarmgen.render.gl.preload_bundled_llvm`` (called by every renderer before it opens
a GL context) loads libtriton first.  Each case runs in a fresh interpreter, since
the test process itself may already hold either library.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.support import needs

ROOT = Path(__file__).resolve().parents[1]

_RENDER_THEN_IMPORT = textwrap.dedent("""
    import sys, numpy as np
    from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene
    platform = sys.argv[1]
    scene = build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=(100.0, 100.0))),
                        np.random.default_rng(0))
    cam = CameraConfig(width=48, height=32)
    T = np.eye(4); T[:3, :3] = np.diag([1.0, -1.0, -1.0]); T[2, 3] = 40.0  # looks down
    renderers = [make_renderer(b, scene, cam, gl=platform) for b in ("mujoco", "pyrender")]
    before = []
    for i in range(3):
        T[0, 3] = 2.0 * i
        before.append([r.render(T) for r in renderers])
    import torch_geometric  # segfaulted here (triton's LLVM bound to Mesa's)
    from torch_geometric.data import Data
    # both LLVMs still work: Mesa's compiles the shaders of a fresh renderer, triton's
    # builds and parses MLIR
    from triton._C.libtriton import ir
    ctx = ir.context(); ir.load_dialects(ctx)
    fresh = make_renderer("mujoco", scene, cam, gl=platform)
    assert np.array_equal(fresh.render(T).depth, before[-1][0].depth)
    fresh.close()
    for r in renderers[::-1]:
        r.close()
    print("ok", Data, float(before[0][0].depth.mean()))
""")

_GL_BEFORE_SWARMGEN = textwrap.dedent("""
    import sys, warnings
    import mujoco
    ctx = mujoco.GLContext(16, 16)  # Mesa (and its LLVM) loaded before any swarmgen renderer
    ctx.make_current()
    from swarmgen.render import gl
    assert gl.llvm_in_global_scope()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = gl.preload_bundled_llvm()  # loading libtriton now would itself crash
    assert loaded == [], loaded
    assert [w.category for w in caught] == [RuntimeWarning], [str(w.message) for w in caught]
    print("warned:", caught[0].message)
""")


def _has(package: str) -> bool:
    return importlib.util.find_spec(package) is not None


def _run(script: str, *args: str, env_extra: dict | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if k not in ("SWARMGEN_GL", "MUJOCO_GL", "PYOPENGL_PLATFORM", "EGL_PLATFORM")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True,
                          text=True, timeout=600, cwd=ROOT)


@pytest.mark.parametrize("platform", ["egl", "osmesa"])
def test_torch_geometric_after_in_process_render(platform):
    from swarmgen.render.gl import probe

    if not _has("torch_geometric"):
        pytest.skip(needs("torch_geometric", "pip install 'swarmgen[data]'"))
    if probe(platform) is None:
        pytest.skip(needs(platform, "this machine's Mesa offers no such offscreen platform"))
    out = _run(_RENDER_THEN_IMPORT, platform)
    assert out.returncode == 0, f"exit {out.returncode}: {out.stderr[-3000:]}"
    assert out.stdout.split()[0] == "ok", out.stdout


def test_gl_opened_before_the_first_renderer_warns_instead_of_crashing():
    """Once Mesa's LLVM is global, preloading libtriton would crash; it warns instead."""
    from swarmgen.render.gl import LLVM_BUNDLES, _package_file, probe

    if not any(_package_file(pkg, rel) for pkg, rel in LLVM_BUNDLES):
        pytest.skip(needs("an LLVM-bundling package (triton)", "none is installed, so there is nothing to preload"))
    platform = "egl" if probe("egl") else "osmesa" if probe("osmesa") else None
    if platform is None:
        pytest.skip(needs("offscreen OpenGL (EGL or OSMesa)", "neither loads on this machine"))
    out = _run(_GL_BEFORE_SWARMGEN, env_extra={"MUJOCO_GL": platform, "PYOPENGL_PLATFORM": platform})
    assert out.returncode == 0, f"exit {out.returncode}: {out.stderr[-3000:]}"
    assert "warned:" in out.stdout and "torch_geometric" in out.stdout
