"""HDF5 shard format: round trip, subsets, validation, error messages."""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

from swarmgen import FORMAT_VERSION  # noqa: E402
from swarmgen.config import SwarmgenError  # noqa: E402
from swarmgen.store import (  # noqa: E402
    COMPRESSIONS,
    IMAGE_MODALITIES,
    ShardData,
    ShardError,
    ShardReader,
    read_shard,
    shard_name,
    write_shard,
)

ARRAYS = [f.name for f in dataclasses.fields(ShardData) if f.name not in ("attrs", "vehicles", "extras")]  # vehicles: test_vehicle_table.py, extras: test_extras.py


def make_data(F=3, N=2, H=6, W=8, seed=0, frame_start=30, **attrs) -> ShardData:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.1, 200, (F, N, H, W)).astype(np.float32)
    depth[:, :, 0, :] = 0.0  # sky row: invalid
    T = np.tile(np.eye(4), (F, N, 1, 1))
    T[..., :3, 3] = rng.normal(size=(F, N, 3))
    config = {"render": {"width": W, "height": H, "tuple": [1, 2]}, "name": "tëst"}
    classes = [{"id": 0, "name": "sky", "color": [0, 0, 0]}, {"id": 1, "name": "drone", "color": [255, 0, 0]}]
    base = dict(format_version=FORMAT_VERSION, seed=1234, shard_index=frame_start // F, frame_start=frame_start,
                frame_stop=frame_start + F, config=json.dumps(config), classes=json.dumps(classes))
    return ShardData(
        rgb=rng.integers(0, 256, (F, N, H, W, 3), dtype=np.uint8),
        depth=depth,
        segmentation=rng.integers(0, 2, (F, N, H, W), dtype=np.uint8),  # ids of the class table
        instance=rng.integers(0, 65536, (F, N, H, W), dtype=np.uint16),
        position=T[..., :3, 3].copy(),
        quaternion=rng.normal(size=(F, N, 4)),
        world_from_camera=T,
        time=np.arange(F) / 30.0 + 1e-9,
        frame_index=np.arange(frame_start, frame_start + F, dtype=np.int64),
        intrinsics=np.array([[100.0, 0, W / 2], [0, 100.0, H / 2], [0, 0, 1]]),
        attrs={**base, **attrs},
    )


def assert_bitwise_equal(a: ShardData, b: ShardData, frames=slice(None), fields=ARRAYS):
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        if name != "intrinsics":
            x = x[frames]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert a.attrs == b.attrs
    assert {k: type(v) for k, v in a.attrs.items()} == {k: type(v) for k, v in b.attrs.items()}


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_round_trip_bit_for_bit(tmp_path, compression):
    data = make_data(extra_float=0.1 + 1e-17, extra_bool=True, extra_int=-7, note="ünïcode", big="x" * 200_000)
    path = write_shard(tmp_path / shard_name(1), data, compression=compression)
    assert path == tmp_path / "shard-00001.h5" and sorted(os.listdir(tmp_path)) == ["shard-00001.h5"]
    back = read_shard(path)
    assert_bitwise_equal(data, back)
    assert back.modalities == IMAGE_MODALITIES and back.image_size == (6, 8) and back.n_drones == 2
    with h5py.File(path) as f:
        assert f["rgb"].chunks == (1, 1, 6, 8, 3) and f["depth"].chunks == (1, 1, 6, 8)
        expected = {"none": [], "lzf": ["lzf"], "gzip": ["gzip"], "blosc": ["32001"]}[compression]
        for name in IMAGE_MODALITIES:
            assert list(f[name]._filters) == expected, name
        assert f["position"].chunks is None and f["intrinsics"].compression is None
        assert isinstance(f.attrs["config"], str)


def test_default_compression_is_the_render_default(tmp_path):
    """write_shard without ``compression`` writes what ``swarmgen render`` writes."""
    from swarmgen.config import RenderConfig

    default = write_shard(tmp_path / "a.h5", make_data())
    product = write_shard(tmp_path / "b.h5", make_data(), RenderConfig().compression)
    with h5py.File(default) as f, h5py.File(product) as g:
        for name in IMAGE_MODALITIES:
            assert f[name]._filters == g[name]._filters, name


