"""verify checks the per-shard vehicle table (group ``vehicles``): each kind of damage to
a copy of a small dataset rendered with ``traffic: moving`` is reported as exactly one
line naming it; the intact dataset, and one whose shards have no table at all (rendered
before the table existed), verify clean."""

from __future__ import annotations

import dataclasses
import json
import shutil

import h5py
import numpy as np
import pytest

from swarmgen.config import RenderConfig
from swarmgen.store import load_manifest, read_shard, record_shard
from swarmgen.store.shard import VEHICLE_SCHEMA
from swarmgen.tools.verify import verify_dataset
from tests.tools._data import small_config

FRAMES, FPS, DRONES = 6, 2, 2


@pytest.fixture(scope="module")
def moving_dataset(tmp_path_factory):
    """2 drones x 6 frames at 48x40 in 3 shards, traffic: moving (no variants)."""
    from swarmgen.pipeline.render import render_dataset

    cfg = small_config()
    cfg = dataclasses.replace(
        cfg, scene=dataclasses.replace(cfg.scene, traffic="moving"),
        trajectory=dataclasses.replace(cfg.trajectory, drones=DRONES, frames=FRAMES),
        render=RenderConfig(frames_per_shard=FPS))
    out = tmp_path_factory.mktemp("vehicles") / "moving"
    render_dataset(cfg, out, progress=False)
    return out


