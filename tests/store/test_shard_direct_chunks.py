"""write_shard's blosc fast path (store/shard.py ``_create_chunked``: chunks compressed by the
filter library's own blosc_compress and written with write_direct_chunk) stores exactly what
h5py's plain ``create_dataset(data=..., **hdf5plugin.Blosc(...))`` stores: the same dataset
properties (dtype, shape, chunks, filter pipeline and cd_values), the same decoded arrays and,
chunk for chunk, the same stored bytes and filter masks."""

import dataclasses

import h5py
import numpy as np
import pytest

pytest.importorskip("hdf5plugin")

from swarmgen.store import shard as shard_mod  # noqa: E402
from swarmgen.store import read_shard, write_shard  # noqa: E402

from test_extras import extras  # noqa: E402
from test_shard import make_data  # noqa: E402

BLOSC = shard_mod._filter_kwargs("blosc")


@pytest.fixture
def plain_path(monkeypatch):
    """Force write_shard onto h5py's own filter pipeline (the reference)."""
    monkeypatch.setattr(shard_mod, "_BLOSC_LIB", False)


def test_fast_path_available():
    # this environment's hdf5plugin exposes its blosc: otherwise the tests below compare the plain path with itself
    assert shard_mod._blosc_lib(), "hdf5plugin's blosc filter library has no usable blosc_compress"


def _props(ds: h5py.Dataset) -> tuple:
    plist = ds.id.get_create_plist()
    return (ds.dtype, ds.shape, ds.chunks, ds.compression, ds.compression_opts, ds.shuffle, ds.fletcher32,
            [plist.get_filter(i) for i in range(plist.get_nfilters())], plist.get_alloc_time(),
            plist.get_fill_time(), plist.get_layout())


def _stored_chunks(ds: h5py.Dataset) -> list:
    """[(offset, filter_mask, raw stored bytes)] in chunk-offset order."""
    out = []
    for i in range(ds.id.get_num_chunks()):
        info = ds.id.get_chunk_info(i)
        mask, raw = ds.id.read_direct_chunk(info.chunk_offset)
        out.append((info.chunk_offset, mask, info.size, raw))
    return sorted(out)


def assert_same_dataset(a: h5py.Dataset, b: h5py.Dataset) -> None:
    assert _props(a) == _props(b), a.name
    x, y = a[()], b[()]
    assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), a.name  # bit for bit
    if a.chunks is not None:
        assert _stored_chunks(a) == _stored_chunks(b), a.name
    assert dict(a.attrs) == dict(b.attrs), a.name


def _images(rng, shape, dtype):
    """Smooth images (compressible) with noise; plus one view of pure noise (incompressible:
    the optional filter fails and HDF5 stores that chunk raw, filter-mask bit set)."""
    F, N, H, W = shape[:4]
    y, x = np.mgrid[0:H, 0:W]
    base = (np.sin(x / 7.0) * np.cos(y / 5.0) * 60 + 100)
    a = base.reshape((1, 1, H, W) + (1,) * (len(shape) - 4)) + rng.normal(0, 3, shape)
    if np.dtype(dtype).kind in "iu":
        info = np.iinfo(dtype)
        a = np.clip(a, info.min, info.max).astype(dtype)
    else:
        a = a.astype(dtype)
    a[0, 0] = rng.integers(0, 256, a[0, 0].nbytes, dtype=np.uint8).view(dtype).reshape(a.shape[2:])  # random bytes
    a[-1, -1] = 0  # an all-zero view
    return a


@pytest.mark.parametrize("shape,dtype,chunks", [
    ((3, 2, 40, 48, 3), np.uint8, "view"),      # rgb
    ((3, 2, 40, 48), np.float32, "view"),       # depth
    ((3, 2, 40, 48), np.uint8, "view"),         # segmentation
    ((3, 2, 40, 48), np.uint16, "view"),        # instance
    ((3, 2, 40, 48, 3), np.float16, "view"),    # normals
    ((3, 2, 40, 48), np.uint64, "view"),        # covisibility
    ((4, 40, 32), np.uint16, "frame"),          # bev maps: one frame per chunk
])
def test_direct_chunks_match_create_dataset(tmp_path, shape, dtype, chunks):
    rng = np.random.default_rng(7)
    arr = _images(rng, shape, dtype) if len(shape) >= 4 else rng.integers(0, 9, shape).astype(dtype)
    chunk_shape = (1, 1) + shape[2:] if chunks == "view" else (1,) + shape[1:]
    with h5py.File(tmp_path / "x.h5", "w") as f:
        ref = f.create_dataset("ref", data=arr, chunks=chunk_shape, **BLOSC)
        new = shard_mod._create_chunked(f, "new", arr, chunk_shape, BLOSC)
        assert_same_dataset(ref, new)
        if len(shape) >= 4:  # the noise view really went down the raw (filter failed) branch
            assert [m for _, m, _, _ in _stored_chunks(new)][0] == 1
        assert new[()].tobytes() == arr.tobytes()


