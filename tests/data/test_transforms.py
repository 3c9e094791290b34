"""The loader as a reader plus transforms: every transform gives the same result on a
prebatched Batch as frame by frame, the convenience keywords equal their explicit chain,
user transforms work (per frame), resizing never invents depths at occlusion edges, and
the dataset object says what it holds."""

from __future__ import annotations

import math
import warnings

import cv2
import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from swarmgen.config import ConfigError
from swarmgen.data import (
    CommModel,
    EvalPolicy,
    SwarmData,
    SwarmDataset,
    SwarmLoader,
    TrainPolicy,
    collate,
    edge_features,
    knn_graph,
    radius_graph,
)
from swarmgen.data import transforms as T
from swarmgen.pipeline.render import render_dataset
from tests.data._chain import chain
from tests.data.test_dataset import ALL, FPS, F, H, N, W, batches_equal, config

IDX = [7, 2, 19, 11]


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("tf") / "d"
    render_dataset(config(), out, progress=False)
    return out


def assert_same_batch(got: Batch, ref: Batch) -> None:
    batches_equal(got, ref)
    assert got.num_graphs == ref.num_graphs
    for b in range(ref.num_graphs):  # PyG's own readers of the batch give the same frames back
        batches_equal(got.get_example(b), ref.get_example(b))


CHAINS = {
    "radius+scaled": [T.Normalize(), T.LongLabels(), T.RadiusGraph(12.0), T.PoseFeatures(scale=12.0)],
    "knn+resize": [T.Resize((20, 24)), T.KNNGraph(2, loop=True), T.PoseFeatures()],
    "complete+cap+min": [T.DepthCap(40.0), T.Resize((13, 16), depth="min"),
                         T.Normalize((0.5, 0.5, 0.5), (0.2, 0.2, 0.2)), T.CompleteGraph(), T.PoseFeatures(30.0)],
    "upscale": [T.Resize((80, 100)), T.LongLabels(("segmentation", "instance")), T.RadiusGraph(math.inf)],
    "no graph": [T.Resize((20, 24))],
}


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_a_chain_on_the_batch_equals_the_chain_per_frame(root, name):
    ds = SwarmDataset(root, split="all", modalities=ALL, variants="on_the_fly", transform=T.Compose(CHAINS[name]),
                      corruption=TrainPolicy(seed=1) if name == "complete+cap+min" else None)
    got = collate(ds.__getitems__(IDX))
    ref = Batch.from_data_list([ds[i] for i in IDX])
    assert_same_batch(got, ref)
    for b, i in enumerate(IDX):
        batches_equal(got.get_example(b), ds[i])


def test_a_plain_callable_runs_frame_by_frame_with_the_same_result(root):
    def flip(data):  # a user transform that knows nothing of batches
        data.rgb = data.rgb.flip(-1)
        return data

    ds = SwarmDataset(root, split="all", transform=T.Compose([T.RadiusGraph(12.0), flip, T.PoseFeatures()]))
    got = collate(ds.__getitems__(IDX))
    ref = Batch.from_data_list([ds[i] for i in IDX])
    assert_same_batch(got, ref)
    plain = SwarmDataset(root, split="all", transform=T.Compose([T.RadiusGraph(12.0), T.PoseFeatures()]))
    np.testing.assert_array_equal(ds[3].rgb.numpy(), plain[3].rgb.flip(-1).numpy())
    # and through a loader with workers
    for a, b in zip(SwarmLoader(ds, batch_size=4, num_workers=2), SwarmLoader(ds, batch_size=4)):
        batches_equal(a, b)


@pytest.mark.parametrize("kw", [dict(threshold=12.0), dict(dtype="uint8"), dict(size=(20, 24)), dict(comm=None)])
def test_transform_keywords_are_not_reader_arguments(root, kw):
    with pytest.raises(TypeError, match="unexpected keyword"):
        SwarmDataset(root, split="all", **kw)


def test_without_a_transform_a_sample_is_what_was_read(root):
    s = SwarmDataset(root, split="all")[3]
    assert s.rgb.dtype == torch.uint8 and s.segmentation.dtype == torch.uint8
    assert "edge_index" not in s and "images" not in s


