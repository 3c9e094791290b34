"""Test fixtures for the optional per-view truths: a small rendered dataset whose shards
are rewritten with normals, flow, covisibility and overlap computed here from the stored
depth and poses by a deliberately plain method (not swarmgen.render.truth, not the
loader): the loader tests need realistic arrays to serve, not a second copy of the truth
code.

- normals: cross product of the back-projected neighbours' differences (depth
  gradients), turned towards the camera; 0 where depth is 0 or a neighbour is missing.
- flow: the pixel's 3-D point (static world) projected with the neighbouring frame's
  pose; flags 1 (surface), 2 (inside that image: -0.5 <= u < W - 0.5, same for v),
  4 (that frame's depth at the nearest pixel within 5 % of the point's depth there).
  The flight's first / last frame has no neighbour: only flag 1.
- covisibility / overlap: the same projection and depth test into the other drones at
  the same frame; bit j for drone j != i; overlap[i, j] = mean of bit j over i's valid
  pixels, diagonal 1.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
)
from swarmgen.store import load_manifest, read_shard, write_shard
from swarmgen.store.manifest import record_shard

N, F, FPS, H, W = 6, 8, 4, 40, 48
TOL = 0.05


def config(drones: int = N, frames: int = F) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=drones, frames=frames, duration=frames * 0.5,  # 0.5 s apart: flow of ~10 px
                            path=PathConfig(amplitude=(40.0, 40.0)), camera=CameraConfig(width=W, height=H))
    return DatasetConfig(seed=5, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=FPS))


def _points(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W) depth -> (H, W, 3) camera-frame points, metres."""
    v, u = np.mgrid[0:depth.shape[0], 0:depth.shape[1]].astype(np.float64)
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1) * depth[..., None]


def _project(Xw: np.ndarray, T: np.ndarray, K: np.ndarray, depth_other: np.ndarray):
    """World points (P, 3) into the camera T (4, 4): pixel (P, 2), inside (P,), unoccluded (P,)."""
    cam = (Xw - T[:3, 3]) @ T[:3, :3]  # inv(T) applied: R^T (X - t)
    z = cam[:, 2]
    zs = np.where(z > 1e-6, z, 1.0)
    u = K[0, 0] * cam[:, 0] / zs + K[0, 2]
    v = K[1, 1] * cam[:, 1] / zs + K[1, 2]
    h, w = depth_other.shape
    inside = (z > 1e-6) & (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    r = np.clip(np.round(v), 0, h - 1).astype(int)
    c = np.clip(np.round(u), 0, w - 1).astype(int)
    d = depth_other[r, c]
    seen = inside & (d > 0) & (np.abs(d - z) <= TOL * z)
    return np.stack([u, v], -1), inside, seen


def normals_of(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W) depth -> (H, W, 3) float16 unit normals (0 where undefined)."""
    P = _points(depth, K)
    valid = depth > 0
    du = P[1:-1, 2:] - P[1:-1, :-2]
    dv = P[2:, 1:-1] - P[:-2, 1:-1]
    n = np.cross(du, dv)
    ok = valid[1:-1, 1:-1] & valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    norm = np.linalg.norm(n, axis=-1)
    ok &= norm > 0
    n = n / np.where(ok, norm, 1.0)[..., None]
    n *= np.where(np.sum(n * P[1:-1, 1:-1], -1) > 0, -1.0, 1.0)[..., None]  # towards the camera
    out = np.zeros(depth.shape + (3,), np.float16)
    out[1:-1, 1:-1] = np.where(ok[..., None], n, 0.0)
    return out


def truths(depth: np.ndarray, T: np.ndarray, K: np.ndarray) -> dict[str, np.ndarray]:
    """The truths of a whole flight: depth (F, N, H, W), T (F, N, 4, 4)."""
    nf, n, h, w = depth.shape
    out = {"normals": np.zeros((nf, n, h, w, 3), np.float16),
           "flow_forward": np.zeros((nf, n, h, w, 2), np.float32),
           "flow_backward": np.zeros((nf, n, h, w, 2), np.float32),
           "flow_valid": np.zeros((nf, n, h, w, 2), np.uint8),
           "covisibility": np.zeros((nf, n, h, w), np.uint8),
           "overlap": np.zeros((nf, n, n), np.float32)}
    v, u = np.mgrid[0:h, 0:w]
    for t in range(nf):
        for i in range(n):
            out["normals"][t, i] = normals_of(depth[t, i], K)
            valid = depth[t, i] > 0
            X = _points(depth[t, i], K)[valid]
            Xw = X @ T[t, i, :3, :3].T + T[t, i, :3, 3]
            for c, (name, s) in enumerate((("flow_forward", t + 1), ("flow_backward", t - 1))):
                flags = np.where(valid, 1, 0).astype(np.uint8)
                if 0 <= s < nf:
                    uv, inside, seen = _project(Xw, T[s, i], K, depth[s, i])
                    flags[valid] |= (2 * inside + 4 * seen).astype(np.uint8)
                    flow = np.zeros((h, w, 2), np.float32)
                    flow[valid] = uv - np.stack([u[valid], v[valid]], -1)
                    out[name][t, i] = flow
                out["flow_valid"][t, i, ..., c] = flags
            out["overlap"][t, i, i] = 1.0
            bits = np.zeros(valid.sum(), np.uint8)
            for j in range(n):
                if j == i:
                    continue
                _, _, seen = _project(Xw, T[t, j], K, depth[t, j])
                bits |= (seen.astype(np.uint8) << j)
                out["overlap"][t, i, j] = seen.mean() if seen.size else 0.0
            out["covisibility"][t, i][valid] = bits
    return out


def add_truths(root: Path, names=None, skip_shards=()) -> dict[str, np.ndarray]:
    """Rewrite ``root``'s shards with the truths ``names`` (default all) added, except
    shards ``skip_shards``; record them in the manifest.  Returns the flight's truths."""
    m = load_manifest(root)
    shards = [read_shard(root / m.shards[s]["file"]) for s in sorted(m.shards)]
    depth = np.concatenate([s.depth for s in shards])
    T = np.concatenate([s.world_from_camera for s in shards])
    all_truths = truths(depth, T, shards[0].intrinsics)
    keep = set(all_truths if names is None else names)
    for s, sd in zip(sorted(m.shards), shards):
        if s in skip_shards:
            continue
        a, b = sd.attrs["frame_start"], sd.attrs["frame_stop"]
        extras = {k: np.ascontiguousarray(v[a:b]) for k, v in all_truths.items() if k in keep}
        path = root / m.shards[s]["file"]
        write_shard(path, dataclasses.replace(sd, extras=extras))
        record_shard(root, s, path)
    return all_truths


def copy_of(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst
