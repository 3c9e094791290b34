"""The trainer with the feature-map fusion on a tiny rendered dataset: the context reaches ``sweep``
through ``train.loop.forward``, it learns, and the comm model's pose error and latency act on it."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import torch

from swarmgen.config import (
    CameraConfig,
    CommConfig,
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
from swarmgen.data import SwarmLoader
from swarmgen.pipeline.render import render_dataset
from swarmgen.train.loop import build_datasets, build_net, forward, loss_terms


@pytest.fixture(scope="module")
def tiny64(tmp_path_factory) -> Path:
    """4 drones x 12 frames at 64 x 64 (stride-8 maps of 8 x 8)."""
    out = tmp_path_factory.mktemp("sweep") / "tiny64"
    cfg = DatasetConfig(seed=5, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
                        trajectory=TrajectoryConfig(drones=4, frames=12, path=PathConfig(amplitude=(30.0, 30.0)),
                                                    camera=CameraConfig(width=64, height=64)),
                        render=RenderConfig(frames_per_shard=12))
    render_dataset(cfg, out, progress=False)
    return out


def config(**comm) -> TrainConfig:
    return TrainConfig(batch_size=2, data=DataConfig(block=4, gap=1, threshold=None, comm=CommConfig(**comm)),
                       model=ModelConfig(fusion="sweep", hidden=16, heads=2, out_dim=16, sweep_planes=8))


def first_batch(cfg, root):
    ds = build_datasets(cfg, [root])["train"]
    return next(iter(SwarmLoader(ds, batch_size=2))), len(ds.classes)


def test_sweep_trains_on_a_rendered_batch(tiny64):
    cfg = config()
    batch, n_classes = first_batch(cfg, tiny64)
    torch.manual_seed(0)
    net = build_net(cfg, n_classes, 50.0)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    losses = []
    for _ in range(8):
        out, depth, valid, seg = forward(net, batch, torch.device("cpu"), False)
        loss, _, _ = loss_terms(out, depth, valid, seg, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert all(math.isfinite(v) for v in losses)
    assert all(b < a for a, b in zip(losses, losses[1:])), losses   # every step helps
    assert net.fusion.message_bytes() == 16 * 8 * 8 * 4 + 28
    for p in net.fusion.send_proj.parameters():          # the messages were used: their projection learned
        assert p.grad is not None and p.grad.abs().sum() > 0


def test_pose_error_and_latency_of_the_comm_model_change_what_sweep_fuses(tiny64):
    torch.manual_seed(0)
    clean_cfg = config()
    batch, n_classes = first_batch(clean_cfg, tiny64)
    net = build_net(clean_cfg, n_classes, 50.0).train()    # batch statistics: features of order 1 at init
    with torch.no_grad():
        clean = forward(net, batch, torch.device("cpu"), False)[0]
        for comm in ({"xyz_std": 2.0, "rpy_std": 2.0, "seed": 1}, {"latency": 2}):
            noisy_batch, _ = first_batch(dataclasses.replace(clean_cfg, data=dataclasses.replace(
                clean_cfg.data, comm=CommConfig(**comm))), tiny64)
            assert torch.equal(noisy_batch.rgb, batch.rgb)
            noisy = forward(net, noisy_batch, torch.device("cpu"), False)[0]
            assert (noisy.logits - clean.logits).abs().amax() > 1e-5, comm
