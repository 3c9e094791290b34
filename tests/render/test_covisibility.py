"""Co-visibility against an independent computation: every pixel of every drone is
ray cast on the exported scene (not rendered), and whether drone j sees that surface
point is decided by a second ray cast from j's camera centre towards it (the point is
seen when nothing lies in front of it), with flight.camera.project for the image bounds.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmgen.config import CameraConfig, NeighborhoodConfig, PathConfig, SceneConfig, TrajectoryConfig, rng_for
from swarmgen.config.trajectory import FormationConfig
from swarmgen.flight import intrinsics, pixel_rays, plan_flight, project
from swarmgen.render.truth import bits_dtype, covisibility
from swarmgen.scene import build_scene
from tests.support import RayCaster

CAM = CameraConfig(width=40, height=32)


@pytest.fixture(scope="module")
def frame():
    """Depth (ray cast) and poses of 5 drones at two frames of a small flight."""
    scene = build_scene(SceneConfig(neighborhood=NeighborhoodConfig(size=(160.0, 160.0))), rng_for(1, "scene"))
    traj = TrajectoryConfig(drones=5, frames=20, path=PathConfig(amplitude=(30.0, 30.0)), camera=CAM,
                            formation=FormationConfig(rows=1, cols=5))
    plan = plan_flight(traj, rng_for(1, "flight"))
    caster = RayCaster(scene)
    K = intrinsics(CAM.width, CAM.height, CAM.fov)
    rows, cols = np.mgrid[0:CAM.height, 0:CAM.width]
    out = []
    for f in (3, 12):
        T = plan.world_from_camera[f]
        depth, points = [], []
        for Ti in T:
            o, d, per_metre = pixel_rays(K, Ti, rows.ravel(), cols.ravel())
            dist, _ = caster.cast(o, d)
            hit = np.isfinite(dist) & (dist * per_metre < CAM.far * 0.999)
            depth.append(np.where(hit, dist * per_metre, 0.0).reshape(rows.shape).astype(np.float32))
            points.append(np.where(hit[:, None], o + d * np.where(hit, dist, 0)[:, None], np.nan))
        out.append((np.stack(depth), T, K, np.stack(points)))
    return caster, out


def test_bits_against_a_second_ray_cast(frame):
    caster, frames = frame
    agree = total = seen = unseen = 0
    for depth, T, K, points in frames:
        bits, overlap = covisibility(depth, T, K)
        N, H, W = depth.shape
        assert bits.dtype == np.uint8 and bits.shape == (N, H, W)
        for i in range(N):
            valid = np.flatnonzero(depth[i].ravel() > 0)
            X = points[i][valid]
            for j in range(N):
                if j == i:
                    continue
                uv, z = project(X, T[j], K)
                inside = (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] < W - 0.5) & (uv[:, 1] >= -0.5) & \
                    (uv[:, 1] < H - 0.5)
                c = T[j][:3, 3]
                vec = X - c
                dist = np.linalg.norm(vec, axis=1)
                first, _ = caster.cast(np.repeat(c[None], len(X), 0), vec / dist[:, None])
                free = first >= dist * (1 - 0.005) - 0.05   # nothing in front of the point
                want = inside & free
                got = (bits[i].ravel()[valid] >> j) & 1
                agree += int((got == want).sum())
                total += len(valid)
                seen += int(want.sum())
                unseen += int((~want).sum())
                # overlap = the mean of the bits over i's valid pixels
                np.testing.assert_allclose(overlap[i, j], got.mean(), rtol=1e-6)
        np.testing.assert_array_equal(np.diag(overlap), 1.0)
        assert np.all((bits >> N) == 0)  # no bit for a drone that is not there
        assert np.all(bits[depth == 0] == 0)
        for i in range(N):  # a drone's own bit is never set
            assert not np.any((bits[i] >> i) & 1)
    assert seen > 1000 and unseen > 1000, (seen, unseen)  # both cases well represented
    print(f"agreement {agree / total:.4f} of {total} pixel pairs")
    assert agree / total > 0.98, agree / total


def test_dtype_and_large_swarms():
    assert bits_dtype(8) == np.uint8 and bits_dtype(9) == np.uint16 and bits_dtype(16) == np.uint16
    assert bits_dtype(33) == np.uint64 and bits_dtype(64) == np.uint64 and bits_dtype(65) is None
    # two cameras looking straight down at a flat floor 10 m below, 2 m apart: they share
    # most of the view; beyond the field of view nothing is shared
    K = intrinsics(20, 20, 90.0)
    R = np.diag([1.0, -1.0, -1.0])  # camera z down, x east, y south
    T = np.stack([np.eye(4)] * 3)
    for n, x in enumerate((0.0, 2.0, 60.0)):
        T[n, :3, :3] = R
        T[n, :3, 3] = [x, 0.0, 10.0]
    depth = np.full((3, 20, 20), 10.0, np.float32)
    bits, overlap = covisibility(depth, T, K)
    # drone 1 is 2 m east: it sees the pixels of drone 0 east of x = 2 - 10 = -8 m: 18 of 20 columns
    np.testing.assert_allclose(overlap[0, 1], 18 / 20, atol=1e-6)
    assert overlap[0, 2] == 0 and overlap[2, 0] == 0
    _, ov = covisibility(depth, T, K, with_bits=False)
    np.testing.assert_array_equal(ov, overlap)
