"""The loader's physical-flight records: modalities body / gnss, ds.body /
ds.sensors, and CommModel(position_error="gnss") against the stored arrays read with h5py."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from swarmgen.config import ConfigError
from swarmgen.data import CommModel, SwarmDataset, collate
from swarmgen.store import load_manifest
from tests.data._chain import chain
from tests.pipeline._quadrotor import FPS, F, N, kinematic_dataset, quad_dataset  # noqa: F401


def raw(root) -> dict:
    m = load_manifest(root)
    parts: dict = {}
    for i in sorted(m.shards):
        with h5py.File(root / m.shards[i]["file"], "r") as f:
            for k in ("time", "position", "world_from_camera", "world_from_body", "wind"):
                parts.setdefault(k, []).append(f[k][()])
            for k in ("imu_time", "gyro", "accel", "gnss_time", "gnss_position"):
                parts.setdefault(k, []).append(f["sensors/" + k][()])
    return {k: np.concatenate(v) for k, v in parts.items()}


def manual_gnss_error(d: dict, frame: int) -> np.ndarray:
    """GNSS linearly interpolated at the frame's time minus the stored position (N, 3)."""
    t, gt = d["time"][frame], d["gnss_time"]
    j = max(k for k in range(len(gt) - 1) if gt[k] <= t) if t >= gt[0] else 0
    u = min(max((t - gt[j]) / (gt[j + 1] - gt[j]), 0.0), 1.0)
    return (1 - u) * d["gnss_position"][j] + u * d["gnss_position"][j + 1] - d["world_from_body"][frame, :, :3, 3]


def test_default_output_is_unchanged_and_body_is_opt_in(quad_dataset, kinematic_dataset):
    q = SwarmDataset(quad_dataset, split="all", modalities=("rgb",), transform=chain())
    k = SwarmDataset(kinematic_dataset, split="all", modalities=("rgb",), transform=chain())
    assert sorted(q[3].keys()) == sorted(k[3].keys())
    assert "body_pose" not in q[3] and "gnss_error" not in q[3]
    d = raw(quad_dataset)
    ds = SwarmDataset(quad_dataset, split="all", modalities=("rgb", "body"), drones=[3, 1], transform=chain())
    frame = FPS + 5                       # inside shard 1
    i = [f for _, f in ds.index].index(frame)
    x = ds[i]
    np.testing.assert_array_equal(x.body_pose.numpy(), d["world_from_body"][frame, [3, 1]].astype(np.float32))
    np.testing.assert_array_equal(x.wind.numpy(), d["wind"][frame, [3, 1]].astype(np.float32))
    b = ds.body(i)
    assert b["world_from_body"].dtype == np.float64
    np.testing.assert_array_equal(b["world_from_body"], d["world_from_body"][frame, [3, 1]])
    batch = collate(ds.__getitems__([i, i + 1]))
    np.testing.assert_array_equal(batch.body_pose.numpy(), d["world_from_body"][[frame, frame + 1]][:, [3, 1]]
                                  .reshape(-1, 4, 4).astype(np.float32))


def test_sensors_of_a_frame_window(quad_dataset):
    d = raw(quad_dataset)
    ds = SwarmDataset(quad_dataset, split="all", modalities=("rgb",), drones=[2, 0], transform=chain())
    for frame in (0, FPS - 1, FPS, F - 1):        # shard ends, shard starts, the flight's last frame
        i = [f for _, f in ds.index].index(frame)
        s = ds.sensors(i)
        lo = d["time"][frame]
        hi = d["time"][frame + 1] if frame + 1 < F else np.inf
        for clock, names in (("imu_time", ("gyro", "accel")), ("gnss_time", ("gnss_position",))):
            sel = (d[clock] >= lo) & (d[clock] < hi)
            np.testing.assert_array_equal(s[clock], d[clock][sel])
            for n in names:
                np.testing.assert_array_equal(s[n], d[n][sel][:, [2, 0]])
        assert s["imu_time"].size >= (12 if frame < F - 1 else 1)    # 62.5 ms at 200 Hz; the last: to the end


