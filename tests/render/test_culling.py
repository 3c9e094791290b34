"""Per-view culling (``render.culling``) draws less and never differently.

* the frustum test (:mod:`swarmgen.render.culling`) against an independent one: box
  corners taken into the OpenCV camera frame of ``swarmgen.flight`` and compared with
  the image bounds (a box is outside when all 8 corners are beyond one bound);
* every array of a View (rgb, depth, segmentation, instance) is bit-identical with
  culling on and off, for a default-scene shard (all 16 drones, several frames),
  views at the map's edges and corners looking at the horizon and outwards, shadow
  maps, MSAA, fog, moving traffic and a downtown scene; the culled renders must
  actually have culled (else the comparison proves nothing);
* a small dataset rendered with culling on and off has identical shards (every
  dataset in every shard file).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
    rng_for,
)
from swarmgen.flight import camera_rotation, intrinsics, plan_flight, world_from_camera
from swarmgen.render.culling import gl_frustum_planes, moved_boxes, part_boxes, visible
from tests.support import requires_module

sys.path.append(str(Path(__file__).resolve().parents[2] / "bench"))  # bench_renderer

FIELDS = ("rgb", "depth", "segmentation", "instance")


# --------------------------------------------------------------------- frustum test

def _corners(c, h):
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T  # (8, 3)
    return c[:, None, :] + signs[None] * h[:, None, :]  # (N, 8, 3)


def _outside_by_corners(T, K, w, h, near, far, corners):
    """Independent test: corners in the OpenCV camera frame (x right, y down, z
    forward); a box is outside when all its corners are beyond one image bound."""
    p = (corners - T[:3, 3]) @ T[:3, :3]  # (N, 8, 3) camera coordinates
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    tx, ty = (w / 2) / K[0, 0], (h / 2) / K[1, 1]  # half-extent tangents of the image
    beyond = [x < -tx * z, x > tx * z, y < -ty * z, y > ty * z, z < near, z > far]
    return np.any([b.all(axis=1) for b in beyond], axis=0)


def _gl_planes(T, K, w, h, near, far, **kw):
    """The planes from the camera as MuJoCo hands it to GL (forward = +z_cv, up = -y_cv)."""
    top = near * (h / 2) / K[1, 1]
    right = near * (w / 2) / K[0, 0]
    return gl_frustum_planes(T[:3, 3], T[:3, 2], -T[:3, 1], -right, right, -top, top, near, far, **kw)


def _random_boxes(rng, n):
    c = rng.uniform([-300, -300, -20], [300, 300, 60], (n, 3))
    h = rng.uniform(0.05, 15.0, (n, 3)) * rng.choice([0.01, 1.0], (n, 3))
    return c, h


def test_visible_agrees_with_the_corner_test_without_margin_and_is_a_superset_with_it():
    rng = np.random.default_rng(0)
    w, h, near, far = 224, 160, 0.5, 250.0
    K = intrinsics(w, h, 90.0)
    c, half = _random_boxes(rng, 4000)
    corners = _corners(c, half)
    n_out = 0
    for _k in range(12):
        R = camera_rotation(rng.uniform(0, 360), rng.uniform(-89, 0), rng.uniform(-20, 20))
        T = world_from_camera(rng.uniform([-100, -100, 5], [100, 100, 80]), R)
        outside = _outside_by_corners(T, K, w, h, near, far, corners)
        exact = visible(_gl_planes(T, K, w, h, near, far, margin=0.0, rel=0.0), c, half)
        # plane test == "all corners beyond one plane" (ties have probability 0)
        np.testing.assert_array_equal(exact, ~outside)
        kept = visible(_gl_planes(T, K, w, h, near, far), c, half)
        assert np.all(kept | ~exact) and kept.sum() >= exact.sum()
        n_out += outside.sum()
    assert 0.2 * 12 * len(c) < n_out < 0.95 * 12 * len(c)  # both kinds present


def test_points_inside_the_image_are_inside_the_planes():
    rng = np.random.default_rng(1)
    w, h, near, far = 160, 224, 0.5, 1000.0
    K = intrinsics(w, h, 70.0)
    T = world_from_camera(np.array([10.0, -5.0, 40.0]), camera_rotation(30.0, -50.0, 5.0))
    u, v = rng.uniform(-0.5, w - 0.5, 5000), rng.uniform(-0.5, h - 0.5, 5000)
    z = rng.uniform(near, far, 5000)
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=1)
    world = cam @ T[:3, :3].T + T[:3, 3]
    P = _gl_planes(T, K, w, h, near, far, margin=0.0, rel=1e-9)
    assert np.all(world @ P[:, :3].T + P[:, 3] >= -1e-9)


def test_a_shadow_volume_entering_the_view_keeps_its_box():
    w, h, near, far = 100, 100, 0.5, 500.0
    K = intrinsics(w, h, 60.0)
    T = world_from_camera(np.array([0.0, 0.0, 50.0]), camera_rotation(0.0, -90.0, 0.0))  # straight down
    P = _gl_planes(T, K, w, h, near, far)
    # a tall box beside the view (outside its footprint) with the sun low in the west:
    # rays travel east, so its shadow falls into the view only from the west side
    c = np.array([[-80.0, 0.0, 10.0], [80.0, 0.0, 10.0]])
    half = np.array([[2.0, 2.0, 10.0], [2.0, 2.0, 10.0]])
    light = np.array([1.0, 0.0, -0.3]) / np.linalg.norm([1.0, 0.0, -0.3])
    assert not visible(P, c, half).any()
    np.testing.assert_array_equal(visible(P, c, half, light=light), [True, False])
    # independent check: points of the west box swept along the rays reach the view
    s = c[0] + np.linspace(0, 400, 2000)[:, None] * light
    cam = (s - T[:3, 3]) @ T[:3, :3]
    px = cam[:, :2] / cam[:, 2:] * K[0, 0] + K[0, 2]
    assert np.any((cam[:, 2] > near) & (np.abs(px - K[0, 2]) < w / 2).all(axis=1))


def test_only_boxes_reaching_the_shadow_maps_cylinder_cast():
    w, h, near, far = 100, 100, 0.5, 500.0
    K = intrinsics(w, h, 60.0)
    T = world_from_camera(np.array([0.0, 0.0, 50.0]), camera_rotation(0.0, -90.0, 0.0))
    P = _gl_planes(T, K, w, h, near, far)
    light = np.array([1.0, 0.0, -0.3]) / np.linalg.norm([1.0, 0.0, -0.3])
    c = np.array([[-80.0, 0.0, 10.0], [-80.0, 30.0, 10.0]])
    half = np.array([[2.0, 2.0, 10.0], [2.0, 2.0, 10.0]])
    point = c[0] - 300 * light  # the axis passes through box 0; box 1 is 30 m beside it
    np.testing.assert_array_equal(visible(P, c, half, light=light, light_axis=(point, 5.0)), [True, False])
    np.testing.assert_array_equal(visible(P, c, half, light=light, light_axis=(point, 5.0), light_pad=25.0),
                                  [True, True])


def test_moved_boxes_contain_the_moved_vertices():
    rng = np.random.default_rng(2)
    verts = [rng.normal(size=(30, 3)) * [4, 2, 1] + rng.uniform(-50, 50, 3) for _ in range(20)]
    c, h = part_boxes(verts)
    a = rng.uniform(0, 2 * np.pi, 20)
    D = np.tile(np.eye(4), (20, 1, 1))
    D[:, 0, 0], D[:, 0, 1], D[:, 1, 0], D[:, 1, 1] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    D[:, :3, 3] = rng.uniform(-10, 10, (20, 3))
    c2, h2 = moved_boxes(c, h, D)
    for v, Di, ci, hi in zip(verts, D, c2, h2):
        moved = v @ Di[:3, :3].T + Di[:3, 3]
        assert np.all(np.abs(moved - ci) <= hi + 1e-9)


# --------------------------------------------------------------------- renders

def _pair(backend, scene, camera, shadows="baked", msaa=0):
    from swarmgen.render import make_renderer

    return (make_renderer(backend, scene, camera, shadows, "auto", msaa, culling=False),
            make_renderer(backend, scene, camera, shadows, "auto", msaa, culling=True))


def _assert_same(off, on, poses, times=None):
    """Every array equal for every pose; returns the geoms drawn with culling per view."""
    drawn = []
    for k, T in enumerate(poses):
        t = 0.0 if times is None else float(times[k])
        a, b = off.render(T, t), on.render(T, t)
        for f in FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            assert _bit_equal(x, y), f"{f} differs at view {k} (t = {t})"
        drawn.append(getattr(on, "drawn", None))
    return drawn


def _edge_poses(scene, heights=(3.0, 40.0)):
    """Cameras at the map's corners and edge midpoints looking outwards at the horizon,
    inwards across the map (level and 10 deg down) and along the edge."""
    (x0, y0, _), (x1, y1, _) = np.asarray(scene.bounds)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    out = []
    for x, y in [(x0, y0), (x1, y1), (x0, y1), (x1, cy), (cx, y0)]:
        inward = np.degrees(np.arctan2(cy - y, cx - x))
        for z in heights:
            for yaw, pitch in [(inward + 180, 0.0), (inward, 0.0), (inward, -10.0), (inward + 90, -3.0)]:
                out.append(world_from_camera(np.array([x, y, z]), camera_rotation(yaw, pitch, 0.0)))
    return out


@pytest.fixture(scope="module")
def default_scene():
    from swarmgen.scene import build_scene

    base = DatasetConfig()
    return build_scene(base.scene, rng_for(base.scene_seed, "scene"))


@pytest.fixture(scope="module")
def default_pair(default_scene):
    """(culling off with the passes drawn and read in turn: bench/bench_renderer.py's
    switches; the product renderer: culling on, both passes submitted before either is
    read)."""
    from bench_renderer import bench_renderer

    from swarmgen.render import make_renderer
    from swarmgen.render.mujoco_backend import MujocoRenderer

    camera = DatasetConfig().trajectory.camera
    off = bench_renderer(default_scene, camera, "baked", "auto", 0, culling=False)
    on = make_renderer("mujoco", default_scene, camera, "baked", "auto", 0, culling=True)
    off.overlap = False
    assert type(on) is MujocoRenderer and on.culling and not off.culling
    yield off, on
    off.close()
    on.close()


def test_default_shard_views_are_identical_and_culled(default_pair):
    """The paper's flight, default 224 x 224 camera: 4 frames of a shard, all 16 drones."""
    base = DatasetConfig()
    plan = plan_flight(base.trajectory, rng_for(base.seed, "flight"))
    frames = [0, 17, 33, 49]  # the first shard's frames (frames_per_shard = 50)
    poses = plan.world_from_camera[frames].reshape(-1, 4, 4)
    assert len(poses) == 16 * len(frames)
    off, on = default_pair
    drawn = np.array(_assert_same(off, on, poses))
    assert off.drawn == off.model.ngeom
    assert np.all(drawn < off.model.ngeom) and np.median(drawn) < 0.5 * off.model.ngeom


