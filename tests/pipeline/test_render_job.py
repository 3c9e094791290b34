"""The render job: shards round-trip, determinism across workers, resume, concurrency."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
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
    from_dict,
    rng_for,
)
from swarmgen.flight import plan_flight
from swarmgen.pipeline.render import render_dataset, render_shard_data
from swarmgen.store import load_manifest, read_shard, shard_name, verify_shards

ROOT = Path(__file__).resolve().parents[2]


def small_config(**render) -> DatasetConfig:
    """A small but real dataset: 200 m map, 4 drones, 48x40 px, 6 frames in 3 shards."""
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=4, frames=6, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=48, height=40))
    return DatasetConfig(seed=3, scene=scene, trajectory=traj,
                         render=RenderConfig(frames_per_shard=2, **render))


def read_all(out: Path) -> dict[str, np.ndarray]:
    m = load_manifest(out)
    shards = [read_shard(out / m.shards[i]["file"]) for i in sorted(m.shards)]
    return {k: np.concatenate([getattr(s, k) for s in shards])
            for k in ("rgb", "depth", "segmentation", "instance", "position", "quaternion",
                      "world_from_camera", "time", "frame_index")}


def test_shards_read_back_equal_to_rendered_and_planned(tmp_path):
    cfg = small_config()
    summary = render_dataset(cfg, tmp_path / "d", progress=False)
    assert summary.views == 6 * 4 and summary.shards_rendered == 3
    m = load_manifest(tmp_path / "d")
    assert sorted(m.shards) == [0, 1, 2] and verify_shards(tmp_path / "d") == []
    data = read_shard(tmp_path / "d" / shard_name(1))
    direct = render_shard_data(cfg, 1)
    for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera", "quaternion", "time"):
        np.testing.assert_array_equal(getattr(data, k), getattr(direct, k), err_msg=k)
    plan = plan_flight(cfg.trajectory, rng_for(cfg.seed, "flight"))
    np.testing.assert_array_equal(data.world_from_camera, plan.world_from_camera[2:4])
    np.testing.assert_array_equal(data.frame_index, [2, 3])
    np.testing.assert_array_equal(data.intrinsics, plan.K)
    # the config saved with the data rebuilds the same config
    assert from_dict(DatasetConfig, json.loads(data.attrs["config"])) == cfg
    assert json.loads(data.attrs["classes"]) == [
        {"id": c.id, "name": c.name, "color": list(c.color)} for c in cfg.scene.classes]
    # labels are consistent: each instance id maps to the class stored for it
    table = np.array(json.loads(data.attrs["instance_classes"]))
    np.testing.assert_array_equal(table[data.instance], data.segmentation)
    # depth is invalid exactly where nothing was hit, positive elsewhere
    assert np.all((data.depth == 0) == (data.instance == 0))
    assert data.depth.max() < cfg.trajectory.camera.far


def test_same_arrays_whatever_the_number_of_workers(tmp_path):
    cfg = small_config()
    render_dataset(cfg, tmp_path / "w1", workers=1, progress=False)
    render_dataset(cfg, tmp_path / "w2", workers=2, progress=False)
    a, b = read_all(tmp_path / "w1"), read_all(tmp_path / "w2")
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_different_seed_changes_the_flight(tmp_path):
    cfg = small_config()
    other = dataclasses.replace(cfg, seed=4)
    a = render_shard_data(cfg, 0)
    b = render_shard_data(other, 0)
    assert not np.array_equal(a.world_from_camera, b.world_from_camera)


def _cli(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "swarmgen.cli.main", "render", "--out", str(out), "--drones", "4",
            "--frames", "40", "--frames-per-shard", "2", "--width", "48", "--height", "40",
            "--no-progress", *extra]


def test_killed_render_resumes_and_renders_only_what_is_missing(tmp_path):
    out = tmp_path / "d"
    cmd = _cli(out, "--frames", "120")  # 60 shards: enough left to kill mid-render (see the Ctrl-C test)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("shard-*.h5"))) < 2:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = sorted(out.glob("shard-*.h5"))
    assert 2 <= len(done) < 60, "kill should land mid-render"
    for p in done:  # every file under a final name is complete and readable
        read_shard(p)
    stamps = {p.name: p.stat().st_mtime_ns for p in done}
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert verify_shards(out) == []
    assert len(load_manifest(out).shards) == 60
    for name, ns in stamps.items():  # finished shards were not rendered again
        assert (out / name).stat().st_mtime_ns == ns
    assert not list(out.glob(".*.tmp-*")) and not list(out.glob(".*.claim"))
    ref = tmp_path / "ref"
    assert subprocess.run(_cli(ref, "--frames", "120"), cwd=ROOT, capture_output=True, timeout=300).returncode == 0
    a, b = read_all(out), read_all(ref)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_two_renders_into_one_directory_at_once(tmp_path):
    out = tmp_path / "d"
    procs = [subprocess.Popen(_cli(out), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err.decode()
    assert verify_shards(out) == []
    assert sorted(load_manifest(out).shards) == list(range(20))


def test_ctrl_c_with_workers_is_one_line_and_resumable(tmp_path):
    """SIGINT to the process group (as a terminal's Ctrl-C) while 2 workers render:
    exit 130 with one line, no temp files left, finished shards kept, rerun completes."""
    out = tmp_path / "d"
    # 60 shards of 160 x 120 views: once each worker has built its scene a tiny shard
    # takes milliseconds, and a job of tiny shards could finish while the signal is
    # delivered and the pool torn down; these take long enough to be interrupted
    cmd = _cli(out, "--workers", "2", "--frames", "120", "--width", "160", "--height", "120")
    # SIG_DFL in the child: a shell's background job (as CI may run us) inherits SIGINT
    # ignored, and Python then installs no KeyboardInterrupt handler at all
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("shard-*.h5"))) < 1:
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert len(list(out.glob("shard-*.h5"))) < 60, "the job finished before the signal"
    assert proc.returncode == 130, err.decode()
    lines = err.decode().strip().splitlines()
    assert lines[-1].startswith("swarmgen: interrupted") and "Traceback" not in err.decode()
    assert not list(out.glob(".*.tmp-*"))
    for p in out.glob("shard-*.h5"):
        read_shard(p)
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert verify_shards(out) == []


def test_a_dataset_with_no_finished_shard_may_be_restarted_with_a_new_config(tmp_path):
    from swarmgen.store import init_dataset

    cfg = small_config()
    init_dataset(tmp_path / "d", {"old": 1}, cfg.seed, 6, 4, 2)  # e.g. a run that failed at once
    render_dataset(cfg, tmp_path / "d", progress=False)
    assert verify_shards(tmp_path / "d") == []


def test_a_shard_written_but_not_recorded_is_adopted_not_rendered_again(tmp_path):
    """Killed between the atomic rename and the manifest update: the rerun records the
    complete file instead of rendering it again; a foreign file there is replaced."""
    from swarmgen.pipeline.render import identity
    from swarmgen.store import init_dataset, write_shard

    cfg = small_config()
    out = tmp_path / "d"
    init_dataset(out, identity(cfg), cfg.seed, 6, 4, 2)
    good = write_shard(out / shard_name(1), render_shard_data(cfg, 1), cfg.render.compression)
    (out / shard_name(2)).write_bytes(b"not a shard")
    stamp = good.stat().st_mtime_ns
    summary = render_dataset(cfg, out, progress=False)
    assert summary.views == 4 * 4  # shards 0 and 2 rendered, 1 adopted
    assert good.stat().st_mtime_ns == stamp
    assert verify_shards(out) == []
    read_shard(out / shard_name(2))