def test_comm_model_takes_the_stored_gnss_error(quad_dataset):
    d = raw(quad_dataset)
    comm = CommModel(position_error="gnss", latency=2)
    ds = SwarmDataset(quad_dataset, split="all", modalities=("rgb",), transform=chain(threshold=1e9, comm=comm))
    assert "gnss" in ds.modalities
    for frame in (2, FPS, FPS + 1, FPS + 7, F - 1):
        i = [f for _, f in ds.index].index(frame)
        x = ds[i]
        want = manual_gnss_error(d, frame)
        np.testing.assert_allclose(ds.gnss_error(0, frame), want, rtol=0, atol=1e-9)
        est = x.pose_est.double().numpy()
        np.testing.assert_allclose(est[:, :3, 3] - d["world_from_camera"][frame, :, :3, 3], want, atol=2e-5)
        np.testing.assert_allclose(est[:, :3, :3], d["world_from_camera"][frame, :, :3, :3], atol=1e-6)  # rpy_std 0
        sent = manual_gnss_error(d, frame - 2)                       # what was sent 2 frames earlier
        comm_pose = x.pose_comm.double().numpy()
        np.testing.assert_allclose(comm_pose[:, :3, 3] - d["world_from_camera"][frame - 2, :, :3, 3], sent, atol=2e-5)
    # a batch: the same errors as frame by frame
    idx = [[f for _, f in ds.index].index(g) for g in (FPS - 1, FPS, FPS + 1)]
    batch = collate(ds.__getitems__(idx))
    for b, g in enumerate((FPS - 1, FPS, FPS + 1)):
        rows = slice(b * N, (b + 1) * N)
        np.testing.assert_allclose(batch.pose_est[rows].double().numpy()[:, :3, 3] - d["world_from_camera"][g, :, :3, 3],
                                   manual_gnss_error(d, g), atol=2e-5)
    # the Gaussian model is untouched: position error from xyz_std, not the GNSS
    g = SwarmDataset(quad_dataset, split="all", modalities=("rgb",), transform=chain(threshold=1e9, comm=CommModel(xyz_std=0.5)))
    e = g[5].pose_est.double().numpy()[:, :3, 3] - d["world_from_camera"][5, :, :3, 3]
    assert not np.allclose(e, manual_gnss_error(d, 5), atol=1e-3) and "gnss_error" not in g[5]


def test_gnss_error_statistics(quad_dataset):
    from tests.pipeline._quadrotor import quad_config

    d = raw(quad_dataset)
    ds = SwarmDataset(quad_dataset, split="all", modalities=("rgb",), transform=chain())
    err = np.stack([ds.gnss_error(0, f) for f in range(F)])            # (F, N, 3)
    sigma = np.asarray(quad_config().trajectory.quadrotor.sensors.gnss_sigma)
    gt = d["gnss_time"]
    j = np.clip(np.searchsorted(gt, d["time"], side="right") - 1, 0, gt.size - 2)
    u = np.clip((d["time"] - gt[j]) / (gt[j + 1] - gt[j]), 0, 1)[:, None, None]
    z = (err / (sigma * np.sqrt((1 - u) ** 2 + u ** 2))).reshape(-1, 3)
    assert np.all(np.abs(z.std(0) - 1) < 0.3), z.std(0)


def test_errors_are_one_line_and_say_how(quad_dataset, kinematic_dataset):
    with pytest.raises(ConfigError, match="xyz_std and xyz_bias to 0"):
        CommModel(position_error="gnss", xyz_std=0.1)
    with pytest.raises(ConfigError, match="position_error must be one of"):
        CommModel(position_error="rtk")
    for kwargs in ({"modalities": ("rgb", "body")},
                   {"modalities": ("rgb",), "transform": chain(comm=CommModel(position_error="gnss"))}):
        with pytest.raises(ConfigError, match="--dynamics quadrotor") as e:
            SwarmDataset(kinematic_dataset, split="all", **kwargs)
        assert "\n" not in str(e.value)
