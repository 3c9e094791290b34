"""Vehicle boxes (swarmgen.render.truth.boxes) on rendered views of a scene with moving
traffic, each against a computation written here: tight boxes and pixel counts from the
instance masks directly; projected 3-D boxes from corners built and projected here;
silhouettes from a ray cast (tools.raycast.TriangleCaster) of the vehicle's own
triangles at every pixel centre; a vehicle no drone sees keeps its row with zeros."""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, SceneConfig, rng_for
from swarmgen.flight import camera_rotation, intrinsics, pixel_rays, world_from_camera
from swarmgen.pipeline.render import vehicle_table
from swarmgen.render.truth.boxes import VehicleMeshes, box_corners, projected_bounds, vehicle_boxes
from swarmgen.tools.raycast import TriangleCaster

CAM = CameraConfig(width=96, height=80)
TIMES = (3.0, 11.5)
NEAR = CAM.near


@pytest.fixture(scope="module")
def scene():
    from swarmgen.scene import build_scene

    cfg = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)), traffic="moving")
    s = build_scene(cfg, rng_for(4, "scene"))
    assert s.traffic is not None and s.traffic.moving.sum() >= 3
    return s


def _poses(scene, t):
    """(6, 4, 4): oblique views from 15-30 m onto moving vehicles, one high wide view
    and one looking away from every vehicle (up into the sky)."""
    tr = scene.traffic
    pos = tr.states([t])["position"][0][tr.moving]
    out = []
    for k, (x, y, _) in enumerate(pos[:4]):
        R = camera_rotation(30.0 + 90.0 * k, -50.0 - 5 * k, 0.0)
        fwd = R[:, 2]
        height = 15.0 + 5 * k
        eye = np.array([x + 3.0 * (k - 1.5), y, 0.0]) - fwd * (height / -fwd[2])
        out.append(world_from_camera(eye, R))
    out.append(world_from_camera([0.0, 0.0, 60.0], camera_rotation(0.0, -89.0, 0.0)))
    out.append(world_from_camera([0.0, 0.0, 5.0], camera_rotation(0.0, 80.0, 0.0)))  # sky
    return np.stack(out)


@pytest.fixture(scope="module")
def frames(gl_platform, scene):
    """Per time: (poses (N, 4, 4), instance (N, H, W)), rendered by the default backend."""
    from swarmgen.render import make_renderer

    out = []
    with make_renderer("mujoco", scene, CAM) as r:
        for t in TIMES:
            T = _poses(scene, t)
            out.append((T, np.stack([r.render(Ti, time=t).instance for Ti in T])))
    return out


@pytest.fixture(scope="module")
def labels(scene, frames):
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    veh = vehicle_table(scene, np.array(TIMES))
    meshes = VehicleMeshes(scene)
    return K, veh, [vehicle_boxes(inst, T, K, veh, f, meshes, TIMES[f], NEAR) for f, (T, inst) in enumerate(frames)]


def test_shapes_and_dtypes(scene, frames, labels):
    _, veh, out = labels
    N, V = len(frames[0][0]), len(scene.traffic.part_index)
    for lab in out:
        for k in ("box2d", "box2d_projected"):
            assert lab[k].shape == (N, V, 4) and lab[k].dtype == np.float32
        for k in ("visible_pixels", "silhouette_pixels"):
            assert lab[k].shape == (N, V) and lab[k].dtype == np.int32
        for k in ("visible_fraction", "truncation"):
            assert lab[k].shape == (N, V) and lab[k].dtype == np.float32
            assert np.all((lab[k] >= 0) & (lab[k] <= 1))


def test_box2d_are_the_instance_masks_bounds(frames, labels):
    _, veh, out = labels
    seen = 0
    for (T, inst), lab in zip(frames, out):
        for n in range(len(T)):
            for v, iid in enumerate(veh["instance_id"]):
                rows, cols = np.nonzero(inst[n] == iid)
                assert lab["visible_pixels"][n, v] == len(rows)
                if len(rows) == 0:
                    assert np.all(np.isnan(lab["box2d"][n, v]))
                    continue
                seen += 1
                want = [cols.min() - 0.5, rows.min() - 0.5, cols.max() + 0.5, rows.max() + 0.5]
                np.testing.assert_array_equal(lab["box2d"][n, v], np.float32(want))
    assert seen >= 8, seen


