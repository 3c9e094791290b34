"""verify finds each kind of damage by name (and nothing on a clean dataset); inspect's
numbers equal hand counts over the stored arrays."""

from __future__ import annotations

import json
import os
import shutil

import h5py
import numpy as np
import pytest

from swarmgen.store import load_manifest, read_shard, record_shard, record_variant
from swarmgen.tools.inspect import format_table, inspect_dataset, sample_frames
from swarmgen.tools.verify import verify_dataset
from tests.tools._data import FPS, LEVELS, TYPES, F, H, N, W


def shard_path(root, i):
    return root / load_manifest(root).shards[i]["file"]


def only(report, needle):
    """The report has exactly one problem, naming ``needle``; return it."""
    assert len(report.problems) == 1, report.problems
    assert needle in report.problems[0], report.problems
    return report.problems[0]


def test_clean_dataset_passes(dataset):
    r = verify_dataset(dataset)
    assert r.ok, r.problems
    m = load_manifest(dataset)
    assert r.files == m.n_shards * (1 + len(m.variants))
    assert r.bytes == sum(p.stat().st_size for p in dataset.rglob("*.h5"))


def test_altered_bytes(fresh_copy):
    p = shard_path(fresh_copy, 1)
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte in an image chunk, same size
    p.write_bytes(bytes(data))
    line = only(verify_dataset(fresh_copy, contents=False), "altered (sha256")
    assert line.startswith(str(p))
    assert any(str(p) in x and "sha256" in x for x in verify_dataset(fresh_copy).problems)


