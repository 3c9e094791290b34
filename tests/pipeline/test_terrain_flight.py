"""The render job flies drones above the terrain when the path says so: a shard's
camera heights differ from the same flight above the datum by the scene's ground
height under each drone (and the datum flight is the paper's, unchanged)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from swarmgen.config import CameraConfig, DatasetConfig, NeighborhoodConfig, PathConfig, SceneConfig, TrajectoryConfig
from swarmgen.config.scene import TerrainConfig


def config(reference: str) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)), terrain=TerrainConfig(relief=20.0))
    traj = TrajectoryConfig(drones=3, frames=4, path=PathConfig(amplitude=(40.0, 40.0), altitude_reference=reference),
                            camera=CameraConfig(width=32, height=24))
    return DatasetConfig(seed=2, scene=scene, trajectory=traj)


def test_shards_fly_above_the_terrain(gl_platform):
    from swarmgen.pipeline.render import close_renderers, job_scene, render_shard_data
    from swarmgen.scene.terrain import scene_ground

    try:
        above = render_shard_data(config("terrain"), 0)
        datum = render_shard_data(config("datum"), 0)
    finally:
        close_renderers()
    ground = scene_ground(job_scene(config("terrain")))
    xy = datum.position[..., :2]
    np.testing.assert_allclose(above.position[..., :2], xy)
    h = ground.height(xy.reshape(-1, 2)).reshape(xy.shape[:2])
    assert np.ptp(h) > 0.5  # the drones are over different ground heights
    np.testing.assert_allclose(above.position[..., 2] - datum.position[..., 2], h, atol=1e-9)


def test_a_terrain_flight_needs_its_ground_and_flat_ground_is_the_datum_flight():
    """(The campaign's up-front check plans such runs over flat ground.)"""
    from swarmgen.config import SwarmgenError, rng_for
    from swarmgen.flight import plan_flight as plan
    from swarmgen.scene.terrain import FLAT

    cfg = config("terrain")
    with pytest.raises(SwarmgenError, match="terrain needs the scene's ground height"):
        plan(cfg.trajectory, rng_for(cfg.seed, "flight"))
    flat = plan(cfg.trajectory, rng_for(cfg.seed, "flight"), ground=FLAT)
    ref = plan(dataclasses.replace(cfg.trajectory, path=dataclasses.replace(cfg.trajectory.path,
                                                                             altitude_reference="datum")),
               rng_for(cfg.seed, "flight"))
    np.testing.assert_array_equal(flat.positions, ref.positions)