def _corners_here(p, size, yaw):
    """The 8 corners of one box, written out independently of box_corners."""
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    out = []
    for dx in (-0.5, 0.5):
        for dy in (-0.5, 0.5):
            for dz in (-0.5, 0.5):
                out.append(p + R @ (np.array([dx, dy, dz]) * size))
    return np.array(out)


def test_projected_box_corners(scene, frames, labels):
    K, veh, out = labels
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    compared = 0
    for f, ((T, _), lab) in enumerate(zip(frames, out)):
        corners = box_corners(veh["position"][f], veh["size"], veh["heading"][f])
        for v in range(len(veh["instance_id"])):
            C = _corners_here(veh["position"][f, v], veh["size"][v], veh["heading"][f, v])
            np.testing.assert_allclose(np.sort(corners[v], 0), np.sort(C, 0), atol=1e-9)
            for n, Tn in enumerate(T):
                cam = (np.linalg.inv(Tn) @ np.c_[C, np.ones(8)].T).T[:, :3]
                if np.all(cam[:, 2] > NEAR):
                    u, w = fx * cam[:, 0] / cam[:, 2] + cx, fy * cam[:, 1] / cam[:, 2] + cy
                    np.testing.assert_allclose(lab["box2d_projected"][n, v], [u.min(), w.min(), u.max(), w.max()],
                                               rtol=1e-5, atol=1e-3)
                    compared += 1
                elif np.all(cam[:, 2] <= NEAR):
                    assert np.all(np.isnan(lab["box2d_projected"][n, v]))
    assert compared > 50
    # where a box straddles the near plane: the bounds of dense samples of its surface in
    # front of the plane lie inside the clipped box's bounds and reach them
    T = world_from_camera([0.0, 0.0, 1.0], camera_rotation(0.0, 0.0, 0.0))[None]  # level, looking north
    box = box_corners(np.array([[0.3, 1.0, 1.0]]), np.array([[4.0, 2.0, 1.5]]), np.array([0.4]))
    got = projected_bounds(box, T, K, NEAR)[0, 0]
    g = np.linspace(-0.5, 0.5, 201)
    a, b = np.meshgrid(g, g)
    pts = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            q = np.zeros((a.size, 3))
            q[:, axis] = side
            q[:, (axis + 1) % 3], q[:, (axis + 2) % 3] = a.ravel(), b.ravel()
            pts.append(q)
    q = np.concatenate(pts) * [4.0, 2.0, 1.5]
    c, s = np.cos(0.4), np.sin(0.4)
    X = np.c_[c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1], q[:, 2]] + [0.3, 1.0, 1.0]
    cam = (np.linalg.inv(T[0]) @ np.c_[X, np.ones(len(X))].T).T[:, :3]
    cam = cam[cam[:, 2] > NEAR]
    assert 0 < len(cam) < len(X)  # it does straddle
    u, w = fx * cam[:, 0] / cam[:, 2] + cx, fy * cam[:, 1] / cam[:, 2] + cy
    want = np.array([u.min(), w.min(), u.max(), w.max()])
    assert np.all(got[:2] <= want[:2] + 1e-9) and np.all(got[2:] >= want[2:] - 1e-9)
    np.testing.assert_allclose(got, want, rtol=0.02, atol=2.0)


@pytest.fixture(scope="module")
def silhouette_cast(scene):
    """(f, n, v, rays) -> the rays that hit vehicle ``v`` (its own triangles at frame
    ``f``'s time) from view ``n``: a float64 ray cast, done once for both methods."""
    meshes, memo = VehicleMeshes(scene), {}

    def cast(f, n, v, o, d):
        if (f, n, v) not in memo:
            tv = meshes.at(TIMES[f])[meshes.vehicle == v]
            lo, hi = tv.reshape(-1, 3).min(0) - 1e-3, tv.reshape(-1, 3).max(0) + 1e-3
            dist, _ = TriangleCaster(tv, [0], [len(tv)], lo[None], hi[None], chunk=2048).cast(o, d)
            memo[f, n, v] = np.isfinite(dist)
        return memo[f, n, v]

    return cast


