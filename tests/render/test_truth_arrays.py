"""The optional truths of a rendered shard against independent computations.

A small dataset with moving traffic is rendered through the real render job
(``render_shard_data``, MuJoCo); each truth is then recomputed without the code under
test: normals and 3-D points from a float64 ray cast of the scene posed at the frame's
time (tests/support.RayCaster, tools/raycast.py), vehicle motion from the
shard's vehicle table (box centre and heading), projection with flight.camera.project.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrafficConfig,
    TrajectoryConfig,
)
from swarmgen.flight import pixel_rays, project
from tests.support import RayCaster

N, F, H, W = 4, 6, 40, 48


def config(fps: int = F, modalities=("all",)) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(160.0, 160.0), cars_per_road_km=60.0),
                        traffic=TrafficConfig(mode="moving"))
    traj = TrajectoryConfig(drones=N, frames=F, duration=F * 0.1, path=PathConfig(amplitude=(30.0, 30.0)),
                            camera=CameraConfig(width=W, height=H))
    return DatasetConfig(seed=5, scene=scene, trajectory=traj,
                         render=RenderConfig(frames_per_shard=fps, modalities=modalities))


@pytest.fixture(scope="module")
def shard(gl_platform):
    from swarmgen.pipeline.render import close_renderers, job_scene, render_shard_data

    cfg = config()
    try:
        data = render_shard_data(cfg, 0)
    finally:
        close_renderers()
    return cfg, job_scene(cfg), data


def ray_cast(scene, data, f):
    """Per drone of frame f: (hit point (H*W, 3) world or nan, face normal (H*W, 3) world
    facing the camera, instance (H*W,))."""
    caster = RayCaster(scene, time=float(data.time[f]))
    tri = caster.v0, caster.e1, caster.e2
    rows, cols = np.mgrid[0:H, 0:W]
    out = []
    for d in range(N):
        o, r, per_metre = pixel_rays(data.intrinsics, data.world_from_camera[f, d], rows.ravel(), cols.ravel())
        dist, face = caster.cast(o, r)
        hit = np.isfinite(dist) & (dist * per_metre < 0.999 * CameraConfig().far)
        X = np.where(hit[:, None], o + r * np.where(hit, dist, 0)[:, None], np.nan)
        n = np.cross(tri[1][face], tri[2][face])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n[np.einsum("ij,ij->i", n, r) > 0] *= -1
        inst = np.where(hit, caster.instance_id[face], 0)
        out.append((X, n, inst))
    return out


def test_shard_holds_every_truth(shard):
    cfg, _, data = shard
    from swarmgen.config.render import TRUTH_DATASETS

    assert set(data.extras) == {d for ds in TRUTH_DATASETS.values() for d in ds}  # all: every truth
    assert data.extras["normals"].dtype == np.float16 and data.extras["covisibility"].dtype == np.uint8


def test_normals_equal_the_ray_cast_face_normals(shard):
    _, scene, data = shard
    stored = data.extras["normals"].astype(np.float64)
    ok = total = 0
    errors = []
    for f in (0, F - 1):
        for d, (_X, n, inst) in enumerate(ray_cast(scene, data, f)):
            same = (inst == data.instance[f, d].ravel()) & (inst > 0)
            R = data.world_from_camera[f, d, :3, :3]
            want = n[same] @ R                      # camera frame: R^T n
            got = stored[f, d].reshape(-1, 3)[same]
            ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", want, got) /
                                               np.linalg.norm(got, axis=1), -1, 1)))
            errors.append(ang)
            ok += int((ang < 0.5).sum())
            total += int(same.sum())
    errors = np.concatenate(errors)
    assert total > 5000
    assert ok / total > 0.97, (ok / total, np.percentile(errors, [50, 99]))
    assert np.median(errors) < 0.1  # float16 storage: ~0.03 degrees
    # nothing hit: the zero vector; elsewhere unit length (float16)
    length = np.linalg.norm(stored, axis=-1)
    assert np.all(length[data.depth == 0] == 0)
    assert np.abs(length[data.depth > 0] - 1).max() < 2e-3


def _vehicle_motion(data, f, g, inst, X):
    """Move the points X (P, 3) of vehicle instances ``inst`` from frame f to frame g
    with the shard's vehicle table: rigid motion of the box (centre, heading about z)."""
    v = data.vehicles
    out = X.copy()
    for k, iid in enumerate(v["instance_id"]):
        sel = inst == iid
        if not sel.any() or not v["moving"][k]:
            continue
        a, b = v["heading"][f, k], v["heading"][g, k]
        rot = lambda h: np.array([[np.cos(h), -np.sin(h), 0], [np.sin(h), np.cos(h), 0], [0, 0, 1]])  # noqa: E731
        out[sel] = (X[sel] - v["position"][f, k]) @ (rot(b) @ rot(a).T).T + v["position"][g, k]
    return out