def test_map_edge_and_horizon_views_are_identical(default_pair, default_scene):
    off, on = default_pair
    drawn = np.array(_assert_same(off, on, _edge_poses(default_scene)))
    assert np.any(drawn < 0.7 * off.model.ngeom)  # outward views cull most of the map


def _near_light_axis(scene):
    """Cameras close to the shadow map's small square (MuJoCo's covers 2 x 2 m around
    the sun's ray through the world origin), looking at it from four sides."""
    ground = np.zeros(3)  # the light sits at 500 m along the sun direction, aimed at the origin
    out = []
    for yaw in (0.0, 90.0, 180.0, 270.0):
        R = camera_rotation(yaw, -50.0, 0.0)
        out.append(world_from_camera(ground - R[:, 2] * 6.0, R))
    return out


@pytest.mark.parametrize("shadows,msaa,condition", [("map", 0, "clear_morning"), ("baked", 4, "foggy"),
                                                    ("off", 0, "clear_sunset")])
def test_shadow_maps_msaa_and_atmosphere_are_identical(default_scene, shadows, msaa, condition):
    from swarmgen.render import make_renderer
    from swarmgen.scene.lighting import relight

    base = DatasetConfig()
    scene = relight(default_scene, base.scene.condition_table()[condition])
    camera = CameraConfig(width=128, height=96)
    plan = plan_flight(dataclasses.replace(base.trajectory, camera=camera), rng_for(base.seed, "flight"))
    poses = (list(plan.world_from_camera[[5, 40]].reshape(-1, 4, 4)[::3]) + _edge_poses(scene, (20.0,))[::3]
             + _near_light_axis(scene))
    off, on = _pair("mujoco", scene, camera, shadows, msaa)
    try:
        drawn = np.array(_assert_same(off, on, poses))
        if shadows == "map":  # the shadow map is in play in the views near its axis
            flat = make_renderer("mujoco", scene, camera, "off", "auto", msaa)
            try:
                assert any(not np.array_equal(on.render(T).rgb, flat.render(T).rgb)
                           for T in _near_light_axis(scene))
            finally:
                flat.close()
    finally:
        off.close()
        on.close()
    assert np.median(drawn) < off.model.ngeom


