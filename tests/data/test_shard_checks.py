"""The reader checks every shard dataset against the store's spec (dtype, byte order,
shape) and a view's destination before any copy; the loader checks each sample's poses
(finite, rigid) and class ids.  Every failure is one ShardError naming the file, the
dataset and expected vs found, or the file, the global frame and the drone."""

from __future__ import annotations

import shutil

import h5py
import hdf5plugin  # noqa: F401  (blosc filter, to rewrite datasets of a copied shard)
import numpy as np
import pytest

from swarmgen.data import SwarmDataset, collate
from swarmgen.pipeline.render import render_dataset
from swarmgen.store import ShardError, load_manifest
from tests.data._chain import chain
from tests.data.test_dataset import FPS, H, N, W, config


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("checks") / "d"
    render_dataset(config(), out, progress=False)
    return out


def mutated(clean, tmp_path, shard: int, change) -> tuple:
    """A copy of the dataset whose shard ``shard`` had ``change(h5py.File)`` applied."""
    root = tmp_path / "d"
    shutil.copytree(clean, root)
    path = root / load_manifest(root).shards[shard]["file"]
    with h5py.File(path, "r+") as f:
        change(f)
    return root, path


def replace(name, make):
    def change(f):
        a = f[name][()]
        del f[name]
        f.create_dataset(name, data=make(a))
    return change


def read_all(root, **kw):
    ds = SwarmDataset(root, split="all", transform=chain(dtype="uint8"), **kw)
    for i in range(0, len(ds), FPS):
        collate(ds.__getitems__(list(range(i, min(i + FPS, len(ds))))))


@pytest.mark.parametrize("name, make, expected, found", [
    ("rgb", lambda a: a[:-1], f"expected uint8 ({FPS}, {N}, {H}, {W}, 3)", f"found uint8 ({FPS - 1}, {N}, {H}, {W}, 3)"),
    ("rgb", lambda a: np.concatenate([a, a], 2), f"expected uint8 ({FPS}, {N}, {H}, {W}, 3)",
     f"found uint8 ({FPS}, {N}, {2 * H}, {W}, 3)"),
    ("depth", lambda a: a.astype(np.float64), "expected float32", "found float64"),
    ("depth", lambda a: a.astype(">f4"), "expected float32", "found float32 big-endian"),
    ("segmentation", lambda a: a.astype(np.int64), "expected uint8", "found int64"),
    ("world_from_camera", lambda a: a[:, :, :3], f"expected float64 ({FPS}, {N}, 4, 4)", f"found float64 ({FPS}, {N}, 3, 4)"),
])
def test_a_dataset_off_the_spec_is_one_error_naming_file_dataset_expected_found(clean, tmp_path, name, make,
                                                                                  expected, found):
    root, path = mutated(clean, tmp_path, 1, replace(name, make))
    with pytest.raises(ShardError) as e:
        read_all(root)
    msg = str(e.value)
    assert str(path) in msg and f"dataset {name!r}" in msg and expected in msg and found in msg, msg
    assert "\n" not in msg


def test_a_deleted_dataset_names_file_and_dataset(clean, tmp_path):
    root, path = mutated(clean, tmp_path, 2, lambda f: f.__delitem__("quaternion"))
    with pytest.raises(ShardError, match=r"dataset 'quaternion': expected float64 \(\d+, \d+, 4\), found nothing") as e:
        read_all(root)
    assert str(path) in str(e.value)


def test_a_destination_of_the_wrong_size_is_refused_before_any_copy(clean):
    ds = SwarmDataset(clean, split="all")
    ds[0]
    path = clean / load_manifest(clean).shards[0]["file"]
    reader = ds.files.views(path, "rgb")
    out = np.full((N, H, W - 1, 3), 7, np.uint8)
    with pytest.raises(ShardError, match=r"dataset 'rgb': expected a destination of uint8 .* found uint8"):
        reader.read(0, None, out)
    assert (out == 7).all()
    with pytest.raises(ShardError, match=r"expected frame < 4 .* found frame 4"):
        reader.read(FPS, None, np.empty((N, H, W, 3), np.uint8))


@pytest.mark.parametrize("what", ["nan", "scaled", "shear"])
def test_a_bad_pose_names_file_global_frame_and_drone(clean, tmp_path, what):
    local, drone = 2, 3

    def bad(a):
        a = a.copy()
        if what == "nan":
            a[local, drone, 0, 3] = np.nan
        elif what == "scaled":
            a[local, drone, :3, :3] *= 1.01
        else:
            a[local, drone, 0, 1] += 0.05
        return a

    root, path = mutated(clean, tmp_path, 1, replace("world_from_camera", bad))
    ds = SwarmDataset(root, split="all", transform=chain(dtype="uint8"))
    ds[FPS + local - 1]  # the frame before is fine
    with pytest.raises(ShardError) as e:
        ds[FPS + local]
    msg = str(e.value)
    assert str(path) in msg and f"frame {FPS + local} drone {drone}" in msg, msg
    assert ("not finite" if what == "nan" else "not a rigid transform") in msg
    with pytest.raises(ShardError, match=f"frame {FPS + local} drone {drone}"):
        ds.__getitems__([0, FPS + local])


def test_class_ids_outside_the_table_name_file_global_frame_and_drone(clean, tmp_path):
    local, drone = 1, 4

    def bad(a):
        a = a.copy()
        a[local, drone, 5, 7] = 200
        return a

    root, path = mutated(clean, tmp_path, 3, replace("segmentation", bad))
    ds = SwarmDataset(root, split="all")
    with pytest.raises(ShardError) as e:
        ds[3 * FPS + local]
    msg = str(e.value)
    assert str(path) in msg and f"frame {3 * FPS + local} drone {drone}" in msg and "class id 200" in msg, msg
    assert "0..4" in msg
    # ids inside the table are served as stored
    ok = SwarmDataset(clean, split="all")[3 * FPS + local]
    assert int(ok.segmentation.max()) <= 4


def test_the_clean_dataset_passes_every_check(clean):
    read_all(clean)