@pytest.fixture
def copy(moving_dataset, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(moving_dataset, dst)
    return dst


def shard_path(root, i):
    return root / load_manifest(root).shards[i]["file"]


def edit(root, shards, fn):
    """Apply fn(h5py.File) to the given shards in place and record their new checksums
    (a writer bug, not damage on disk: only the content checks can see it)."""
    for i in shards:
        p = shard_path(root, i)
        with h5py.File(p, "r+") as f:
            fn(f)
        record_shard(root, i, p)
    return shard_path(root, shards[0])


def replace(f, name, arr):
    """Rewrite vehicles/name with arr (any dtype / shape)."""
    g = f["vehicles"]
    del g[name]
    g.create_dataset(name, data=arr)


def only(root, needle, shards=(None,)):
    """verify reports exactly one problem per shard of ``shards`` (default: one problem in
    all), each naming ``needle`` (and its shard's file); return the first."""
    r = verify_dataset(root)
    assert len(r.problems) == len(shards), r.problems
    for line, i in zip(r.problems, shards):
        assert needle in line, r.problems
        assert i is None or line.startswith(f"{shard_path(root, i)}: "), r.problems
    return r.problems[0]


ALL = [0, 1, 2]


def test_intact_moving_dataset_verifies_clean(moving_dataset):
    r = verify_dataset(moving_dataset)
    assert r.ok, r.problems
    # and the table is really there and really moving (the checks below have something to check)
    v = read_shard(shard_path(moving_dataset, 0)).vehicles
    assert v is not None and v["moving"].any() and not v["moving"].all()
    moving = v["moving"].astype(bool)
    assert np.abs(v["velocity"][:, moving]).max() > 1.0


def test_parked_dataset_with_table_verifies_clean(dataset):
    v = read_shard(shard_path(dataset, 0)).vehicles
    assert v is not None and not v["moving"].any()
    assert verify_dataset(dataset).ok


def test_no_table_at_all_is_fine(copy):
    edit(copy, ALL, lambda f: f.__delitem__("vehicles"))
    assert read_shard(shard_path(copy, 1)).vehicles is None
    assert verify_dataset(copy).ok


def test_table_in_some_shards_only(copy):
    p = edit(copy, [1], lambda f: f.__delitem__("vehicles"))
    assert only(copy, "has no vehicle table (group 'vehicles') but shard 0 has one").startswith(str(p))


@pytest.mark.parametrize("name", sorted(VEHICLE_SCHEMA))
def test_missing_dataset(copy, name):
    p = edit(copy, [2], lambda f: f["vehicles"].__delitem__(name))
    line = only(copy, f"dataset 'vehicles/{name}': expected ")
    assert line.startswith(str(p)) and "found nothing (the dataset is missing)" in line and "[check: spec]" in line


def test_wrong_dtype(copy):
    edit(copy, [1], lambda f: replace(f, "heading", f["vehicles/heading"][()].astype(np.float32)))
    V = read_shard(shard_path(copy, 0)).vehicles["instance_id"].shape[0]
    only(copy, f"dataset 'vehicles/heading': expected float64 ({FPS}, {V}), found float32 ({FPS}, {V})")


def test_wrong_dtype_of_ids(copy):
    edit(copy, [0], lambda f: replace(f, "instance_id", f["vehicles/instance_id"][()].astype(np.int32)))
    V = read_shard(shard_path(copy, 1)).vehicles["instance_id"].shape[0]
    only(copy, f"dataset 'vehicles/instance_id': expected uint16 (V,), found int32 ({V},)")  # V: bound by it


def test_per_frame_array_with_wrong_frame_count(copy):
    edit(copy, [1], lambda f: replace(f, "position", f["vehicles/position"][:1]))
    V = read_shard(shard_path(copy, 0)).vehicles["instance_id"].shape[0]
    only(copy, f"dataset 'vehicles/position': expected float64 ({FPS}, {V}, 3), found float64 (1, {V}, 3)")


def test_per_frame_array_with_wrong_vehicle_count(copy):
    edit(copy, [2], lambda f: replace(f, "velocity", f["vehicles/velocity"][:, :-1]))
    V = read_shard(shard_path(copy, 0)).vehicles["instance_id"].shape[0]
    only(copy, f"dataset 'vehicles/velocity': expected float64 ({FPS}, {V}, 3), found float64 ({FPS}, {V - 1}, 3)")


def test_fewer_vehicles_in_one_shard(copy):
    def drop_last(f):
        for name, (_, template, _) in VEHICLE_SCHEMA.items():
            a = f["vehicles"][name][()]
            replace(f, name, a[:-1] if template[0] == "V" else a[:, :-1])
    p = edit(copy, [1], drop_last)
    V = read_shard(shard_path(copy, 0)).vehicles["instance_id"].shape[0]
    assert only(copy, f"vehicle table has V = {V - 1} vehicles, shard 0 has {V}").startswith(str(p))


@pytest.mark.parametrize("name", ["kind", "size", "moving"])
def test_static_array_differs_between_shards(copy, name):
    def change(f):
        a = f["vehicles"][name][()]
        if name == "moving":
            a[np.argmax(a == 0)] = 1  # a parked vehicle now claims to drive (no parked-pose line)
        elif name == "kind":
            a[0] = 1 - a[0]  # car <-> truck
        else:
            a[0, 0] += 0.5
        f["vehicles"][name][...] = a
    p = edit(copy, [2], change)
    assert only(copy, f"vehicles/{name} differ(s) from shard 0's").startswith(str(p))


def test_instance_id_differs_between_shards(copy):
    def swap(f):
        a = f["vehicles/instance_id"][()]
        a[[0, 1]] = a[[1, 0]]  # still vehicles, but not the same rows
        f["vehicles/instance_id"][...] = a
    edit(copy, [1], swap)
    only(copy, "vehicles/instance_id differ(s) from shard 0's")


def _non_vehicle_instance(f):
    table = json.loads(f.attrs["instance_classes"])
    vid = next(c["id"] for c in json.loads(f.attrs["classes"]) if c["name"] == "vehicle")
    k = next(i for i, c in enumerate(table) if c not in (0, vid))  # e.g. a building
    return k, table[k]


def test_instance_id_of_another_class(copy):
    def put(f):
        a = f["vehicles/instance_id"][()]
        a[3], _ = _non_vehicle_instance(f)
        f["vehicles/instance_id"][...] = a
    edit(copy, ALL, put)  # the same in every shard: only the class check can see it
    with h5py.File(shard_path(copy, 0)) as f:
        k, c = _non_vehicle_instance(f)
    only(copy, "1 vehicle(s) whose instance id is not of class 'vehicle' (id ", ALL)
    assert f"(first: vehicle 3, instance id {k} of class {c})" in verify_dataset(copy).problems[0]


def test_instance_id_beyond_the_instance_table(copy):
    def put(f):
        a = f["vehicles/instance_id"][()]
        a[0] = len(json.loads(f.attrs["instance_classes"])) + 5
        f["vehicles/instance_id"][...] = a
    edit(copy, ALL, put)
    only(copy, "1 vehicle(s) whose instance id is not of class 'vehicle'", ALL)
    assert "beyond the instance table" in verify_dataset(copy).problems[0]


def test_instance_table_says_another_class(copy):
    def put(f):
        table = json.loads(f.attrs["instance_classes"])
        table[int(f["vehicles/instance_id"][2])] = 1 if table[int(f["vehicles/instance_id"][2])] != 1 else 2
        f.attrs["instance_classes"] = json.dumps(table)
    edit(copy, ALL, put)
    only(copy, "1 vehicle(s) whose instance id is not of class 'vehicle'", ALL)


def test_class_id_not_vehicle(copy):
    def put(f):
        a = f["vehicles/class_id"][()]
        a[4] = 0
        f["vehicles/class_id"][...] = a
    edit(copy, ALL, put)
    only(copy, "1 vehicle(s) with class_id != ", ALL)


def test_moving_in_a_parked_dataset(fresh_copy):
    """The tools dataset is traffic: parked; one vehicle flagged moving in every shard."""
    def put(f):
        a = f["vehicles/moving"][()]
        a[0] = 1
        f["vehicles/moving"][...] = a
    for i in range(3):
        p = shard_path(fresh_copy, i)
        with h5py.File(p, "r+") as f:
            put(f)
        record_shard(fresh_copy, i, p)
    m = load_manifest(fresh_copy)
    for v in m.variants.values():  # keep the variants fresh
        from swarmgen.store import record_variant
        for i in range(3):
            record_variant(fresh_copy, v["corruption"], v["intensity"], i, fresh_copy / v["shards"][i]["file"])
    only(fresh_copy, "1 vehicle(s) with moving = 1 but the dataset's scene.traffic.mode is 'parked'", ALL)


def _parked(f):
    return int(np.flatnonzero(f["vehicles/moving"][()] == 0)[1])


def test_parked_vehicle_moves_within_a_shard(copy):
    def put(f):
        k = _parked(f)
        a = f["vehicles/position"][()]
        a[1, k, 0] += 0.01
        f["vehicles/position"][...] = a
    edit(copy, [1], put)
    with h5py.File(shard_path(copy, 1)) as f:
        k = _parked(f)
    # local frame 1 of shard 1 (frames 2, 3) is the dataset's frame 3
    only(copy, f"1 parked vehicle(s) (moving = 0) change position or heading (first: vehicle {k} at frame 3, "
         "against the first frame of shard 0)")


def test_parked_vehicle_turned_in_a_whole_shard(copy):
    def put(f):
        k = _parked(f)
        a = f["vehicles/heading"][()]
        a[:, k] += 1e-9 if a[0, k] < 0 else -1e-9  # constant within the shard, not across shards
        f["vehicles/heading"][...] = a
    edit(copy, [2], put)
    only(copy, "1 parked vehicle(s) (moving = 0) change position or heading (first: vehicle")


def test_parked_vehicle_with_velocity(copy):
    def put(f):
        k = _parked(f)
        a = f["vehicles/velocity"][()]
        a[0, k, 1] = 0.3
        f["vehicles/velocity"][...] = a
    edit(copy, [0], put)
    only(copy, "1 parked vehicle(s) (moving = 0) with non-zero velocity (first: vehicle")


@pytest.mark.parametrize("name,value", [("position", np.nan), ("velocity", np.inf), ("heading", np.nan),
                                        ("size", -np.inf)])
def test_nan_and_inf(copy, name, value):
    def put(f):
        a = f["vehicles"][name][()]
        moving = np.flatnonzero(f["vehicles/moving"][()] == 1)[0]  # a moving row: no parked-pose line
        if name == "size":
            a[moving, 2] = value
        elif name == "heading":
            a[-1, moving] = value
        else:
            a[-1, moving, 0] = value
        f["vehicles"][name][...] = a
    shards = ALL if name == "size" else [1]  # size is the same in every shard
    edit(copy, shards, put)
    only(copy, f"1 NaN/infinite value(s) in 'vehicles/{name}'", shards)


@pytest.mark.parametrize("value", [np.pi, -np.pi - 1e-9, 4.0])
def test_heading_outside_range(copy, value):
    def put(f):
        a = f["vehicles/heading"][()]
        a[0, np.flatnonzero(f["vehicles/moving"][()] == 1)[0]] = value
        f["vehicles/heading"][...] = a
    edit(copy, [0], put)
    only(copy, "1 vehicle heading(s) outside [-pi, pi)")


def test_heading_minus_pi_is_in_range(copy):
    def put(f):
        a = f["vehicles/heading"][()]
        a[0, np.flatnonzero(f["vehicles/moving"][()] == 1)[0]] = -np.pi
        f["vehicles/heading"][...] = a
    edit(copy, [0], put)
    assert verify_dataset(copy).ok


def test_moving_flag_not_0_or_1(copy):
    def put(f):
        a = f["vehicles/moving"][()]
        a[np.argmax(a == 1)] = 2
        f["vehicles/moving"][...] = a
    edit(copy, ALL, put)
    only(copy, "vehicles/moving holds values other than 0 and 1", ALL)


def test_kind_beyond_the_kinds(copy):
    def put(f):
        a = f["vehicles/kind"][()]
        a[1] = len(json.loads(f["vehicles"].attrs["kinds"]))
        f["vehicles/kind"][...] = a
    edit(copy, ALL, put)
    only(copy, "1 vehicle(s) with kind beyond the group's 2 kinds", ALL)
