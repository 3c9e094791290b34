"""The small real dataset of the tools tests: 6 drones x 12 frames at 48x40 in 3 shards,
with mb and mb+sn stored at intensities 1 and 3 (renders in a few seconds), and its fixtures (imported by
tests/tools/conftest.py and
tests/cli/test_tools_cli.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
)

N, F, FPS, H, W = 6, 12, 4, 40, 48
TYPES, LEVELS = ("mb", "mb+sn"), (1, 3)


def small_config(seed: int = 3) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=N, frames=F, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=W, height=H))
    return DatasetConfig(seed=seed, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=FPS))


@pytest.fixture(scope="session")
def dataset(tmp_path_factory) -> Path:
    """The shared small dataset (read-only: copy it with ``fresh_copy`` to damage it)."""
    from swarmgen.pipeline.corrupt import corrupt_dataset
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("tools") / "ds"
    render_dataset(small_config(), out, progress=False)
    corrupt_dataset(out, list(TYPES), list(LEVELS), progress=False)
    return out


@pytest.fixture(scope="session")
def other_dataset(tmp_path_factory) -> Path:
    """Another dataset with the same layout and a different seed (its shards are foreign)."""
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("tools") / "other"
    render_dataset(small_config(seed=4), out, progress=False)
    return out


@pytest.fixture
def fresh_copy(dataset, tmp_path) -> Path:
    """A private copy of the small dataset that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(dataset, dst)
    return dst
