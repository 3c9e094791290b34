"""The pure shard function, called directly (no job, no files, no process state).

:func:`swarmgen.pipeline.shard_task.render_shard_arrays` is given a scene and any
renderer: with a recording renderer (no GL) the test checks where every view lands, the
poses and times it is asked for (against the whole flight planned here), the progress
counts, the shard-split independence and the array pool's reuse; with the real MuJoCo
renderer, that the job's stored shard holds exactly what the pure function returns.
"""

from __future__ import annotations

import json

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
from swarmgen.flight import plan_flight
from swarmgen.pipeline.shard_task import ArrayPool, render_shard_arrays
from swarmgen.render.view import View
from swarmgen.scene import build_scene
from swarmgen.store import read_shard, shard_name


def tiny_config(frames_per_shard: int = 2) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=3, frames=5, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=20, height=16))
    return DatasetConfig(seed=7, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=frames_per_shard))


@pytest.fixture(scope="module")
def scene():
    cfg = tiny_config()
    return build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))


class Recorder:
    """A renderer that encodes what it was asked into the view: depth = the camera's x
    (m, absolute), instance = round(time * 1000), segmentation = the call's number mod 256."""

    def __init__(self, camera: CameraConfig):
        self.camera, self.calls = camera, []

    def render(self, world_from_camera, time=0.0):
        h, w = self.camera.height, self.camera.width
        k = len(self.calls)
        self.calls.append((np.array(world_from_camera), time))
        return View(rgb=np.full((h, w, 3), k % 251, np.uint8),
                    depth=np.full((h, w), abs(world_from_camera[0, 3]), np.float32),
                    segmentation=np.full((h, w), k % 256, np.uint8),
                    instance=np.full((h, w), round(time * 1000), np.uint16))

    def close(self):
        pass


def test_views_land_in_frame_drone_order_with_the_flight_s_poses_and_times(scene):
    cfg = tiny_config()
    whole = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))  # all 5 frames, planned here
    r, counts = Recorder(cfg.trajectory.camera), []
    data = render_shard_arrays(cfg, 1, scene, r, progress=counts.append)  # frames 2, 3
    F, N = 2, 3
    assert counts == [N] * F
    assert len(r.calls) == F * N
    for k, (T, t) in enumerate(r.calls):
        f, d = divmod(k, N)  # frame-major: every drone of a frame, then the next frame
        np.testing.assert_array_equal(T, whole.world_from_camera[2 + f, d])
        assert t == whole.times[2 + f]
        assert (data.segmentation[f, d] == k).all() and (data.rgb[f, d] == k).all()
        assert (data.depth[f, d] == np.float32(abs(whole.world_from_camera[2 + f, d, 0, 3]))).all()
        assert (data.instance[f, d] == round(whole.times[2 + f] * 1000)).all()
    np.testing.assert_array_equal(data.world_from_camera, whole.world_from_camera[2:4])
    np.testing.assert_array_equal(data.position, whole.positions[2:4])
    np.testing.assert_array_equal(data.time, whole.times[2:4])
    np.testing.assert_array_equal(data.frame_index, [2, 3])
    a = data.attrs
    assert (a["shard_index"], a["frame_start"], a["frame_stop"], a["seed"]) == (1, 2, 4, 7)
    assert json.loads(a["classes"]) == json.loads(json.dumps(scene.class_table()))
    assert data.vehicles is None or data.vehicles["position"].shape[0] == F
    assert data.body is None and data.sensors is None  # a kinematic flight


def test_the_arrays_do_not_depend_on_the_shard_split(scene):
    split, whole = tiny_config(2), tiny_config(5)
    one = render_shard_arrays(whole, 0, scene, Recorder(whole.trajectory.camera))
    last = render_shard_arrays(split, 2, scene, Recorder(split.trajectory.camera))  # frame 4 alone
    np.testing.assert_array_equal(last.depth, one.depth[4:5])
    np.testing.assert_array_equal(last.instance, one.instance[4:5])
    np.testing.assert_array_equal(last.world_from_camera, one.world_from_camera[4:5])


def test_an_array_pool_is_reused_and_a_pool_less_call_owns_its_arrays(scene):
    cfg = tiny_config()
    pool = ArrayPool()
    a = render_shard_arrays(cfg, 0, scene, Recorder(cfg.trajectory.camera), arrays=pool)
    first = a.depth.copy()
    b = render_shard_arrays(cfg, 2, scene, Recorder(cfg.trajectory.camera), arrays=pool)  # one frame
    assert np.shares_memory(a.depth, b.depth)  # the pool's memory, overwritten by the next shard
    np.testing.assert_array_equal(a.depth[:1], b.depth)
    assert not np.array_equal(a.depth[:1], first[:1])
    own = render_shard_arrays(cfg, 0, scene, Recorder(cfg.trajectory.camera))
    np.testing.assert_array_equal(own.depth, first)
    assert not np.shares_memory(own.depth, b.depth)


def test_the_job_stores_what_the_pure_function_returns(gl_platform, scene, tmp_path):
    from swarmgen.pipeline.render import close_renderers, render_dataset
    from swarmgen.render import make_renderer

    cfg = tiny_config()
    try:
        render_dataset(cfg, tmp_path / "d", progress=False)
    finally:
        close_renderers()
    r = cfg.render
    with make_renderer(r.backend, scene, cfg.trajectory.camera, r.shadows, r.gl, r.msaa, culling=r.culling) as gl:
        direct = render_shard_arrays(cfg, 1, scene, gl)
    stored = read_shard(tmp_path / "d" / shard_name(1))
    for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera", "time", "frame_index"):
        np.testing.assert_array_equal(getattr(stored, k), getattr(direct, k), err_msg=k)
    assert (stored.depth > 0).any() and (stored.segmentation > 0).any()  # the views show the scene
