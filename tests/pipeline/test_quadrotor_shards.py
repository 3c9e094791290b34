"""Shards of a quadrotor flight: body pose and sensor streams stored, checked
against truths computed here from the stored arrays (read with h5py, not ShardReader);
bit-identical for any shard split and worker count; kinematic shards hold nothing new."""

from __future__ import annotations

import shutil

import h5py
import hdf5plugin  # noqa: F401  (blosc images)
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from swarmgen.pipeline.render import render_dataset
from swarmgen.store import load_manifest, record_shard
from swarmgen.store.shard import SCHEMA, ShardReader
from swarmgen.tools.verify import verify_dataset
from tests.pipeline._quadrotor import FPS, F, N, kinematic_dataset, quad_config, quad_dataset  # noqa: F401

G = 9.81
ROOT = ("time", "position", "world_from_camera", "world_from_body", "wind", "rgb", "depth")
STREAMS = ("imu_time", "gyro", "accel", "gnss_time", "gnss_position")


def raw(root) -> dict:
    """Every shard's arrays concatenated in frame order, read with h5py."""
    m = load_manifest(root)
    parts: dict = {}
    for i in sorted(m.shards):
        with h5py.File(root / m.shards[i]["file"], "r") as f:
            for k in ROOT:
                parts.setdefault(k, []).append(f[k][()])
            for k in STREAMS:
                parts.setdefault(k, []).append(f["sensors/" + k][()])
    return {k: np.concatenate(v) for k, v in parts.items()}


def test_shards_hold_the_body_pose_and_streams_of_their_span(quad_dataset):
    m = load_manifest(quad_dataset)
    cfg = quad_config().trajectory
    period = cfg.quadrotor.time_scale * cfg.duration / cfg.frames
    for i in sorted(m.shards):
        with h5py.File(quad_dataset / m.shards[i]["file"], "r") as f:
            n = f["time"].shape[0]
            assert f["world_from_body"].shape == (n, N, 4, 4) and f["world_from_body"].dtype == np.float64
            assert f["wind"].shape == (n, N, 3)
            M, G_ = f["sensors/imu_time"].shape[0], f["sensors/gnss_time"].shape[0]
            for k, shape in (("gyro", (M, N, 3)), ("accel", (M, N, 3)), ("gnss_position", (G_, N, 3))):
                assert f["sensors/" + k].shape == shape and f["sensors/" + k].dtype == np.float64
            t0, t1 = f["time"][0], (m.shards[i]["frame_stop"]) * period
            for clock, step in (("imu_time", 1 / cfg.quadrotor.rate), ("gnss_time", 1 / cfg.quadrotor.sensors.gnss_rate)):
                ts = f["sensors/" + clock][()]
                np.testing.assert_allclose(np.diff(ts), step, atol=1e-9)
                assert ts[0] >= t0 - 1e-9 and ts[0] - t0 < step + 1e-9          # starts with the span
                if m.shards[i]["frame_stop"] < F:                                # ends where the next shard starts
                    assert ts[-1] < t1 and t1 - ts[-1] <= step + 1e-9
            T = f["world_from_body"][()]
            R = T[..., :3, :3]
            np.testing.assert_allclose(np.einsum("fnji,fnjk->fnik", R, R), np.broadcast_to(np.eye(3), R.shape),
                                       atol=1e-12)
            np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
            np.testing.assert_array_equal(T[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0], T.shape[:2] + (4,)))
            np.testing.assert_array_equal(T[..., :3, 3], f["position"][()])  # camera at the centre of mass
    assert verify_dataset(quad_dataset).ok, verify_dataset(quad_dataset).text()


def test_gyro_averaged_over_a_frame_matches_the_rate_of_the_stored_poses(quad_dataset):
    d = raw(quad_dataset)
    t, R = d["time"], d["world_from_body"][..., :3, :3]
    rel = np.einsum("fnji,fnjk->fnik", R[:-1], R[1:])                        # R_k^T R_{k+1}, body frame k
    truth = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(F - 1, N, 3) / np.diff(t)[:, None, None]
    owner = np.searchsorted(t, d["imu_time"], side="right") - 1
    mean = np.stack([d["gyro"][owner == k].mean(0) for k in range(F - 1)])
    q = quad_config().trajectory.quadrotor
    noise = q.sensors.gyro_noise * np.sqrt(q.rate) / np.sqrt(np.bincount(owner)[:F - 1])[:, None, None]
    assert np.abs(truth).max() > 0.05                                      # the drones do turn
    # white noise of the mean (5 sigma) + the bias walk over 3 s (< 1e-4) + O(dt^2) of the mean-vs-Log
    # rate (measured: max 4.9e-3, mean 6.7e-4 rad/s, against rates up to 0.2 rad/s)
    assert np.all(np.abs(mean - truth) < 5 * noise + 3e-3), np.abs(mean - truth).max()
    assert np.abs(mean - truth).mean() < 1.5e-3


