"""The physical flight's records in a shard (BODY_SCHEMA, group sensors): validation,
bit-for-bit round trip, and the sensor window of a frame selection."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from swarmgen import FORMAT_VERSION
from swarmgen.store import BODY_SCHEMA, SENSOR_SCHEMA, ShardData, ShardError, ShardReader, read_shard, write_shard

F, N = 5, 3


def make(body=True, sensors=True, M=53, G=4) -> ShardData:
    rng = np.random.default_rng(1)
    T = np.tile(np.eye(4), (F, N, 1, 1))
    T[..., :3, 3] = rng.normal(size=(F, N, 3))
    t = 2.0 + 0.1 * np.arange(F)                       # frames every 100 ms from 2 s
    imu = 2.0 + 0.01 * np.arange(M) - 0.005            # one sample before the first frame, none owned
    attrs = dict(format_version=FORMAT_VERSION, seed=1, shard_index=0, frame_start=0, frame_stop=F,
                 config=json.dumps({}), classes=json.dumps([{"id": 0, "name": "background", "color": [0, 0, 0]}]))
    return ShardData(
        rgb=np.zeros((F, N, 2, 2, 3), np.uint8), depth=np.ones((F, N, 2, 2), np.float32),
        segmentation=np.zeros((F, N, 2, 2), np.uint8), instance=np.ones((F, N, 2, 2), np.uint16),
        position=T[..., :3, 3].copy(), quaternion=np.tile([1.0, 0, 0, 0], (F, N, 1)), world_from_camera=T,
        time=t, frame_index=np.arange(F, dtype=np.int64), intrinsics=np.eye(3), attrs=attrs,
        body={"world_from_body": T.copy(), "wind": rng.normal(size=(F, N, 3))} if body else None,
        sensors={"imu_time": imu, "gyro": rng.normal(size=(M, N, 3)), "accel": rng.normal(size=(M, N, 3)),
                 "gnss_time": 2.0 + 0.15 * np.arange(G), "gnss_position": rng.normal(size=(G, N, 3))}
        if sensors else None)


def test_round_trip_bit_for_bit(tmp_path):
    d = make()
    back = read_shard(write_shard(tmp_path / "s.h5", d, "lzf"))
    for table, schema in ((d.body, BODY_SCHEMA), (d.sensors, SENSOR_SCHEMA)):
        got = back.body if schema is BODY_SCHEMA else back.sensors
        want = table if schema is BODY_SCHEMA else {k: v[1:] if v.shape[0] == 53 else v for k, v in table.items()}
        assert set(got) == set(schema)
        for k in schema:
            assert got[k].dtype == np.float64 and got[k].tobytes() == want[k].tobytes(), k
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert f["world_from_body"].attrs["description"] and f["sensors/gyro"].attrs["description"]
        assert f["sensors/imu_time"].shape == (53,)               # stored whole; read() drops the unowned one
    assert d.nbytes > make(body=False, sensors=False).nbytes


def test_kinematic_shard_has_neither(tmp_path):
    path = write_shard(tmp_path / "k.h5", make(body=False, sensors=False))
    with h5py.File(path, "r") as f:
        assert "world_from_body" not in f and "wind" not in f and "sensors" not in f
    with ShardReader(path) as r:
        assert r.read().body is None and r.read().sensors is None
        with pytest.raises(ShardError, match="--dynamics quadrotor"):
            r.read(modalities=("sensors",))


def test_sensor_window_of_a_frame_selection(tmp_path):
    d = make()
    path = write_shard(tmp_path / "s.h5", d)
    with ShardReader(path) as r:
        for frames in ([1], [3, 1], slice(1, 3), [4], [0, 0]):
            s = r.read(frames=frames, modalities=("sensors",)).sensors
            idx = np.arange(F)[frames] if isinstance(frames, slice) else np.asarray(frames)
            keep = np.zeros(d.sensors["imu_time"].shape, bool)
            gkeep = np.zeros(d.sensors["gnss_time"].shape, bool)
            for k in set(idx.tolist()):
                hi = d.time[k + 1] if k + 1 < F else np.inf
                keep |= (d.sensors["imu_time"] >= d.time[k]) & (d.sensors["imu_time"] < hi)
                gkeep |= (d.sensors["gnss_time"] >= d.time[k]) & (d.sensors["gnss_time"] < hi)
            np.testing.assert_array_equal(s["imu_time"], d.sensors["imu_time"][keep])
            np.testing.assert_array_equal(s["accel"], d.sensors["accel"][keep])
            np.testing.assert_array_equal(s["gnss_position"], d.sensors["gnss_position"][gkeep])
        assert r.read(frames=[1], modalities=()).sensors is None
        assert r.read(frames=[1], modalities=()).body["wind"].shape == (1, N, 3)


@pytest.mark.parametrize("change,message", [
    (lambda d: {"body": {**d.body, "wind": d.body["wind"][:, :2]}}, r"body\['wind'\]"),
    (lambda d: {"body": {"world_from_body": d.body["world_from_body"]}}, "expected a dict with keys"),
    (lambda d: {"sensors": {**d.sensors, "gyro": d.sensors["gyro"][:-1]}}, r"sensors\['gyro'\]"),
    (lambda d: {"sensors": {**d.sensors, "gnss_time": d.sensors["gnss_time"].astype(np.float32)}}, "float64"),
])
def test_validation(change, message):
    d = make()
    fields = {k: getattr(d, k) for k in ("rgb", "depth", "segmentation", "instance", "position", "quaternion",
                                         "world_from_camera", "time", "frame_index", "intrinsics", "attrs")}
    with pytest.raises(ValueError, match=message):
        ShardData(**{**fields, "body": d.body, "sensors": d.sensors, **change(d)})