def test_plain_h5py_reader_from_docstring(tmp_path):
    data = make_data()
    path = write_shard(tmp_path / "s.h5", data, compression="gzip")
    with h5py.File(path, "r") as f:
        classes = json.loads(f.attrs["classes"])
        assert classes[1]["name"] == "drone" and f.attrs["frame_start"] == 30
        for i in range(f["rgb"].shape[0]):
            np.testing.assert_array_equal(f["rgb"][i], data.rgb[i])
            np.testing.assert_array_equal(f["depth"][i], data.depth[i])
            np.testing.assert_array_equal(f["world_from_camera"][i], data.world_from_camera[i])


def test_hdf5plugin_imported_lazily(tmp_path):
    """Writing lzf needs no hdf5plugin; read_shard imports it itself for blosc files."""
    code = f"""
        import sys
        from test_shard import make_data
        from swarmgen.store import read_shard, write_shard
        write_shard({str(tmp_path / "a.h5")!r}, make_data(), "lzf")
        assert "hdf5plugin" not in sys.modules
        read_shard({str(tmp_path / "a.h5")!r})
        print("ok")
    """
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).parent)
    assert out.stdout.strip() == "ok"
    write_shard(tmp_path / "b.h5", make_data(), "blosc")
    code = f"""
        import sys
        from swarmgen.store import read_shard
        assert "hdf5plugin" not in sys.modules
        print(int(read_shard({str(tmp_path / "b.h5")!r}).depth.sum() > 0))
    """
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


@pytest.mark.parametrize(
    "frames, expect",
    [(None, [0, 1, 2, 3, 4]), (slice(1, 3), [1, 2]), (slice(None, None, 2), [0, 2, 4]), ([3], [3]), (2, [2]),
     ([4, 0, 4, -1], [4, 0, 4, 4]), ([1, 2, 3], [1, 2, 3]), ([], [])],
)
def test_frames_subset(tmp_path, frames, expect):
    data = make_data(F=5, frame_start=0)
    path = write_shard(tmp_path / "s.h5", data)
    assert_bitwise_equal(data, read_shard(path, frames=frames), frames=np.array(expect, dtype=int))


def test_modalities_subset(tmp_path):
    data = make_data()
    path = write_shard(tmp_path / "s.h5", data, "blosc")
    back = read_shard(path, frames=[2, 0], modalities=["depth", "instance"])
    assert back.rgb is None and back.segmentation is None and back.modalities == ("depth", "instance")
    assert_bitwise_equal(data, back, frames=[2, 0], fields=["depth", "instance", "position", "time", "intrinsics"])
    none = read_shard(path, modalities=[])
    assert none.modalities == () and none.image_size is None and none.n_frames == 3
    with pytest.raises(ValueError, match="unknown modality 'surface_normals'"):
        read_shard(path, modalities=["surface_normals"])
    with pytest.raises(IndexError):
        read_shard(path, frames=[3])
    with ShardReader(path) as r:  # one open file, many reads
        assert r.n_frames == 3 and r.attrs["seed"] == 1234
        for i in range(3):
            np.testing.assert_array_equal(r.read(frames=[i], modalities=["rgb"]).rgb[0], data.rgb[i])


