"""Robustness tables and curves, and ``swarmgen reproduce robustness``: gat vs ca vs none under
pose error, message loss and latency, trained on some scenes and tested on an unseen one.

``sweep_rows`` / ``write_sweep`` turn the rows of ``evaluate(..., sweeps=...)`` into a
markdown table, a CSV and one robustness-curve figure per metric axis
(``swarmgen eval --sweep``).

The study (:func:`reproduce_robustness`): every ``model x seed`` is an ordinary
training run under ``OUT/runs/<model>-s<seed>/`` with ``data.split_by: runs`` (train
and validate on frame blocks of the first runs of the campaign, test on the last,
unseen one), evaluated under the clean / partial / full corruption scenarios and
under the sweeps (clean images), and written to ``OUT/runs/<name>/eval.json``.
Rerunning the command continues unfinished runs and reuses finished evaluations
(resumable).  Then the mean and standard deviation over seeds (numpy ``std``,
``ddof=1``; one seed gives std 0) of every score, with bytes per frame beside it,
go to ``OUT/robustness.md``, ``OUT/robustness.csv`` and ``OUT/robustness-*.png``.

The sweeps run on clean images (corruption scenario ``none``).

Without ``data`` it renders the default study campaign (4 scenes x 8 drones x 48
frames at 64 x 64, :func:`study_campaign`) into ``OUT/data``.

``quick=True``: without ``data`` it renders a campaign of 4 scenes (scene seeds 0..3,
4 drones x 16 frames at 32 x 32) into ``OUT/data`` and trains 1 epoch of 2 steps per
run, 2 seeds, evaluating 2 test batches (minutes on a CPU; a smoke test of the
pipeline, not a result).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import time
from pathlib import Path
from typing import Callable, Sequence

from ..campaign import campaign_from_dict, run_campaign
from ..config import TrainConfig
from ..store.atomic import write_text_atomic
from .evaluate import evaluate
from .loop import train

DEFAULT_SWEEPS = {"pose_noise": (0.0, 0.1, 0.5, 1.0, 2.0), "drop": (0.0, 0.25, 0.5), "latency": (0, 1, 3)}
#: (key in an evaluate_loader result, column label); ``per_image.x`` reads the nested dict
METRICS = (("abs_rel", "AbsRel (pooled)"), ("per_image.abs_rel", "AbsRel (per image)"), ("rmse", "RMSE m (pooled)"),
           ("per_image.rmse", "RMSE m (per image)"), ("delta1", "δ<1.25 (pooled)"), ("log10", "log10 (pooled)"),
           ("miou", "mIoU"), ("pixel_acc", "pixel acc"), ("bytes_per_frame", "bytes/frame"),
           ("bytes_per_message", "bytes/message"))
LOWER_IS_BETTER = {"abs_rel", "per_image.abs_rel", "rmse", "per_image.rmse", "log10"}


def metric(result: dict, key: str) -> float:
    """The number under ``key`` in an evaluate_loader result; dots walk nested dicts
    (``per_image.abs_rel``, ``split.covisible.miou``)."""
    value = result
    for part in key.split("."):
        value = value[part]
    return float(value)


# --- one checkpoint's sweep ---------------------------------------------------------------------
def sweep_rows(result: dict) -> list[dict]:
    """Flat rows (scenario, axis, value, metric columns) of ``evaluate(..., sweeps=...)``."""
    return [{"scenario": r["scenario"], "axis": r["axis"], "value": r["value"],
             **{k: metric(r, k) for k, _ in METRICS}} for r in result["sweeps"]]


def csv_text(rows: list[dict], fields: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields))
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3f}"


def write_sweep(result: dict, out_dir: str | Path, stem: str = "sweep") -> list[Path]:
    """``stem``.md, ``stem``.csv and ``stem``.png (curves) of one checkpoint's sweep into ``out_dir``."""
    out_dir = Path(out_dir)
    rows = sweep_rows(result)
    head = ["scenario", "axis", "value"] + [label for _, label in METRICS]
    lines = [f"checkpoint {result['checkpoint']} (epoch {result['epoch']}, fusion {result['fusion']}, compression "
             f"{result['compression']}); test split: {result['split_protocol']}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['axis']} | {r['value']:g} | "
                     + " | ".join(fmt(r[k]) for k, _ in METRICS) + " |")
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.csv", out_dir / f"{stem}.png"]
    write_text_atomic(paths[0], "\n".join(lines) + "\n")
    write_text_atomic(paths[1], csv_text(rows, ["scenario", "axis", "value"] + [k for k, _ in METRICS]))
    curves = {(result["fusion"], r["scenario"]): [] for r in rows}
    for r in rows:
        curves[(result["fusion"], r["scenario"])].append(r)
    plot_curves({f"{f} ({sc})": [(r["axis"], r["value"], {k: (r[k], 0.0) for k, _ in METRICS}) for r in rs]
                 for (f, sc), rs in curves.items()}, paths[2], title=f"{Path(result['checkpoint']).parent.name}")
    return paths


