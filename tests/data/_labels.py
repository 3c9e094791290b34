"""Test fixtures for the detection labels in the loader: tiny datasets rendered
with ``swarmgen render --modalities segmentation_fine,boxes,bev`` and moving traffic, and
the stored arrays read back with the store's own reader (ShardReader), which the loader
tests compare the served samples against."""

from __future__ import annotations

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
from swarmgen.config.labels import LabelConfig
from swarmgen.store import ShardReader, load_manifest

N, F, FPS, H, W = 4, 4, 2, 40, 48
LABELS = ("segmentation_fine", "boxes", "bev")
# a non-default, non-square BEV window: Y = 24 / 0.5 = 48 rows, X = 32 / 0.5 = 64 columns
BEV = LabelConfig(bev_extent=(32.0, 24.0), bev_cell=0.5)
BOX_ARRAYS = ("box2d", "box2d_projected", "visible_pixels", "silhouette_pixels", "visible_fraction", "truncation")
STORED = ("segmentation", "instance", "segmentation_fine") + BOX_ARRAYS + ("bev_fine", "bev_vehicle", "bev_origin")


def config(traffic="moving", modalities=LABELS, frames: int = F, seed: int = 5) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)), traffic=traffic)
    traj = TrajectoryConfig(drones=N, frames=frames, duration=frames * 0.5, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=W, height=H))
    return DatasetConfig(seed=seed, scene=scene, trajectory=traj,
                         render=RenderConfig(frames_per_shard=FPS, modalities=tuple(modalities), labels=BEV))


def stored(root: Path) -> dict[str, np.ndarray]:
    """The flight's stored label arrays (frames of all shards concatenated) and its
    vehicle table (``vehicles/<name>``), plus ``K`` and ``world_from_camera``."""
    m = load_manifest(root)
    parts = []
    for s in sorted(m.shards):
        with ShardReader(root / m.shards[s]["file"]) as r:
            parts.append(r.read(modalities=[k for k in STORED if k in ("segmentation", "instance") or k in r.extras]))
    out = {k: np.concatenate([p.extras[k] for p in parts]) for k in parts[0].extras}
    for k in ("segmentation", "instance", "world_from_camera"):
        out[k] = np.concatenate([getattr(p, k) for p in parts])
    out["K"] = parts[0].intrinsics
    if parts[0].vehicles is not None:
        for k, v in parts[0].vehicles.items():
            out["vehicles/" + k] = (np.concatenate([p.vehicles[k] for p in parts]) if v.ndim and k in
                                    ("position", "heading", "velocity") else v)
    return out
