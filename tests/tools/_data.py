"""The small real dataset of the tools tests: 6 drones x 12 frames at 48x40 in 3 shards,
with mb and mb+sn stored at intensities 1 and 3 (renders in a few seconds)."""

from __future__ import annotations

from swarmgen.config import CameraConfig, DatasetConfig, NeighborhoodConfig, PathConfig, RenderConfig, SceneConfig, \
    TrajectoryConfig

N, F, FPS, H, W = 6, 12, 4, 40, 48
TYPES, LEVELS = ("mb", "mb+sn"), (1, 3)


def small_config(seed: int = 3) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=N, frames=F, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=W, height=H))
    return DatasetConfig(seed=seed, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=FPS))
