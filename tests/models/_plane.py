"""NumPy references for the reprojection tests: cameras over flat planes, analytic depth, per-pixel loops.

Written independently of swarmgen.models.reproject (no torch): the ray/plane intersection
is solved per pixel in closed form, and reprojection and splatting are plain Python loops
over pixels, so the torch code is checked against a second computation.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from swarmgen.flight.camera import camera_rotation, intrinsics, world_from_camera
from swarmgen.models.context import SwarmContext


def camera(position, yaw, pitch, roll=0.0) -> np.ndarray:
    """(4, 4) float64 world_from_camera at ``position`` (metres) with attitude in degrees."""
    return world_from_camera(np.asarray(position, float), camera_rotation(yaw, pitch, roll))


def K_of(width: int, height: int, fov: float = 90.0) -> np.ndarray:
    return intrinsics(width, height, fov)


def plane_depth(K: np.ndarray, T: np.ndarray, h: int, w: int, height: float = 0.0, pad: int = 0) -> np.ndarray:
    """(h, w) float64 planar depth of the horizontal plane z = ``height`` seen by camera (K, T); 0 where
    the ray misses it (parallel or behind).  The camera-frame ray through pixel (r, c) is
    K^-1 [c, r, 1] (z component 1), so the ray parameter at the plane is the planar depth.
    ``pad``: also the ``pad`` rows and columns outside each border (output (h + 2 pad, w + 2 pad))."""
    Kinv = np.linalg.inv(K)
    out = np.zeros((h + 2 * pad, w + 2 * pad))
    R, o = T[:3, :3], T[:3, 3]
    for r in range(-pad, h + pad):
        for c in range(-pad, w + pad):
            d = R @ (Kinv @ np.array([c, r, 1.0]))
            if abs(d[2]) < 1e-12:
                continue
            t = (height - o[2]) / d[2]
            out[r + pad, c + pad] = t if t > 0 else 0.0
    return out


def ground_point(K: np.ndarray, T: np.ndarray, r: float, c: float, height: float = 0.0) -> np.ndarray | None:
    """World point where pixel (r, c)'s ray meets the plane z = ``height`` (None if it does not)."""
    d = T[:3, :3] @ (np.linalg.inv(K) @ np.array([c, r, 1.0]))
    if abs(d[2]) < 1e-12:
        return None
    t = (height - T[2, 3]) / d[2]
    return T[:3, 3] + t * d if t > 0 else None


def to_pixel(K: np.ndarray, T: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """(u, v, z) of world point ``p`` in camera (K, T)."""
    q = np.linalg.inv(T) @ np.append(p, 1.0)
    x, y, z = q[:3]
    return K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2], z


