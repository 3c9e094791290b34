"""The shard's optional vehicle table: round trip, frame subsets, checks."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
from test_shard import make_data  # noqa: E402  (tests/store is on sys.path)

from swarmgen.config.traffic import VEHICLE_KINDS
from swarmgen.store import read_shard, write_shard
from swarmgen.store.shard import VEHICLE_SCHEMA


def table(F=3, V=5, seed=1) -> dict:
    rng = np.random.default_rng(seed)
    return {"instance_id": rng.integers(1, 65535, V).astype(np.uint16),
            "class_id": np.full(V, 4, np.uint8), "kind": rng.integers(0, 2, V).astype(np.uint8),
            "moving": rng.integers(0, 2, V).astype(np.uint8), "size": rng.uniform(1, 9, (V, 3)),
            "position": rng.normal(0, 100, (F, V, 3)), "heading": rng.uniform(-np.pi, np.pi, (F, V)),
            "velocity": rng.normal(0, 10, (F, V, 3))}


def test_vehicle_table_round_trip_and_frame_subsets(tmp_path):
    data = dataclasses.replace(make_data(F=3), vehicles=table(F=3))
    path = write_shard(tmp_path / "s.h5", data)
    back = read_shard(path)
    assert set(back.vehicles) == set(VEHICLE_SCHEMA)
    for k, v in data.vehicles.items():
        assert back.vehicles[k].dtype == v.dtype
        np.testing.assert_array_equal(back.vehicles[k], v, err_msg=k)
    for frames in ([2, 0], slice(1, 3), 1):
        sub = read_shard(path, frames=frames)
        idx = np.atleast_1d(np.arange(3)[frames])
        np.testing.assert_array_equal(sub.vehicles["position"], data.vehicles["position"][idx])
        np.testing.assert_array_equal(sub.vehicles["size"], data.vehicles["size"])
    with h5py.File(path, "r") as f:  # plain h5py sees it too, with the kind names
        assert list(np.asarray(f["vehicles/heading"]).shape) == [3, 5]
        assert f["vehicles"].attrs["kinds"] == '["car", "truck"]' and VEHICLE_KINDS == ("car", "truck")


def test_shard_without_vehicles_reads_none(tmp_path):
    back = read_shard(write_shard(tmp_path / "s.h5", make_data(F=2)))
    assert back.vehicles is None


@pytest.mark.parametrize("bad", ["missing", "frames", "dtype"])
def test_bad_vehicle_table_is_refused(bad):
    t = table(F=3)
    if bad == "missing":
        del t["velocity"]
    elif bad == "frames":
        t["position"] = t["position"][:2]
    else:
        t["heading"] = t["heading"].astype(np.float32)
    with pytest.raises(ValueError, match="ShardData.vehicles"):
        dataclasses.replace(make_data(F=3), vehicles=t)
