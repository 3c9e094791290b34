"""A tiny rendered quadrotor dataset shared by the physical-flight tests:
4 drones x 48 frames at 32x32 in 3 shards, 1 s of the kinematic clock = 2.9 s of
flight (time_scale 3, a frame every 62.5 ms like the paper's 1400 frames over 90 s),
in 4 m/s mean wind with moderate turbulence (renders in a few seconds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    QuadrotorConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
    WindConfig,
)

N, F, FPS = 4, 48, 16


def quad_config(frames_per_shard: int = FPS, dynamics: str = "quadrotor", seed: int = 7) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    quad = QuadrotorConfig(wind=WindConfig(mean=(4.0, 0.0, 0.0), turbulence="moderate"))
    traj = TrajectoryConfig(drones=N, frames=F, duration=1.0, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=32, height=32), dynamics=dynamics, quadrotor=quad)
    return DatasetConfig(seed=seed, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=frames_per_shard))


@pytest.fixture(scope="session")
def quad_dataset(tmp_path_factory) -> Path:
    """The shared quadrotor dataset (read-only)."""
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("quad") / "ds"
    render_dataset(quad_config(), out, progress=False)
    return out


@pytest.fixture(scope="session")
def kinematic_dataset(tmp_path_factory) -> Path:
    """The same config with the default kinematic flight."""
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("kin") / "ds"
    render_dataset(quad_config(dynamics="kinematic"), out, progress=False)
    return out