def reproject_loop(depth: np.ndarray, K_src: np.ndarray, T_src: np.ndarray, K_dst: np.ndarray,
                   T_dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel loop: (h, w, 2) receiver (u, v) and (h, w) receiver z of each sender pixel."""
    h, w = depth.shape
    uv, z = np.zeros((h, w, 2)), np.zeros((h, w))
    Kinv = np.linalg.inv(K_src)
    dst_from_src = np.linalg.inv(T_dst) @ T_src
    for r in range(h):
        for c in range(w):
            p = depth[r, c] * (Kinv @ np.array([c, r, 1.0]))
            q = dst_from_src @ np.append(p, 1.0)
            z[r, c] = q[2]
            uv[r, c] = (K_dst @ q[:3])[:2] / q[2]
    return uv, z


def splat_loop(values: np.ndarray, uv: np.ndarray, z: np.ndarray, valid: np.ndarray, receiver, n: int,
               H: int, W: int):
    """Per-pixel loop z-buffer: values (E, C, h, w) -> (n, C, H, W) values, (n, H, W) z, hit, edge."""
    E, C, h, w = values.shape
    out = np.zeros((n, C, H, W))
    zb = np.full((n, H, W), np.inf)
    edge = np.full((n, H, W), -1)
    for e in range(E):
        for r in range(h):
            for c in range(w):
                if not valid[e, r, c] or not np.isfinite(z[e, r, c]) or z[e, r, c] <= 1e-3:
                    continue
                cc, rr = int(math.floor(uv[e, r, c, 0] + 0.5)), int(math.floor(uv[e, r, c, 1] + 0.5))
                if not (0 <= cc < W and 0 <= rr < H):
                    continue
                i = receiver[e]
                if z[e, r, c] <= zb[i, rr, cc]:
                    zb[i, rr, cc] = z[e, r, c]
                    out[i, :, rr, cc] = values[e, :, r, c]
                    edge[i, rr, cc] = e
    hit = edge >= 0
    return out, np.where(hit, zb, 0.0), hit, edge


def window_range(a: np.ndarray, radius: int, pad: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel min and max of ``a`` over the (2 radius + 1)^2 window (clipped at the array's edges).
    ``a`` (H + 2 pad, W + 2 pad) holds ``pad`` extra rows and columns around the (H, W) image (e.g.
    ``plane_depth(..., pad=radius)``), so that border pixels see values from beyond the border."""
    H, W = a.shape[0] - 2 * pad, a.shape[1] - 2 * pad
    lo, hi = np.empty((H, W)), np.empty((H, W))
    for r in range(H):
        for c in range(W):
            R, C = r + pad, c + pad
            block = a[max(0, R - radius):R + radius + 1, max(0, C - radius):C + radius + 1]
            lo[r, c], hi[r, c] = block.min(), block.max()
    return lo, hi


def context(edge_index, poses, K, size, *, pose_sent=None, depth=None, depth_valid=None) -> SwarmContext:
    """A hand-built SwarmContext of one frame: ``poses`` (M, 4, 4) as both own and sent unless
    ``pose_sent`` is given; ``K`` (3, 3) shared or (M, 3, 3)."""
    poses = torch.as_tensor(np.asarray(poses), dtype=torch.float32)
    sent = poses.clone() if pose_sent is None else torch.as_tensor(np.asarray(pose_sent), dtype=torch.float32)
    m = poses.shape[0]
    K = np.asarray(K, float)
    Ks = torch.as_tensor(np.broadcast_to(K, (m, 3, 3)).copy(), dtype=torch.float32)
    ei = torch.as_tensor(np.asarray(edge_index), dtype=torch.int64).reshape(2, -1)
    dt = None if depth is None else torch.as_tensor(np.asarray(depth), dtype=torch.float32).reshape(m, 1, *size)
    dv = None if depth_valid is None else torch.as_tensor(np.asarray(depth_valid)).bool().reshape(m, 1, *size)
    return SwarmContext(ei, torch.zeros(m, dtype=torch.int64), poses, sent, Ks, tuple(size), dt, dv)


#: a receiver and a neighbour 8 m apart over the ground plane, both looking down and forward
RECEIVER = dict(position=(0.0, 0.0, 40.0), yaw=0.0, pitch=-60.0)
NEIGHBOUR = dict(position=(6.0, 5.0, 42.0), yaw=12.0, pitch=-55.0, roll=3.0)


def render_tiny(out):
    """4 drones x 2 frames at 64 x 64 over a 200 m neighbourhood, with the stored co-visibility (the
    renderer's depth and the project's NumPy co-visibility: a second, independent geometry)."""
    from swarmgen.config import (
        CameraConfig,
        DatasetConfig,
        NeighborhoodConfig,
        PathConfig,
        RenderConfig,
        SceneConfig,
        TrajectoryConfig,
    )
    from swarmgen.pipeline.render import render_dataset

    cfg = DatasetConfig(seed=5, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
                        trajectory=TrajectoryConfig(drones=4, frames=2, path=PathConfig(amplitude=(30.0, 30.0)),
                                                    camera=CameraConfig(width=64, height=64)),
                        render=RenderConfig(frames_per_shard=2, modalities=("covisibility",)))
    render_dataset(cfg, out, progress=False)
    return out


def rendered_pairs(root):
    """(sample, j, i, covisible (H, W) bool: receiver i's valid pixels whose surface sender j sees) for
    every ordered pair of every frame of :func:`render_tiny`'s dataset."""
    from swarmgen.data import SwarmDataset

    ds = SwarmDataset(root, split="all", modalities=("rgb", "depth", "segmentation", "covisibility"))
    for f in range(len(ds)):
        s = ds[f]
        n = s.pose.shape[0]
        for j in range(n):
            for i in range(n):
                if i != j:
                    cov = ((s.covisibility[i] >> j) & 1).bool().numpy() & s.depth_valid[i, 0].numpy()
                    yield s, j, i, cov
