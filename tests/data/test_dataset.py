"""SwarmDataset over a small real dataset: round trip, graphs and batching, splits,
corruption policies (stored = on the fly, missing variant = error), workers,
DistributedSampler, unreadable files, and the options (modalities, size, stride,
drones, depth_cap)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from torch_geometric.loader import DataLoader

from swarmgen.config import (
    CameraConfig,
    ConfigError,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrajectoryConfig,
)
from swarmgen.corrupt import corrupt_view
from swarmgen.data import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    EvalPolicy,
    SwarmDataset,
    SwarmLoader,
    TrainPolicy,
    block_splits,
    collate,
    edge_features,
    knn_graph,
    normalize,
    radius_graph,
)
from swarmgen.flight.camera import intrinsics
from swarmgen.pipeline.corrupt import corrupt_dataset
from swarmgen.pipeline.render import render_dataset
from swarmgen.store import ShardError, load_manifest, read_shard, read_variant, variant_path
from tests.data._batching import assert_block_diagonal
from tests.data._chain import chain

N, F, FPS, H, W = 6, 24, 4, 40, 48  # drones, frames, frames per shard, pixels
TYPES, LEVELS = ("mb", "mb+sn"), (1, 3, 5)
SEED = 3  # the dataset seed (config() below): the policies' per-dataset stream
ALL = ("rgb", "depth", "segmentation", "instance")


def config(width=W, height=H) -> DatasetConfig:
    scene = SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0)))
    traj = TrajectoryConfig(drones=N, frames=F, path=PathConfig(amplitude=(40.0, 40.0)),
                            camera=CameraConfig(width=width, height=height))
    return DatasetConfig(seed=SEED, scene=scene, trajectory=traj, render=RenderConfig(frames_per_shard=FPS))


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """6 drones x 24 frames at 48x40 in 6 shards, with mb and mb+sn stored at 1, 3, 5."""
    out = tmp_path_factory.mktemp("swarm") / "d"
    render_dataset(config(), out, progress=False)
    corrupt_dataset(out, list(TYPES), list(LEVELS), progress=False)
    return out


@pytest.fixture(scope="module")
def hires(tmp_path_factory) -> Path:
    """The same flight rendered at 3x the resolution (144x120)."""
    out = tmp_path_factory.mktemp("swarm") / "hires"
    render_dataset(config(3 * W, 3 * H), out, progress=False)
    return out


def read_all(out: Path) -> dict[str, np.ndarray]:
    m = load_manifest(out)
    shards = [read_shard(out / m.shards[i]["file"]) for i in sorted(m.shards)]
    d = {k: np.concatenate([getattr(s, k) for s in shards])
         for k in ALL + ("position", "quaternion", "world_from_camera", "time", "frame_index")}
    d["K"] = shards[0].intrinsics
    return d


@pytest.fixture(scope="module")
def stored(root):
    return read_all(root)


@pytest.fixture(scope="module")
def variants(root):
    """(name, level) -> (F, N, H, W, 3) uint8 read from the variant files."""
    m = load_manifest(root)
    return {(t, lv): np.concatenate([read_variant(variant_path(root, t, lv, s)).rgb for s in range(m.n_shards)])
            for t in TYPES for lv in LEVELS}


def denorm(images: torch.Tensor, mean=IMAGENET_MEAN, std=IMAGENET_STD) -> np.ndarray:
    """(N, 3, H, W) normalised -> (N, H, W, 3) on the 0..255 scale (float64)."""
    x = images.double().numpy().transpose(0, 2, 3, 1)
    return x * np.asarray(std) * 255.0 + np.asarray(mean) * 255.0


def hwc(images: torch.Tensor) -> np.ndarray:
    assert images.dtype == torch.uint8
    return images.numpy().transpose(0, 2, 3, 1)


def batches_equal(a, b, skip=()):
    da, db = a.to_dict(), b.to_dict()
    for k in skip:
        da.pop(k), db.pop(k)
    assert sorted(da) == sorted(db)
    for k in da:
        if torch.is_tensor(da[k]):
            assert da[k].dtype == db[k].dtype, k
            torch.testing.assert_close(da[k], db[k], rtol=0, atol=0, msg=k)
        else:
            assert da[k] == db[k], k


# --- round trip ------------------------------------------------------------------------

def test_round_trip_float_mode(root, stored):
    ds = SwarmDataset(root, split="all", modalities=ALL, transform=chain())
    assert len(ds) == F
    keys = {"rgb", "depth", "depth_valid", "segmentation", "instance", "pose", "position", "quaternion",
            "intrinsics", "corruption", "intensity", "drone", "edge_index", "edge_attr", "frame", "time",
            "source"}
    for i in range(F):
        s = ds[i]
        assert set(s.keys()) - {"num_nodes"} == keys and s.num_nodes == N
        f = int(s.frame)
        assert f == i == stored["frame_index"][i]
        assert s.rgb.dtype == torch.float32 and s.rgb.shape == (N, 3, H, W)
        x = denorm(s.rgb)
        np.testing.assert_allclose(x, stored["rgb"][f], atol=2e-3, rtol=0)
        np.testing.assert_array_equal(np.rint(x).astype(np.uint8), stored["rgb"][f])
        assert s.depth.dtype == torch.float32 and s.depth.shape == (N, 1, H, W)
        np.testing.assert_array_equal(s.depth[:, 0].numpy(), stored["depth"][f])
        np.testing.assert_array_equal(s.depth_valid[:, 0].numpy(), stored["depth"][f] > 0)
        assert s.segmentation.dtype == torch.int64 and s.instance.dtype == torch.int64
        np.testing.assert_array_equal(s.segmentation.numpy(), stored["segmentation"][f])
        np.testing.assert_array_equal(s.instance.numpy(), stored["instance"][f])
        for key, ref in (("pose", "world_from_camera"), ("position", "position"), ("quaternion", "quaternion")):
            assert getattr(s, key).dtype == torch.float32
            np.testing.assert_array_equal(getattr(s, key).numpy(), stored[ref][f].astype(np.float32), err_msg=key)
        np.testing.assert_array_equal(s.intrinsics.numpy(), np.repeat(stored["K"][None], N, 0).astype(np.float32))
        assert float(s.time) == stored["time"][f]
        np.testing.assert_array_equal(s.drone.numpy(), np.arange(N))
        assert np.all(s.corruption.numpy() == -1) and np.all(s.intensity.numpy() == 0)
        assert int(s.source) == 0


def test_uint8_mode_is_the_stored_bytes_and_normalize_gives_the_float_mode(root, stored):
    u8 = SwarmDataset(root, split="all", transform=chain(dtype="uint8"))
    fl = SwarmDataset(root, split="all", transform=chain())
    mean, std = (0.5, 0.4, 0.3), (0.2, 0.25, 0.3)
    custom = SwarmDataset(root, split="all", transform=chain(mean=mean, std=std))
    for i in (0, 7, 23):
        a = u8[i]
        np.testing.assert_array_equal(hwc(a.rgb), stored["rgb"][i])
        torch.testing.assert_close(normalize(a.rgb), fl[i].rgb, rtol=0, atol=1e-5)
        c = custom[i].rgb
        np.testing.assert_allclose(denorm(c, mean, std), stored["rgb"][i], atol=2e-3, rtol=0)
        torch.testing.assert_close(normalize(a.rgb, mean, std), c, rtol=0, atol=1e-5)


# --- graphs and batching ------------------------------------------------------------------

@pytest.mark.parametrize("kw", [{}, {"threshold": 12.0}, {"threshold": 12.0, "self_loops": True},
                                {"graph": "knn", "k": 2}, {"threshold": float("inf")}])
def test_sample_graph_is_built_from_the_stored_poses(root, stored, kw):
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(**kw))
    for i in (0, 11, 23):
        s = ds[i]
        p, T = stored["position"][i], stored["world_from_camera"][i]
        want = (knn_graph(p, kw["k"]) if kw.get("graph") == "knn"
                else radius_graph(p, kw.get("threshold", 25.0), kw.get("self_loops", False)))
        np.testing.assert_array_equal(s.edge_index.numpy(), want)
        np.testing.assert_allclose(s.edge_attr.numpy(), edge_features(T, want), atol=1e-5)
        if kw.get("threshold") == 12.0 and not kw.get("self_loops"):
            assert 0 < want.shape[1] < N * (N - 1)  # a real, partial graph
        if kw.get("threshold") == float("inf"):
            assert want.shape[1] == N * (N - 1)


def test_batches_are_block_diagonal_and_the_dense_mask_matches(root):
    ds = SwarmDataset(root, split="all", transform=chain(threshold=12.0))
    batches = list(DataLoader(ds, batch_size=4, shuffle=False))
    assert len(batches) == F // 4
    for bi, batch in enumerate(batches):
        samples = [ds[4 * bi + b] for b in range(4)]
        assert batch.num_graphs == 4 and batch.rgb.shape == (4 * N, 3, H, W)
        assert_block_diagonal(batch, samples, N, keys=("edge_attr", "rgb"))


@pytest.mark.parametrize("reader, kw", [({}, {}), (dict(modalities=ALL), dict(dtype="uint8")),
                                        (dict(drones=[5, 1, 3], corruption=TrainPolicy(seed=2)), dict(depth_cap=60.0)),
                                        (dict(modalities=ALL, corruption=EvalPolicy("partial")), dict(size=(20, 24)))])
def test_batches_of_the_loader_equal_pyg_collation_of_the_samples(root, reader, kw):
    from torch_geometric.data import Batch

    ds = SwarmDataset(root, split="all", transform=chain(**kw), **reader)
    idx = [7, 2, 19, 11]
    frames = ds.__getitems__(idx)
    got = collate(frames)
    ref = Batch.from_data_list([ds[i] for i in idx])
    batches_equal(got, ref)
    assert got.rgb.data_ptr() == frames[0].rgb.data_ptr()  # the batch buffer itself, not a copy
    # the batch splits back into the samples
    for b, i in enumerate(idx):
        batches_equal(got.get_example(b), ds[i])
        batches_equal(frames[b], ds[i])


@pytest.mark.parametrize("workers", [0, 2])
def test_swarm_loader_equals_pyg_loader(root, workers):
    ds = SwarmDataset(root, split="all", corruption=TrainPolicy(seed=4), modalities=ALL, transform=chain(dtype="uint8"))
    ref = list(DataLoader(ds, batch_size=5, num_workers=0))
    got = list(SwarmLoader(ds, batch_size=5, num_workers=workers))
    assert len(ref) == len(got) == -(-F // 5)
    for a, b in zip(ref, got):
        batches_equal(a, b)
        assert b.rgb.shape[1] == 3 and b.rgb.is_contiguous(memory_format=torch.channels_last)
    with pytest.raises(TypeError, match="collate_fn"):
        SwarmLoader(ds, collate_fn=list)


def test_a_batch_of_two_resolutions_is_an_error_until_size_is_given(root, hires):
    ds = SwarmDataset([root, hires], split="all", transform=chain())
    with pytest.raises(ConfigError, match=r"different resolutions.*T\.Resize"):
        ds.__getitems__([0, F])
    same = SwarmDataset([root, hires], split="all", transform=chain(size=(H, W)))
    assert collate(same.__getitems__([0, F])).rgb.shape == (2 * N, 3, H, W)


# --- splits -----------------------------------------------------------------------------

def test_dataset_splits_are_disjoint_leak_free_and_overridable(root):
    frames = {}
    for split in ("train", "val", "test"):
        ds = SwarmDataset(root, split=split, block=4, gap=1, modalities=("segmentation",), transform=chain())
        frames[split] = [int(ds[i].frame) for i in range(len(ds))]
        np.testing.assert_array_equal(frames[split], block_splits(F, block=4, gap=1)[split])
        assert frames[split], split
    for a in frames:
        for b in frames:
            if a != b:
                near = {f + d for f in frames[b] for d in (-1, 0, 1)}
                assert not near & set(frames[a]), (a, b)
    # deterministic and overridable
    again = SwarmDataset(root, split="val", block=4, gap=1, transform=chain())
    assert [f for _, f in again.index] == frames["val"]
    other = SwarmDataset(root, split="val", block=4, gap=1, split_seed=9, transform=chain())
    assert [f for _, f in other.index] == block_splits(F, block=4, gap=1, seed=9)["val"].tolist()
    half = SwarmDataset(root, split="test", block=4, gap=1, fractions=(0.5, 0.0, 0.5), transform=chain())
    assert [f for _, f in half.index] == block_splits(F, (0.5, 0.0, 0.5), 4, 1)["test"].tolist()
    chosen = [3, 17, 4, 20]
    ds = SwarmDataset(root, frames=chosen, transform=chain())
    assert [int(ds[i].frame) for i in range(len(ds))] == chosen
    assert len(SwarmDataset(root, split="all", transform=chain())) == F


def test_split_by_whole_datasets(root, hires):
    ds = SwarmDataset([root, hires], split="all", modalities=("segmentation",), transform=chain())
    assert len(ds) == 2 * F
    a, b = ds[3], ds[F + 3]
    assert (int(a.source), int(a.frame)) == (0, 3) and (int(b.source), int(b.frame)) == (1, 3)
    assert a.segmentation.shape == (N, H, W) and b.segmentation.shape == (N, 3 * H, 3 * W)
    alone = SwarmDataset(hires, split="all", modalities=("segmentation",), transform=chain())[3]
    assert int(alone.source) == 0
    batches_equal(b, alone, skip=("source",))


# --- corruption policies ----------------------------------------------------------------

def test_train_policy_in_the_dataset(root, stored, variants):
    pol = TrainPolicy(types=TYPES, levels=LEVELS, seed=2)
    ds = SwarmDataset(root, split="all", corruption=pol, transform=chain(dtype="uint8"))
    seen = {}
    for epoch in (0, 1):
        ds.set_epoch(epoch)
        for i in range(F):
            s = ds[i]
            kind, level = pol.assign(N, i, epoch, SEED)
            np.testing.assert_array_equal(s.corruption.numpy(), kind)
            np.testing.assert_array_equal(s.intensity.numpy(), level)
            img = hwc(s.rgb)
            for d in range(N):
                if kind[d] < 0:
                    np.testing.assert_array_equal(img[d], stored["rgb"][i, d])
                    continue
                name = TYPES[kind[d]]
                ref, _ = corrupt_view(stored["rgb"][i, d], name, int(level[d]), 3, i, d)
                np.testing.assert_array_equal(img[d], ref)
                np.testing.assert_array_equal(img[d], variants[(name, int(level[d]))][i, d])
                assert not np.array_equal(img[d], stored["rgb"][i, d])
            seen[epoch, i] = (kind.tobytes(), level.tobytes())
    assert sum(seen[0, i] != seen[1, i] for i in range(F)) >= F // 2, "epochs should differ"
    assert ds.corruption_types == TYPES


@pytest.mark.parametrize("policy", [TrainPolicy(seed=0), EvalPolicy("partial", seed=1), EvalPolicy("full", seed=1)])
def test_stored_variants_and_on_the_fly_give_equal_pixels(root, policy):
    a = SwarmDataset(root, split="all", corruption=policy, modalities=("rgb",), transform=chain(dtype="uint8"))
    b = SwarmDataset(root, split="all", corruption=policy, modalities=("rgb",), variants="on_the_fly", transform=chain(dtype="uint8"))
    corrupted = 0
    for epoch in (0, 1, 2):
        a.set_epoch(epoch)
        b.set_epoch(epoch)
        for i in range(F):
            x, y = a[i], b[i]
            np.testing.assert_array_equal(x.corruption.numpy(), y.corruption.numpy())
            torch.testing.assert_close(x.rgb, y.rgb, rtol=0, atol=0)
            corrupted += int((x.corruption >= 0).sum())
    assert corrupted > 0


def test_eval_policy_in_the_dataset(root):
    for scenario, m in (("none", 0), ("partial", round(N / 3)), ("full", N)):
        pol = EvalPolicy(scenario, seed=7)
        ds = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), transform=chain())
        first = [ds[i].corruption.clone() for i in range(F)]
        ds.set_epoch(5)  # epoch-independent
        for i in range(F):
            s = ds[i]
            assert int((s.corruption >= 0).sum()) == m
            torch.testing.assert_close(s.corruption, first[i])
            np.testing.assert_array_equal(s.corruption.numpy(), pol.assign(N, i, 0, SEED)[0])
            np.testing.assert_array_equal(s.intensity.numpy(), pol.assign(N, i, 0, SEED)[1])


def test_a_missing_stored_variant_is_an_error_naming_it(root, tmp_path):
    # a level that was never stored: every sample needs it, none falls back to clean
    ds = SwarmDataset(root, split="all", corruption=EvalPolicy("full", types=("mb",), levels=(2,)), variants="stored", transform=chain())
    for i in range(0, F, 5):
        with pytest.raises(ShardError) as e:
            ds[i]
        assert str(variant_path(root, "mb", 2, i // FPS)) in str(e.value)
    ds = SwarmDataset(root, split="all", corruption=EvalPolicy("full", types=("sn",), levels=(1,)), variants="stored", transform=chain())
    with pytest.raises(ShardError, match=str(variant_path(root, "sn", 1, 0))):
        ds[0]
    # a recorded variant whose file is gone
    d = shutil.copytree(root, tmp_path / "d")
    gone = variant_path(d, "mb", 3, 2)
    gone.unlink()
    ds = SwarmDataset(d, split="all", corruption=EvalPolicy("full", types=("mb",), levels=(3,)), variants="stored", transform=chain())
    ds[0]  # other shards still load
    with pytest.raises(ShardError, match=str(gone)):
        ds[2 * FPS + 1]
    # the training policy too: some sample of some epoch needs the missing file
    ds = SwarmDataset(d, split="all", corruption=TrainPolicy(types=("mb",), levels=(3,)), variants="stored", transform=chain())
    errors = 0
    for epoch in range(4):
        ds.set_epoch(epoch)
        for i in range(2 * FPS, 3 * FPS):
            try:
                s = ds[i]
                assert not (s.corruption >= 0).any(), "a corrupted drone was served without its variant"
            except ShardError as e:
                assert str(gone) in str(e)
                errors += 1
    assert errors > 0


# --- workers, persistent workers, DistributedSampler ------------------------------------

def test_workers_give_the_same_samples(root):
    ds = SwarmDataset(root, split="all", corruption=TrainPolicy(seed=4), modalities=ALL, transform=chain())
    ds[0]  # the parent holds open HDF5 handles before the workers start
    ref = list(DataLoader(ds, batch_size=3, num_workers=0))
    got = list(DataLoader(ds, batch_size=3, num_workers=2))
    assert len(ref) == len(got) == F // 3
    for a, b in zip(ref, got):
        batches_equal(a, b)


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_epochs_reach_persistent_workers(root, context):
    pol = TrainPolicy(seed=6)

    def run(num_workers, **kw):
        ds = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), transform=chain(dtype="uint8"))
        loader = DataLoader(ds, batch_size=4, num_workers=num_workers, **kw)
        out = []
        for epoch in (0, 1):
            ds.set_epoch(epoch)
            out.append(list(loader))
        return out

    ref = run(0)
    got = run(2, persistent_workers=True, multiprocessing_context=context)
    for e in (0, 1):
        for a, b in zip(ref[e], got[e]):
            batches_equal(a, b)
        for b in ref[e]:  # and the assignment is the policy's for that epoch
            for g in range(4):
                f = int(b.frame[g])
                np.testing.assert_array_equal(b.corruption[g * N:(g + 1) * N].numpy(), pol.assign(N, f, e, SEED)[0])
    c0 = torch.cat([b.corruption for b in got[0]])
    c1 = torch.cat([b.corruption for b in got[1]])
    assert not torch.equal(c0, c1), "the second epoch must draw new corruptions"


def test_distributed_sampler_covers_each_index_once(root):
    from torch.utils.data.distributed import DistributedSampler
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain())
    for epoch in (0, 1):
        parts = []
        for rank in (0, 1):
            sampler = DistributedSampler(ds, num_replicas=2, rank=rank, shuffle=True, seed=3)
            sampler.set_epoch(epoch)
            idx = list(sampler)
            loaded = [int(f) for b in DataLoader(ds, batch_size=5, sampler=sampler) for f in b.frame]
            assert loaded == [ds.index[i][1] for i in idx]
            parts.append(idx)
        assert len(parts[0]) == len(parts[1]) == F // 2
        assert not set(parts[0]) & set(parts[1])
        assert sorted(parts[0] + parts[1]) == list(range(F))
    assert parts[0] != sorted(parts[0])  # shuffled


# --- unreadable files ---------------------------------------------------------------------

def _smash_chunk(path: Path, name: str, local: int):
    """Overwrite the stored bytes of one chunk (frame ``local``) with garbage."""
    with h5py.File(path, "r") as f:
        ds = f[name]
        info = ds.id.get_chunk_info_by_coord((local,) + (0,) * (ds.ndim - 1))
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * info.size)


SHARD_DAMAGE = ["missing", "truncated", "not_hdf5", "foreign_hdf5", "damaged_chunk", "other_dataset",
                "wrong_shard"]
VARIANT_DAMAGE = ["variant_missing", "variant_truncated", "variant_foreign_hdf5", "variant_damaged_chunk"]


@pytest.mark.parametrize("damage", SHARD_DAMAGE + VARIANT_DAMAGE)
def test_unreadable_file_gives_an_error_naming_it(root, hires, tmp_path, damage):
    d = shutil.copytree(root, tmp_path / "d")
    frame = FPS + 1  # shard 1, local frame 1
    policy = None
    if damage.startswith("variant"):
        policy = EvalPolicy("full", types=("mb",), levels=(3,))
        victim = variant_path(d, "mb", 3, 1)
        damage = damage[len("variant_"):]
    else:
        victim = d / "shard-00001.h5"
    if damage == "missing":
        victim.unlink()
    elif damage == "truncated":
        os.truncate(victim, victim.stat().st_size // 2)
    elif damage == "not_hdf5":
        victim.write_bytes(b"this is not a shard\n" * 1000)
    elif damage == "foreign_hdf5":
        victim.unlink()
        with h5py.File(victim, "w") as f:
            f["data"] = np.zeros((4, 3))
    elif damage == "damaged_chunk":
        _smash_chunk(victim, "rgb", 1)
    elif damage == "other_dataset":  # a valid shard, same frame range and seed, other config
        shutil.copy(hires / "shard-00001.h5", victim)
    elif damage == "wrong_shard":  # a valid shard of this dataset, holding other frames
        shutil.copy(d / "shard-00002.h5", victim)
    ds = SwarmDataset(d, split="all", corruption=policy, modalities=ALL, transform=chain())
    ds[0]  # the rest of the dataset still loads
    with pytest.raises(ShardError) as e:
        ds[frame]
    assert str(victim) in str(e.value)


# --- options ----------------------------------------------------------------------------

def test_modality_subsets(root, stored):
    only_depth = SwarmDataset(root, split="all", modalities=("depth",), transform=chain())[5]
    assert "rgb" not in only_depth and "segmentation" not in only_depth and "instance" not in only_depth
    np.testing.assert_array_equal(only_depth.depth[:, 0].numpy(), stored["depth"][5])
    only_rgb = SwarmDataset(root, split="all", modalities=("rgb",), transform=chain(dtype="uint8"))[5]
    assert "depth" not in only_rgb and "depth_valid" not in only_rgb and "segmentation" not in only_rgb
    np.testing.assert_array_equal(hwc(only_rgb.rgb), stored["rgb"][5])
    seg = SwarmDataset(root, split="all", modalities=("segmentation", "instance"), transform=chain())[5]
    assert "rgb" not in seg and "depth" not in seg
    np.testing.assert_array_equal(seg.instance.numpy(), stored["instance"][5])
    # the graph and the poses come with every subset
    np.testing.assert_array_equal(seg.edge_index.numpy(), only_rgb.edge_index.numpy())


def test_resize_to_a_native_resolution_matches_a_native_render(root, hires, stored):
    """Resizing 144x120 to 48x40 gives what rendering at 48x40 gives: the same K,
    labels on the same pixels, depth and RGB close."""
    ds = SwarmDataset(hires, split="all", modalities=ALL, transform=chain(size=(H, W), dtype="uint8"))
    agree_seg = agree_inst = agree_valid = 0.0
    for i in range(0, F, 4):
        s = ds[i]
        assert s.rgb.shape == (N, 3, H, W) and s.segmentation.shape == (N, H, W)
        np.testing.assert_allclose(s.intrinsics[0].numpy(), stored["K"], atol=1e-5)
        agree_seg += (s.segmentation.numpy() == stored["segmentation"][i]).mean()
        agree_inst += (s.instance.numpy() == stored["instance"][i]).mean()
        valid = s.depth_valid[:, 0].numpy()
        agree_valid += (valid == (stored["depth"][i] > 0)).mean()
        both = valid & (stored["depth"][i] > 0)
        rel = np.abs(s.depth[:, 0].numpy()[both] / stored["depth"][i][both] - 1)
        assert np.median(rel) < 0.01
        diff = np.abs(hwc(s.rgb).astype(float) - stored["rgb"][i])
        assert diff.mean() < 8, diff.mean()
    n = len(range(0, F, 4))
    assert agree_valid / n > 0.98
    # nearest-neighbour labels must sample the pixel at the output pixel's centre
    # (a 3x downscale takes the middle source pixel of each 3x3 block)
    assert agree_seg / n > 0.995, agree_seg / n
    assert agree_inst / n > 0.995, agree_inst / n


@pytest.mark.parametrize("size", [(20, 24), (80, 96), (30, 64), (13, 16)])
def test_resize_keeps_label_classes_and_intrinsics_project_right(root, stored, size):
    h, w = size
    ds = SwarmDataset(root, split="all", modalities=ALL, transform=chain(size=size))
    sx, sy = w / W, h / H
    rng = np.random.default_rng(0)
    for i in (0, 13):
        s = ds[i]
        assert s.rgb.shape == (N, 3, h, w) and s.rgb.dtype == torch.float32
        assert s.depth.shape == s.depth_valid.shape == (N, 1, h, w)
        assert s.segmentation.shape == s.instance.shape == (N, h, w) and s.segmentation.dtype == torch.int64
        for d in range(N):
            assert set(np.unique(s.segmentation[d].numpy())) <= set(np.unique(stored["segmentation"][i, d]))
            assert set(np.unique(s.instance[d].numpy())) <= set(np.unique(stored["instance"][i, d]))
        K0, K1 = stored["K"], s.intrinsics[0].numpy().astype(np.float64)
        if np.isclose(sx, sy):
            np.testing.assert_allclose(K1, intrinsics(w, h, 90.0), atol=1e-4)
        # a point that projects to (u, v) in the input lands on output pixel floor((u + 0.5) * s)
        X = np.c_[rng.uniform(-1, 1, (200, 2)) * 0.9, np.ones(200)] * rng.uniform(2, 50, (200, 1))
        uv0 = (X @ K0.T)[:, :2] / X[:, 2:]
        uv1 = (X @ K1.T)[:, :2] / X[:, 2:]
        np.testing.assert_allclose(uv1, (uv0 + 0.5) * [sx, sy] - 0.5, atol=1e-4)
        inside = np.all((uv1 > -0.49) & (uv1 < np.array([w, h]) - 0.51), axis=1)
        assert inside.sum() > 100
        np.testing.assert_array_equal(np.floor(uv1[inside] + 0.5), np.floor((uv0[inside] + 0.5) * [sx, sy]))


def test_resized_depth_averages_only_valid_pixels(root, stored):
    ds = SwarmDataset(root, split="all", modalities=("depth",), transform=chain(size=(H // 2, W // 2)))
    mixed = 0
    for i in (5, 7, 8):  # frames that see some sky (depth 0)
        s = ds[i]
        dep, val = s.depth[:, 0].numpy(), s.depth_valid[:, 0].numpy()
        assert np.all(dep[~val] == 0)
        src = stored["depth"][i].reshape(N, H // 2, 2, W // 2, 2).transpose(0, 1, 3, 2, 4).reshape(N, H // 2, W // 2, 4)
        ok = src > 0
        lo = np.where(ok, src, np.inf).min(-1)
        hi = np.where(ok, src, -np.inf).max(-1)
        # every valid output depth lies within the valid input depths of its 2x2 block
        assert np.all(dep[val] >= lo[val] * (1 - 1e-5)) and np.all(dep[val] <= hi[val] * (1 + 1e-5))
        np.testing.assert_array_equal(val[ok.all(-1)], True)
        np.testing.assert_array_equal(val[~ok.any(-1)], False)
        mixed += int((ok.any(-1) & ~ok.all(-1) & val).sum())
    assert mixed > 0, "no sky/ground boundary in the test frames"


def test_stride(root):
    ds = SwarmDataset(root, split="all", stride=5, modalities=("segmentation",), transform=chain())
    assert [int(ds[i].frame) for i in range(len(ds))] == [0, 5, 10, 15, 20]
    tr = SwarmDataset(root, split="train", block=4, gap=1, stride=2, transform=chain())
    assert [f for _, f in tr.index] == block_splits(F, block=4, gap=1)["train"][::2].tolist()


def test_drone_subset(root, stored, variants):
    sub = [4, 1, 3]
    pol = EvalPolicy("partial", seed=2)
    ds = SwarmDataset(root, split="all", drones=sub, corruption=pol, modalities=ALL, transform=chain(threshold=12.0, dtype="uint8"))
    edges = 0
    for i in range(F):
        s = ds[i]
        assert s.num_nodes == 3 and s.rgb.shape == (3, 3, H, W)
        np.testing.assert_array_equal(s.drone.numpy(), sub)
        np.testing.assert_array_equal(s.pose.numpy(), stored["world_from_camera"][i, sub].astype(np.float32))
        np.testing.assert_array_equal(s.depth[:, 0].numpy(), stored["depth"][i, sub])
        np.testing.assert_array_equal(s.segmentation.numpy(), stored["segmentation"][i, sub])
        want = radius_graph(stored["position"][i, sub], 12.0)
        np.testing.assert_array_equal(s.edge_index.numpy(), want)
        np.testing.assert_allclose(s.edge_attr.numpy(), edge_features(stored["world_from_camera"][i, sub], want),
                                   atol=1e-5)
        edges += want.shape[1]
        assert int((s.corruption >= 0).sum()) == 1
        for n, d in enumerate(sub):  # corrupted views are those of the flight's drone d
            k = int(s.corruption[n])
            ref = stored["rgb"][i, d] if k < 0 else variants[(TYPES[k], int(s.intensity[n]))][i, d]
            np.testing.assert_array_equal(hwc(s.rgb)[n], ref)
    assert edges > 0  # drones 4 and 3 are 9 m apart
    assert SwarmDataset(root, split="all", drones=[2], modalities=("rgb",), transform=chain())[0].edge_index.shape == (2, 0)


def test_depth_cap(root, stored):
    cap = float(np.median(stored["depth"][stored["depth"] > 0]))
    ds = SwarmDataset(root, split="all", modalities=("depth",), transform=chain(depth_cap=cap))
    for i in (1, 20):
        s = ds[i]
        ref = stored["depth"][i]
        valid = (ref > 0) & (ref <= cap)
        assert 0 < valid.sum() < (ref > 0).sum()
        np.testing.assert_array_equal(s.depth_valid[:, 0].numpy(), valid)
        np.testing.assert_array_equal(s.depth[:, 0].numpy(), np.where(valid, ref, 0))
        assert s.depth.max() <= cap


@pytest.mark.parametrize("kw", [{"modalities": ("rgb", "normals")}, {"split": "dev"}, {"corruption": "full"},
                                {"variants": "cache"}, {"transform": 3}, {"drones": [0, N]},
                                {"corruption": EvalPolicy("full", types=("no-such",))}, {"stride": 0},
                                {"frames": [0, F]}, {"frames": [-1]}])
def test_bad_options_are_config_errors(root, kw):
    with pytest.raises(ConfigError):
        SwarmDataset(root, **kw)