def test_moving_traffic_is_identical():
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0)), traffic="moving")
    scene = build_scene(cfg, np.random.default_rng(0))
    tr = scene.traffic
    assert tr is not None and tr.moving.sum() >= 4
    camera = CameraConfig(width=96, height=96)
    poses, times = [], []
    for t in (0.0, 6.5, 19.0):
        pos = tr.states([t])["position"][0][tr.moving]
        for k, (x, y, _) in enumerate(pos[:4]):
            R = camera_rotation(45.0 + 90.0 * k, -55.0, 0.0)
            poses.append(world_from_camera(np.array([x, y, 0.0]) - R[:, 2] * (30.0 / -R[2, 2]), R))
            times.append(t)
    off, on = _pair("mujoco", scene, camera)
    try:
        drawn = np.array(_assert_same(off, on, poses, times))
    finally:
        off.close()
        on.close()
    assert np.all(drawn < off.model.ngeom)


def test_downtown_views_are_identical():
    from swarmgen.scene import build_scene

    cfg = SceneConfig(generator="downtown")
    scene = build_scene(cfg, np.random.default_rng(5))
    camera = CameraConfig(width=128, height=128)
    traj = TrajectoryConfig(drones=6, frames=30, camera=camera)
    plan = plan_flight(traj, np.random.default_rng(7))
    poses = list(plan.world_from_camera[[0, 29]].reshape(-1, 4, 4)) + _edge_poses(scene, (30.0,))[::2]
    off, on = _pair("mujoco", scene, camera)
    try:
        drawn = np.array(_assert_same(off, on, poses))
    finally:
        off.close()
        on.close()
    assert np.median(drawn) < off.model.ngeom