@pytest.mark.parametrize("method", ["pieces", "triangles"])
def test_silhouettes_against_a_ray_cast(scene, frames, labels, silhouette_cast, method):
    """Silhouette pixels (in the image and in the window around it) equal a ray cast of
    the vehicle's own triangles, posed at the frame's time, through every pixel centre;
    the visible pixels lie inside it (the renderer may take a silhouette-edge tie).
    Both methods: convex pieces (the neighbourhood's vehicles) and triangles (any mesh)."""
    K, veh, out = labels
    meshes = VehicleMeshes(scene)
    assert meshes.pieces  # every vehicle of the neighbourhood is a union of convex pieces
    if method == "triangles":
        meshes.pieces = False
        out = [vehicle_boxes(inst, T, K, veh, f, meshes, TIMES[f], NEAR) for f, (T, inst) in enumerate(frames)]
    H, W = CAM.height, CAM.width
    rows, cols = np.mgrid[-H:2 * H, -W:2 * W]  # the image and one image size around it
    inside = ((rows >= 0) & (rows < H) & (cols >= 0) & (cols < W)).ravel()
    pairs = truncated = outside_px = visible_px = 0
    for f, ((T, inst), lab) in enumerate(zip(frames, out)):
        for n in range(len(T)):
            o, d, _ = pixel_rays(K, T[n], rows.ravel(), cols.ravel())
            for v in np.flatnonzero(lab["silhouette_pixels"][n] + lab["visible_pixels"][n] > 0):
                sil = silhouette_cast(f, n, v, o, d)
                assert lab["silhouette_pixels"][n, v] == int((sil & inside).sum()), (f, n, v)
                want_trunc = 1.0 - (sil & inside).sum() / sil.sum()
                np.testing.assert_allclose(lab["truncation"][n, v], want_trunc, atol=1e-6)
                mask = (inst[n] == veh["instance_id"][v]).ravel()
                in_img = sil.reshape(rows.shape)[H:2 * H, W:2 * W].ravel()
                outside_px += int((mask & ~in_img).sum())
                visible_px += int(mask.sum())
                np.testing.assert_allclose(lab["visible_fraction"][n, v],
                                           min(1.0, mask.sum() / max(in_img.sum(), 1)), rtol=1e-6)
                pairs += 1
                truncated += 0 < want_trunc < 1
    print(f"{pairs} pairs, {truncated} truncated, {outside_px} of {visible_px} visible pixels off the silhouette")
    assert pairs >= 10 and truncated >= 1, (pairs, truncated)
    assert outside_px <= 0.01 * visible_px, (outside_px, visible_px)


def test_unseen_vehicles_are_kept_with_visibility_zero(scene, frames, labels):
    _, veh, out = labels
    V = len(veh["instance_id"])
    for (T, _inst), lab in zip(frames, out):
        assert lab["box2d"].shape[1] == V  # every vehicle has its row
        sky = len(T) - 1  # the view up into the sky sees no vehicle
        assert np.all(lab["visible_pixels"][sky] == 0) and np.all(lab["silhouette_pixels"][sky] == 0)
        assert np.all(np.isnan(lab["box2d"][sky])) and np.all(lab["visible_fraction"][sky] == 0)
        assert np.all(lab["truncation"][sky] == 1)
        nobody = np.flatnonzero(lab["visible_pixels"].sum(0) == 0)
        assert len(nobody) > 0  # some vehicle no drone sees: zeros and NaN boxes, kept
        assert np.all(np.isnan(lab["box2d"][:, nobody])) and np.all(lab["visible_fraction"][:, nobody] == 0)
        seen = np.flatnonzero(lab["visible_pixels"].sum(0) > 0)
        assert len(seen) > 0 and np.all(lab["visible_fraction"][:, seen].max(0) > 0)


def test_a_frame_whose_views_show_no_piece_of_some_rank(gl_platform):
    """Regression: parked traffic, seed 11, two frames rendered with boxes failed when one
    piece rank (e.g. the wheels) had no piece in any view; now it gives a table per vehicle."""
    from swarmgen.pipeline.render import close_renderers, render_shard_data
    from tests.data._labels import config

    try:
        data = render_shard_data(config(traffic="parked", frames=2, seed=11, modalities=("boxes",)), 0)
    finally:
        close_renderers()
    V = len(data.vehicles["instance_id"])
    assert V > 0 and data.extras["box2d"].shape[2] == V
    vis = data.extras["visible_pixels"]
    for f in range(2):  # the visible pixel counts are the instance masks' sizes
        for d in range(data.instance.shape[1]):
            want = [(data.instance[f, d] == i).sum() for i in data.vehicles["instance_id"]]
            np.testing.assert_array_equal(vis[f, d], want)