def test_truncated(fresh_copy):
    p = shard_path(fresh_copy, 0)
    size = p.stat().st_size
    os.truncate(p, size // 3)
    assert only(verify_dataset(fresh_copy), f"truncated ({size // 3} of {size} bytes)").startswith(str(p))


def test_deleted(fresh_copy):
    p = shard_path(fresh_copy, 2)
    p.unlink()
    only(verify_dataset(fresh_copy), f"{p}: missing")


def test_deleted_variant(fresh_copy):
    m = load_manifest(fresh_copy)
    p = fresh_copy / m.variants["mb+sn/3"]["shards"][1]["file"]
    p.unlink()
    assert "rerun `swarmgen corrupt`" in only(verify_dataset(fresh_copy), f"{p}: missing")


def test_foreign_shard_swapped_in(fresh_copy, other_dataset):
    p = shard_path(fresh_copy, 1)
    shutil.copyfile(shard_path(other_dataset, 1), p)
    # even with the manifest updated to the intruder's checksum, it is found by its contents
    record_shard(fresh_copy, 1, p)
    problems = verify_dataset(fresh_copy).problems
    assert any(x.startswith(f"{p}: foreign (made by another dataset: seed 4") for x in problems), problems
    # the variants made from the original shard 1 are now stale
    assert sum("stale" in x for x in problems) == len(TYPES) * len(LEVELS)


def test_shard_of_another_index(fresh_copy):
    p0, p1 = shard_path(fresh_copy, 0), shard_path(fresh_copy, 1)
    shutil.copyfile(p0, p1)
    record_shard(fresh_copy, 1, p1)
    problems = verify_dataset(fresh_copy).problems
    assert any(x.startswith(f"{p1}: foreign (it is shard 0") for x in problems), problems


def resign_edit(root, i, fn):
    """Change shard i's arrays in place and record the new checksum (a writer bug, not damage)."""
    p = shard_path(root, i)
    with h5py.File(p, "r+") as f:
        fn(f)
    record_shard(root, i, p)
    m = load_manifest(root)
    for v in m.variants.values():  # keep the variants fresh: only the content check may fire
        record_variant(root, v["corruption"], v["intensity"], i, root / v["shards"][i]["file"])
    return p


def test_nan_depth(fresh_copy):
    def put(f):
        d = f["depth"][2]
        d[3, 5, 7] = np.nan
        d[4, 0, 0] = np.nan
        f["depth"][2] = d
    p = resign_edit(fresh_copy, 1, put)  # shard 1 holds frames 4..7: local frame 2 is the dataset's frame 6
    line = only(verify_dataset(fresh_copy), "2 pixel(s) with depth NaN (first at frame 6, drone 3)")
    assert line.startswith(str(p)) and line.endswith("[check: depth_values]")
    assert verify_dataset(fresh_copy, contents=False).ok  # checksums alone cannot see it


def test_class_id_out_of_range(fresh_copy):
    def put(f):
        s = f["segmentation"][0]
        s[1, 2, 3] = 200
        f["segmentation"][0] = s
    resign_edit(fresh_copy, 2, put)  # shard 2's first frame is the dataset's frame 8
    only(verify_dataset(fresh_copy), "1 pixel(s) with segmentation class id not in the class table (first at frame 8, drone 1)")


def test_non_unit_quaternion(fresh_copy):
    def put(f):
        q = f["quaternion"][()]
        q[1, 4] *= 1.01
        f["quaternion"][...] = q
    resign_edit(fresh_copy, 0, put)
    only(verify_dataset(fresh_copy), "1 non-unit quaternion(s) (|q| = 1.010000 at frame 1, drone 4)")


def test_quaternion_disagreeing_with_pose(fresh_copy):
    def put(f):
        q = f["quaternion"][()]
        q[2, 0] = q[2, 0, [1, 0, 3, 2]]  # still unit, another rotation
        f["quaternion"][...] = q
    resign_edit(fresh_copy, 0, put)
    only(verify_dataset(fresh_copy), "quaternion disagrees with world_from_camera at frame 2, drone 0")


def test_newer_format_version(fresh_copy):
    p = resign_edit(fresh_copy, 0, lambda f: f.attrs.__setitem__("format_version", 99))
    only(verify_dataset(fresh_copy), f"{p}: format_version 99 != the dataset's 1")


def test_not_a_dataset(tmp_path):
    r = verify_dataset(tmp_path)
    assert not r.ok and "not a swarmgen dataset" in r.problems[0]


def test_inspect_all_views_equals_hand_counts(dataset):
    info = inspect_dataset(dataset, sample=0)
    m = load_manifest(dataset)
    shards = [read_shard(dataset / m.shards[i]["file"], modalities=("depth", "segmentation")) for i in range(3)]
    seg = np.concatenate([s.segmentation for s in shards])
    depth = np.concatenate([s.depth for s in shards])
    classes = json.loads(read_shard(dataset / m.shards[0]["file"], frames=[0]).attrs["classes"])
    counts = np.bincount(seg.ravel(), minlength=256)
    assert info["class_shares"] == {c["name"]: pytest.approx(counts[c["id"]] / seg.size) for c in classes}
    valid = depth > 0
    assert info["depth"] == {"min_m": pytest.approx(depth[valid].min()), "max_m": pytest.approx(depth[valid].max()),
                             "invalid_fraction": pytest.approx((~valid).mean())}
    assert info["sample"] == {"views": F * N, "of": F * N, "frames": F, "all": True}
    assert (info["shards"], info["frames"], info["drones"]) == ({"recorded": 3, "total": 3, "frames_per_shard": FPS},
                                                                {"recorded": F, "total": F}, N)
    assert info["resolution"] == {"width": W, "height": H, "fov_deg": 90.0}
    assert info["modalities"] == ["rgb", "depth", "segmentation", "instance"]
    assert info["variants"] == {f"{t}/{s}": {"shards": 3, "of": 3} for t in TYPES for s in LEVELS}
    assert info["bytes"]["on_disk"] == sum(p.stat().st_size for p in dataset.rglob("*") if p.is_file())
    assert info["bytes"]["shards"] == sum(p.stat().st_size for p in dataset.glob("shard-*.h5"))
    json.dumps(info)  # JSON-able
    table = format_table(info)
    assert "from all views" in table and f"{W}x{H} px" in table and "mb+sn/3 (3/3 shards)" in table


def test_inspect_sample_reads_the_stated_frames(dataset):
    assert sample_frames(list(range(12)), N, 18) == [0, 6, 11]  # round(linspace(0, 11, 3)), 5.5 rounds to even
    assert sample_frames(list(range(12)), N, 0) == list(range(12))
    info = inspect_dataset(dataset, sample=18)
    m = load_manifest(dataset)
    seg = np.stack([read_shard(dataset / m.shards[f // FPS]["file"], frames=[f % FPS]).segmentation[0]
                    for f in (0, 6, 11)])
    counts = np.bincount(seg.ravel(), minlength=5)
    assert info["sample"] == {"views": 3 * N, "of": F * N, "frames": 3, "all": False}
    assert list(info["class_shares"].values()) == pytest.approx((counts / seg.size).tolist())
    assert "a sample of 18 of 72 views (3 frames" in format_table(info)