def replace(data, **changes):
    fields = {f.name: getattr(data, f.name) for f in dataclasses.fields(data)}
    return ShardData(**{**fields, **changes})


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("rgb", lambda d: d.rgb.astype(np.float32), "rgb: expected dtype uint8"),
        ("rgb", lambda d: d.rgb[..., 0], r"rgb: expected dtype uint8 with shape \(F,N,H,W,3\)"),
        ("rgb", lambda d: np.zeros((3, 2, 6, 8, 4), np.uint8), "rgb"),
        ("depth", lambda d: d.depth[:, :1], "depth"),
        ("depth", lambda d: d.depth.astype(np.float64), "depth"),
        ("instance", lambda d: d.instance[:, :, :5].copy(), "instance"),
        ("instance", lambda d: d.instance.astype(np.int32), "instance"),
        ("segmentation", lambda d: d.segmentation.tolist(), "segmentation: expected a numpy array"),
        ("time", lambda d: d.time[:2], "time"),
        ("frame_index", lambda d: d.frame_index.astype(np.int32), "frame_index"),
        ("intrinsics", lambda d: np.eye(4), "intrinsics"),
        ("world_from_camera", lambda d: d.world_from_camera[..., :3, :], "world_from_camera"),
        ("position", lambda d: None, "position"),
    ],
)
def test_invalid_shapes_rejected(field, value, match):
    data = make_data()
    with pytest.raises(ValueError, match=match):
        replace(data, **{field: value(data)})


@pytest.mark.parametrize("bad", [np.nan, -1.0, np.inf])
def test_invalid_depth_values_rejected(bad):
    data = make_data()
    depth = data.depth.copy()
    depth[1, 1, 2, 3] = bad
    with pytest.raises(ValueError, match="depth"):
        replace(data, depth=depth)


@pytest.mark.parametrize(
    "attrs, match",
    [({"seed": None}, "seed"), ({"config": "{not json"}, "config"), ({"frame_start": 1.5}, "frame_start"),
     ({"extra": [1, 2]}, "extra"), ({"classes": 3}, "classes")],
)
def test_invalid_attrs_rejected(attrs, match):
    data = make_data()
    with pytest.raises(ValueError, match=match):
        replace(data, attrs={**data.attrs, **attrs})
    partial = dict(data.attrs)
    del partial["shard_index"]
    with pytest.raises(ValueError, match="shard_index"):
        replace(data, attrs=partial)


def test_write_shard_checks(tmp_path):
    data = make_data()
    with pytest.raises(ValueError, match="compression 'zstd'"):
        write_shard(tmp_path / "s.h5", data, "zstd")
    with pytest.raises(ValueError, match="frame range"):
        write_shard(tmp_path / "s.h5", replace(data, attrs={**data.attrs, "frame_stop": 99}))
    with pytest.raises(ValueError, match="lacks image modalities"):
        write_shard(tmp_path / "s.h5", replace(data, rgb=None))
    assert list(tmp_path.iterdir()) == []


def shard_error(path) -> str:
    with pytest.raises(ShardError) as e:
        read_shard(path)
    assert isinstance(e.value, SwarmgenError) and "\n" not in str(e.value)
    assert str(e.value).startswith(f"{path}: ")
    return str(e.value)


