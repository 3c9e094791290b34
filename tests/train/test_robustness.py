"""The trainer under a communication model on a small campaign: scene-held-out splits, bandwidth,
the sent views, ``eval --sweep`` (table, CSV, plot; bad values), and ``reproduce robustness``."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from swarmgen.cli.main import main
from swarmgen.config import DataConfig, ModelConfig, TrainConfig
from swarmgen.config.train import CommConfig, parse_sweep
from swarmgen.train import evaluate, train
from swarmgen.train.loop import build_datasets


@pytest.fixture(scope="module")
def camp(tmp_path_factory) -> Path:
    """A campaign of 3 scenes, 4 drones x 16 frames at 32 x 32 (no stored corruptions)."""
    from swarmgen.train.robustness import quick_campaign

    return quick_campaign(tmp_path_factory.mktemp("robust") / "camp", log=lambda _: None, frames=16, drones=4,
                          size=32, scenes=3)


def tiny_cfg(**comm) -> TrainConfig:
    return TrainConfig(epochs=1, batch_size=2, max_steps_per_epoch=2, max_val_batches=1,
                       model=ModelConfig(fusion="gat"),
                       data=DataConfig(split_by="runs", block=4, gap=1, threshold=None, comm=CommConfig(**comm)))


def runs_of(ds) -> set[str]:
    return {Path(r).name for r in ds.roots}


def test_scene_held_out_split_tests_on_the_unseen_last_run(camp):
    from swarmgen.campaign import load_runs

    names = [Path(r.path).name for r in load_runs(camp)]
    ds = build_datasets(tiny_cfg(), [camp], splits=("train", "val", "test"), modalities=("depth",))
    assert runs_of(ds["test"]) == {names[-1]} and len(ds["test"]) == 16          # the whole unseen flight
    assert runs_of(ds["train"]) == runs_of(ds["val"]) == set(names[:-1])
    train_frames = {(ds["train"].roots[s], f) for s, f in ds["train"].index}
    val_frames = {(ds["val"].roots[s], f) for s, f in ds["val"].index}
    assert train_frames and val_frames and not train_frames & val_frames
    assert ds["test"].protocol.startswith("scene-held-out") and names[-1] in ds["test"].protocol
    frames = DataConfig(block=4, gap=1, fractions=(0.5, 0.25, 0.25))
    within = build_datasets(dataclasses.replace(tiny_cfg(), data=frames), [camp], splits=("test",),
                            modalities=("depth",))["test"]
    assert within.protocol.startswith("within-scene") and runs_of(within) == set(names)


def test_trainer_end_to_end_with_a_comm_model(camp, tmp_path, monkeypatch):
    from swarmgen.models.model import SwarmNet

    seen = []
    original = SwarmNet.forward

    def spy(self, images, edge_index, edge_attr, batch, images_comm=None):
        seen.append(images_comm is not None)
        return original(self, images, edge_index, edge_attr, batch, images_comm)

    monkeypatch.setattr(SwarmNet, "forward", spy)
    cfg = tiny_cfg(xyz_std=0.5, rpy_std=2.0, latency=1, drop=0.3)
    summary = train(cfg, [camp], tmp_path / "run", log=lambda _: None)
    assert summary["epochs"] == 1 and summary["steps"] == 2 and (tmp_path / "run" / "best.pt").exists()
    assert seen and all(seen)                         # trained and validated on the views the drones sent
    val = summary["history"][0]["val"]
    assert val["bytes_per_message"] == 2 * 128 * 4 + 28   # hidden 128, two rounds, float32, + pose
    seen.clear()
    ev = evaluate(tmp_path / "run" / "best.pt", None, "none", max_batches=2, with_baselines=False,
                  sweeps={"latency": (0, 2), "drop": (0.0, 1.0)}, log=lambda _: None)
    assert ev["split_protocol"].startswith("scene-held-out")
    rows = {(r["axis"], r["value"]): r for r in ev["sweeps"]}
    for r in ev["sweeps"]:
        assert r["bytes_per_frame"] == pytest.approx(r["bytes_per_message"] * r["messages_per_frame"])
    assert rows[("drop", 1.0)]["messages_per_frame"] == 0 and rows[("drop", 1.0)]["bytes_per_frame"] == 0
    # 4 drones, complete graph: 12 directed messages a frame when none is lost (latency 0 keeps drop 0.3)
    assert rows[("latency", 0)]["messages_per_frame"] < 12
    assert True in seen and False in seen             # latency 1 and 2 feed the sent views, latency 0 does not
    assert ev["scenarios"]["none"]["abs_rel"] != rows[("drop", 1.0)]["abs_rel"]   # losing messages changes outputs
    q = evaluate(tmp_path / "run" / "best.pt", None, "none", max_batches=1, with_baselines=False,
                    compression="int8", log=lambda _: None)
    assert q["compression"] == "int8" and q["scenarios"]["none"]["bytes_per_message"] == 2 * (128 + 4) + 28


def test_eval_sweep_writes_table_csv_and_plot(camp, tmp_path, capsys):
    cfg = tiny_cfg()
    train(cfg, [camp], tmp_path / "run", log=lambda _: None)
    out = tmp_path / "sw"
    out.mkdir()
    assert main(["eval", str(tmp_path / "run" / "best.pt"), "--scenario", "none", "--max-batches", "1",
                 "--sweep", "pose_noise=0,1", "--sweep", "drop=0,0.5", "--sweep-dir", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "scene-held-out" in printed
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [(r["axis"], float(r["value"])) for r in rows] == [("pose_noise", 0), ("pose_noise", 1), ("drop", 0),
                                                               ("drop", 0.5)]
    assert "AbsRel (per image)" in (out / "sweep.md").read_text()
    assert (out / "sweep.png").stat().st_size > 1000


@pytest.mark.parametrize("value, expect", [
    ("drop=0,1.5", "not a probability"), ("latency=0,0.5", "whole number"), ("pose_noise=-1", ">= 0"),
    ("speed=1", "AXIS one of pose_noise, drop, latency"), ("drop=0,,1", "is not a number"),
    ("drop", "expected AXIS=V"), ("drop=0,0", "repeated"),
])
def test_bad_sweep_values_are_one_line_and_exit_2(tmp_path, capsys, value, expect):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(["eval", str(tmp_path / "x.pt"), "--sweep", value]))
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err, err


def test_a_sweep_axis_given_twice_is_refused(tmp_path, capsys):
    assert main(["eval", str(tmp_path / "x.pt"), "--sweep", "drop=0", "--sweep", "drop=0.5"]) == 2
    assert "given twice" in capsys.readouterr().err
    assert parse_sweep("latency=0,1,3") == ("latency", (0, 1, 3))


def test_reproduce_robustness_aggregates_seeds_and_resumes(camp, tmp_path):
    from swarmgen.train.robustness import reproduce_robustness

    base = dataclasses.replace(tiny_cfg(), data=DataConfig(block=4, gap=1))
    kw = dict(base=base, models=("gat", "none"), seeds=(0, 1), sweeps={"drop": (0.0, 0.5)}, log=lambda _: None)
    out = tmp_path / "study"
    rows = reproduce_robustness(out, [camp], **kw)
    evs = {(m, s): json.loads((out / "runs" / f"{m}-s{s}" / "eval.json").read_text())
           for m in ("gat", "none") for s in (0, 1)}
    row = next(r for r in rows if r["model"] == "gat" and r["condition"] == "corruption" and r["value"] == "full")
    vals = [evs[("gat", s)]["scenarios"]["full"]["abs_rel"] for s in (0, 1)]
    assert row["abs_rel"] == pytest.approx(np.mean(vals)) and row["abs_rel_std"] == pytest.approx(np.std(vals, ddof=1))
    none = [r for r in rows if r["model"] == "none"]
    assert all(r["bytes_per_frame"] == 0 for r in none)
    gat_drop = {r["value"]: r for r in rows if r["model"] == "gat" and r["condition"] == "drop"}
    assert gat_drop[0.5]["bytes_per_frame"] < gat_drop[0.0]["bytes_per_frame"]
    assert {"robustness.md", "robustness.csv", "robustness-curves.png"} <= {p.name for p in out.iterdir()}
    assert "scene-held-out" in (out / "robustness.md").read_text()
    kept = [p for p in out.glob("runs/*/*") if p.suffix == ".pt" or p.name == "eval.json"]
    assert len(kept) == 4 * 3
    stamp = {p: p.stat().st_mtime_ns for p in kept}
    reproduce_robustness(out, [camp], **kw)                        # resumed: nothing retrained or re-evaluated
    assert {p: p.stat().st_mtime_ns for p in kept} == stamp
