"""The loader's optional per-view truths: normals, flow, covisibility, overlap
are served as stored (shapes, dtypes, drone subsets), Resize samples them with the
labels' rule and scales flow vectors, the overlap graph and edge weights are a direct
threshold / lookup of the stored matrix, a batch equals its frames, and asking for a
truth a dataset lacks names the render option.  The shards' truths are written by
tests/data/_truths.py from the stored depth and poses."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from swarmgen.config import ConfigError
from swarmgen.data import (
    CommModel,
    SwarmDataset,
    SwarmLoader,
    collate,
    overlap_matrices,
    radius_graph,
)
from swarmgen.data import transforms as T
from swarmgen.data.frames import flight_bits_to_sample
from swarmgen.pipeline.render import render_dataset
from tests.data._chain import chain
from tests.data._truths import FPS, F, H, N, W, add_truths, config, copy_of
from tests.data.test_dataset import batches_equal
from tests.data.test_transforms import assert_same_batch

TRUTHS = ("normals", "flow", "covisibility", "overlap")
IMAGES = ("rgb", "depth", "segmentation", "instance")
IDX = [5, 0, 3, 6]  # frames from both shards, out of order
ALL_REAL = ("rgb", "depth", "segmentation") + TRUTHS


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """6 drones x 8 frames at 48x40 in 2 shards, rendered without the truths."""
    out = tmp_path_factory.mktemp("truths") / "plain"
    render_dataset(config(), out, progress=False)
    return out


@pytest.fixture(scope="module")
def full(plain, tmp_path_factory):
    """(root, truths of the whole flight) with every truth in every shard."""
    root = copy_of(plain, tmp_path_factory.mktemp("truths") / "full")
    return root, add_truths(root)


@pytest.fixture(scope="module")
def root(full):
    return full[0]


@pytest.fixture(scope="module")
def tr(full):
    return full[1]


def bit(x, k):
    return (x >> k) & 1


# --- served as stored ----------------------------------------------------------------------

def test_truths_are_served_as_stored_with_their_shapes_and_dtypes(root, tr):
    ds = SwarmDataset(root, split="all", modalities=IMAGES + TRUTHS, transform=T.Compose([]))
    assert len(ds) == F and ds.truths == TRUTHS
    for f in range(F):
        s = ds[f]
        assert s.normals.shape == (N, 3, H, W) and s.normals.dtype == torch.float16
        for k in ("flow_forward", "flow_backward"):
            assert s[k].shape == (N, 2, H, W) and s[k].dtype == torch.float32
            np.testing.assert_array_equal(s[k].numpy().transpose(0, 2, 3, 1), tr[k][f])
        assert s.flow_valid.shape == (N, 2, H, W) and s.flow_valid.dtype == torch.uint8
        assert s.covisibility.shape == (N, H, W) and s.covisibility.dtype == torch.int64
        assert s.overlap.shape == (N, N) and s.overlap.dtype == torch.float32
        np.testing.assert_array_equal(s.normals.numpy().transpose(0, 2, 3, 1), tr["normals"][f])
        np.testing.assert_array_equal(s.flow_valid.numpy().transpose(0, 2, 3, 1), tr["flow_valid"][f])
        np.testing.assert_array_equal(s.covisibility.numpy(), tr["covisibility"][f].astype(np.int64))
        np.testing.assert_array_equal(s.overlap.numpy(), tr["overlap"][f])
        # the matrix's orientation against the bits: overlap[i, j] = mean of bit j over i's valid pixels
        valid = s.depth_valid[:, 0].numpy()
        cov = s.covisibility.numpy()
        for i in range(N):
            for j in range(N):
                want = 1.0 if i == j else bit(cov[i][valid[i]], j).mean()
                assert s.overlap[i, j].item() == pytest.approx(want, abs=1e-6), (f, i, j)
        # what the arrays mean, in the loader's terms: unit normals and surface flags where depth is valid
        n = np.linalg.norm(s.normals.float().numpy(), axis=1)
        assert np.all((n == 0) | (np.abs(n - 1) < 2e-3))
        assert not np.any(n[~valid] > 0)
        np.testing.assert_array_equal(s.flow_valid[:, 0].numpy() & 1, valid)


def test_a_drone_subset_keeps_its_own_bits_and_overlap_block(root, tr):
    drones = [4, 1, 3]
    ds = SwarmDataset(root, split="all", drones=drones, modalities=("covisibility", "overlap", "normals"),
                      transform=T.Compose([]))
    for f in (0, 6):
        s = ds[f]
        raw = tr["covisibility"][f][drones].astype(np.int64)
        for k, j in enumerate(drones):  # bit k of the sample = flight drone drones[k]
            np.testing.assert_array_equal(bit(s.covisibility.numpy(), k), bit(raw, j))
        assert int(s.covisibility.max()) < 2 ** len(drones)
        np.testing.assert_array_equal(s.overlap.numpy(), tr["overlap"][f][np.ix_(drones, drones)])
        np.testing.assert_array_equal(s.normals.numpy().transpose(0, 2, 3, 1), tr["normals"][f][drones])


def test_wide_covisibility_words_keep_every_bit_in_int64():
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 2 ** 63, (3, 4, 5), dtype=np.uint64) | (np.uint64(1) << np.uint64(63))
    raw[0, 0, 0] = np.uint64(2 ** 64 - 1)
    out = np.empty(raw.shape, np.int64)
    flight_bits_to_sample(raw, None, out)
    for k in (0, 17, 62, 63):
        np.testing.assert_array_equal(bit(torch.from_numpy(out), k).numpy(),
                                      ((raw >> np.uint64(k)) & np.uint64(1)).astype(np.int64))
    drones = np.array([63, 0, 40])
    flight_bits_to_sample(raw, drones, out)
    for k, j in enumerate(drones):
        np.testing.assert_array_equal(bit(out, k), ((raw >> np.uint64(j)) & np.uint64(1)).astype(np.int64))
    assert out.max() < 8 and out.min() >= 0
    for dt in (np.uint8, np.uint16, np.uint32):
        small = (raw & np.uint64(np.iinfo(dt).max)).astype(dt)
        flight_bits_to_sample(small, None, out)
        np.testing.assert_array_equal(out, small.astype(np.int64))


# --- resizing ----------------------------------------------------------------------------

@pytest.mark.parametrize("size", [(20, 24), (13, 16), (80, 72)])
def test_resize_samples_the_labels_pixel_and_scales_flow(root, size):
    h, w = size
    mods = IMAGES + TRUTHS
    raw = SwarmDataset(root, split="all", modalities=mods, transform=T.Compose([]))
    ds = SwarmDataset(root, split="all", modalities=mods, transform=T.Compose([T.Resize(size)]))
    rows = np.minimum(np.floor((np.arange(h) + 0.5) * H / h).astype(int), H - 1)  # source pixel under each centre
    cols = np.minimum(np.floor((np.arange(w) + 0.5) * W / w).astype(int), W - 1)
    pick = (slice(None), slice(None), rows[:, None], cols[None, :])
    for f in (1, 6):
        a, b = raw[f], ds[f]
        for k in ("normals", "flow_valid", "flow_forward", "flow_backward"):
            assert b[k].shape == (N, a[k].shape[1], h, w) and b[k].dtype == a[k].dtype, k
        np.testing.assert_array_equal(b.normals.numpy(), a.normals.numpy()[pick])
        np.testing.assert_array_equal(b.flow_valid.numpy(), a.flow_valid.numpy()[pick])
        np.testing.assert_array_equal(b.covisibility.numpy(), a.covisibility.numpy()[:, rows[:, None], cols[None, :]])
        np.testing.assert_array_equal(b.depth.numpy(), a.depth.numpy()[pick])
        np.testing.assert_array_equal(b.overlap.numpy(), a.overlap.numpy())  # of the stored views
        for k in ("flow_forward", "flow_backward"):
            src = a[k].numpy()
            want = src[pick] * np.array([w / W, h / H], np.float32)[None, :, None, None]
            np.testing.assert_allclose(b[k].numpy(), want, rtol=1e-6, atol=1e-6)
            # OpenCV's own nearest-exact resize of the (du, dv) image, rescaled (when shrinking:
            # enlarging by 1.5 puts pixel centres on exact ties, which its fixed point rounds down)
            for i in range(N if h < H else 0):
                cv = cv2.resize(np.ascontiguousarray(src[i].transpose(1, 2, 0)), (w, h),
                                interpolation=cv2.INTER_NEAREST_EXACT) * np.array([w / W, h / H], np.float32)
                np.testing.assert_allclose(b[k][i].numpy().transpose(1, 2, 0), cv, rtol=1e-6, atol=1e-6)
        for i in range(N if h < H else 0):  # flags and labels: OpenCV agrees on the sampled pixel
            fv = np.ascontiguousarray(a.flow_valid[i].numpy().transpose(1, 2, 0))
            np.testing.assert_array_equal(b.flow_valid[i].numpy().transpose(1, 2, 0),
                                          cv2.resize(fv, (w, h), interpolation=cv2.INTER_NEAREST_EXACT))
        # normals stay unit (or zero), and zero exactly where the resized depth is invalid
        n = np.linalg.norm(b.normals.float().numpy(), axis=1)
        assert np.all((n == 0) | (np.abs(n - 1) < 2e-3))
        assert not np.any(n[~b.depth_valid[:, 0].numpy()] > 0)
        np.testing.assert_array_equal(b.flow_valid[:, 0].numpy() & 1, b.depth_valid[:, 0].numpy())


def test_resized_flow_still_lands_where_the_point_projects(root):
    """On a flow-valid pixel the stored flow is the 3-D point's motion to frame t+1; after
    Resize the scaled flow from the pixel's own position (its source pixel's centre in the
    new image) lands where that point projects with the rescaled intrinsics."""
    h, w = 20, 24
    ds = SwarmDataset(root, split="all", modalities=("depth", "flow"), transform=T.Compose([T.Resize((h, w))]))
    raw = SwarmDataset(root, split="all", modalities=("depth", "flow"), transform=T.Compose([]))
    rows = np.floor((np.arange(h) + 0.5) * H / h).astype(int)
    cols = np.floor((np.arange(w) + 0.5) * W / w).astype(int)
    for f in (2, 5):
        s, s1, r = ds[f], ds[f + 1], raw[f]
        K, K1 = s.intrinsics[0].double().numpy(), s1.intrinsics[0].double().numpy()
        for i in range(N):
            ok = s.flow_valid[i, 0].numpy() == 7
            v, u = np.nonzero(ok)
            # the source pixel's centre in the output image: u' = (u_src + 0.5) w / W - 0.5
            us, vs = (cols[u] + 0.5) * w / W - 0.5, (rows[v] + 0.5) * h / H - 0.5
            d = s.depth[i, 0].numpy()[v, u].astype(np.float64)
            X = np.stack([(us - K[0, 2]) / K[0, 0] * d, (vs - K[1, 2]) / K[1, 1] * d, d], -1)
            T0, T1 = s.pose[i].double().numpy(), s1.pose[i].double().numpy()
            Xw = X @ T0[:3, :3].T + T0[:3, 3]
            c = (Xw - T1[:3, 3]) @ T1[:3, :3]
            proj = np.stack([K1[0, 0] * c[:, 0] / c[:, 2] + K1[0, 2], K1[1, 1] * c[:, 1] / c[:, 2] + K1[1, 2]], -1)
            got = np.stack([us, vs], -1) + s.flow_forward[i].numpy()[:, v, u].T
            np.testing.assert_allclose(got, proj, atol=1e-3)
            assert np.abs(r.flow_forward[i].numpy()).max() > 1.0  # real motion, not a zero field


# --- overlap graphs and weights --------------------------------------------------------------

@pytest.mark.parametrize("threshold,loop", [(0.6, False), (0.8, True), (0.0, False), (1.0, False)])
def test_overlap_graph_is_a_threshold_of_the_stored_matrix(root, tr, threshold, loop):
    ds = SwarmDataset(root, split="all", modalities=("rgb",), transform=chain(dtype="uint8", graph="overlap", threshold=threshold, self_loops=loop))
    assert "overlap" in ds.modalities  # read because the graph needs it
    for f in range(F):
        s = ds[f]
        ov = tr["overlap"][f]
        want = sorted((j, i) for i in range(N) for j in range(N) if (i != j or loop) and ov[i, j] >= threshold)
        got = sorted(map(tuple, s.edge_index.t().tolist()))
        assert got == want, f
        assert len(want) not in (0, N * N) or threshold in (0.0, 1.0)
        w = {tuple(e): x for e, x in zip(s.edge_index.t().tolist(), s.edge_weight.tolist())}
        for j, i in want:
            assert w[(j, i)] == pytest.approx(float(ov[i, j]), abs=0)
        assert s.edge_attr.shape == (len(want), 10)


def test_the_thresholds_pick_different_graphs(root, tr):
    ds = SwarmDataset(root, split="all", transform=T.Compose([T.OverlapGraph(0.7)]))
    counts = {int(ds[f].edge_index.shape[1]) for f in range(F)}
    assert 0 < min(counts) and max(counts) < N * (N - 1)  # neither empty nor complete: the fixture discriminates


def test_overlap_weight_on_a_radius_graph_is_the_matrix_entry(root, tr):
    ds = SwarmDataset(root, split="all", transform=T.Compose([T.RadiusGraph(20.0, loop=True), T.OverlapWeight(),
                                                             T.PoseFeatures()]))
    for f in (0, 4, 7):
        s = ds[f]
        ei = s.edge_index.numpy()
        np.testing.assert_array_equal(ei, radius_graph(s.position.double().numpy(), 20.0, True))
        np.testing.assert_array_equal(s.edge_weight.numpy(), tr["overlap"][f][ei[1], ei[0]])
        assert np.all(s.edge_weight.numpy()[ei[0] == ei[1]] == 1.0)


def test_a_new_graph_drops_the_old_weights(root):
    ds = SwarmDataset(root, split="all", transform=T.Compose([T.OverlapGraph(0.5), T.KNNGraph(2)]))
    assert "edge_weight" not in ds[0]
    assert "edge_weight" not in collate(ds.__getitems__(IDX))


def test_overlap_in_a_batch_is_rows_per_node(root, tr):
    ds = SwarmDataset(root, split="all", modalities=("overlap",), transform=T.Compose([]))
    b = collate(ds.__getitems__(IDX))
    assert b.overlap.shape == (len(IDX) * N, N)
    m = overlap_matrices(b)
    assert m.shape == (len(IDX), N, N)
    for k, f in enumerate(IDX):
        np.testing.assert_array_equal(m[k].numpy(), tr["overlap"][f])
        np.testing.assert_array_equal(b.get_example(k).overlap.numpy(), tr["overlap"][f])
    assert overlap_matrices(ds[2]).shape == (1, N, N)


# --- batches equal frames ------------------------------------------------------------------

CHAINS = {
    "resize+overlap graph": [T.Resize((20, 24)), T.Normalize(), T.OverlapGraph(0.6), T.PoseFeatures()],
    "upscale+weights": [T.Resize((50, 60)), T.LongLabels(("segmentation", "covisibility")),
                        T.RadiusGraph(math.inf), T.OverlapWeight()],
    "min depth+loops": [T.Resize((13, 16), depth="min"), T.OverlapGraph(0.8, loop=True), T.OverlapWeight()],
    "comm": chain(graph="overlap", threshold=0.5, comm=CommModel(drop=0.3, seed=2)).transforms,
    # the comm model drops links after the overlap graph: the weights must follow the kept edges
    "overlap graph then comm": [T.OverlapGraph(0.5), CommModel(drop=0.3, seed=2), T.PoseFeatures()],
}


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_a_chain_on_the_batch_equals_the_chain_per_frame(root, name):
    ds = SwarmDataset(root, split="all", modalities=IMAGES + TRUTHS, transform=T.Compose(CHAINS[name]))
    got = collate(ds.__getitems__(IDX))
    ref = Batch.from_data_list([ds[i] for i in IDX])
    assert_same_batch(got, ref)
    for b, i in enumerate(IDX):
        batches_equal(got.get_example(b), ds[i])
    if "edge_weight" in got:
        ov = overlap_matrices(got).numpy()
        src, dst = got.edge_index.numpy()
        g = got.batch.numpy()[dst]
        start = got.ptr.numpy()[g]
        np.testing.assert_array_equal(got.edge_weight.numpy(), ov[g, dst - start, src - start])


def test_workers_give_the_same_batches(root):
    ds = SwarmDataset(root, split="all", modalities=TRUTHS, transform=chain(size=(20, 24), graph="overlap", threshold=0.6))
    for a, b in zip(SwarmLoader(ds, batch_size=3, num_workers=2), SwarmLoader(ds, batch_size=3)):
        batches_equal(a, b)


# --- what the dataset says, and errors --------------------------------------------------------

def test_repr_lists_the_truths(root, plain):
    text = repr(SwarmDataset(root, split="all", modalities=("rgb", "flow", "overlap"), transform=chain(graph="overlap", threshold=0.3)))
    for part in ("modalities: rgb, flow, overlap", "stored truths: normals, flow, covisibility, overlap",
                 "OverlapGraph(threshold=0.3)"):
        assert part in text, (part, text)
    assert "stored truths: none" in repr(SwarmDataset(plain, split="all", transform=chain()))


@pytest.mark.parametrize("modality,option", [("normals", "normals"), ("flow", "flow"),
                                             ("covisibility", "covisibility"), ("overlap", "covisibility")])
def test_a_truth_the_dataset_lacks_names_the_render_option(plain, modality, option):
    with pytest.raises(ConfigError, match=f"rendered without '{modality}'.*`swarmgen render --modalities {option}`"):
        SwarmDataset(plain, split="all", modalities=("rgb", modality), transform=chain())
    with pytest.raises(ConfigError, match="--modalities covisibility"):
        SwarmDataset(plain, split="all", transform=chain(graph="overlap", threshold=0.2))


def test_a_shard_without_the_truth_says_so_when_read(plain, tmp_path):
    root = copy_of(plain, tmp_path / "partial")
    add_truths(root, names=("normals", "overlap"), skip_shards=(1,))
    ds = SwarmDataset(root, split="all", modalities=("normals",), transform=chain(graph="overlap", threshold=0.5))
    assert ds[0].normals.shape == (N, 3, H, W)
    with pytest.raises(ConfigError, match="shard-00001.h5: rendered without 'normals'.*--modalities normals"):
        ds[FPS]
    with pytest.raises(ConfigError, match="rendered without 'flow'"):
        SwarmDataset(root, split="all", modalities=("flow",), transform=chain())


def test_overlap_needs_one_drone_count_per_batch(root, tmp_path):
    small = tmp_path / "four"
    render_dataset(config(drones=4), small, progress=False)
    add_truths(small)
    ds = SwarmDataset([root, small], split="all", modalities=("rgb", "overlap"), transform=T.Compose([]))
    assert collate(ds.__getitems__([0, 1])).overlap.shape == (2 * N, N)
    assert collate(ds.__getitems__([F, F + 1])).overlap.shape == (8, 4)
    with pytest.raises(ConfigError, match="frames of 4 and 6 drones in one batch .* 'overlap'"):
        ds.__getitems__([0, F])
    with pytest.raises(ConfigError, match="frames of 4 and 6 drones"):  # a per-frame chain too
        SwarmDataset([root, small], split="all", modalities=("overlap",),
                     transform=T.Compose([lambda d: d])).__getitems__([0, F])
    # without overlap the mixed swarm batches as before, covisibility included (one dtype)
    b = collate(SwarmDataset([root, small], split="all", modalities=("covisibility",),
                             transform=T.Compose([])).__getitems__([0, F]))
    assert b.covisibility.shape == (N + 4, H, W) and b.covisibility.dtype == torch.int64


def test_bad_options_are_one_line_errors(root):
    with pytest.raises(ConfigError, match="unknown modality 'normal'; valid: .*normals, flow, covisibility, overlap"):
        SwarmDataset(root, modalities=("normal",), transform=chain())
    with pytest.raises(ConfigError, match=r"fraction of a view in \[0, 1\], got None"):
        T.OverlapGraph(None)
    with pytest.raises(ConfigError, match="fraction of a view in \\[0, 1\\]"):
        T.OverlapGraph(25.0)
    with pytest.raises(ConfigError, match="OverlapGraph needs the 'overlap' key"):
        T.OverlapGraph(0.5)(SwarmDataset(root, split="all", transform=T.Compose([]))[0])
    with pytest.raises(ConfigError, match="put a graph transform"):
        SwarmDataset(root, split="all", transform=T.Compose([T.OverlapWeight()]))[0]


# --- end to end: what `swarmgen render --modalities all` writes ----------------------------

@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """4 drones x 4 frames at 48x40 in 2 shards, rendered with every truth."""
    import dataclasses

    from swarmgen.config import RenderConfig

    cfg = config(drones=4, frames=4)
    cfg = dataclasses.replace(cfg, render=RenderConfig(frames_per_shard=2, modalities=("all",)))
    out = tmp_path_factory.mktemp("truths") / "rendered"
    render_dataset(cfg, out, progress=False)
    return out


def test_a_real_render_is_served_as_stored(rendered):
    from swarmgen.store import load_manifest, read_shard

    m = load_manifest(rendered)
    names = ("normals", "flow_forward", "flow_backward", "flow_valid", "covisibility", "overlap")
    shards = [read_shard(rendered / m.shards[s]["file"], modalities=("depth",) + names) for s in sorted(m.shards)]
    stored = {k: np.concatenate([s.extras[k] for s in shards]) for k in names}
    depth = np.concatenate([s.depth for s in shards])
    ds = SwarmDataset(rendered, split="all", modalities=("depth",) + TRUTHS, transform=T.Compose([]))
    assert ds.truths == TRUTHS and len(ds) == 4
    for f in range(4):
        s = ds[f]
        for k in ("normals", "flow_forward", "flow_backward", "flow_valid"):
            np.testing.assert_array_equal(s[k].numpy().transpose(0, 2, 3, 1), stored[k][f], err_msg=k)
        np.testing.assert_array_equal(s.covisibility.numpy(), stored["covisibility"][f].astype(np.int64))
        np.testing.assert_array_equal(s.overlap.numpy(), stored["overlap"][f])
        np.testing.assert_array_equal(s.depth[:, 0].numpy(), depth[f])
        valid = s.depth_valid[:, 0].numpy()
        for i in range(4):  # the overlap is the mean of the bits, in the loader's orientation
            for j in range(4):
                if i != j:
                    assert s.overlap[i, j].item() == pytest.approx(bit(s.covisibility[i].numpy()[valid[i]], j).mean(),
                                                                   abs=1e-6)
        n = np.linalg.norm(s.normals.float().numpy(), axis=1)
        assert np.all(np.abs(n[valid] - 1) < 2e-3) and not np.any(n[~valid] > 0)
        np.testing.assert_array_equal(s.flow_valid[:, 0].numpy() & 1, valid)


def test_a_real_render_resizes_and_batches_like_its_frames(rendered):
    chain = [T.Resize((20, 24)), T.OverlapGraph(0.5), T.PoseFeatures()]
    ds = SwarmDataset(rendered, split="all", modalities=ALL_REAL, transform=T.Compose(chain))
    got = collate(ds.__getitems__([3, 0, 2]))
    assert_same_batch(got, Batch.from_data_list([ds[i] for i in (3, 0, 2)]))
    # static flow-valid pixels: the scaled flow from the pixel's source centre lands where the
    # point projects into frame t + 1 with the rescaled intrinsics
    h, w = 20, 24
    rows = np.floor((np.arange(h) + 0.5) * H / h).astype(int)
    cols = np.floor((np.arange(w) + 0.5) * W / w).astype(int)
    vehicle = ds.class_names.index("vehicle")
    checked = 0
    for f in (0, 2):
        s, s1 = ds[f], ds[f + 1]
        K, K1 = s.intrinsics[0].double().numpy(), s1.intrinsics[0].double().numpy()
        for i in range(4):
            ok = (s.flow_valid[i, 0].numpy() == 7) & (s.segmentation[i].numpy() != vehicle)
            v, u = np.nonzero(ok)
            us, vs = (cols[u] + 0.5) * w / W - 0.5, (rows[v] + 0.5) * h / H - 0.5
            d = s.depth[i, 0].numpy()[v, u].astype(np.float64)
            X = np.stack([(us - K[0, 2]) / K[0, 0] * d, (vs - K[1, 2]) / K[1, 1] * d, d], -1)
            T0, T1 = s.pose[i].double().numpy(), s1.pose[i].double().numpy()
            c = (X @ T0[:3, :3].T + T0[:3, 3] - T1[:3, 3]) @ T1[:3, :3]
            proj = np.stack([K1[0, 0] * c[:, 0] / c[:, 2] + K1[0, 2], K1[1, 1] * c[:, 1] / c[:, 2] + K1[1, 2]], -1)
            got_uv = np.stack([us, vs], -1) + s.flow_forward[i].numpy()[:, v, u].T
            np.testing.assert_allclose(got_uv, proj, atol=0.02)
            checked += len(v)
    assert checked > 500