def test_non_contiguous_input(tmp_path):
    rng = np.random.default_rng(3)
    big = _images(rng, (3, 4, 40, 48), np.float32)
    arr = big[:, ::2]  # a strided view
    assert not arr.flags.c_contiguous
    with h5py.File(tmp_path / "x.h5", "w") as f:
        ref = f.create_dataset("ref", data=arr, chunks=(1, 1, 40, 48), **BLOSC)
        new = shard_mod._create_chunked(f, "new", arr, (1, 1, 40, 48), BLOSC)
        assert_same_dataset(ref, new)


@pytest.mark.parametrize("compression", ["none", "lzf", "gzip"])
def test_other_compressions_use_plain_path(tmp_path, compression):
    arr = _images(np.random.default_rng(1), (2, 2, 16, 16), np.uint16)
    filters = shard_mod._filter_kwargs(compression)
    with h5py.File(tmp_path / "x.h5", "w") as f:
        ref = f.create_dataset("ref", data=arr, chunks=(1, 1, 16, 16), **filters)
        new = shard_mod._create_chunked(f, "new", arr, (1, 1, 16, 16), filters)
        assert_same_dataset(ref, new)


def _shard_with_everything():
    rng = np.random.default_rng(11)
    # realistic (compressible) images at a size where blosc really compresses
    F, N, H, W = 3, 2, 48, 64
    d = make_data(F=F, N=N, H=H, W=W)
    depth = _images(rng, (F, N, H, W), np.float32)
    depth[0, 0] = rng.uniform(0.1, 200, (H, W))  # depth must be finite and >= 0
    return dataclasses.replace(
        d, rgb=_images(rng, (F, N, H, W, 3), np.uint8), depth=depth,
        segmentation=(_images(rng, (F, N, H, W), np.uint8) // 40), instance=_images(rng, (F, N, H, W), np.uint16),
        extras={k: v for k, v in extras(rng).items() if not (v.ndim >= 4 and v.shape[2:4] == (6, 8))}
        | {"normals": _images(rng, (F, N, H, W, 3), np.float16),
           "bev_vehicle": rng.integers(0, 9, (F, 40, 32)).astype(np.uint16)},  # per-frame chunks, blosc
    )


def _write_reference(path, data, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(shard_mod, "_BLOSC_LIB", False)
        write_shard(path, data)


def test_write_shard_same_file_contents_as_plain_h5py(tmp_path, monkeypatch):
    data = _shard_with_everything()
    _write_reference(tmp_path / "ref.h5", data, monkeypatch)
    assert shard_mod._blosc_lib()
    write_shard(tmp_path / "new.h5", data)
    with h5py.File(tmp_path / "ref.h5") as a, h5py.File(tmp_path / "new.h5") as b:
        names = []
        a.visit(names.append)
        b_names = []
        b.visit(b_names.append)
        assert names == b_names
        for name in names:
            if isinstance(a[name], h5py.Dataset):
                assert_same_dataset(a[name], b[name])
            else:
                assert dict(a[name].attrs) == dict(b[name].attrs)
        assert dict(a.attrs) == dict(b.attrs)
        assert b["rgb"].id.get_create_plist().get_filter(0)[:3] == (32001, 1, (2, 2, 1, 48 * 64 * 3, 5, 1, 1))
    back = read_shard(tmp_path / "new.h5")
    for name in ("rgb", "depth", "segmentation", "instance"):
        assert getattr(back, name).tobytes() == getattr(data, name).tobytes()
    for name, arr in data.extras.items():
        assert back.extras[name].tobytes() == arr.tobytes()


def test_write_shard_without_library_still_writes(tmp_path, plain_path):
    data = _shard_with_everything()
    write_shard(tmp_path / "s.h5", data)
    back = read_shard(tmp_path / "s.h5")
    assert back.depth.tobytes() == data.depth.tobytes() and back.rgb.tobytes() == data.rgb.tobytes()
