"""Both render backends against an independent ray cast, and against each other.

Every pixel centre of 11 views (10 poses from the flight + one level view with sky)
is ray cast on ``scene.merged()`` with a vectorised Moller-Trumbore test (per-part
bounding boxes prune the candidates; trimesh's own ray_triangle intersector is too
slow and memory-hungry for ~100k long oblique rays).  Rays come from
``swarmgen.flight.camera.pixel_rays`` (OpenCV pixel centres), so these tests also pin
the intrinsics (principal point, focal length) and the pose / row conventions.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from swarmgen.config import CameraConfig
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.tools.raycast import interior_mask
from tests.support import RayCaster, needs
from tests.support import depth_tolerance as _tolerance

ROOT = Path(__file__).resolve().parents[2]
BACKENDS = ("mujoco", "pyrender")
CAM = CameraConfig(width=96, height=96)

@pytest.fixture(scope="module")
def poses(small_flight):
    """(11, 4, 4): ten flight poses (varied frames and drones) and a level view east
    from 30 m over the map centre (upper half sky)."""
    picks = [small_flight.world_from_camera[5 * k, (5 * k + 3) % small_flight.n_drones]
             for k in range(10)]
    level = world_from_camera([0.0, 0.0, 30.0], camera_rotation(0.0, -10.0, 0.0))
    return np.stack(picks + [level])


@pytest.fixture(scope="module")
def views(gl_platform, small_scene, poses):
    """{backend: [View per pose]}, both backends live at once (as in one process)."""
    from swarmgen.render import make_renderer

    renderers = {}
    try:
        for name in BACKENDS:
            renderers[name] = make_renderer(name, small_scene, CAM)
        return {name: [r.render(T) for T in poses] for name, r in renderers.items()}
    finally:
        # pyrender first: MujocoRenderer.close frees its GL objects in whichever
        # context is current at the time
        for name in ("pyrender", "mujoco"):
            if name in renderers:
                renderers[name].close()


@pytest.fixture(scope="module")
def truth(small_scene, poses):
    """Ray cast of every pixel centre: dict of (N, H, W) arrays ``depth`` (planar,
    0 = miss or beyond far), ``hit``, ``class_id``, ``instance_id``, ``interior``
    (hit, and no depth edge or crease in the 3x3 neighbourhood)."""
    caster = RayCaster(small_scene)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    out = {k: [] for k in ("depth", "hit", "class_id", "instance_id", "interior")}
    for T in poses:
        o, d, per_metre = pixel_rays(K, T, rows.ravel(), cols.ravel())
        dist, face = caster.cast(o, d)
        depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(rows.shape)
        hit = (depth > 0) & (depth < CAM.far * 0.999)
        depth = np.where(hit, depth, 0.0)
        f = np.where(hit.ravel(), face, 0)
        out["depth"].append(depth)
        out["hit"].append(hit)
        out["class_id"].append(np.where(hit.ravel(), caster.class_id[f], 0).reshape(rows.shape))
        out["instance_id"].append(np.where(hit.ravel(), caster.instance_id[f], 0).reshape(rows.shape))
        out["interior"].append(interior_mask(depth, hit))  # planar patches (no edge or crease)
    return {k: np.stack(v) for k, v in out.items()}


def _stack(views, field):
    return np.stack([getattr(v, field) for v in views])


@pytest.mark.parametrize("backend", BACKENDS)
def test_view_format(views, backend):
    for v in views[backend]:
        assert v.rgb.shape == (CAM.height, CAM.width, 3) and v.rgb.dtype == np.uint8
        assert v.depth.shape == (CAM.height, CAM.width) and v.depth.dtype == np.float32
        assert v.segmentation.shape == v.depth.shape and v.segmentation.dtype == np.uint8
        assert v.instance.shape == v.depth.shape and v.instance.dtype == np.uint16
        assert np.all(np.isfinite(v.depth)) and v.depth.min() >= 0 and v.depth.max() < CAM.far


def test_ray_cast_sees_varied_content(truth):
    # guard against vacuous passes: plenty of interior pixels, several classes, sky
    assert truth["interior"].sum() > 0.5 * truth["hit"].size
    assert len(np.unique(truth["class_id"][truth["hit"]])) >= 4
    assert (~truth["hit"][-1]).mean() > 0.3  # the level view's sky


@pytest.mark.parametrize("backend", BACKENDS)
def test_depth_matches_ray_cast(views, truth, backend):
    depth = _stack(views[backend], "depth").astype(np.float64)
    m = truth["interior"]
    err = np.abs(depth[m] - truth["depth"][m])
    assert np.mean(err <= _tolerance(truth["depth"][m])) >= 0.99
    assert np.median(err) < 0.005
    # at every hit pixel (edges included) the backend hits something too
    assert np.mean(depth[truth["hit"]] > 0) >= 0.995


@pytest.mark.parametrize("backend", BACKENDS)
def test_labels_match_ray_cast(views, truth, backend):
    hit = truth["hit"]
    seg, inst = _stack(views[backend], "segmentation"), _stack(views[backend], "instance")
    assert np.mean(seg[hit] == truth["class_id"][hit]) >= 0.99
    assert np.mean(inst[hit] == truth["instance_id"][hit]) >= 0.99


@pytest.mark.parametrize("backend", BACKENDS)
def test_sky_is_empty(views, truth, backend):
    miss = ~truth["hit"]
    assert miss.sum() > 1000
    depth, seg = _stack(views[backend], "depth"), _stack(views[backend], "segmentation")
    inst = _stack(views[backend], "instance")
    empty = (depth[miss] == 0) & (seg[miss] == 0) & (inst[miss] == 0)
    assert np.mean(empty) >= 0.995
    # labels are consistent with depth everywhere: no id without depth, and vice versa
    assert np.array_equal(depth > 0, inst > 0)


def test_backends_agree(views):
    a, b = views["mujoco"], views["pyrender"]
    da, db = _stack(a, "depth").astype(np.float64), _stack(b, "depth").astype(np.float64)
    assert np.mean((da > 0) == (db > 0)) >= 0.995
    both = (da > 0) & (db > 0)
    assert np.mean(np.abs(da - db)[both] <= _tolerance(np.maximum(da, db)[both])) >= 0.99
    assert np.mean(_stack(a, "segmentation") == _stack(b, "segmentation")) >= 0.99
    assert np.mean(_stack(a, "instance") == _stack(b, "instance")) >= 0.99


@pytest.mark.parametrize("backend", BACKENDS)
def test_rgb_plausible(views, truth, backend):
    rgb = _stack(views[backend], "rgb").astype(np.float64)
    for img in rgb:
        assert img.mean() > 30, "too dark"
        assert img.reshape(-1, 3).std(0).min() > 8, "uniform"
    # the level view: its sky pixels are light blue, its top rows all sky
    sky = rgb[-1][~truth["hit"][-1]]
    r, g, b = sky.mean(0)
    assert b > 180 and b > g > r, (r, g, b)
    assert not truth["hit"][-1][:10].any()
    # the ground under a down-looking camera is not blue-tinted like the sky
    ground = rgb[:-1][truth["hit"][:-1]].mean(0)
    assert ground[2] < 0.9 * b


def test_rgb_backends_comparable(views, truth):
    # same textures and sun, different shading models: similar brightness, and most
    # pixels close; edges (anti-aliasing differs) excluded
    a = _stack(views["mujoco"], "rgb").astype(np.float64)
    b = _stack(views["pyrender"], "rgb").astype(np.float64)
    m = truth["interior"]
    assert abs(a[m].mean() / b[m].mean() - 1) < 0.1
    assert np.median(np.abs(a[m] - b[m]).max(-1)) < 16
    sky = ~truth["hit"]
    assert np.abs(a[sky].mean(0) - b[sky].mean(0)).max() < 12


def test_pyrender_options(gl_platform, small_scene, poses, views):
    """Shadow maps and MSAA off change the colour only; ids and depth stay exact."""
    from swarmgen.render import make_renderer

    r = make_renderer("pyrender", small_scene, CAM, shadows="map", msaa=0)
    try:
        out = [r.render(poses[k]) for k in (0, 4)]
    finally:
        r.close()
    for v, ref in zip(out, [views["pyrender"][0], views["pyrender"][4]]):
        assert np.array_equal(v.instance, ref.instance)
        assert np.array_equal(v.depth, ref.depth)
        assert not np.array_equal(v.rgb, ref.rgb)
        assert v.rgb.mean() > 30


_LEAK_SCRIPT = textwrap.dedent("""
    import os, sys, numpy as np
    from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig
    from swarmgen.render import make_renderer
    from swarmgen.scene import build_scene
    scene = build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
                        np.random.default_rng(0))
    T = np.eye(4); T[:3, :3] = np.diag([1.0, -1.0, -1.0]); T[2, 3] = 40.0  # looks down
    r = make_renderer("pyrender", scene, CameraConfig(width=64, height=64), gl="osmesa")
    def rss():
        return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    for _ in range(5):
        r.render(T)
    before = rss()
    for i in range(100):
        T[0, 3] = i * 0.5
        r.render(T)
    print(rss() - before, len(r._renderer._program_cache._program_cache))
    r.close()
""")


def test_pyrender_osmesa_does_not_leak(tmp_path):
    """On OSMesa, stock pyrender compiles (and leaks, ~3 MB) a shader program per draw."""
    from swarmgen.render.gl import probe

    if probe("osmesa") is None:
        pytest.skip(needs("OSMesa", "libosmesa6 (the Makefile's system packages) does not load here"))
    env = {k: v for k, v in os.environ.items()
           if k not in ("SWARMGEN_GL", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", _LEAK_SCRIPT], env=env, capture_output=True,
                         text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    growth_mb, programs = out.stdout.split()[-2:]
    assert int(programs) <= 3  # textured + flat id (+ shadow) programs, compiled once
    assert float(growth_mb) < 20, growth_mb
