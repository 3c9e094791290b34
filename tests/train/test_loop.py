"""The trainer on a tiny rendered dataset: learning, exact resume, checkpoints, eval
(every valid test pixel counted, baselines right), Table I, the CLI, torchrun + DDP."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from swarmgen.cli.main import main
from swarmgen.cli.train import FUSION_NAMES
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
from swarmgen.data import SwarmDataset, SwarmLoader
from swarmgen.pipeline.corrupt import corrupt_dataset
from swarmgen.pipeline.render import render_dataset
from swarmgen.train import checkpoint as ckpt
from swarmgen.train import evaluate, reproduce_table1, train
from swarmgen.train.loop import build_datasets, build_net, forward, loss_terms, train_depth_scale
from tests.support import requires

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """6 drones x 32 frames at 32 x 32, mb and mb+sn stored at 1/3/5."""
    out = tmp_path_factory.mktemp("train") / "tiny"
    cfg = DatasetConfig(seed=3, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(200.0, 200.0))),
                        trajectory=TrajectoryConfig(drones=6, frames=32, path=PathConfig(amplitude=(40.0, 40.0)),
                                                    camera=CameraConfig(width=32, height=32)),
                        render=RenderConfig(frames_per_shard=8))
    render_dataset(cfg, out, progress=False)
    corrupt_dataset(out, ["mb", "mb+sn"], [1, 3, 5], progress=False)
    return out


def small(**kw) -> TrainConfig:
    base = TrainConfig(epochs=2, batch_size=2, max_steps_per_epoch=3, max_val_batches=2,
                       data=DataConfig(block=4, gap=1), model=ModelConfig(hidden=16, heads=2, out_dim=16))
    return dataclasses.replace(base, **kw)


def test_fusion_names_listed_by_the_cli_are_the_registry():
    from swarmgen.models import fusion_names

    assert tuple(fusion_names()) == FUSION_NAMES


def test_a_few_steps_reduce_the_loss_on_a_rendered_batch(tiny):
    cfg = small()
    torch.manual_seed(0)
    ds = build_datasets(cfg, [tiny])["train"]
    batch = next(iter(SwarmLoader(ds, batch_size=4)))
    net = build_net(cfg, len(ds.classes), train_depth_scale(ds))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    losses, l1s, ces = [], [], []
    for _ in range(15):
        out, depth, valid, seg = forward(net, batch, torch.device("cpu"), False)
        loss, l1, ce = loss_terms(out, depth, valid, seg, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item()), l1s.append(l1.item()), ces.append(ce.item())
    assert all(math.isfinite(v) for v in losses)
    assert all(b < a for a, b in zip(losses, losses[1:])), losses   # every step helps
    # both terms learn (depth starts at the best constant, the median, so it moves slower)
    assert l1s[-1] < 0.95 * l1s[0] and ces[-1] < 0.7 * ces[0], (l1s, ces)


@pytest.mark.parametrize("fusion", FUSION_NAMES)
def test_every_fusion_trains_a_step(tiny, fusion):
    cfg = small(model=ModelConfig(fusion=fusion, hidden=16, heads=2, out_dim=16))
    ds = build_datasets(cfg, [tiny])["train"]
    batch = next(iter(SwarmLoader(ds, batch_size=2)))
    net = build_net(cfg, len(ds.classes), 50.0)
    out, depth, valid, seg = forward(net, batch, torch.device("cpu"), False)
    assert out.depth.shape == depth.shape and out.logits.shape[1] == len(ds.classes)
    loss, _, _ = loss_terms(out, depth, valid, seg, cfg)
    loss.backward()
    assert math.isfinite(loss.item())
    assert all(p.grad is not None for p in net.fusion.parameters() if p.requires_grad)


def test_resume_continues_exactly(tiny, tmp_path):
    straight = train(small(), [tiny], tmp_path / "a", log=lambda s: None)
    train(small(epochs=1), [tiny], tmp_path / "b", log=lambda s: None)
    resumed = train(small(), [tiny], tmp_path / "b", log=lambda s: None)  # epoch 2 after a restart
    a, _ = ckpt.load(tmp_path / "a" / "last.pt")
    b, _ = ckpt.load(tmp_path / "b" / "last.pt")
    assert a["epoch"] == b["epoch"] == 2 and a["step"] == b["step"] == 6
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0, msg=k)
    for sa, sb in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values()):
        torch.testing.assert_close(sa["exp_avg"], sb["exp_avg"], rtol=0, atol=0)
    for ra, rb in zip(straight["history"], resumed["history"]):
        assert ra["train_loss"] == rb["train_loss"] and ra["val"]["loss"] == rb["val"]["loss"]


def test_resume_may_change_the_device_precision_workers_and_epochs(tiny, tmp_path):
    """What the weights' shapes, the data and the schedule do not depend on may change on
    resume: the run continues from its checkpoint."""
    train(small(epochs=1), [tiny], tmp_path / "r", log=lambda s: None)
    first, _ = ckpt.load(tmp_path / "r" / "last.pt")
    logs = []
    summary = train(small(epochs=2, amp=True, timing=True, data=dataclasses.replace(small().data, workers=1)),
                    [tiny], tmp_path / "r", log=logs.append)
    assert any("resuming" in line and "after epoch 1" in line for line in logs), logs
    state, cfg = ckpt.load(tmp_path / "r" / "last.pt")
    assert state["epoch"] == 2 and state["step"] == 2 * first["step"] and cfg.amp and cfg.data.workers == 1
    assert state["history"][0] == first["history"][0]  # epoch 1 was not rerun
    assert math.isfinite(summary["history"][1]["train_loss"])


def test_resume_refuses_another_model_data_or_optimiser_naming_each_key(tiny, tmp_path):
    train(small(epochs=1), [tiny], tmp_path / "r", log=lambda s: None)
    before = (tmp_path / "r" / "last.pt").read_bytes()
    other = small(epochs=2, lr=1e-4, model=dataclasses.replace(small().model, hidden=32),
                  data=dataclasses.replace(small().data, threshold=50.0))
    with pytest.raises(ConfigError) as e:
        train(other, [tiny], tmp_path / "r", log=lambda s: None)
    msg = str(e.value)
    assert len(msg.splitlines()) == 1
    assert "lr: 0.001 -> 0.0001" in msg and "model.hidden: 16 -> 32" in msg and "data.threshold: 25.0 -> 50.0" in msg
    assert "epochs" not in msg.split("(only")[0] and "amp, data.workers, device, epochs, timing" in msg
    assert (tmp_path / "r" / "last.pt").read_bytes() == before


def test_resume_changes_lists_only_what_may_not_change():
    base = TrainConfig()
    safe = dataclasses.replace(base, epochs=99, device="cuda:1", amp=True, timing=True,
                               data=dataclasses.replace(base.data, workers=8))
    assert ckpt.resume_changes(base, safe) == []
    unsafe = dataclasses.replace(base, seed=1, batch_size=8, max_steps_per_epoch=5,
                                 model=dataclasses.replace(base.model, fusion="ca"),
                                 data=dataclasses.replace(base.data, size=(64, 64),
                                                          comm=dataclasses.replace(base.data.comm, drop=0.5)))
    assert ckpt.resume_changes(base, unsafe) == [
        "batch_size: 4 -> 8", "data.comm.drop: 0.0 -> 0.5", "data.size: None -> [64, 64]",
        "max_steps_per_epoch: None -> 5", "model.fusion: 'gat' -> 'ca'", "seed: 0 -> 1"]


def test_checkpoint_holds_config_epoch_optimiser_rng_and_timings(tiny, tmp_path):
    summary = train(small(epochs=1), [tiny], tmp_path / "r", log=lambda s: None)
    state, cfg = ckpt.load(tmp_path / "r" / "best.pt")
    assert cfg == small(epochs=1)
    assert state["epoch"] == 1 and state["step"] == 3 and len(state["rng"]) == 1
    assert state["optimizer"]["state"] and state["classes"][0]["name"] == "background"
    assert state["best"]["metric"] == "val_loss" and state["best"]["epoch"] == 1
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["steps"] == 3
    h = summary["history"][0]
    assert h["compute_s"] > 0 and h["fusion_forward_s"] > 0 and h["fusion_backward_s"] > 0
    assert h["fusion_forward_s"] + h["fusion_backward_s"] < h["compute_s"]
    assert h["epoch_s"] >= h["compute_s"] + h["data_wait_s"] and h["train_samples"] == 6
    with pytest.raises(ConfigError, match="another config"):
        train(small(epochs=1, lr=1e-4), [tiny], tmp_path / "r", log=lambda s: None)


def test_eval_counts_every_valid_test_pixel_and_the_baselines(tiny, tmp_path):
    train(small(epochs=1), [tiny], tmp_path / "r", log=lambda s: None)
    res = evaluate(tmp_path / "r" / "best.pt", scenario="all")
    assert list(res["scenarios"]) == ["none", "partial", "full"]
    cfg = small()
    test = SwarmDataset(tiny, split="test", fractions=cfg.data.fractions, block=4, gap=1, split_seed=0,
                        modalities=("depth", "segmentation"))
    trainset = SwarmDataset(tiny, split="train", fractions=cfg.data.fractions, block=4, gap=1, split_seed=0,
                            modalities=("depth",))
    g = np.concatenate([test[i].depth[test[i].depth_valid].numpy() for i in range(len(test))]).astype(np.float64)
    c = np.mean(np.concatenate([trainset[i].depth[trainset[i].depth_valid].numpy() for i in range(len(trainset))],
                               dtype=np.float64))
    for sc in ("none", "partial", "full"):
        assert res["scenarios"][sc]["valid_pixels"] == g.size
        assert res["scenarios"][sc]["samples"] == len(test)
        base = res["baseline"]
        assert base["mean_depth"] == pytest.approx(c, rel=1e-9)
        assert base["abs_rel"] == pytest.approx(np.mean(np.abs(c - g) / g), rel=1e-6)  # c as float32
        assert base["rmse"] == pytest.approx(np.sqrt(np.mean((c - g) ** 2)), rel=1e-6)
    # corrupted inputs reach the model: its predictions change
    assert res["scenarios"]["full"]["abs_rel"] != res["scenarios"]["none"]["abs_rel"]


def test_table1_runs_every_cell_and_writes_md_and_csv(tiny, tmp_path):
    import csv

    rows = reproduce_table1(tmp_path / "t", [tiny], base=small(epochs=1), thresholds=(12.0, None), log=lambda s: None)
    assert [(r["model"], r["threshold"]) for r in rows] == [("GAT", "12"), ("CA", "12"), ("GAT", "all"), ("CA", "all")]
    with open(tmp_path / "t" / "table1.csv") as f:
        read = list(csv.DictReader(f))
    assert [float(r["abs_rel"]) for r in read] == pytest.approx([r["abs_rel"] for r in rows])
    md = (tmp_path / "t" / "table1.md").read_text().splitlines()
    assert len(md) == 2 + 4 and md[2].startswith("| GAT | 12 | none |")
    for name in ("gat-t12", "ca-t12", "gat-tall", "ca-tall"):
        assert (tmp_path / "t" / "runs" / name / "best.pt").exists()


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2 if argv[0] != "--" else None
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("argv, expect", [
    (["train", "--data", "NOPE", "--out", "o"], "NOPE"),
    (["train", "--data", "D", "--out", "o", "--fusion", "transformer"], "unknown fusion 'transformer'"),
    (["train", "--data", "D", "--out", "o", "--threshold", "-3"], "threshold"),
    (["train", "--data", "D", "--out", "o", "--size", "40x40"], "multiples of 32"),
    (["eval", "--checkpoint", "missing.pt"], "no such checkpoint"),
    (["reproduce", "table1", "--out", "o"], "swarmgen reproduce table1 DIR --out OUT"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tiny, tmp_path, capsys, argv, expect):
    argv = [str(tiny) if a == "D" else str(tmp_path / a) if a in ("o", "missing.pt") else a for a in argv]
    with pytest.raises(SystemExit) as e:
        code = main(argv)
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err, err
    assert not (tmp_path / "o").exists()


def test_cli_train_then_eval(tiny, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--data", str(tiny), "--out", str(run), "--epochs", "1", "--batch-size", "2",
                 "--max-steps-per-epoch", "2", "--max-val-batches", "1", "--fusion", "ca", "--threshold", "inf",
                 "--block", "4", "--gap", "1"]) == 0
    assert "trained 1 epochs (2 steps)" in capsys.readouterr().out
    assert main(["eval", str(run / "best.pt"), "--scenario", "partial", "--out", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "| partial | model |" in out and "| any | baseline |" in out
    saved = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert list(saved["scenarios"]) == ["partial"] and saved["epoch"] == 1


def test_torchrun_two_cpu_processes_ddp(tiny, tmp_path):
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "swarmgen.cli.main", "train", "--data", str(tiny), "--out", str(out), "--epochs", "1",
           "--batch-size", "2", "--max-val-batches", "1", "--block", "4", "--gap", "1"]
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    state, _ = ckpt.load(out / "last.pt")
    n_train = len(SwarmDataset(tiny, split="train", block=4, gap=1, modalities=("depth",)))
    per_rank = math.ceil(n_train / 2)                       # DistributedSampler pads to equal shares
    assert len(state["rng"]) == 2
    assert not torch.equal(state["rng"][0]["torch"], state["rng"][1]["torch"])  # a dropout stream per process
    assert state["history"][0]["train_samples"] == 2 * per_rank
    assert state["step"] == math.ceil(per_rank / 2)         # steps per process, batch 2
    assert p.stdout.count("epoch 1/1") == 1                 # only rank 0 logs and writes


def test_mixed_precision_on_the_cpu_trains(tiny, tmp_path):
    summary = train(small(epochs=1, amp=True, max_steps_per_epoch=2), [tiny], tmp_path / "amp", log=lambda s: None)
    h = summary["history"][0]
    assert math.isfinite(h["train_loss"]) and math.isfinite(h["val"]["loss"]) and h["step"] == 2


@pytest.mark.gpu
@requires(torch.cuda.is_available(), "a CUDA device", "runs on a GPU machine")
@pytest.mark.parametrize("amp", [False, True])
def test_cuda_training_with_and_without_amp(tiny, tmp_path, amp):
    summary = train(small(epochs=1, device="cuda", amp=amp, max_steps_per_epoch=2), [tiny], tmp_path / "cuda",
                    log=lambda s: None)
    assert math.isfinite(summary["history"][0]["train_loss"])
    res = evaluate(tmp_path / "cuda" / "best.pt", scenario="none", device="cuda")
    assert res["scenarios"]["none"]["samples"] > 0


def test_quick_table1_end_to_end_in_a_fresh_process(tmp_path):
    """Renders its tiny dataset and trains all six cells in one process, writing the
    table (a render before importing PyG segfaulted until swarmgen.render.gl preloaded
    triton's LLVM; tests/test_import_order.py)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "swarmgen.cli.main", "reproduce", "table1", "--quick", "--epochs", "1",
           "--out", str(tmp_path / "t")]
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    md = (tmp_path / "t" / "table1.md").read_text().splitlines()
    assert [line.split("|")[1:3] for line in md[2:]] == [[" GAT ", " 12 "], [" CA ", " 12 "], [" GAT ", " 25 "],
                                                         [" CA ", " 25 "], [" GAT ", " 50 "], [" CA ", " 50 "]]
    assert (tmp_path / "t" / "data" / "manifest.json").exists() and "table1.md" in p.stdout + p.stderr


class _Arbitrary:  # an object a checkpoint must never need to unpickle
    pass


def test_checkpoints_load_without_unpickling_objects(tmp_path):
    bad = tmp_path / "bad.pt"
    torch.save({"config": {}, "model": {}, "epoch": 1, "extra": _Arbitrary()}, bad)
    with pytest.raises(ConfigError, match="not a readable checkpoint"):
        ckpt.load(bad)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="not a readable checkpoint"):
        ckpt.load(tmp_path / "junk.pt")
