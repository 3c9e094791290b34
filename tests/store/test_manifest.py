"""Dataset manifest: init / conflict / record / missing / verify / concurrency."""

import hashlib
import json
import multiprocessing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

from swarmgen import FORMAT_VERSION, __version__  # noqa: E402
from swarmgen.config import SwarmgenError  # noqa: E402
from swarmgen.store import (  # noqa: E402
    DatasetConflictError,
    DatasetError,
    Manifest,
    config_hash,
    init_dataset,
    load_manifest,
    missing_shards,
    record_shard,
    sha256_file,
    shard_frames,
    shard_name,
    verify_shards,
)

CONFIG = {"render": {"width": 64, "height": 48, "fov": 90.0}, "scene": {"classes": ["sky", "drone"]}, "seed": 7}
LAYOUT = dict(seed=7, n_frames=10, n_drones=3, frames_per_shard=4)


def new_dataset(tmp_path, config=CONFIG, **layout) -> Path:
    d = tmp_path / "ds"
    init_dataset(d, config, **{**LAYOUT, **layout})
    return d


def fake_shard(d: Path, index: int, content: bytes | None = None) -> Path:
    """Manifest code never parses HDF5, so any bytes make a shard file."""
    p = d / shard_name(index)
    p.write_bytes(content if content is not None else bytes([index]) * (1000 + index))
    return p


def test_shard_frames():
    assert [shard_frames(10, 4, i) for i in range(3)] == [(0, 4), (4, 8), (8, 10)]
    assert shard_frames(8, 4, 1) == (4, 8)
    for bad in (-1, 3):
        with pytest.raises(IndexError):
            shard_frames(10, 4, bad)


def test_sha256_file_streams(tmp_path):
    data = bytes(range(256)) * 1000
    (tmp_path / "f").write_bytes(data)
    assert sha256_file(tmp_path / "f", chunk_size=4096) == hashlib.sha256(data).hexdigest() == sha256_file(tmp_path / "f")


def test_init_creates_manifest_and_reopens(tmp_path):
    d = new_dataset(tmp_path)
    m = load_manifest(d)
    assert (m.format_version, m.seed, m.n_frames, m.n_drones, m.frames_per_shard, m.n_shards) == (FORMAT_VERSION, 7, 10, 3, 4, 3)
    assert m.config == CONFIG and m.config_hash == config_hash(CONFIG) and len(m.config_hash) == 64
    assert m.shards == {} and m.created == m.updated and m.swarmgen_version == __version__
    assert json.loads((d / "manifest.json").read_text())["n_shards"] == 3
    # same config, other key order and tuples instead of lists: same dataset
    same = {"seed": 7, "scene": {"classes": ("sky", "drone")}, "render": {"fov": 90.0, "height": 48, "width": 64}}
    again = init_dataset(d, same, **LAYOUT)
    assert again.created == m.created and again.config_hash == m.config_hash


@pytest.mark.parametrize(
    "config, layout, diff",
    [
        ({**CONFIG, "render": {**CONFIG["render"], "width": 128}}, {}, "render.width: 64 != 128"),
        ({**CONFIG, "render": {**CONFIG["render"], "fov": 90}}, {}, "render.fov: 90.0 != 90"),
        ({**CONFIG, "extra": 1}, {}, "extra: absent != 1"),
        ({**CONFIG, "scene": {"classes": ["sky"]}}, {}, 'scene.classes: ["sky", "drone"] != ["sky"]'),
        (CONFIG, {"seed": 8}, "seed: 7 != 8"),
        (CONFIG, {"frames_per_shard": 5}, "frames_per_shard: 4 != 5"),
        (CONFIG, {"n_frames": 20}, "n_frames: 10 != 20"),
    ],
)
def test_init_conflict(tmp_path, config, layout, diff):
    d = new_dataset(tmp_path)
    record_shard(d, 0, fake_shard(d, 0))  # a finished shard: the old config must be kept
    before = (d / "manifest.json").read_text()
    with pytest.raises(DatasetConflictError) as e:
        init_dataset(d, config, **{**LAYOUT, **layout})
    msg = str(e.value)
    assert isinstance(e.value, SwarmgenError) and "\n" not in msg
    assert msg == (f"{d} already holds a dataset made with a different config ({diff}); "
                   f"choose a new --out or delete {d}")
    assert (d / "manifest.json").read_text() == before


def test_init_replaces_a_dataset_with_no_finished_shard(tmp_path):
    d = new_dataset(tmp_path)
    m = init_dataset(d, {**CONFIG, "extra": 1}, **LAYOUT)
    assert m.config["extra"] == 1 and load_manifest(d).config_hash == m.config_hash


