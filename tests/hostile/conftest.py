"""The tiny valid dataset of the hostile-shard tests, rendered once per session, and a
private copy of it with one mutation applied (tests/hostile/mutations.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from swarmgen.config import CameraConfig, RenderConfig
from tests.hostile.mutations import FPS, F, H, N, W, hostile_copy
from tests.tools._data import small_config


@pytest.fixture(scope="session")
def valid_dataset(tmp_path_factory) -> Path:
    """4 drones x 4 frames at 32 x 32 in 2 shards (the tools tests' scene and flight, smaller;
    parked vehicles: a vehicle table).  Read-only: mutate a copy."""
    from swarmgen.pipeline.render import render_dataset

    cfg = small_config(seed=5)
    cfg = dataclasses.replace(cfg, trajectory=dataclasses.replace(cfg.trajectory, drones=N, frames=F,
                                                                  camera=CameraConfig(width=W, height=H)),
                              render=RenderConfig(frames_per_shard=FPS))
    out = tmp_path_factory.mktemp("hostile") / "valid"
    render_dataset(cfg, out, progress=False)
    return out


@pytest.fixture
def hostile(valid_dataset, tmp_path):
    """``hostile(mutation, resign=True)`` -> (dataset root, mutated shard path): a private copy."""
    def make(mutation, resign: bool = True):
        root = tmp_path / f"{mutation.name}-{'signed' if resign else 'unsigned'}"
        return root, hostile_copy(valid_dataset, root, mutation, resign)
    return make
