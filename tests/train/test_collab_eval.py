"""The evaluation side of the collaboration study: metrics split into co-visible and other
pixels within a depth cap (checked against a numpy loop on a hand-built batch), only sent
messages counted, the ``overlap`` graph and edge weights, the default chain unchanged,
``shuffle`` sweeps and the ``blind`` scenario end to end, config errors in one line."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from swarmgen.config import (
    CameraConfig,
    ConfigError,
    DataConfig,
    DatasetConfig,
    ModelConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrainConfig,
    TrajectoryConfig,
)
from swarmgen.config.train import CommConfig, parse_sweep, sweep_comm
from swarmgen.data import SwarmData, SwarmDataset, TrainPolicy, collate
from swarmgen.data import transforms as T
from swarmgen.models.model import ModelOutput
from swarmgen.pipeline.render import render_dataset
from swarmgen.train import evaluate, train
from swarmgen.train.loop import build_datasets, evaluate_loader, transform_chain
from swarmgen.train.metrics import covisible_pixels

N_DRONES, FRAMES, SIZE = 4, 32, 32


def dataset(out: Path, modalities=()) -> Path:
    cfg = DatasetConfig(seed=3, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
                        trajectory=TrajectoryConfig(drones=N_DRONES, frames=FRAMES, path=PathConfig(amplitude=(40.0, 40.0)),
                                                    camera=CameraConfig(width=SIZE, height=SIZE)),
                        render=RenderConfig(frames_per_shard=8, modalities=tuple(modalities)))
    render_dataset(cfg, out, progress=False)
    return out


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> Path:
    return dataset(tmp_path_factory.mktemp("collab") / "plain")


@pytest.fixture(scope="module")
def covis(tmp_path_factory) -> Path:
    return dataset(tmp_path_factory.mktemp("collab") / "covis", ("covisibility",))


def small(**data) -> TrainConfig:
    return TrainConfig(epochs=1, batch_size=2, max_steps_per_epoch=2, max_val_batches=1,
                       data=DataConfig(block=4, gap=1, **data), model=ModelConfig(hidden=16, heads=2, out_dim=16))


# --- config ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, expect", [
    (dict(graph="knn"), "data.graph: must be radius or overlap"),
    (dict(overlap_threshold=1.5), "data.overlap_threshold"), (dict(overlap_threshold=-0.1), "data.overlap_threshold"),
    (dict(eval_cap_m=0.0), "data.eval_cap_m"), (dict(eval_cap_m=math.inf), "data.eval_cap_m"),
    (dict(edge_overlap="yes"), "data.edge_overlap"),
])
def test_data_config_errors_are_one_line(kw, expect):
    with pytest.raises(ConfigError) as e:
        DataConfig(**kw)
    assert expect in str(e.value) and "\n" not in str(e.value)


def test_shuffle_sweep_axis():
    assert parse_sweep("shuffle=0,1") == ("shuffle", (0, 1))
    with pytest.raises(ConfigError, match="not 0 or 1"):
        parse_sweep("shuffle=0,2")
    base = CommConfig(xyz_std=0.5)
    assert sweep_comm(base, "shuffle", 1) == dataclasses.replace(base, shuffle_poses=True)
    assert sweep_comm(base, "shuffle", 0) == base
    with pytest.raises(ConfigError, match="shuffle_poses"):
        CommConfig(shuffle_poses=1)
    assert not CommConfig(shuffle_poses=True).active            # a transform of its own, not a CommModel


# --- the chain ------------------------------------------------------------------------------

def test_default_chain_is_unchanged(plain):
    cfg = small()
    assert repr(transform_chain(cfg)) == repr(T.Compose([T.RadiusGraph(25.0), T.PoseFeatures(25.0)]))
    comm = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, comm=CommConfig(drop=0.3)))
    assert [type(t).__name__ for t in transform_chain(comm)] == ["RadiusGraph", "CommModel", "PoseFeatures"]
    d = cfg.data
    ds = build_datasets(cfg, [plain], splits=("train",))["train"]
    ref = SwarmDataset(plain, split="train", fractions=d.fractions, block=d.block, gap=d.gap, split_seed=cfg.seed,
                       variants=d.variants, modalities=("rgb", "depth", "segmentation"), classes=d.classes,
                       corruption=TrainPolicy(types=d.corruption_types, levels=d.corruption_levels,
                                              max_fraction=d.max_corrupt_fraction, seed=cfg.seed),
                       transform=T.Compose([T.RadiusGraph(25.0), T.PoseFeatures(25.0)]))
    assert ds.modalities == ref.modalities and len(ds) == len(ref)
    for i in range(len(ds)):
        a, b = ds[i], ref[i]
        assert sorted(a.keys()) == sorted(b.keys())
        for k in a.keys():
            torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


def stored_overlap(root, i) -> np.ndarray:
    return SwarmDataset(root, split="all", modalities=("overlap",))[i].overlap.numpy().astype(np.float64)


def test_overlap_graph_thresholds_the_stored_matrix(covis):
    off = ~np.eye(N_DRONES, dtype=bool)
    thr = round(float(np.median([stored_overlap(covis, i)[off] for i in range(FRAMES)])), 3)  # keeps about half
    cfg = small(graph="overlap", overlap_threshold=thr)
    chain = transform_chain(cfg)
    assert [type(t).__name__ for t in chain] == ["OverlapGraph", "PoseFeatures"] and chain.transforms[0].threshold == thr
    ds = SwarmDataset(covis, split="all", modalities=("rgb",), transform=chain)
    assert "overlap" in ds.modalities
    edges = 0
    for i in range(len(ds)):
        s, ov = ds[i], stored_overlap(covis, i)
        want = {(j, k) for k in range(N_DRONES) for j in range(N_DRONES) if j != k and ov[k, j] >= thr}
        got = s.edge_index.numpy()
        assert set(map(tuple, got.T.tolist())) == want
        np.testing.assert_array_equal(s.edge_weight.numpy(), ov[got[1], got[0]].astype(np.float32))
        edges += len(want)
    assert 0 < edges < len(ds) * N_DRONES * (N_DRONES - 1)          # the threshold removes some pairs


def test_edge_overlap_weighs_the_radius_graph_after_message_loss(covis):
    cfg = small(edge_overlap=True, threshold=None, comm=CommConfig(drop=0.4, seed=2))
    chain = transform_chain(cfg)
    assert [type(t).__name__ for t in chain] == ["RadiusGraph", "CommModel", "OverlapWeight", "PoseFeatures"]
    ds = SwarmDataset(covis, split="all", modalities=("rgb",), transform=chain)
    kept = 0
    for i in range(len(ds)):
        s, ov = ds[i], stored_overlap(covis, i)
        ei = s.edge_index.numpy()
        np.testing.assert_array_equal(s.edge_weight.numpy(), ov[ei[1], ei[0]].astype(np.float32))
        kept += ei.shape[1]
    assert 0 < kept < len(ds) * N_DRONES * (N_DRONES - 1)


def test_overlap_graph_on_data_without_it_names_the_render_option(plain):
    with pytest.raises(ConfigError, match="--modalities covisibility"):
        build_datasets(small(graph="overlap"), [plain], splits=("train",))


def test_the_test_split_reads_covisibility_when_stored(covis, plain):
    ds = build_datasets(small(), [covis], splits=("train", "val", "test"))
    assert "covisibility" in ds["test"].modalities
    assert "covisibility" not in ds["train"].modalities and "covisibility" not in ds["val"].modalities
    assert "covisibility" not in build_datasets(small(), [plain], splits=("test",))["test"].modalities
    depth_only = build_datasets(small(), [covis], splits=("test",), modalities=("depth", "segmentation"))["test"]
    assert "covisibility" not in depth_only.modalities


# --- split metrics on a hand-built batch ----------------------------------------------------

N, H, W, K = 3, 4, 5, 4


class StubFusion(nn.Module):
    def __init__(self, sent=None):
        super().__init__()
        self.last_edge_mask = sent

    def message_bytes(self) -> int:
        return 100


class StubNet(nn.Module):
    """Returns the predictions it was given (the metrics are what is under test)."""

    def __init__(self, depth, logits, sent=None):
        super().__init__()
        self.fusion = StubFusion(sent)
        self.depth, self.logits = depth, logits

    def forward(self, images, edge_index, edge_attr, batch, images_comm=None, *, context=None):
        return ModelOutput(self.depth, self.logits)


def hand_batch(rng, with_covis=True):
    """2 frames of 3 drones at 4x5; the graph: frame 0: 1->0, 2->0, 0->0 (a self loop),
    0->1; frame 1: 2->0, 0->1 (local indices).  Drone 2 of frame 0 and drone 2 of frame 1
    receive nothing."""
    frames = []
    graphs = [np.array([[1, 2, 0, 0], [0, 0, 0, 1]]), np.array([[2, 0], [0, 1]])]
    for f, ei in enumerate(graphs):
        depth = rng.uniform(1.0, 300.0, (N, 1, H, W)).astype(np.float32)
        depth[rng.random((N, 1, H, W)) < 0.2] = 0.0                         # sky
        d = dict(num_nodes=N, rgb=torch.from_numpy(rng.integers(0, 256, (N, 3, H, W), dtype=np.uint8)),
                 depth=torch.from_numpy(depth), depth_valid=torch.from_numpy(depth > 0),
                 segmentation=torch.from_numpy(rng.integers(0, K, (N, H, W))),
                 edge_index=torch.from_numpy(ei), edge_attr=torch.zeros(ei.shape[1], 10),
                 pose=torch.eye(4).repeat(N, 1, 1), intrinsics=torch.eye(3).repeat(N, 1, 1),
                 frame=torch.tensor([f]))
        if with_covis:  # bits of every drone, self bits included (they must not count)
            d["covisibility"] = torch.from_numpy(rng.integers(0, 8, (N, H, W)))
        frames.append(SwarmData(**d))
    return collate(frames), graphs


def reference(true, valid, gt_cls, pred, pred_cls, mask) -> dict:
    """Pooled AbsRel / RMSE / delta1, per-image AbsRel, mIoU and pixel accuracy over ``mask`` (numpy loops)."""
    sel = mask & valid
    g, d = true[sel].astype(np.float64), pred[sel].astype(np.float64)
    out = {"valid_pixels": int(sel.sum()), "abs_rel": np.mean(np.abs(d - g) / g), "rmse": np.sqrt(np.mean((d - g) ** 2)),
           "delta1": np.mean(np.maximum(d / g, g / d) < 1.25)}
    per = []
    for m in range(len(true)):
        s = sel[m]
        if s.any():
            dm, gm = pred[m][s].astype(np.float64), true[m][s].astype(np.float64)
            per.append(np.mean(np.abs(dm - gm) / gm))
    out["per_image_abs_rel"] = np.mean(per)
    t, p = gt_cls[mask], pred_cls[mask]
    ious = []
    for k in range(K):
        inter, union = np.sum((t == k) & (p == k)), np.sum((t == k) | (p == k))
        if union:
            ious.append(inter / union)
    out["miou"], out["pixel_acc"] = np.mean(ious), np.mean(t == p)
    return out


def check(got: dict, want: dict):
    assert got["valid_pixels"] == want["valid_pixels"]
    for k in ("abs_rel", "rmse", "delta1", "miou", "pixel_acc"):
        assert got[k] == pytest.approx(want[k], rel=1e-9), k
    assert got["per_image"]["abs_rel"] == pytest.approx(want["per_image_abs_rel"], rel=1e-9)


def test_split_metrics_match_a_numpy_loop():
    rng = np.random.default_rng(11)
    batch, graphs = hand_batch(rng)
    M = 2 * N
    pred = torch.from_numpy(rng.uniform(1.0, 300.0, (M, 1, H, W)).astype(np.float32))
    logits = torch.from_numpy(rng.normal(size=(M, K, H, W)).astype(np.float32))
    cfg = TrainConfig(data=DataConfig(eval_cap_m=150.0))
    res = evaluate_loader(StubNet(pred, logits), [batch], torch.device("cpu"), cfg, K)
    true = batch.depth[:, 0].numpy()
    valid = batch.depth_valid[:, 0].numpy()
    gt_cls, p, p_cls = batch.segmentation.numpy(), pred[:, 0].numpy(), logits.argmax(1).numpy()
    bits = batch.covisibility.numpy()
    # co-visible by hand: receiver i (frame f, local li) hears senders j != li of its frame
    seen = np.zeros((M, H, W), bool)
    for f, ei in enumerate(graphs):
        for li in range(N):
            senders = {int(j) for j, i in ei.T if i == li and j != li}
            for r in range(H):
                for c in range(W):
                    seen[f * N + li, r, c] = any((int(bits[f * N + li, r, c]) >> j) & 1 for j in senders)
    capped = valid & (true <= 150.0)
    assert res["split"]["cap_m"] == 150.0 and set(res["split"]) == {"cap_m", "all", "covisible", "rest"}
    check(res["split"]["all"], reference(true, valid, gt_cls, p, p_cls, capped))
    check(res["split"]["covisible"], reference(true, valid, gt_cls, p, p_cls, capped & seen))
    check(res["split"]["rest"], reference(true, valid, gt_cls, p, p_cls, capped & ~seen))
    assert not seen[2].any() and not seen[5].any() and seen.any() and (capped & ~seen).any()
    # the top level is the paper's protocol: every valid pixel, segmentation on every pixel
    everywhere = reference(true, valid, gt_cls, p, p_cls, np.ones_like(valid))
    check(res, everywhere)
    assert res["abs_rel"] != res["split"]["all"]["abs_rel"]
    # messages: the 5 non-self edges of 2 frames, 100 bytes each
    assert res["messages_per_frame"] == 2.5 and res["bytes_per_frame"] == 250.0
    torch.testing.assert_close(covisible_pixels(batch.covisibility, batch.edge_index, batch.batch),
                               torch.from_numpy(seen))


def test_the_corrupted_drones_co_visible_pixels_are_scored_alone():
    rng = np.random.default_rng(5)
    batch, graphs = hand_batch(rng)
    M = 2 * N
    corrupted = np.array([-1, 0, -1, 0, -1, -1])       # drone 1 of frame 0 and drone 0 of frame 1 are blind
    batch.corruption = torch.from_numpy(corrupted)
    pred = torch.from_numpy(rng.uniform(1.0, 300.0, (M, 1, H, W)).astype(np.float32))
    logits = torch.from_numpy(rng.normal(size=(M, K, H, W)).astype(np.float32))
    res = evaluate_loader(StubNet(pred, logits), [batch], torch.device("cpu"), TrainConfig(), K)
    true, valid, bits = batch.depth[:, 0].numpy(), batch.depth_valid[:, 0].numpy(), batch.covisibility.numpy()
    seen = np.zeros((M, H, W), bool)
    for f, ei in enumerate(graphs):
        for li in range(N):
            for j in {int(j) for j, i in ei.T if i == li and j != li}:
                seen[f * N + li] |= ((bits[f * N + li] >> j) & 1).astype(bool)
    own = (corrupted >= 0)[:, None, None]
    want = reference(true, valid, batch.segmentation.numpy(), pred[:, 0].numpy(), logits.argmax(1).numpy(),
                     valid & (true <= 200.0) & seen & own)
    check(res["split"]["corrupted_covisible"], want)
    clean = evaluate_loader(StubNet(pred, logits), [hand_batch(np.random.default_rng(5))[0]], torch.device("cpu"),
                            TrainConfig(), K)
    assert "corrupted_covisible" not in clean["split"]   # no drone corrupted: no such split


def test_only_sent_messages_are_counted():
    rng = np.random.default_rng(2)
    batch, _ = hand_batch(rng)
    pred, logits = torch.ones(2 * N, 1, H, W), torch.zeros(2 * N, K, H, W)
    sent = torch.tensor([True, False, True, False, False, True])    # 1->0 and frame 1's 0->1; the self loop
    res = evaluate_loader(StubNet(pred, logits, sent), [batch], torch.device("cpu"), TrainConfig(), K)
    assert res["messages_per_frame"] == 1.0 and res["bytes_per_frame"] == 100.0


def test_without_covisibility_the_split_says_so():
    batch, _ = hand_batch(np.random.default_rng(3), with_covis=False)
    res = evaluate_loader(StubNet(torch.full((2 * N, 1, H, W), 50.0), torch.zeros(2 * N, K, H, W)), [batch],
                          torch.device("cpu"), TrainConfig(), K)
    assert set(res["split"]) == {"cap_m", "all", "unavailable"} and res["split"]["cap_m"] == 200.0
    assert "--modalities covisibility" in res["split"]["unavailable"]
    true = batch.depth[:, 0].numpy()
    assert res["split"]["all"]["valid_pixels"] == int(((true > 0) & (true <= 200.0)).sum())


# --- end to end -----------------------------------------------------------------------------

def test_eval_blind_and_shuffle_with_split_metrics(covis, tmp_path, monkeypatch):
    from swarmgen.models.model import SwarmNet

    cfg = small(threshold=None)
    train(cfg, [covis], tmp_path / "r", log=lambda s: None)
    fed, original = [], SwarmNet.forward

    def spy(self, images, edge_index, edge_attr, *args, **kw):
        fed.append((images.clone(), edge_attr.clone()))
        return original(self, images, edge_index, edge_attr, *args, **kw)

    monkeypatch.setattr(SwarmNet, "forward", spy)
    res = evaluate(tmp_path / "r" / "best.pt", scenario=("none", "blind"), with_baselines=False,
                   sweeps={"shuffle": (0, 1)}, sweep_scenarios=("none",), log=lambda s: None)
    assert list(res["scenarios"]) == ["none", "blind"]
    test = SwarmDataset(covis, split="test", fractions=cfg.data.fractions, block=4, gap=1, split_seed=0,
                        modalities=("depth",))
    g = np.concatenate([test[i].depth[test[i].depth_valid].numpy() for i in range(len(test))])
    for sc in ("none", "blind"):
        sp = res["scenarios"][sc]["split"]
        assert sp["cap_m"] == 200.0
        assert sp["all"]["valid_pixels"] == int((g <= 200.0).sum())
        assert sp["covisible"]["valid_pixels"] + sp["rest"]["valid_pixels"] == sp["all"]["valid_pixels"]
        assert sp["covisible"]["valid_pixels"] > 0 and res["scenarios"][sc]["valid_pixels"] == g.size
    assert res["scenarios"]["blind"]["abs_rel"] != res["scenarios"]["none"]["abs_rel"]
    rows = {r["value"]: r for r in res["sweeps"]}
    assert set(rows) == {0, 1} and rows[0]["abs_rel"] == res["scenarios"]["none"]["abs_rel"]
    assert rows[1]["messages_per_frame"] == rows[0]["messages_per_frame"]
    # calls: the clean test batches, then the shuffled ones (shuffle=0 is the clean run), then the blind ones
    nb = len(fed) // 3
    assert len(fed) == 3 * nb and nb == math.ceil(len(test) / cfg.batch_size)
    for k in range(nb):
        clean, shuffled, blind = fed[k], fed[nb + k], fed[2 * nb + k]
        assert torch.equal(clean[0], shuffled[0]) and not torch.equal(clean[1], shuffled[1])  # poses, not views
        assert torch.equal(clean[1], blind[1]) and not torch.equal(clean[0], blind[0])        # views, not poses
    with pytest.raises(ConfigError, match="unknown scenario 'blnd'"):
        evaluate(tmp_path / "r" / "best.pt", scenario="blnd")