def test_pyrender_takes_the_flag_and_renders_the_same(default_scene):
    """pyrender draws three merged meshes (nothing to cull): the flag is accepted and
    the arrays are the same."""
    requires_module("pyrender", "the pyrender extra: pip install 'swarmgen[pyrender]'")
    camera = CameraConfig(width=64, height=64)
    off, on = _pair("pyrender", default_scene, camera)
    try:
        assert (off.culling, on.culling) == (False, True)
        _assert_same(off, on, _edge_poses(default_scene, (30.0,))[:4])
    finally:
        off.close()
        on.close()


# --------------------------------------------------------------------- render job

def _shard_arrays(root):
    out = {}
    for path in sorted(root.rglob("*.h5")):
        with h5py.File(path, "r") as f:
            def grab(name, obj, rel=path.relative_to(root)):  # noqa: B008 (this file's path, bound now)
                if isinstance(obj, h5py.Dataset):
                    out[f"{rel}:{name}"] = obj[()]
            f.visititems(grab)
    return out


def _bit_equal(a, b) -> bool:
    """Same type, shape and bits (NaNs included)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind == "O":
        return a.tolist() == b.tolist()
    return a.tobytes() == b.tobytes()


def _small_dataset(culling: bool) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=4, frames=6, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=64, height=48))
    return DatasetConfig(seed=3, scene=scene, trajectory=traj,
                         render=RenderConfig(frames_per_shard=2, culling=culling, modalities=("boxes", "normals")))


def test_a_dataset_rendered_with_and_without_culling_is_identical(tmp_path, monkeypatch):
    """Every dataset of every shard file, rendered by a job whose renderer culls and by
    one whose renderer does not (the renderers are made with the flag forced and
    checked, whatever the job passes)."""
    import swarmgen.pipeline.resources as render  # where the job's resources make their renderer
    from swarmgen.pipeline.render import close_renderers, render_dataset

    made, original = [], render.make_renderer
    arrays = {}
    for culling in (False, True):
        def forced(*args, culling_=culling, **kw):
            kw["culling"] = culling_
            made.append(original(*args, **kw))
            return made[-1]

        monkeypatch.setattr(render, "make_renderer", forced)
        close_renderers()
        render_dataset(_small_dataset(culling), tmp_path / str(culling), progress=False)
        close_renderers()
        assert made and made[-1].culling is culling
        arrays[culling] = _shard_arrays(tmp_path / str(culling))
    assert len(arrays[True]) >= 3 * 10 and arrays[True].keys() == arrays[False].keys()
    for k in arrays[True]:
        assert _bit_equal(arrays[False][k], arrays[True][k]), k


def test_the_render_job_passes_render_culling_to_its_renderer(tmp_path, monkeypatch):
    import swarmgen.pipeline.resources as render  # where the job's resources make their renderer
    from swarmgen.pipeline.render import close_renderers, render_dataset

    made, original = [], render.make_renderer

    def watched(*args, **kw):
        made.append(original(*args, **kw))
        return made[-1]

    monkeypatch.setattr(render, "make_renderer", watched)
    close_renderers()
    cfg = _small_dataset(False)
    cfg = dataclasses.replace(cfg, trajectory=dataclasses.replace(cfg.trajectory, frames=2))
    render_dataset(cfg, tmp_path / "d", progress=False)
    close_renderers()
    assert made and made[-1].culling is False
