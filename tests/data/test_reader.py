"""ViewReader: the direct blosc path returns exactly h5py's bytes, every other layout
falls back to h5py, and a damaged chunk header raises instead of overrunning."""

from __future__ import annotations

import blosc
import h5py
import hdf5plugin
import numpy as np
import pytest

from swarmgen.data.reader import ViewReader
from swarmgen.store import ShardError

F, N, H, W = 3, 5, 12, 16

COMPRESSIONS = {
    "blosc": dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)),
    "blosc-zstd": dict(hdf5plugin.Blosc(cname="zstd", clevel=3, shuffle=hdf5plugin.Blosc.BITSHUFFLE)),
    "gzip": dict(compression="gzip", compression_opts=1),
    "lzf": dict(compression="lzf"),
    "none": {},
}
ARRAYS = {"rgb": ((3,), np.uint8), "depth": ((), np.float32), "segmentation": ((), np.uint8),
          "instance": ((), np.uint16)}


def write(path, compression: str, per_view: bool = True) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    data = {}
    with h5py.File(path, "w") as f:
        for name, (tail, dtype) in ARRAYS.items():
            shape = (F, N, H, W) + tail
            a = (rng.random(shape) * 200).astype(dtype)
            a[..., : W // 2] = 7  # compressible runs, as in real views
            chunks = (1, 1 if per_view else N, H, W) + tail
            f.create_dataset(name, data=a, chunks=chunks if compression != "none" or per_view else None,
                             **COMPRESSIONS[compression])
            data[name] = a
    return data


@pytest.mark.parametrize("per_view", [True, False])
@pytest.mark.parametrize("compression", list(COMPRESSIONS))
def test_reads_equal_h5py_for_every_layout(tmp_path, compression, per_view):
    path = tmp_path / "s.h5"
    data = write(path, compression, per_view)
    with h5py.File(path, "r") as f:
        for name, want in data.items():
            r = ViewReader(f[name])
            assert r.direct == (compression.startswith("blosc") and per_view), (name, compression)
            for frame in range(F):
                out = np.full((N, H, W) + want.shape[4:], 255, want.dtype)
                r.read(frame, None, out)
                np.testing.assert_array_equal(out, want[frame], err_msg=f"{name} {frame}")
                pick = np.array([4, 0, 2])
                out = np.zeros((3, H, W) + want.shape[4:], want.dtype)
                r.read(frame, pick, out)
                np.testing.assert_array_equal(out, want[frame][pick], err_msg=f"{name} {frame} subset")


def test_direct_read_fills_a_slice_of_a_larger_buffer(tmp_path):
    path = tmp_path / "s.h5"
    data = write(path, "blosc")
    batch = np.zeros((3 * N, H, W, 3), np.uint8)
    with h5py.File(path, "r") as f:
        r = ViewReader(f["rgb"])
        r.read(2, None, batch[N:2 * N])
    np.testing.assert_array_equal(batch[N:2 * N], data["rgb"][2])
    assert not batch[:N].any() and not batch[2 * N:].any()  # nothing written outside the slot


def test_a_chunk_whose_header_claims_more_bytes_raises(tmp_path):
    path = tmp_path / "s.h5"
    write(path, "blosc")
    big = blosc.compress(np.zeros(4 * H * W, np.uint8).tobytes(), typesize=1)  # 4x the view size
    with h5py.File(path, "r+") as f:
        f["segmentation"].id.write_direct_chunk((1, 3, 0, 0), big)
    with h5py.File(path, "r") as f:
        r = ViewReader(f["segmentation"])
        out = np.zeros((N, H, W), np.uint8)
        with pytest.raises(ShardError, match=r"chunk \(1, 3\).*damaged"):
            r.read(1, None, out)
        r.read(0, None, out)  # other frames still read


def test_a_chunk_with_a_damaged_body_raises_a_shard_error(tmp_path):
    path = tmp_path / "s.h5"
    data = write(path, "blosc")
    with h5py.File(path, "r+") as f:
        d = f["depth"]
        _, raw = d.id.read_direct_chunk((2, 1, 0, 0))
        bad = bytearray(raw)
        for i in range(16, len(bad)):  # keep the 16-byte header (sizes pass), wreck the body
            bad[i] ^= 0xA5
        d.id.write_direct_chunk((2, 1, 0, 0), bytes(bad))
    with h5py.File(path, "r") as f:
        out = np.zeros((N, H, W), np.float32)
        try:
            ViewReader(f["depth"]).read(2, None, out)
        except ShardError as e:
            assert "chunk (2, 1)" in str(e) and str(path) in str(e) and "'depth'" in str(e)
        else:  # lz4 may decode garbage without noticing: then the bytes must differ
            assert not np.array_equal(out[1], data["depth"][2, 1])