@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_flow_equals_reprojected_ray_cast_points(shard, direction):
    _, scene, data = shard
    flow, flags = data.extras[f"flow_{direction}"], data.extras["flow_valid"][..., int(direction == "backward")]
    step = 1 if direction == "forward" else -1
    rows, cols = np.mgrid[0:H, 0:W]
    err_static, err_moving, err_if_static = [], [], []
    moving_ids = set(data.vehicles["instance_id"][data.vehicles["moving"] == 1].tolist())
    for f in range(F):
        g = f + step
        if not 0 <= g < F:  # the flight's first / last frame: no flow that way, only the surface flag
            assert np.all(flow[f] == 0) and np.array_equal(flags[f], (data.depth[f] > 0).astype(np.uint8))
            continue
        for d, (X, _, inst) in enumerate(ray_cast(scene, data, f)):
            use = (flags[f, d].ravel() == 7) & (inst == data.instance[f, d].ravel()) & (inst > 0)
            X2 = _vehicle_motion(data, f, g, inst[use], X[use])
            uv, z = project(X2, data.world_from_camera[g, d], data.intrinsics)
            want = uv - np.stack([cols.ravel()[use], rows.ravel()[use]], 1)
            got = flow[f, d].reshape(-1, 2)[use]
            err = np.linalg.norm(got - want, axis=1)
            mov = np.isin(inst[use], list(moving_ids))
            err_static.append(err[~mov])
            err_moving.append(err[mov])
            uv0, _ = project(X[use][mov], data.world_from_camera[g, d], data.intrinsics)  # as if parked
            still = uv0 - np.stack([cols.ravel()[use][mov], rows.ravel()[use][mov]], 1)
            err_if_static.append(np.linalg.norm(got[mov] - still, axis=1))
    es, em = np.concatenate(err_static), np.concatenate(err_moving)
    assert len(es) > 5000 and len(em) > 30, (len(es), len(em))  # moving vehicles are in view
    assert np.percentile(es, 99) < 0.05 and np.percentile(em, 99) < 0.05, (np.percentile(es, 99), np.percentile(em, 99))
    # the vehicles' own motion is in the flow (not only the camera's): ignoring it is far off
    assert np.median(np.concatenate(err_if_static)) > 0.3


def test_warping_the_next_frame_by_the_flow_gives_this_frame(shard):
    import cv2

    _, _, data = shard
    flow, flags = data.extras["flow_forward"], data.extras["flow_valid"][..., 0]
    rows, cols = np.mgrid[0:H, 0:W].astype(np.float32)
    agree = total = 0
    mae_flow, mae_still = [], []
    for f in range(F - 1):
        for d in range(N):
            mx, my = cols + flow[f, d, ..., 0], rows + flow[f, d, ..., 1]
            nxt = data.instance[f + 1, d]
            # ids are compared where the landing point's 3 x 3 neighbourhood in frame t+1 is
            # one instance (nearest sampling at a part's border may round to its neighbour)
            lo = cv2.erode(nxt, np.ones((3, 3), np.uint8))
            hi = cv2.dilate(nxt, np.ones((3, 3), np.uint8))
            interior = cv2.remap((lo == hi).astype(np.uint8), mx, my, cv2.INTER_NEAREST) == 1
            valid = (flags[f, d] == 7)
            inst = cv2.remap(nxt, mx, my, cv2.INTER_NEAREST)
            agree += int((inst == data.instance[f, d])[valid & interior].sum())
            total += int((valid & interior).sum())
            rgb = cv2.remap(data.rgb[f + 1, d], mx, my, cv2.INTER_LINEAR).astype(np.float64)
            m = valid
            mae_flow.append(np.abs(rgb - data.rgb[f, d])[m].mean())
            mae_still.append(np.abs(data.rgb[f + 1, d].astype(np.float64) - data.rgb[f, d])[m].mean())
    assert total > 5000 and agree / total > 0.995, agree / total
    # colour: bilinear resampling of textures at 48 x 40 blurs, so not exact; the flow
    # still removes most of the difference between consecutive frames
    assert np.mean(mae_flow) < 0.6 * np.mean(mae_still), (np.mean(mae_flow), np.mean(mae_still))


def test_covisibility_bits_and_overlap(shard):
    _, _, data = shard
    bits, overlap = data.extras["covisibility"], data.extras["overlap"]
    assert np.all(bits >> N == 0) and np.all(bits[data.depth == 0] == 0)
    for f in range(F):
        for i in range(N):
            valid = data.depth[f, i] > 0
            assert not np.any((bits[f, i] >> i) & 1)
            for j in range(N):
                want = 1.0 if i == j else ((bits[f, i][valid] >> j) & 1).mean()
                np.testing.assert_allclose(overlap[f, i, j], want, rtol=1e-6)
    assert 0 < overlap[:, ~np.eye(N, dtype=bool)].mean() < 1


def test_same_arrays_for_any_shard_split_and_worker_count(gl_platform, shard, tmp_path):
    """Flow at a shard's edges renders the neighbour frame: splitting the flight into
    shards of 4 frames over 2 workers gives the one-shard arrays bit for bit."""
    from swarmgen.pipeline.render import render_dataset
    from swarmgen.store import read_shard

    _, _, whole = shard
    out = tmp_path / "split"
    render_dataset(config(fps=4), out, workers=2, progress=False)
    parts = [read_shard(out / f"shard-0000{i}.h5") for i in range(2)]
    for name, arr in whole.extras.items():
        joined = np.concatenate([p.extras[name] for p in parts])
        assert joined.tobytes() == arr.tobytes(), name


def test_default_render_stores_no_truths_and_keeps_its_identity():
    from swarmgen.pipeline.render import identity

    assert RenderConfig().modalities == ("rgb", "depth", "segmentation", "instance")
    assert "modalities" not in identity(DatasetConfig())["render"]  # config hash as before truths existed
    assert "modalities" in identity(config())["render"]
    assert RenderConfig(modalities=("flow", "normals")).modalities == (
        "rgb", "depth", "segmentation", "instance", "normals", "flow")


def test_truth_names_match_the_config():
    from swarmgen.config.render import TRUTH_DATASETS, TRUTH_MODALITIES
    from swarmgen.pipeline.truths import TRUTHS
    from swarmgen.store import EXTRA_SCHEMA

    assert tuple(TRUTHS) == TRUTH_MODALITIES == tuple(TRUTH_DATASETS)
    for t in TRUTHS.values():
        assert set(t.datasets) <= set(EXTRA_SCHEMA) and t.datasets == TRUTH_DATASETS[t.name]