def test_load_manifest_errors(tmp_path):
    for d in (tmp_path, tmp_path / "nonexistent"):
        with pytest.raises(DatasetError, match=r"is not a swarmgen dataset \(no manifest.json\); pass the --out"):
            load_manifest(d)
    (tmp_path / "manifest.json").write_text("{truncated")
    with pytest.raises(DatasetError, match="corrupt manifest"):
        load_manifest(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format_version": 1}))
    with pytest.raises(DatasetError, match="missing key"):
        missing_shards(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format_version": FORMAT_VERSION + 1}))
    with pytest.raises(DatasetError, match="newer than this swarmgen supports"):
        load_manifest(tmp_path)
    with pytest.raises(ValueError, match="frames_per_shard"):
        init_dataset(tmp_path / "x", CONFIG, seed=1, n_frames=10, n_drones=1, frames_per_shard=0)


def test_record_and_missing(tmp_path):
    d = new_dataset(tmp_path)
    assert missing_shards(d) == [0, 1, 2]
    p1 = fake_shard(d, 1)
    m = record_shard(d, 1, p1)
    rec = {"file": "shard-00001.h5", "frame_start": 4, "frame_stop": 8, "sha256": sha256_file(p1), "bytes": 1001}
    assert m.shards == {1: rec} and load_manifest(d).shards == {1: rec}
    assert missing_shards(d) == [0, 2]
    fake_shard(d, 2)
    record_shard(d, 2, shard_name(2))  # a bare name is relative to DIR
    assert load_manifest(d).shards[2]["frame_stop"] == 10 and missing_shards(d) == [0]
    p1.write_bytes(b"short")  # size mismatch -> to render again
    assert missing_shards(d) == [0, 1]
    p1.unlink()
    assert missing_shards(d) == [0, 1]
    with pytest.raises(IndexError):
        record_shard(d, 3, fake_shard(d, 3))
    (tmp_path / "elsewhere.h5").write_bytes(b"x")
    with pytest.raises(ValueError, match="not inside"):
        record_shard(d, 0, tmp_path / "elsewhere.h5")
    assert sorted(p.name for p in d.iterdir() if p.name.startswith(".")) == [".swarmgen.lock"]


def test_verify_reports_flipped_byte(tmp_path):
    d = new_dataset(tmp_path)
    for i in range(3):
        record_shard(d, i, fake_shard(d, i))
    assert verify_shards(d) == [] and missing_shards(d) == []
    p = d / shard_name(1)
    raw = bytearray(p.read_bytes())
    raw[500] ^= 0x01
    p.write_bytes(bytes(raw))
    assert missing_shards(d) == []  # same size: only the full check sees it
    problems = verify_shards(d)
    assert len(problems) == 1 and problems[0].startswith(f"{p}: sha256 mismatch")
    (d / shard_name(2)).unlink()
    fake_shard(d, 0, b"123")
    problems = verify_shards(d)
    assert len(problems) == 3 and "size 3 != recorded 1000 bytes" in problems[0] and "missing" in problems[2]


def test_verify_reports_unrendered(tmp_path):
    d = new_dataset(tmp_path)
    record_shard(d, 0, fake_shard(d, 0))
    assert verify_shards(d) == [f"shard {i}: not rendered yet; rerun `swarmgen render` with the same --out to re-create it"
                                for i in (1, 2)]


def _record_worker(args):
    d, index = args
    fake_shard(Path(d), index)
    record_shard(d, index, Path(d) / shard_name(index))
    return index


def _init_worker(d):
    return init_dataset(d, CONFIG, **{**LAYOUT, "n_frames": 64, "frames_per_shard": 2}).created


def test_concurrent_init_and_record(tmp_path):
    d = tmp_path / "ds"
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(8) as pool:
        created = pool.map(_init_worker, [d] * 8)
        assert len(set(created)) == 1
        assert sorted(pool.map(_record_worker, [(d, i) for i in range(32)], chunksize=1)) == list(range(32))
    m = load_manifest(d)
    assert sorted(m.shards) == list(range(32)) and missing_shards(d) == [] and verify_shards(d) == []
    assert all(not p.name.startswith(".manifest") for p in d.iterdir())


def test_manifest_json_round_trip(tmp_path):
    d = new_dataset(tmp_path)
    record_shard(d, 0, fake_shard(d, 0))
    m = load_manifest(d)
    assert Manifest.from_json(m.to_json()) == m