def plot_curves(series: dict[str, list[tuple[str, float, dict]]], path: Path, title: str = "",
                keys: Sequence[str] = ("abs_rel", "miou")) -> Path:
    """Robustness curves: one panel per (metric, axis), one line per series.

    series: {label: [(axis, value, {metric key: (mean, std)})]}; std > 0 draws error bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = [*DEFAULT_SWEEPS, "shuffle"]
    axes = sorted({a for pts in series.values() for a, _, _ in pts},
                  key=lambda a: (order.index(a) if a in order else len(order), a))
    labels = dict(METRICS)
    fig, grid = plt.subplots(len(keys), max(len(axes), 1), figsize=(4.0 * max(len(axes), 1), 3.2 * len(keys)),
                             squeeze=False)
    units = {"pose_noise": "pose noise (m and deg)", "drop": "message loss probability", "latency": "latency (frames)",
             "shuffle": "neighbours' poses shuffled (1) or not (0)"}
    for r, key in enumerate(keys):
        for c, axis in enumerate(axes):
            ax = grid[r][c]
            for name, pts in series.items():
                sel = sorted((v, m[key]) for a, v, m in pts if a == axis)
                if not sel:
                    continue
                xs = [v for v, _ in sel]
                ys = [m for _, (m, _) in sel]
                es = [s for _, (_, s) in sel]
                ax.errorbar(xs, ys, yerr=es if any(es) else None, marker="o", capsize=3, label=name)
            ax.set_xlabel(units.get(axis, axis))
            ax.set_ylabel(labels.get(key, key) + (" ↓" if key in LOWER_IS_BETTER else " ↑"))
            ax.grid(alpha=0.3)
    grid[0][0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


# --- the study ----------------------------------------------------------------------------------
def quick_campaign(out: Path, log: Callable[[str], None] = print, frames: int = 16, drones: int = 4,
                   size: int = 32, scenes: int = 4, modalities: Sequence[str] = (), name: str = "robustness") -> Path:
    """Render (or resume) a campaign of ``scenes`` scenes (scene seeds 0..scenes-1) into ``out``;
    ``modalities``: optional truths stored beside the base ones (e.g. ``("covisibility",)``)."""
    render = {"frames_per_shard": 8, **({"modalities": list(modalities)} if modalities else {})}
    spec = campaign_from_dict({
        "name": name, "seed": 0,
        "scene": {"neighborhood": {"size": [200.0, 200.0]}},
        "base": {"frames": frames, "drones": drones, "resolution": [size, size], "amplitude": 40.0},
        "render": render,
        "vary": [{"product": {"scene_seed": list(range(scenes))}}]}, f"<{name}>")
    extra = f" (+ {', '.join(modalities)})" if modalities else ""
    log(f"rendering {scenes} scenes x {drones} drones x {frames} frames at {size}x{size}{extra} into {out}")
    run_campaign(spec, out, workers=1, progress=False)
    return out


def study_campaign(out: Path, log: Callable[[str], None] = print) -> Path:
    """The default study campaign: 4 scenes x 8 drones x 48 frames at 64 x 64 (sized for
    about an hour of training on a 2-core CPU; docs/results.md)."""
    return quick_campaign(out, log, frames=48, drones=8, size=64, scenes=4)


def study_config(base: TrainConfig, quick: bool) -> TrainConfig:
    data = dataclasses.replace(base.data, split_by="runs", test_runs=1)
    if quick:
        return dataclasses.replace(base, epochs=1, max_steps_per_epoch=2, max_val_batches=1, batch_size=2,
                                   data=dataclasses.replace(data, block=4, gap=1))
    if base.data.block == 50 and base.data.gap == 2:  # the defaults: too long for 48-frame flights
        data = dataclasses.replace(data, block=8, gap=1)
    return dataclasses.replace(base, data=data)


def aggregate(values: list[float]) -> tuple[float, float]:
    import numpy as np

    a = np.asarray([v for v in values if not math.isnan(v)], dtype=np.float64)
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def train_and_evaluate(out: Path, data: Sequence[str | Path], base: TrainConfig, models: Sequence[str],
                       seeds: Sequence[int], evaluate_run: Callable[[Path], dict], spec: dict,
                       log: Callable[[str], None] = print) -> dict[tuple[str, int], dict]:
    """Train every ``model x seed`` as an ordinary run under ``out/runs/<model>-s<seed>/``
    and evaluate its ``best.pt`` with ``evaluate_run``; returns {(model, seed): result}.

    Resumable: :func:`train` continues an unfinished run (and returns at once for a
    finished one), and ``runs/<name>/eval.json`` is reused when it was written for the
    same number of trained epochs and the same evaluation ``spec`` (a JSON-able dict
    naming what ``evaluate_run`` computes).  Each result gains ``train_s`` (the run's
    training time), ``train_steps`` and ``eval_s`` (the evaluation's wall time).  Seed-major order: a
    study cut off early has every model at the first seeds."""
    spec = json.loads(json.dumps(spec))            # tuples -> lists: compared with what eval.json holds
    per_run: dict[tuple[str, int], dict] = {}
    for seed in seeds:
        for model in models:
            cfg = dataclasses.replace(base, seed=seed, model=dataclasses.replace(base.model, fusion=model))
            name = f"{model}-s{seed}"
            run = out / "runs" / name
            log(f"--- {name}")
            summary = train(cfg, data, run, log=log)
            ev_path = run / "eval.json"
            ev = json.loads(ev_path.read_text()) if ev_path.exists() else None
            if ev is None or ev.get("trained_epochs") != summary["epochs"] or ev.get("study") != spec:
                t0 = time.perf_counter()
                ev = evaluate_run(run / "best.pt")
                ev.update(train_s=summary["total_s"], train_steps=summary["steps"], eval_s=time.perf_counter() - t0,
                          trained_epochs=summary["epochs"], study=spec)
                write_text_atomic(ev_path, json.dumps(ev, indent=1, allow_nan=True) + "\n")
            per_run[(model, seed)] = ev
    return per_run


def reproduce_robustness(out: str | Path, data: Sequence[str | Path] | None = None, *,
                         base: TrainConfig | None = None, models: Sequence[str] = ("gat", "ca", "none"),
                         seeds: Sequence[int] = (0, 1, 2), sweeps: dict | None = None, quick: bool = False,
                         log: Callable[[str], None] = print) -> list[dict]:
    """Train, evaluate and aggregate every model x seed (module docstring); returns the rows
    of OUT/robustness.csv."""
    out = Path(out)
    base = study_config(base or TrainConfig(), quick)
    sweeps = dict(DEFAULT_SWEEPS if sweeps is None else sweeps)
    if quick:
        seeds = tuple(seeds)[:2]
        if not data:
            data = [quick_campaign(out / "data", log)]
    if not data:
        data = [study_campaign(out / "data", log)]
    spec = {"scenarios": ["none", "partial", "full"], "sweeps": sweeps, "sweep_scenarios": ["none"],
            "max_batches": 2 if quick else None}

    def evaluate_run(checkpoint: Path) -> dict:
        return evaluate(checkpoint, data, "all", max_batches=spec["max_batches"], with_baselines=False,
                        sweeps=sweeps, sweep_scenarios=("none",), log=log)

    per_run = train_and_evaluate(out, data, base, models, seeds, evaluate_run, spec, log)
    rows = []
    protocol = next(iter(per_run.values()))["split_protocol"]
    conditions = [("scenario", sc, None) for sc in ("none", "partial", "full")]
    conditions += [(axis, sc, v) for axis, vs in sweeps.items() for v in vs for sc in ("none",)]
    for model in models:
        for kind, sc, value in conditions:
            results = []
            for seed in seeds:
                ev = per_run[(model, seed)]
                if kind == "scenario":
                    results.append(ev["scenarios"][sc])
                else:
                    results.append(next(r for r in ev["sweeps"] if r["scenario"] == sc and r["axis"] == kind
                                        and r["value"] == value))
            row = {"model": model, "condition": kind if kind != "scenario" else "corruption",
                   "value": sc if kind == "scenario" else value, "seeds": len(results)}
            for key, _ in METRICS:
                row[key], row[key + "_std"] = aggregate([metric(r, key) for r in results])
            rows.append(row)
    fields = ["model", "condition", "value", "seeds"] + [f for k, _ in METRICS for f in (k, k + "_std")]
    write_text_atomic(out / "robustness.csv", csv_text(rows, fields))
    write_text_atomic(out / "robustness.md", study_markdown(rows, protocol, base, seeds))
    series = {m: [(r["condition"], r["value"], {k: (r[k], r[k + "_std"]) for k, _ in METRICS})
                  for r in rows if r["model"] == m and r["condition"] != "corruption"] for m in models}
    plot_curves(series, out / "robustness-curves.png", title=f"test: {protocol}",
                keys=("abs_rel", "per_image.abs_rel", "miou"))
    log(f"wrote {out / 'robustness.md'}, {out / 'robustness.csv'} and {out / 'robustness-curves.png'}")
    return rows


def study_markdown(rows: list[dict], protocol: str, cfg: TrainConfig, seeds: Sequence[int]) -> str:
    head = ["model", "condition", "value"] + [label for _, label in METRICS if not label.startswith("bytes/m")]
    lines = [f"Test split: {protocol}. Mean ± std over seeds {', '.join(map(str, seeds))}; "
             f"{cfg.epochs} epochs, batch {cfg.batch_size}, size {cfg.data.size or 'as stored'}, threshold "
             f"{cfg.data.threshold if cfg.data.threshold is not None else 'all'} m.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["model"], r["condition"], str(r["value"]) if isinstance(r["value"], str) else f"{r['value']:g}"]
        for key, label in METRICS:
            if label.startswith("bytes/m"):
                continue
            cells.append(f"{fmt(r[key])} ± {fmt(r[key + '_std'])}" if key != "bytes_per_frame"
                         else fmt(r[key]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
