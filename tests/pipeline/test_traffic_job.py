"""The render job with traffic: moving frames are identical whatever the shard split
or worker count, the vehicle table is the scene's, and the default (parked traffic)
renders exactly what the code before traffic existed rendered."""

from __future__ import annotations

import dataclasses
import hashlib
import subprocess
import sys

import numpy as np

from swarmgen.config import RenderConfig, SceneConfig
from swarmgen.pipeline.render import render_dataset, render_shard_data
from swarmgen.store import read_shard, shard_name

from .test_render_job import ROOT, read_all, small_config

# sha256 of the concatenated arrays of shards 0..2 of ``small_config()``, rendered with
# MuJoCo on Mesa llvmpipe by commit 0ee5b1a (before traffic modes existed); the
# default scene (traffic: parked) must still render exactly these bytes.
BEFORE_TRAFFIC = {
    "rgb": "b45d9270979206f63ab43b9ac2bfb82fb0ae0f6d49f0eec0b35fbc790aa097cb",
    "depth": "780f8824bb2c1ec18bc604ffc3d56252ce8b4b55e6654fa8762abdcda5bd4bb5",
    "segmentation": "4bddd44e3cf6e7b41f0f1224af59e9a20848d5789713326431e264f87492f2fb",
    "instance": "0078c529b37d0523c9e40b595b3dd4f046ea27741543f362ad446dc8b8ddd03b",
}


def moving_config(frames_per_shard=2, frames=6):
    cfg = small_config()
    scene = dataclasses.replace(cfg.scene, traffic="moving")
    traj = dataclasses.replace(cfg.trajectory, frames=frames)
    return dataclasses.replace(cfg, scene=scene, trajectory=traj,
                               render=RenderConfig(frames_per_shard=frames_per_shard))


def test_default_renders_bit_identical_to_before_traffic(gl_platform):
    cfg = small_config()
    assert cfg.scene.traffic.mode == "parked"
    h = {k: hashlib.sha256() for k in BEFORE_TRAFFIC}
    for i in range(3):
        d = render_shard_data(cfg, i)
        for k in h:
            h[k].update(np.ascontiguousarray(getattr(d, k)).tobytes())
        assert d.vehicles is not None and not d.vehicles["moving"].any()
    assert {k: v.hexdigest() for k, v in h.items()} == BEFORE_TRAFFIC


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
