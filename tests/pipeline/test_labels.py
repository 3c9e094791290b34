"""The label truths of swarmgen.pipeline.labels run on a rendered shard's arrays
(TruthContext as the render job builds it): their arrays fit LABEL_SCHEMA (ShardData
validates them and a shard written with them reads back equal), the coarse class of
every fine id equals the rendered segmentation, the BEV window follows the formation,
and a scene without vehicles gives V = 0 box arrays."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from swarmgen.config import (
    CameraConfig,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
    rng_for,
)
from swarmgen.config.labels import LabelConfig
from swarmgen.flight import plan_flight
from swarmgen.pipeline import labels
from swarmgen.pipeline.shard_task import shard_attrs, vehicle_table
from swarmgen.pipeline.truths import TruthContext
from swarmgen.scene import build_scene
from swarmgen.store import ShardData, read_shard, write_shard

LABELS = (labels.fine_segmentation, labels.vehicle_boxes, labels.bev_maps)


def _config(traffic="moving") -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)), traffic=traffic)
    traj = TrajectoryConfig(drones=4, frames=3, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=64, height=48))
    return DatasetConfig(seed=2, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=3))


def _context(cfg):
    from swarmgen.render import make_renderer

    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    F, N = plan.world_from_camera.shape[:2]
    views = []
    with make_renderer("mujoco", scene, cfg.trajectory.camera) as r:
        for f in range(F):
            views.append([r.render(T, time=float(plan.times[f])) for T in plan.world_from_camera[f]])
    arr = {k: np.stack([np.stack([getattr(v, k) for v in row]) for row in views])
           for k in ("rgb", "depth", "segmentation", "instance")}
    ctx = TruthContext(cfg, scene, 0, F, plan.times, plan.world_from_camera, plan.K, arr["depth"],
                       arr["segmentation"], arr["instance"], vehicle_table(scene, plan.times), render_frame=None)
    return ctx, plan, arr


@pytest.mark.parametrize("traffic", ["moving", "none"])
def test_labels_fit_the_schema_and_round_trip(gl_platform, tmp_path, traffic):
    cfg = _config(traffic)
    ctx, plan, arr = _context(cfg)
    extras = {}
    for fn in LABELS:
        extras.update(fn(ctx))
    V = 0 if ctx.vehicles is None else len(ctx.vehicles["instance_id"])
    assert extras["box2d"].shape == (3, 4, V, 4)
    assert extras["bev_fine"].shape == (3,) + LabelConfig().bev_shape
    # the coarse class of the fine ids is the rendered segmentation, pixel for pixel
    lut = ctx.scene.fine_to_coarse()
    np.testing.assert_array_equal(lut[extras["segmentation_fine"]], arr["segmentation"])
    assert len(np.unique(extras["segmentation_fine"])) > len(np.unique(arr["segmentation"]))
    # the BEV window is centred on the drones (to half a cell) and on the lattice
    mid = extras["bev_origin"] + np.array(LabelConfig().bev_extent) / 2
    np.testing.assert_allclose(mid, plan.world_from_camera[:, :, :2, 3].mean(1), atol=0.125 + 1e-9)
    data = ShardData(rgb=arr["rgb"], depth=arr["depth"], segmentation=arr["segmentation"], instance=arr["instance"],
                     position=plan.positions, quaternion=plan.quaternions, world_from_camera=plan.world_from_camera,
                     time=plan.times, frame_index=plan.frame_index.astype(np.int64), intrinsics=plan.K,
                     attrs=shard_attrs(cfg, ctx.scene, 0, 0, cfg.trajectory.frames), vehicles=ctx.vehicles,
                     extras=extras)
    path = write_shard(tmp_path / "shard-00000.h5", data, "lzf")
    back = read_shard(path)
    for k, v in extras.items():
        np.testing.assert_array_equal(back.extras[k], v)


def test_bev_cell_from_the_config(gl_platform):
    """A config with its own label settings (``render.labels`` once the render config
    has the field; any object with ``.render.labels`` meanwhile) sets the BEV window."""
    cfg = _config()
    ctx, plan, _ = _context(cfg)

    class Render:
        labels = LabelConfig(bev_extent=(30.0, 20.0), bev_cell=0.5)

    class Cfg:
        render = Render()
        trajectory = cfg.trajectory

    out = labels.bev_maps(dataclasses.replace(ctx, cfg=Cfg()))
    assert out["bev_fine"].shape == (3, 40, 60) and out["bev_vehicle"].shape == (3, 40, 60)
    np.testing.assert_allclose(out["bev_origin"] / 0.5, np.round(out["bev_origin"] / 0.5), atol=1e-9)