def test_the_default_graph_and_features_are_the_stored_poses(root):
    ds = SwarmDataset(root, split="all", modalities=("segmentation",),
                      transform=T.Compose([T.KNNGraph(2), T.PoseFeatures(scale=10.0)]))
    s = ds[5]
    p, pose = s.position.double().numpy(), s.pose.double().numpy()
    want = knn_graph(p, 2)
    np.testing.assert_array_equal(s.edge_index.numpy(), want)
    ref = edge_features(pose, want)
    ref[:, :3] /= 10.0
    ref[:, 9] /= 10.0
    np.testing.assert_allclose(s.edge_attr.numpy(), ref, atol=1e-6)


def test_scaled_pose_features_are_within_one_for_a_radius_graph(root):
    r = 25.0
    ds = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=r, pose_scale=r))
    raw = SwarmDataset(root, split="all", modalities=("segmentation",), transform=chain(threshold=r))
    for i in (0, 9, 23):
        s, m = ds[i], raw[i]
        assert s.edge_attr.shape[0] > 0
        assert float(s.edge_attr[:, 9].max()) <= 1.0 + 1e-6
        assert float(m.edge_attr[:, 9].max()) > 1.0  # metres, unscaled
        torch.testing.assert_close(s.edge_attr[:, :3] * r, m.edge_attr[:, :3], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(s.edge_attr[:, 3:9], m.edge_attr[:, 3:9])  # rotations untouched
        np.testing.assert_array_equal(s.edge_index.numpy(), radius_graph(s.position.double().numpy(), r))


# --- resizing at an occlusion edge --------------------------------------------------------

def edge_frame(h: int = 12, w: int = 18) -> SwarmData:
    """Two drones looking at a car roof (10 m, class 4, instance 7) in front of the
    ground (50 m, class 2) with sky (depth 0) in one corner; the edge runs through
    2x2 and 3x3 blocks."""
    depth = np.full((2, h, w), 50.0, np.float32)
    seg = np.full((2, h, w), 2, np.uint8)
    inst = np.zeros((2, h, w), np.int64)
    depth[:, 3:8, 5:13] = 10.0
    seg[:, 3:8, 5:13] = 4
    inst[:, 3:8, 5:13] = 7
    depth[1, :4, :5] = 0.0
    seg[1, :4, :5] = 0
    rgb = np.zeros((2, h, w, 3), np.uint8)
    rgb[..., 0] = seg * 40
    K = np.array([[w / 2, 0, (w - 1) / 2], [0, w / 2, (h - 1) / 2], [0, 0, 1]], np.float32)
    return SwarmData(num_nodes=2, rgb=torch.from_numpy(rgb).permute(0, 3, 1, 2),
                     depth=torch.from_numpy(depth)[:, None], depth_valid=torch.from_numpy(depth > 0)[:, None],
                     segmentation=torch.from_numpy(seg), instance=torch.from_numpy(inst),
                     intrinsics=torch.from_numpy(np.repeat(K[None], 2, 0)))


@pytest.mark.parametrize("factor", [2, 3])
def test_resized_depth_at_an_occlusion_edge_is_a_real_surface_on_the_labels_pixel(factor):
    src = edge_frame()
    d0, s0 = src.depth[:, 0].numpy().copy(), src.segmentation.numpy().copy()
    h, w = 12 // factor, 18 // factor
    out = T.Resize((h, w))(edge_frame())
    d, v, s = out.depth[:, 0].numpy(), out.depth_valid[:, 0].numpy(), out.segmentation.numpy()
    # the source pixel under each output pixel's centre, written out by hand: the middle of
    # a 3x3 block, the lower-right of a 2x2 block
    c = factor // 2
    np.testing.assert_array_equal(d, d0[:, c::factor, c::factor])
    np.testing.assert_array_equal(s, s0[:, c::factor, c::factor])
    # OpenCV's own nearest-exact agrees on the labels
    for i in range(2):
        np.testing.assert_array_equal(s[i], cv2.resize(s0[i], (w, h), interpolation=cv2.INTER_NEAREST_EXACT))
    assert set(np.unique(d)) <= {0.0, 10.0, 50.0}, "a depth no surface has"
    np.testing.assert_array_equal(v, d > 0)
    # depth and class describe the same point: roof pixels are 10 m, ground 50 m, sky invalid
    np.testing.assert_array_equal(d == 10.0, s == 4)
    np.testing.assert_array_equal(d == 0.0, s == 0)
    # the area average this replaced would have put ~30 m on the edge blocks
    area = cv2.resize(d0[0], (w, h), interpolation=cv2.INTER_AREA)
    assert np.any((area > 11) & (area < 49))


def test_min_rule_keeps_the_nearest_valid_surface_of_each_block():
    src = edge_frame()
    d0 = src.depth[:, 0].numpy().copy()
    out = T.Resize((6, 9), depth="min")(edge_frame())
    blocks = d0.reshape(2, 6, 2, 9, 2).transpose(0, 1, 3, 2, 4).reshape(2, 6, 9, 4)
    want = np.where(blocks > 0, blocks, np.inf).min(-1)
    want[np.isinf(want)] = 0
    np.testing.assert_array_equal(out.depth[:, 0].numpy(), want)
    np.testing.assert_array_equal(out.depth_valid[:, 0].numpy(), want > 0)


def test_resize_options_are_checked():
    with pytest.raises(ConfigError, match="depth rule"):
        T.Resize((10, 10), depth="mean")
    with pytest.raises(ConfigError, match="height, width"):
        T.Resize((0, 10))


# --- what the dataset object says --------------------------------------------------------

def test_repr_classes_and_names(root):
    ds = SwarmDataset(root, split="all", drones=[0, 2], transform=chain(threshold=12.0))
    text = repr(ds)
    for part in (str(root), "split: all (24 of 24 frames)", "drones: 2 of 6", "stored size: 40x48",
                 "modalities: rgb, depth, segmentation", "variants: auto", "RadiusGraph(r=12)", "Normalize()"):
        assert part in text, (part, text)
    assert ds.num_classes == len(ds.classes) == 5
    assert ds.class_names == ["background", "building", "road", "vegetation", "vehicle"]
    assert [c["id"] for c in ds.classes] == list(range(5))
    s = ds[0]
    assert "rgb" in s and "images" not in s
    assert "frames=" in repr(SwarmDataset(root, frames=[1, 2], transform=chain()))


def test_conflicting_options_are_errors(root):
    with pytest.raises(ConfigError, match="frames= picks the frames itself"):
        SwarmDataset(root, split="val", frames=[1, 2], transform=chain())
    with pytest.raises(ConfigError, match="more than one CommModel"):
        SwarmDataset(root, transform=T.Compose([T.RadiusGraph(5.0), CommModel(), CommModel(drop=0.5)]))
    with pytest.raises(ConfigError, match="corruption must be a TrainPolicy or EvalPolicy"):
        SwarmDataset(root, corruption="full")
    with pytest.raises(ConfigError, match="the images are 'rgb'"):
        SwarmDataset(root, modalities=("images",), transform=chain())
    with pytest.raises(ConfigError, match="put a graph transform"):
        SwarmDataset(root, split="all", transform=T.Compose([T.PoseFeatures()]))[0]
    with pytest.raises(TypeError, match="unexpected keyword argument 'treshold'"):
        SwarmDataset(root, treshold=5.0, transform=chain())


def test_an_empty_split_says_so(root):
    with pytest.warns(UserWarning, match=r"'val' split of .* is empty \(24 frames in blocks of 50"):
        ds = SwarmDataset(root, split="val", transform=chain())
    assert len(ds) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(SwarmDataset(root, split="val", block=4, gap=1, transform=chain())) > 0


def test_auto_variants_compute_what_is_not_stored(root):
    pol = EvalPolicy("full", types=("mb",), levels=(3,))
    auto = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), transform=chain(dtype="uint8"))
    fly = SwarmDataset(root, split="all", corruption=pol, modalities=("rgb",), variants="on_the_fly", transform=chain(dtype="uint8"))
    assert auto.variants == "auto"
    for i in (0, FPS + 1, F - 1):
        torch.testing.assert_close(auto[i].rgb, fly[i].rgb, rtol=0, atol=0)
    from swarmgen.store import ShardError

    with pytest.raises(ShardError, match="not stored"):
        SwarmDataset(root, split="all", corruption=pol, variants="stored", transform=chain())[0]


def test_frame_sizes_are_reported(root):
    s = SwarmDataset(root, split="all", modalities=ALL, transform=chain(dtype="uint8"))[0]
    assert s.rgb.shape == (N, 3, H, W) and s.segmentation.dtype == torch.uint8
