"""``swarmgen reproduce table1``: the paper's Table I, {gat, ca} x thresholds {12, 25, 50}.

Each cell is an ordinary training run under ``OUT/runs/<fusion>-t<threshold>/``
(resumable: rerunning the command continues unfinished runs and reuses finished
ones), evaluated on the test split; the table is written as ``OUT/table1.md`` and
``OUT/table1.csv`` with the paper's columns (AbsRel, SqRel, RMSE, mIoU, pixel
accuracy, time per epoch [total]) plus RMSE log, delta < 1.25 and the scenario.

``ca`` at a threshold is cross-attention masked by that distance graph (dense,
batched: its cost does not shrink with the threshold, which is the paper's point);
``threshold: null`` gives the classic all-to-all cross-attention.

``quick=True`` makes the whole pipeline run in minutes on a CPU: without ``data`` it
renders a tiny 16-drone dataset (64 frames at 64 x 64) with mb and mb+sn at 1/3/5
into ``OUT/data``, and trains 2 epochs of 4 steps per cell.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path
from typing import Callable, Sequence

from ..config import (
    CameraConfig,
    ConfigError,
    DatasetConfig,
    NeighborhoodConfig,
    PathConfig,
    RenderConfig,
    SceneConfig,
    TrainConfig,
    TrajectoryConfig,
)
from ..pipeline.corrupt import corrupt_dataset
from ..pipeline.render import render_dataset
from ..store.atomic import write_text_atomic
from .evaluate import evaluate
from .loop import train

COLUMNS = ("model", "threshold", "scenario", "abs_rel", "sq_rel", "rmse", "rmse_log", "delta1", "miou",
           "pixel_acc", "s_per_epoch", "total_s")


def quick_dataset(out: Path, log: Callable[[str], None] = print) -> Path:
    """Render (or resume) the tiny quick-mode dataset into ``out`` (the render extra,
    imported here: training on a dataset made elsewhere does not need it)."""
    cfg = DatasetConfig(seed=0, scene=SceneConfig(neighborhood=NeighborhoodConfig(size=(240.0, 240.0))),
                        trajectory=TrajectoryConfig(drones=16, frames=64, path=PathConfig(amplitude=(60.0, 60.0)),
                                                    camera=CameraConfig(width=64, height=64)),
                        render=RenderConfig(frames_per_shard=16))
    log(f"quick: rendering 16 drones x 64 frames at 64x64 into {out}")
    render_dataset(cfg, out, progress=False)
    corrupt_dataset(out, ["mb", "mb+sn"], [1, 3, 5], progress=False)
    return out


def quick_config(base: TrainConfig, epochs: int | None = None) -> TrainConfig:
    return dataclasses.replace(base, epochs=epochs or 2, max_steps_per_epoch=4, max_val_batches=2, batch_size=2,
                               data=dataclasses.replace(base.data, block=8, gap=1))


def reproduce_table1(out: str | Path, data: Sequence[str | Path] | None = None, *, base: TrainConfig | None = None,
                     models: Sequence[str] = ("gat", "ca"), thresholds: Sequence[float | None] = (12.0, 25.0, 50.0),
                     scenario: str = "none", quick: bool = False, quick_epochs: int | None = None,
                     log: Callable[[str], None] = print) -> list[dict]:
    """Train and evaluate every cell; returns the table rows (also written to OUT).
    ``quick_epochs`` replaces quick mode's 2 epochs."""
    out = Path(out)
    base = base or TrainConfig()
    if quick:
        base = quick_config(base, quick_epochs)
        if not data:
            data = [quick_dataset(out / "data", log)]
    if not data:
        raise ConfigError("reproduce table1: give the dataset directory, `swarmgen reproduce table1 DIR --out OUT` "
                          "(rendered and corrupted), or --quick")
    rows = []
    for threshold in thresholds:
        for model in models:
            cfg = dataclasses.replace(base, model=dataclasses.replace(base.model, fusion=model),
                                      data=dataclasses.replace(base.data, threshold=threshold))
            name = f"{model}-t{'all' if threshold is None else f'{threshold:g}'}"
            log(f"--- {name}")
            summary = train(cfg, data, out / "runs" / name, log=log)
            ev = evaluate(out / "runs" / name / "best.pt", data, scenario,
                          max_batches=cfg.max_val_batches if quick else None,
                          with_baselines=False, log=log)
            for sc, m in ev["scenarios"].items():
                rows.append({"model": model.upper(), "threshold": "all" if threshold is None else f"{threshold:g}",
                             "scenario": sc, **{k: m[k] for k in COLUMNS[3:10]},
                             "s_per_epoch": summary["seconds_per_epoch"], "total_s": summary["total_s"]})
    write_text_atomic(out / "table1.md", markdown(rows))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(out / "table1.csv", buf.getvalue())
    log(f"wrote {out / 'table1.md'} and {out / 'table1.csv'}")
    return rows


def markdown(rows: list[dict]) -> str:
    head = ("| Model | Thresh. | Scenario | Abs Rel ↓ | Sq Rel ↓ | RMSE ↓ | RMSE log ↓ | δ<1.25 ↑ | mIoU ↑ | "
            "Pixel Acc ↑ | Time/Epoch (s) [Total (s)] |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(f"| {r['model']} | {r['threshold']} | {r['scenario']} | {r['abs_rel']:.3f} | {r['sq_rel']:.3f} | "
                     f"{r['rmse']:.3f} | {r['rmse_log']:.3f} | {r['delta1']:.3f} | {r['miou']:.3f} | "
                     f"{r['pixel_acc']:.3f} | {r['s_per_epoch']:.2f} [{r['total_s']:.2f}] |")
    return "\n".join(lines) + "\n"

