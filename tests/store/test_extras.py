"""Optional per-view truths (EXTRA_SCHEMA) round-trip through a shard, and are checked."""

import h5py
import numpy as np
import pytest
from test_shard import make_data

from swarmgen.store import EXTRA_SCHEMA, ShardError, ShardReader, read_shard, shard_name, write_shard

F, N, H, W = 3, 2, 6, 8  # make_data's defaults


def extras(rng):
    return {
        "normals": rng.normal(size=(F, N, H, W, 3)).astype(np.float16),
        "flow_forward": rng.normal(size=(F, N, H, W, 2)).astype(np.float32),
        "flow_backward": rng.normal(size=(F, N, H, W, 2)).astype(np.float32),
        "flow_valid": rng.integers(0, 8, (F, N, H, W, 2), dtype=np.uint8),
        "covisibility": rng.integers(0, 2 ** N, (F, N, H, W)).astype(np.uint8),
        "overlap": rng.random((F, N, N), dtype=np.float32),
        # the detection labels (store/label_schema.py), V = 5 vehicles, a 40 x 32 BEV map
        "segmentation_fine": rng.integers(0, 17, (F, N, H, W), dtype=np.uint8),
        "box2d": rng.random((F, N, 5, 4), dtype=np.float32),
        "box2d_projected": rng.random((F, N, 5, 4), dtype=np.float32),
        "visible_pixels": rng.integers(0, 50, (F, N, 5)).astype(np.int32),
        "silhouette_pixels": rng.integers(50, 99, (F, N, 5)).astype(np.int32),
        "visible_fraction": rng.random((F, N, 5), dtype=np.float32),
        "truncation": rng.random((F, N, 5), dtype=np.float32),
        "bev_fine": rng.integers(0, 17, (F, 40, 32), dtype=np.uint8),
        "bev_vehicle": rng.integers(0, 9, (F, 40, 32), dtype=np.uint16),
        "bev_origin": rng.normal(size=(F, 2)),
    }


def with_extras(ex):
    import dataclasses

    return dataclasses.replace(make_data(), extras=ex)


def test_round_trip_and_subsets(tmp_path):
    ex = extras(np.random.default_rng(0))
    assert set(ex) == set(EXTRA_SCHEMA)
    path = write_shard(tmp_path / shard_name(0), with_extras(ex))
    with ShardReader(path) as r:
        assert set(r.extras) == set(ex)
        whole = r.read()  # None reads everything the shard holds
        part = r.read(frames=[2, 0], modalities=["depth", "overlap"])
    for k, a in ex.items():
        assert whole.extras[k].dtype == a.dtype and whole.extras[k].tobytes() == a.tobytes(), k
    assert set(part.extras) == {"overlap"} and part.rgb is None
    np.testing.assert_array_equal(part.extras["overlap"], ex["overlap"][[2, 0]])
    with h5py.File(path) as f:  # image-like truths are chunked one view per chunk, like rgb
        assert f["normals"].chunks == (1, 1, H, W, 3) and f["overlap"].chunks is None
        assert f["bev_vehicle"].chunks == (1, 40, 32)  # per-frame maps: one frame per chunk


def test_absent_and_unknown(tmp_path):
    path = write_shard(tmp_path / shard_name(0), make_data())
    with ShardReader(path) as r:
        assert r.extras == ()
        assert r.read().extras is None
        with pytest.raises(ShardError, match="holds no 'normals'.*--modalities"):
            r.read(modalities=["normals"])
        with pytest.raises(ValueError, match="unknown modality 'nope'"):
            r.read(modalities=["nope"])


@pytest.mark.parametrize("name,bad", [
    ("normals", np.zeros((F, N, H, W, 3), np.float32)),       # wrong dtype
    ("overlap", np.zeros((F, N, N + 1), np.float32)),         # N disagrees with the images
    ("covisibility", np.zeros((F, N, H, W), np.int16)),       # signed
    ("lidar_points", np.zeros((F, N), np.float32)),           # not in the schema
])
def test_bad_extras_rejected(name, bad):
    with pytest.raises(ValueError, match="extras"):
        with_extras({name: bad})


def test_read_shard_default_reads_extras(tmp_path):
    ex = {"overlap": np.eye(N, dtype=np.float32)[None].repeat(F, 0)}
    path = write_shard(tmp_path / shard_name(0), with_extras(ex))
    assert list(read_shard(path).extras) == ["overlap"]