def test_accelerometer_matches_the_specific_force_of_the_stored_positions(quad_dataset):
    d = raw(quad_dataset)
    t, T = d["time"], d["world_from_body"]
    dt = t[1] - t[0]
    p = T[..., :3, 3]
    a = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt ** 2                              # (F-2, N, 3) world, frames 1..F-2
    # the second difference is the mean of a(t) under a triangle of half-width dt: weigh the
    # accelerometer (rotated to world axes with the stored attitude) the same way
    ts = d["imu_time"]
    got = np.empty_like(a)
    for n in range(N):
        rot = Slerp(t, Rotation.from_matrix(T[:, n, :3, :3]))(np.clip(ts, t[0], t[-1]))
        f_world = rot.apply(d["accel"][:, n]) - [0.0, 0.0, G]
        for k in range(1, F - 1):
            w = np.clip(1.0 - np.abs(ts - t[k]) / dt, 0.0, None)
            got[k - 1, n] = (w[:, None] * f_world).sum(0) / w.sum()
    assert np.abs(a).max() > 0.3                                           # accelerating (gusts), not hovering
    err = np.abs(got - a)            # measured: max 0.031, mean 0.008 m/s^2
    assert err.max() < 0.08, err.max()
    assert err.mean() < 0.02, err.mean()


def test_gnss_error_has_the_configured_sigma(quad_dataset):
    d = raw(quad_dataset)
    gt, gp, t, p = d["gnss_time"], d["gnss_position"], d["time"], d["world_from_body"][..., :3, 3]
    # at the frames: interpolate the fixes; white error of sigma at the fixes -> sigma sqrt((1-u)^2 + u^2)
    i = np.clip(np.searchsorted(gt, t, side="right") - 1, 0, gt.size - 2)
    u = np.clip((t - gt[i]) / (gt[i + 1] - gt[i]), 0, 1)[:, None, None]
    err = (1 - u) * gp[i] + u * gp[i + 1] - p
    sigma = np.asarray(quad_config().trajectory.quadrotor.sensors.gnss_sigma)
    z = err / (sigma * np.sqrt((1 - u) ** 2 + u ** 2))
    std = z.reshape(-1, 3).std(0)
    assert np.all(np.abs(std - 1) < 0.3), std
    assert np.all(np.abs(z.reshape(-1, 3).mean(0)) < 0.35)


def test_bit_identical_for_any_shard_split_and_worker_count(quad_dataset, tmp_path):
    render_dataset(quad_config(frames_per_shard=7), tmp_path / "split", workers=2, progress=False)
    a, b = raw(quad_dataset), raw(tmp_path / "split")
    assert load_manifest(tmp_path / "split").n_shards == 7
    for k in ROOT + STREAMS:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def test_kinematic_shards_hold_no_flight_records(kinematic_dataset):
    m = load_manifest(kinematic_dataset)
    for i in sorted(m.shards):
        path = kinematic_dataset / m.shards[i]["file"]
        with h5py.File(path, "r") as f:
            assert set(f.keys()) - {"vehicles"} == set(SCHEMA)
        with ShardReader(path) as r:
            assert not r.has_body and not r.has_sensors
            d = r.read()
            assert d.body is None and d.sensors is None
    assert verify_dataset(kinematic_dataset).ok


def _edit(src, tmp_path, fn):
    root = tmp_path / "copy"
    shutil.copytree(src, root)
    path = root / load_manifest(root).shards[1]["file"]
    with h5py.File(path, "r+") as f:
        fn(f)
    record_shard(root, 1, path)  # a writer bug, not damage: only the content checks see it
    return [line for line in verify_dataset(root).problems if "problem(s)" not in line]


def _replace(f, name, fn):
    x = fn(f[name][()])
    del f[name]
    f[name] = x


def _scaled(T):
    T = T.copy()
    T[..., :3, :3] *= 1.01          # rotation part 1 % too long: not orthonormal
    return T


@pytest.mark.parametrize("fn,message", [
    (lambda f: _replace(f, "world_from_body", _scaled), "world_from_body is not rigid"),
    (lambda f: _replace(f, "sensors/imu_time", lambda t: t[::-1].copy()), "imu_time is not strictly increasing"),
    (lambda f: _replace(f, "sensors/gnss_time", lambda t: t + 5.0), "gnss_time spans"),
    (lambda f: _replace(f, "sensors/gyro", lambda g: g[:-1].copy()), "'sensors/gyro'"),
    (lambda f: _replace(f, "wind", lambda w: w.astype(np.float32)), "'wind'"),
    (lambda f: _replace(f, "sensors/accel", lambda a: np.where(a > 9, np.nan, a)), "NaN/infinite"),
])
def test_verify_flags_broken_flight_records(quad_dataset, tmp_path, fn, message):
    problems = _edit(quad_dataset, tmp_path, fn)
    assert len(problems) == 1 and message in problems[0] and "shard-00001.h5" in problems[0], problems


def test_verify_flags_flight_records_in_a_kinematic_dataset(kinematic_dataset, tmp_path):
    problems = _edit(kinematic_dataset, tmp_path, lambda f: f.create_dataset("wind", data=np.zeros((FPS, N, 3))))
    assert len(problems) == 1 and "dynamics is kinematic" in problems[0], problems