def test_missing_truncated_foreign_files(tmp_path):
    assert "no such shard file" in shard_error(tmp_path / "shard-00009.h5")
    good = write_shard(tmp_path / "good.h5", make_data(), "none")
    raw = good.read_bytes()
    for name, content in [("half.h5", raw[: len(raw) // 2]), ("short.h5", raw[:-1]), ("head.h5", raw[:100]),
                          ("random.h5", np.random.default_rng(0).bytes(5000)), ("empty.h5", b"")]:
        (tmp_path / name).write_bytes(content)
        msg = shard_error(tmp_path / name)
        assert "not an HDF5 file (truncated or foreign); delete it and rerun `swarmgen render`" in msg, name
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = np.zeros(3)
    assert "not a swarmgen shard" in shard_error(tmp_path / "foreign.h5")
    with h5py.File(tmp_path / "partial.h5", "w") as f:
        f.attrs["format_version"] = 1
        f["rgb"] = np.zeros(3)
    assert "not a complete swarmgen shard (missing attribute 'seed')" in shard_error(tmp_path / "partial.h5")
    partial = write_shard(tmp_path / "no-depth.h5", make_data(), "none")
    with h5py.File(partial, "r+") as f:
        del f["depth"]
    assert shard_error(partial).startswith(f"{partial}: dataset 'depth': expected float32 (3, 2, 6, 8), "
                                           "found nothing (the dataset is missing); delete it and rerun")


@pytest.mark.parametrize("name,change,found", [
    ("depth", lambda a: a.astype(np.float64), "float64 (3, 2, 6, 8)"),
    ("depth", lambda a: a.astype(">f4"), "float32 big-endian (3, 2, 6, 8)"),
    ("rgb", lambda a: a[:-1], "uint8 (2, 2, 6, 8, 3)"),
    ("intrinsics", lambda a: np.eye(4), "float64 (4, 4)"),
    ("segmentation", lambda a: a.astype(np.uint16), "uint16 (3, 2, 6, 8)"),
])
def test_dataset_against_the_spec_before_reading(tmp_path, name, change, found):
    """Opening checks every dataset's dtype and shape against the format (the frame range
    fixes F; the others are bound by the pose arrays): one line, expected against found."""
    path = write_shard(tmp_path / "s.h5", make_data(), "none")
    with h5py.File(path, "r+") as f:
        a = change(f[name][()])
        del f[name]
        f[name] = a
    want = {"depth": "float32 (3, 2, 6, 8)", "rgb": "uint8 (3, 2, H, W, 3)",  # H, W: bound by rgb itself
            "intrinsics": "float64 (3, 3)",
            "segmentation": "uint8 (3, 2, 6, 8)"}[name]
    assert shard_error(path) == (f"{path}: dataset {name!r}: expected {want}, found {found}; delete it and rerun "
                                 "`swarmgen render` with the same --out to re-create it")


@pytest.mark.parametrize("where,value,what", [
    ((1, 0, 0, 0), np.nan, "is not finite"),
    ((2, 1, 0, 1), 0.5, "is not rigid"),
    ((0, 1, 3, 2), 1.0, "has a last row other than 0 0 0 1"),
])
def test_read_refuses_a_pose_that_is_not_rigid(tmp_path, where, value, what):
    """A camera pose read must be a rigid transform; the error names the global frame
    (frame_start 30 + the local index) and the drone."""
    path = write_shard(tmp_path / "s.h5", make_data(), "none")
    with h5py.File(path, "r+") as f:
        T = f["world_from_camera"][()]
        T[where] = value
        f["world_from_camera"][...] = T
    msg = shard_error(path)
    assert f"dataset 'world_from_camera': frame {30 + where[0]}, drone {where[1]}: pose {what}" in msg
    read_shard(path, frames=[0] if where[0] else [1])  # the other frames read fine


def test_read_refuses_class_ids_outside_the_class_table(tmp_path):
    path = write_shard(tmp_path / "s.h5", make_data(), "none")
    with h5py.File(path, "r+") as f:
        s = f["segmentation"][()]
        s[2, 1, 4, 5] = 7
        f["segmentation"][...] = s
    msg = shard_error(path)
    assert "dataset 'segmentation': frame 32, drone 1: class id 7 not in the class table (ids 0, 1; 1 pixel(s)" in msg
    assert read_shard(path, modalities=("depth",)).segmentation is None  # not read: not checked


def test_corrupt_chunk_gives_shard_error(tmp_path):
    path = write_shard(tmp_path / "s.h5", make_data(H=32, W=32), "gzip")
    with h5py.File(path) as f:
        offset = f["rgb"].id.get_chunk_info(1).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset: offset + 64] = b"\xff" * 64
    path.write_bytes(bytes(raw))
    assert "corrupt data in dataset 'rgb'" in shard_error(path)


def test_newer_format_version_rejected(tmp_path):
    path = write_shard(tmp_path / "s.h5", make_data())
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = FORMAT_VERSION + 1
    assert f"newer than this swarmgen supports ({FORMAT_VERSION})" in shard_error(path)
    with pytest.raises(ValueError, match="format_version"):
        write_shard(tmp_path / "t.h5", make_data(format_version=FORMAT_VERSION + 1))


def test_shard_name():
    assert shard_name(0) == "shard-00000.h5" and shard_name(123) == "shard-00123.h5"
