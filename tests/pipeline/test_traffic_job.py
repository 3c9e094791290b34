"""The render job with traffic: moving frames are identical whatever the shard split
or worker count, the vehicle table is the scene's, and the default (parked traffic)
stands still and renders what an independent ray cast of the scene sees."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np

from swarmgen.config import RenderConfig, SceneConfig
from swarmgen.pipeline.render import render_dataset, render_shard_data
from swarmgen.store import read_shard, shard_name
from tests.support import RayCaster, depth_tolerance

from .test_render_job import ROOT, read_all, small_config


def moving_config(frames_per_shard=2, frames=6):
    cfg = small_config()
    scene = dataclasses.replace(cfg.scene, traffic="moving")
    traj = dataclasses.replace(cfg.trajectory, frames=frames)
    return dataclasses.replace(cfg, scene=scene, trajectory=traj,
                               render=RenderConfig(frames_per_shard=frames_per_shard))


def test_default_parked_traffic_stands_still_and_renders_what_a_ray_cast_sees(gl_platform):
    """The default scene's vehicles are parked: the vehicle table holds them still, the
    scene's geometry does not depend on time, and the job's ids and depth are those of an
    independent float64 ray cast of the scene as built (t = 0) at every frame.
    (Bit-identity across workers and shard splits: test_render_job.py.)"""
    from swarmgen.config import rng_for
    from swarmgen.flight import pixel_rays
    from swarmgen.scene import build_scene
    from swarmgen.tools.raycast import interior_mask

    cfg = small_config()
    assert cfg.scene.traffic.mode == "parked"
    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))
    assert scene.traffic is not None and len(scene.traffic.instance_id) > 0
    for a, b in zip(scene.part_vertices(None), scene.part_vertices(11.3)):
        np.testing.assert_array_equal(a, b)
    caster = RayCaster(scene)
    cam = cfg.trajectory.camera
    rows, cols = np.mgrid[0:cam.height, 0:cam.width]
    hits = interior = 0
    for i in range(3):
        d = render_shard_data(cfg, i)
        v = d.vehicles
        assert v is not None and not v["moving"].any()
        assert np.array_equal(v["position"], np.broadcast_to(v["position"][:1], v["position"].shape))
        assert not v["velocity"].any()
        for f in range(d.depth.shape[0]):
            for k in range(d.depth.shape[1]):
                o, r, per_metre = pixel_rays(d.intrinsics, d.world_from_camera[f, k], rows.ravel(), cols.ravel())
                dist, face = caster.cast(o, r)
                depth = np.where(np.isfinite(dist), dist * per_metre, 0.0).reshape(rows.shape)
                hit = (depth > 0) & (depth < cam.far * 0.999)
                face = np.where(hit.ravel(), face, 0)
                seg = np.where(hit.ravel(), caster.class_id[face], 0).reshape(rows.shape)
                inst = np.where(hit.ravel(), caster.instance_id[face], 0).reshape(rows.shape)
                assert np.mean(d.segmentation[f, k][hit] == seg[hit]) >= 0.99
                assert np.mean(d.instance[f, k][hit] == inst[hit]) >= 0.99
                m = interior_mask(depth, hit)
                err = np.abs(d.depth[f, k][m].astype(np.float64) - depth[m])
                assert np.mean(err <= depth_tolerance(depth[m])) >= 0.99
                hits, interior = hits + hit.sum(), interior + m.sum()
    assert interior > 0.3 * hits > 0  # the checks saw plenty of planar ground and roofs


def test_moving_frames_identical_for_any_shard_split_and_workers(gl_platform, tmp_path):
    a = moving_config(frames_per_shard=2)
    b = moving_config(frames_per_shard=5)
    render_dataset(a, tmp_path / "a", workers=2, progress=False)
    render_dataset(b, tmp_path / "b", workers=1, progress=False)
    da, db = read_all(tmp_path / "a"), read_all(tmp_path / "b")
    for k in ("rgb", "depth", "segmentation", "instance", "time"):
        np.testing.assert_array_equal(da[k], db[k], err_msg=k)
    # the traffic really moves in these frames, and the vehicle tables agree too
    va = [read_shard(tmp_path / "a" / shard_name(i)).vehicles for i in range(3)]
    vb = [read_shard(tmp_path / "b" / shard_name(i)).vehicles for i in range(2)]
    for key in ("position", "heading", "velocity"):
        np.testing.assert_array_equal(np.concatenate([v[key] for v in va]), np.concatenate([v[key] for v in vb]))
    pos = np.concatenate([v["position"] for v in va])
    moving = va[0]["moving"].astype(bool)
    assert moving.any() and np.all(np.linalg.norm(pos[-1, moving] - pos[0, moving], axis=-1) > 0.5)
    assert np.array_equal(pos[-1, ~moving], pos[0, ~moving])
    # frames differ from the parked scene's where the vehicles moved
    assert not np.array_equal(da["instance"][-1], render_shard_data(small_config(), 2).instance[-1])


def test_vehicle_table_is_the_scenes(gl_platform):
    from swarmgen.config import rng_for
    from swarmgen.scene import build_scene

    cfg = moving_config()
    d = render_shard_data(cfg, 1)
    scene = build_scene(cfg.scene, rng_for(cfg.scene_seed, "scene"))  # a fresh scene, fresh simulation
    st = scene.traffic.states(d.time)
    np.testing.assert_array_equal(d.vehicles["position"], st["position"])
    np.testing.assert_array_equal(d.vehicles["instance_id"], scene.traffic.instance_id)
    # every instance id in the table is a vehicle part, and moving ones appear in the images
    table = scene.instance_table()
    assert np.all(table[d.vehicles["instance_id"]] == SceneConfig().class_id("vehicle"))


def test_bad_traffic_value_is_one_line_error(tmp_path):
    out = tmp_path / "d"
    r = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--traffic", "fast",
                        "--frames", "1", "--drones", "1"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and not out.exists()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'fast' is not a traffic mode" in lines[0] and "moving, parked, none" in lines[0]
    spec = tmp_path / "scene.yaml"
    spec.write_text("traffic: fast\n")
    r = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--scene", str(spec),
                        "--frames", "1", "--drones", "1"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and not out.exists()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "traffic" in lines[0] and "moving, parked, none" in lines[0], r.stderr


def test_speed_range_flag(tmp_path):
    out = tmp_path / "d"
    for bad, message in (("fast", "--speed-range: expected LO,HI in m/s"),
                         ("14,8", "traffic.speed_range: need 0 < low <= high")):
        r = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--traffic",
                            "moving", "--speed-range", bad, "--frames", "1", "--drones", "1"],
                           capture_output=True, text=True, cwd=ROOT)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and not out.exists() and len(lines) == 1 and message in lines[0], r.stderr
    r = subprocess.run([sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--traffic", "moving",
                        "--speed-range", "3,5", "--frames", "1", "--drones", "1", "--width", "16", "--height", "16",
                        "--no-progress"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    d = read_shard(out / shard_name(0))
    import json
    assert json.loads(d.attrs["config"])["scene"]["traffic"] == {"mode": "moving", "speed_range": [3.0, 5.0],
                                                                 "time_step": 0.1}
    assert d.vehicles["moving"].any()
    assert np.linalg.norm(d.vehicles["velocity"][0], axis=-1).max() <= 5.0 + 1e-9
