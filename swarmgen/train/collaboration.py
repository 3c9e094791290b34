"""``swarmgen reproduce collaboration``: when does exchanging messages help a drone, and
does the help come from geometry?

The study (:func:`reproduce_collaboration`) trains every ``model x seed`` as an ordinary
run (``swarmgen.train.robustness.train_and_evaluate``: resumable, finished evaluations
reused) and evaluates it on an unseen scene:

- models (:data:`MODELS`): ``none`` (no communication: the lower bound), ``gat`` and
  ``ca`` (one pooled vector per drone), ``sweep`` (feature maps aligned by the
  communicated poses over depth planes), ``late`` (neighbours' predicted depth and
  classes forward-splatted into the receiver's view), ``early_oracle`` (neighbours' RGB
  reprojected with the *true* depth: an oracle, the upper bound, labelled so in every
  table);
- protocol: scene-held-out (``data.split_by: runs``: train and validate on frame blocks
  of the first runs of the campaign, test on the last, unseen run), seeds 0, 1, 2;
  trained with the run's corruption types plus ``blackout`` (a lost image or a lens
  cover), so a model can learn what to do when its own camera fails;
- conditions (:data:`CONDITIONS`): ``clean`` (evaluation scenario ``none``), ``blind``
  (scenario ``blind``: max(1, round(N/8)) drones of each frame see a black image), and on
  clean images, one axis at a time: pose noise 0 / 0.1 / 0.5 / 1 / 2 (m and degrees),
  ``shuffle`` 1 (each neighbour's sent pose replaced by another drone's of the same
  frame), message loss 0 / 0.5 / 1, latency 0 / 1 / 3 frames;
- metrics: every top-level metric of ``evaluate_loader`` (pooled and per image) and
  ``result["split"]``: depth and classes within its depth cap (``cap_m``, 200 m; sky
  never counts) over all pixels, over *co-visible* pixels (seen by >= 1 neighbour whose
  message was delivered, from the stored co-visibility) and over the rest; bytes per
  message and per frame.  Mean and standard deviation over seeds (ddof 1; one seed
  gives std 0) and each seed alone.

Outputs: ``OUT/collaboration.csv`` (:data:`FIELDS`; ``seed`` is ``mean`` for the mean /
std rows, else the seed), ``OUT/collaboration.json`` (protocol, configuration,
timings, machine, criteria), ``OUT/collaboration.md`` (the tables and the criteria,
:func:`study_markdown`, rendered from the CSV text) and ``OUT/collaboration-curves.png``.

The criteria (:func:`criteria`) are the issue's (a)-(f), each evaluated from the CSV
rows and written as a PASS / FAIL line with the numbers; a criterion whose model is not
in the study is NOT EVALUATED.  ``blind`` rows' all / covisible / rest metrics cover
every drone of the blind frames (the 1 blind drone in 8 and its 7 seeing neighbours
alike); criterion (e) reads ``corrupted_covisible``, the blind drones' co-visible
pixels alone.

Without ``data`` the study renders its campaign into ``OUT/data``
(:func:`collaboration_campaign`: 4 scenes x 8 drones x 48 frames at 96 x 96, with the
``covisibility`` truth).  ``quick=True``: 3 scenes x 4 drones x 16 frames at 32 x 32, the
first two seeds, 2 training steps, one test batch per condition: a smoke test of the
pipeline, not a result.

docs/results.md's collaboration section is generated from a study's CSV and JSON::

    python -m swarmgen.train.collaboration --write-doc OUT     # copies them into docs/, rewrites the section
    python -m swarmgen.train.collaboration --check             # exit 1 if the page differs from the files
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

from ..config import ConfigError, TrainConfig
from ..config.train import SWEEP_AXES
from ..corrupt import names as corruption_names
from ..models import fusion_names
from ..store.atomic import write_text_atomic
from .evaluate import SCENARIOS, evaluate
from .loop import build_datasets
from .robustness import (
    METRICS,
    aggregate,
    csv_text,
    fmt,
    metric,
    plot_curves,
    quick_campaign,
    study_config,
    train_and_evaluate,
)

MODELS = ("none", "gat", "ca", "sweep", "late", "early_oracle")
#: models that see what no drone could know (true depth): labelled as oracles in every table
ORACLES = ("early_oracle",)
#: the communication axes, each varied alone on clean images (``evaluate(..., sweeps=)``)
SWEEPS = {"pose_noise": (0.0, 0.1, 0.5, 1.0, 2.0), "shuffle": (0, 1), "drop": (0.0, 0.5, 1.0), "latency": (0, 1, 3)}
#: condition name -> evaluation scenario (``swarmgen.train.evaluate``)
SCENARIO_OF = {"clean": "none", "blind": "blind"}
CONDITIONS = [(c, "") for c in SCENARIO_OF] + [(axis, v) for axis, vs in SWEEPS.items() for v in vs]
SPLITS = ("all", "covisible", "rest", "corrupted_covisible")
SPLIT_METRICS = ("abs_rel", "rmse", "delta1", "miou", "pixel_acc", "valid_pixels")
METRIC_KEYS = ([k for k, _ in METRICS] + ["messages_per_frame"]
               + [f"split.{s}.{k}" for s in SPLITS for k in SPLIT_METRICS])
FIELDS = ["model", "condition", "value", "seed", "seeds"] + [f for k in METRIC_KEYS for f in (k, k + "_std")]
#: the training corruption every study run adds to the config's (the ``blind`` rows need it)
BLACKOUT = "blackout"
SUBJECT = "sweep"

BEGIN = ("<!-- generated by `python -m swarmgen.train.collaboration --write-doc STUDY` from "
         "docs/results-collaboration.csv and docs/results-collaboration.json: rerun it, do not edit this block -->")
END = "<!-- end of the generated collaboration study -->"
DOC_CSV, DOC_META = "results-collaboration.csv", "results-collaboration.json"


# --- what the study needs ----------------------------------------------------------------------
def check_parts(models: Sequence[str]) -> None:
    """ConfigError (one line) naming the first part of the study this install lacks: a
    fusion, the ``blind`` scenario, the ``shuffle`` sweep axis or the ``blackout``
    corruption.  Called before anything is rendered or trained."""
    if not models:
        raise ConfigError("reproduce collaboration: give at least one model (--models)")
    known = fusion_names()
    for m in models:
        if m not in known:
            raise ConfigError(f"reproduce collaboration: fusion {m!r} is not registered in swarmgen.models "
                              f"(registered: {', '.join(known)}); give --models from those")
    if len(set(models)) != len(models):
        raise ConfigError("reproduce collaboration: a model is named twice in --models; name each once")
    if "blind" not in SCENARIOS:
        raise ConfigError("reproduce collaboration: the evaluation scenario 'blind' is not available "
                          f"(swarmgen.train.evaluate.SCENARIOS: {', '.join(SCENARIOS)})")
    if "shuffle" not in SWEEP_AXES:
        raise ConfigError("reproduce collaboration: the sweep axis 'shuffle' is not available "
                          f"(swarmgen.config.train.SWEEP_AXES: {', '.join(SWEEP_AXES)})")
    if BLACKOUT not in corruption_names():
        raise ConfigError(f"reproduce collaboration: the corruption {BLACKOUT!r} is not registered "
                          f"(swarmgen.corrupt.names(): {', '.join(corruption_names())})")


def collaboration_campaign(out: Path, log: Callable[[str], None] = print, quick: bool = False) -> Path:
    """Render (or resume) the study's campaign into ``out``, with the ``covisibility`` truth:
    4 scenes x 8 drones x 48 frames at 96 x 96 (``quick``: 3 scenes x 4 drones x 16 frames
    at 32 x 32)."""
    if quick:
        return quick_campaign(out, log, frames=16, drones=4, size=32, scenes=3, modalities=("covisibility",),
                              name="collaboration")
    return quick_campaign(out, log, frames=48, drones=8, size=96, scenes=4, modalities=("covisibility",),
                          name="collaboration")


def collaboration_config(base: TrainConfig, quick: bool) -> TrainConfig:
    """The robustness study's protocol (``study_config``: scene-held-out, short blocks)
    with ``blackout`` among the training corruptions."""
    cfg = study_config(base, quick)
    types = tuple(cfg.data.corruption_types)
    if BLACKOUT not in types:
        cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, corruption_types=types + (BLACKOUT,)))
    return cfg


def _input_size(cfg: TrainConfig, data) -> tuple[int, int]:
    """(H, W) of the network input on the test split; a one-line error if the test runs
    lack the covisibility truth (the co-visible / rest split needs it)."""
    test = build_datasets(cfg, data, splits=("test",), modalities=("depth", "covisibility"))["test"]
    return tuple(int(s) for s in test[0].depth.shape[-2:])


# --- the study ---------------------------------------------------------------------------------
def reproduce_collaboration(out: str | Path, data: Sequence[str | Path] | None = None, *,
                            base: TrainConfig | None = None, models: Sequence[str] = MODELS,
                            seeds: Sequence[int] = (0, 1, 2), quick: bool = False,
                            log: Callable[[str], None] = print) -> list[dict]:
    """Train, evaluate and aggregate every model x seed (module docstring); returns the rows
    of OUT/collaboration.csv (as read back from it)."""
    t_start = time.perf_counter()
    out = Path(out)
    models = tuple(models)
    check_parts(models)
    seeds = tuple(seeds)[:2] if quick else tuple(seeds)
    if not seeds:
        raise ConfigError("reproduce collaboration: give at least one seed (--seeds)")
    base = collaboration_config(base or TrainConfig(), quick)
    render_s = None
    if not data:                 # rendering time summed over the calls that rendered (or resumed) the campaign
        t0 = time.perf_counter()
        data = [collaboration_campaign(out / "data", log, quick)]
        stamp = out / "render-time.json"
        before = json.loads(stamp.read_text())["render_s"] if stamp.exists() else 0.0
        render_s = before + time.perf_counter() - t0
        write_text_atomic(stamp, json.dumps({"render_s": render_s}) + "\n")
    data = [Path(d) for d in data]
    size = _input_size(base, data)
    if not quick and min(size) < 96:
        log(f"note: the study runs at {size[0]}x{size[1]}; below 96x96 the disparity between neighbours "
            "spans only a few feature pixels")
    max_batches = 1 if quick else None
    spec = {"study": "collaboration", "scenarios": list(SCENARIO_OF.values()),
            "sweeps": {k: list(v) for k, v in SWEEPS.items()}, "max_batches": max_batches}

    def evaluate_run(checkpoint: Path) -> dict:
        clean = evaluate(checkpoint, data, "none", workers=base.data.workers, max_batches=max_batches,
                         with_baselines=False, sweeps=SWEEPS, sweep_scenarios=("none",), log=log)
        blind = evaluate(checkpoint, data, "blind", workers=base.data.workers, max_batches=max_batches,
                         with_baselines=False, log=log)
        clean["scenarios"]["blind"] = blind["scenarios"]["blind"]
        for name, r in [*clean["scenarios"].items(), *((f"{s['axis']}={s['value']}", s) for s in clean["sweeps"])]:
            split = r.get("split")
            if not isinstance(split, dict) or not all(s in split for s in SPLITS if s != "corrupted_covisible"):
                raise ConfigError(f"{checkpoint}: the {name} evaluation reports no co-visible / rest split "
                                  f"(result['split'] has {sorted(split) if isinstance(split, dict) else 'nothing'}); "
                                  "the test runs need the covisibility truth (render with --modalities covisibility)")
        return clean

    per_run = train_and_evaluate(out, data, base, models, seeds, evaluate_run, spec, log)
    rows = study_rows(per_run, models, seeds)
    text = csv_text(rows, FIELDS)
    rows = read_rows(text)
    protocol = next(iter(per_run.values()))["split_protocol"]
    cap = next(iter(per_run.values()))["scenarios"]["none"]["split"].get("cap_m")
    meta = {
        "protocol": protocol, "models": list(models), "oracles": [m for m in models if m in ORACLES],
        "seeds": list(seeds), "quick": quick, "cap_m": cap, "size": list(size),
        "epochs": base.epochs, "batch_size": base.batch_size, "threshold_m": base.data.threshold,
        "max_steps_per_epoch": base.max_steps_per_epoch,
        "corruption_types": list(base.data.corruption_types), "corruption_levels": list(base.data.corruption_levels),
        "steps": {f"{m}-s{s}": per_run[(m, s)]["train_steps"] for m, s in per_run},
        "train_s": {f"{m}-s{s}": round(per_run[(m, s)]["train_s"], 1) for m, s in per_run},
        "eval_s": {f"{m}-s{s}": round(per_run[(m, s)]["eval_s"], 1) for m, s in per_run},
        "render_s": None if render_s is None else round(render_s, 1),
        "machine": machine(base.device),
    }
    meta["criteria"] = criteria(rows)
    meta["wall_s"] = round(time.perf_counter() - t_start, 1)
    write_text_atomic(out / "collaboration.csv", text)
    write_text_atomic(out / "collaboration.json", json.dumps(meta, indent=1, allow_nan=True) + "\n")
    write_text_atomic(out / "collaboration.md", study_markdown(rows, meta))
    series = {label(m): [(r["condition"], r["value"], {k: (r[k], r[k + "_std"]) for k in CURVE_KEYS})
                         for r in rows if r["model"] == m and r["seed"] == "mean" and r["condition"] in SWEEPS]
              for m in models}
    plot_curves(series, out / "collaboration-curves.png", title=f"test: {protocol}", keys=CURVE_KEYS)
    for c in meta["criteria"]:
        log(f"({c['id']}) {c['status']}: {c['text']}")
    log(f"wrote {out / 'collaboration.md'}, {out / 'collaboration.csv'}, {out / 'collaboration.json'} and "
        f"{out / 'collaboration-curves.png'}")
    return rows


CURVE_KEYS = ("split.covisible.abs_rel", "split.covisible.miou", "split.rest.abs_rel")


def machine(device: str = "cpu") -> dict:
    """What ran the study: CPU model and cores, torch, the training device, the date."""
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    gpu = torch.cuda.get_device_name(0) if device.startswith("cuda") and torch.cuda.is_available() else None
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "device": gpu or "cpu", "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def _result_of(ev: dict, condition: str, value) -> dict:
    if condition in SCENARIO_OF:
        return ev["scenarios"][SCENARIO_OF[condition]]
    for r in ev["sweeps"]:
        if r["scenario"] == "none" and r["axis"] == condition and r["value"] == value:
            return r
    raise KeyError(f"no sweep row {condition}={value}")


def study_rows(per_run: dict[tuple[str, int], dict], models: Sequence[str], seeds: Sequence[int]) -> list[dict]:
    """CSV rows: per model x condition, one ``seed: mean`` row (mean and ``_std`` over
    seeds) and one row per seed (its value, std empty)."""
    rows = []
    for model in models:
        for condition, value in CONDITIONS:
            results = [(seed, _result_of(per_run[(model, seed)], condition, value)) for seed in seeds]
            row = {"model": model, "condition": condition, "value": value, "seed": "mean", "seeds": len(results)}
            for key in METRIC_KEYS:
                row[key], row[key + "_std"] = aggregate([_metric(r, key) for _, r in results])
            rows.append(row)
            for seed, r in results:
                rows.append({"model": model, "condition": condition, "value": value, "seed": seed, "seeds": 1,
                             **{key: _metric(r, key) for key in METRIC_KEYS}})
    return rows


def _metric(result: dict, key: str) -> float:
    """``metric``, NaN where the result has no such split (``corrupted_covisible`` exists
    only where some drone's own view was corrupted)."""
    try:
        return metric(result, key)
    except KeyError:
        if key.startswith("split.corrupted_covisible."):
            return float("nan")
        raise


def read_rows(text: str) -> list[dict]:
    """Rows of a collaboration CSV: numbers as floats (empty: nan), ``value`` a float or "",
    ``seed`` "mean" or an int."""
    rows = []
    for r in csv.DictReader(io.StringIO(text)):
        row = {"model": r["model"], "condition": r["condition"],
               "value": float(r["value"]) if r["value"] != "" else "",
               "seed": r["seed"] if r["seed"] == "mean" else int(r["seed"]), "seeds": int(r["seeds"])}
        for k in FIELDS[5:]:
            row[k] = float(r[k]) if r.get(k, "") != "" else float("nan")
        rows.append(row)
    return rows


def label(model: str) -> str:
    return f"{model} (oracle: true depth)" if model in ORACLES else model


# --- the criteria ------------------------------------------------------------------------------
class _Rows:
    def __init__(self, rows: list[dict]):
        self.rows = {(r["model"], r["condition"], r["value"] if r["value"] == "" else float(r["value"]),
                      r["seed"]): r for r in rows}
        self.models = list(dict.fromkeys(r["model"] for r in rows))
        self.seeds = sorted({r["seed"] for r in rows if r["seed"] != "mean"})

    def get(self, model, condition, key, value="", seed="mean", std=False) -> float:
        r = self.rows.get((model, condition, value if value == "" else float(value), seed))
        if r is None:
            return float("nan")
        return float(r[key + "_std"] if std else r[key])


def _n(v: float) -> str:
    return "nan" if math.isnan(v) else f"{v:+.3f}" if v < 0 else f"{v:.3f}"


def criteria(rows: list[dict], subject: str = SUBJECT) -> list[dict]:
    """The issue's criteria (a)-(f) on the CSV rows: [{"id", "status" (PASS, FAIL or NOT
    EVALUATED), "text" (what was compared, with the numbers)}].

    AbsRel gain = none's AbsRel - the model's (positive: better); mIoU gain = the model's -
    none's.  (a) clean, co-visible pixels, every seed: AbsRel gain >= 0.02 and mIoU gain
    >= 0.03.  (b) clean, means: gain on co-visible > 0 and >= 2 x the gain on the rest,
    both metrics.  (c) the co-visible gains with shuffled poses are <= 50 % of the clean
    gains (both metrics, clean gains > 0), and with every message lost (drop 1) AbsRel and
    mIoU over all pixels within the cap are within one std (none's, over seeds) of none's
    clean ones.  (d) co-visible AbsRel: pose noise 0.5 costs >= 0.01, 0.1 costs <= 0.003,
    and it never falls as the noise grows (0, 0.1, 0.5, 1, 2).  (e) blind scenario,
    co-visible pixels: ``sweep`` or ``late`` recovers >= 0.10 mIoU and >= 0.05 AbsRel over
    none.  (f) clean, all pixels within the cap: AbsRel early_oracle <= sweep <= none and
    mIoU early_oracle >= sweep >= none."""
    t = _Rows(rows)
    have = set(t.models)
    out = []

    def add(cid: str, needs: Sequence[str], fn: Callable[[], tuple[bool, str]]):
        missing = [m for m in needs if m not in have]
        if missing:
            out.append({"id": cid, "status": "NOT EVALUATED", "text": f"needs {', '.join(missing)} in the study"})
            return
        ok, text = fn()
        out.append({"id": cid, "status": "PASS" if ok else "FAIL", "text": text})

    s = subject
    cov_a, cov_m = "split.covisible.abs_rel", "split.covisible.miou"
    rest_a, rest_m = "split.rest.abs_rel", "split.rest.miou"
    all_a, all_m = "split.all.abs_rel", "split.all.miou"
    blind_a, blind_m = "split.corrupted_covisible.abs_rel", "split.corrupted_covisible.miou"

    def gain_a(model, key, condition="clean", value="", seed="mean", base_condition=None):
        return (t.get("none", base_condition or condition, key, seed=seed)
                - t.get(model, condition, key, value, seed=seed))

    def gain_m(model, key, condition="clean", value="", seed="mean", base_condition=None):
        return (t.get(model, condition, key, value, seed=seed)
                - t.get("none", base_condition or condition, key, seed=seed))

    def a():
        ga = [gain_a(s, cov_a, seed=k) for k in t.seeds]
        gm = [gain_m(s, cov_m, seed=k) for k in t.seeds]
        ok = bool(ga) and all(g >= 0.02 for g in ga) and all(g >= 0.03 for g in gm)
        return ok, (f"{s} vs none, clean, co-visible pixels, seeds {', '.join(map(str, t.seeds))}: AbsRel gain "
                    f"{', '.join(map(_n, ga))} (need >= 0.02 each); mIoU gain {', '.join(map(_n, gm))} "
                    "(need >= 0.03 each)")

    def b():
        ca_, ra = gain_a(s, cov_a), gain_a(s, rest_a)
        cm, rm = gain_m(s, cov_m), gain_m(s, rest_m)
        ok = ca_ > 0 and cm > 0 and ca_ >= 2 * ra and cm >= 2 * rm
        return ok, (f"{s} vs none, clean: AbsRel gain co-visible {_n(ca_)} vs rest {_n(ra)}; mIoU gain co-visible "
                    f"{_n(cm)} vs rest {_n(rm)} (need co-visible > 0 and >= 2x rest, both)")

    def c():
        ca_, cm = gain_a(s, cov_a), gain_m(s, cov_m)
        sa = gain_a(s, cov_a, "shuffle", 1, base_condition="clean")
        sm = gain_m(s, cov_m, "shuffle", 1, base_condition="clean")
        shuffled_ok = ca_ > 0 and cm > 0 and sa <= 0.5 * ca_ and sm <= 0.5 * cm
        da = t.get(s, "drop", all_a, 1.0) - t.get("none", "clean", all_a)
        dm = t.get(s, "drop", all_m, 1.0) - t.get("none", "clean", all_m)
        sd_a, sd_m = t.get("none", "clean", all_a, std=True), t.get("none", "clean", all_m, std=True)
        drop_ok = abs(da) <= sd_a and abs(dm) <= sd_m
        kept = [_pct(sa, ca_), _pct(sm, cm)]
        return shuffled_ok and drop_ok, (
            f"{s}, co-visible gain over none clean {_n(ca_)} AbsRel / {_n(cm)} mIoU, shuffled poses {_n(sa)} / "
            f"{_n(sm)} (keeps {kept[0]} / {kept[1]}; need <= 50 %); drop 1 minus none clean, all pixels: AbsRel "
            f"{_n(da)} (none's std {_n(sd_a)}), mIoU {_n(dm)} (std {_n(sd_m)}) (need |diff| <= std)")

    def d():
        noise = SWEEPS["pose_noise"]
        err = [t.get(s, "pose_noise", cov_a, v) for v in noise]
        c01, c05 = err[noise.index(0.1)] - err[0], err[noise.index(0.5)] - err[0]
        grows = all(b_ >= a_ for a_, b_ in zip(err, err[1:]))
        ok = c05 >= 0.01 and c01 <= 0.003 and grows
        return ok, (f"{s}, co-visible AbsRel at pose noise {', '.join(f'{v:g}' for v in noise)}: "
                    f"{', '.join(map(_n, err))}; cost at 0.5 {_n(c05)} (need >= 0.01), at 0.1 {_n(c01)} "
                    f"(need <= 0.003), {'never falls' if grows else 'falls somewhere'} as noise grows")

    def e():
        parts, ok = [], False
        for m in ("sweep", "late"):
            if m not in have:
                continue
            ra, rm = gain_a(m, blind_a, "blind"), gain_m(m, blind_m, "blind")
            ok = ok or (ra >= 0.05 and rm >= 0.10)
            parts.append(f"{m} recovers {_n(rm)} mIoU and {_n(ra)} AbsRel")
        return ok, (f"blind scenario, the blind drones' co-visible pixels, over none: {'; '.join(parts)} "
                    "(need >= 0.10 mIoU and "
                    ">= 0.05 AbsRel for one of them)")

    def f():
        ea, sa, na = (t.get(m, "clean", all_a) for m in ("early_oracle", s, "none"))
        em, sm, nm = (t.get(m, "clean", all_m) for m in ("early_oracle", s, "none"))
        ok = ea <= sa <= na and em >= sm >= nm
        return ok, (f"clean, all pixels within the cap: AbsRel early_oracle {_n(ea)}, {s} {_n(sa)}, none {_n(na)} "
                    f"(need rising); mIoU {_n(em)}, {_n(sm)}, {_n(nm)} (need falling)")

    add("a", (s, "none"), a)
    add("b", (s, "none"), b)
    add("c", (s, "none"), c)
    add("d", (s,), d)
    if "sweep" in have or "late" in have:
        add("e", ("none",), e)
    else:
        out.append({"id": "e", "status": "NOT EVALUATED", "text": "needs sweep or late in the study"})
    add("f", ("early_oracle", s, "none"), f)
    return out


def _pct(part: float, whole: float) -> str:
    if whole <= 0 or math.isnan(part) or math.isnan(whole):
        return "n/a"
    return f"{100 * part / whole:.0f} %"


# --- the page ------------------------------------------------------------------------------------
def _cell(r: dict | None, key: str, std: bool = True) -> str:
    if r is None:
        return "-"
    v = r[key]
    if key.startswith("bytes"):
        return "-" if math.isnan(v) else f"{v:,.0f}"
    if not std or r["seeds"] < 2:
        return fmt(v)
    return f"{fmt(v)} ± {fmt(r[key + '_std'])}"


def _share(r: dict) -> str:
    n, m = r["split.all.valid_pixels"], r["split.covisible.valid_pixels"]
    return "-" if not n or math.isnan(n) or math.isnan(m) else f"{100 * m / n:.0f} %"


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def study_markdown(rows: list[dict], meta: dict) -> str:
    """The study's page (tables and criteria) from the CSV rows and the JSON meta."""
    cap = meta.get("cap_m")
    capt = f"≤ {cap:g} m" if isinstance(cap, (int, float)) else "within the cap"
    seeds = meta["seeds"]
    h, w = meta["size"]
    lines = [f"Test split: {meta['protocol']}. {'Mean ± std over seeds' if len(seeds) > 1 else 'Seed'} "
             f"{', '.join(map(str, seeds))}; {meta['epochs']} epoch{'s' if meta['epochs'] != 1 else ''}"
             + (f" of at most {meta['max_steps_per_epoch']} steps" if meta.get("max_steps_per_epoch") else "")
             + f", batch {meta['batch_size']}, {h} × {w} input, graph radius "
             f"{'complete' if meta['threshold_m'] is None else format(meta['threshold_m'], 'g') + ' m'}; trained with "
             f"{', '.join(meta['corruption_types'])} at intensities {', '.join(map(str, meta['corruption_levels']))}. "
             f"Depth metrics pooled over pixels with true depth {capt} (sky excluded); *co-visible*: pixels of a "
             "drone seen by at least one neighbour whose message was delivered; *rest*: the other pixels. "
             "`early_oracle` is an oracle (it reprojects neighbours' images with the true depth)."
             + (" **Quick run: a smoke test of the pipeline, not a result.**" if meta.get("quick") else ""), ""]
    lines += ["Criteria (evaluated from the rows below):", ""]
    for c in criteria(rows):
        lines.append(f"- ({c['id']}) **{c['status']}**: {c['text']}")
    lines.append("")
    mean = {(r["model"], r["condition"], r["value"]): r for r in rows if r["seed"] == "mean"}
    models = list(dict.fromkeys(r["model"] for r in rows))
    head = ["model", "condition", f"AbsRel {capt}", "AbsRel co-visible", "AbsRel rest", "mIoU",
            "mIoU co-visible", "mIoU rest", "co-visible share", "bytes/message", "bytes/frame"]
    lines += ["Clean images, and one blind drone in 8 (its image black):", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in models:
        for cond in SCENARIO_OF:
            r = mean.get((m, cond, ""))
            if r is None:
                continue
            lines.append("| " + " | ".join([label(m), cond] + [_cell(r, k) for k in (
                "split.all.abs_rel", "split.covisible.abs_rel", "split.rest.abs_rel", "split.all.miou",
                "split.covisible.miou", "split.rest.miou")] + [_share(r), _cell(r, "bytes_per_message", False),
                                                               _cell(r, "bytes_per_frame", False)]) + " |")
    head = ["model", "axis", "value", f"AbsRel co-visible ({capt})", "AbsRel rest", "mIoU co-visible", "mIoU rest",
            "bytes/frame"]
    lines += ["", "Communication conditions, clean images, one axis at a time (pose noise in m and degrees; "
              "shuffle 1: every neighbour's sent pose is another drone's; drop: message-loss probability; "
              "latency in frames):", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in models:
        for axis, vs in SWEEPS.items():
            for v in vs:
                r = mean.get((m, axis, float(v)))
                if r is None:
                    continue
                lines.append("| " + " | ".join([label(m), axis, f"{v:g}"] + [_cell(r, k) for k in (
                    "split.covisible.abs_rel", "split.rest.abs_rel", "split.covisible.miou", "split.rest.miou")]
                    + [_cell(r, "bytes_per_frame", False)]) + " |")
    t = meta.get("train_s", {})
    e = meta.get("eval_s", {})
    lines += ["", f"Compute: training {_duration(sum(t.values()))} and evaluation {_duration(sum(e.values()))} "
              f"summed over the {len(t)} runs"
              + (f", rendering {_duration(meta['render_s'])}" if meta.get("render_s") else "")
              + f"; this invocation's wall time {_duration(meta['wall_s'])}; machine: {meta['machine']['cores']} CPU "
              f"cores ({meta['machine']['cpu']}), device {meta['machine']['device']}, torch {meta['machine']['torch']}, "
              f"{meta['machine']['date']}."]
    return "\n".join(lines) + "\n"


def doc_block(docs: Path) -> str:
    """The generated block of docs/results.md, from ``docs/results-collaboration.csv`` and
    ``.json`` (or the line saying the study has not been recorded there)."""
    csv_path, meta_path = docs / DOC_CSV, docs / DOC_META
    if not csv_path.exists():
        body = (f"No study is recorded here yet ({DOC_CSV} is absent). Run `swarmgen reproduce collaboration "
                "--out STUDY`, then `python -m swarmgen.train.collaboration --write-doc STUDY`.\n")
    else:
        body = study_markdown(read_rows(csv_path.read_text()), json.loads(meta_path.read_text()))
    return f"{BEGIN}\n\n{body}\n{END}"


def render_page(page: str, block: str) -> str:
    """``page`` with its generated block replaced by ``block`` (ValueError without markers)."""
    i, j = page.find(BEGIN), page.find(END)
    if i < 0 or j < i:
        raise ValueError(f"the page has no generated collaboration block (the lines {BEGIN!r} ... {END!r})")
    return page[:i] + block + page[j + len(END):]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarmgen.train.collaboration",
                                 description="Write or check docs/results.md's collaboration section.")
    ap.add_argument("--write-doc", type=Path, metavar="STUDY",
                    help="copy STUDY/collaboration.csv and .json into the docs directory and rewrite the section")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if the page differs from the files")
    ap.add_argument("--docs", type=Path, default=Path("docs"), help="the docs directory (default ./docs)")
    args = ap.parse_args(argv)
    page_path = args.docs / "results.md"
    if not page_path.exists():
        print(f"{page_path}: no such page; give --docs (the directory holding results.md)", file=sys.stderr)
        return 2
    if args.write_doc is not None and not args.check:
        for name in ("collaboration.csv", "collaboration.json"):
            if not (args.write_doc / name).exists():
                print(f"{args.write_doc / name}: missing; give the --out directory of a finished "
                      "`swarmgen reproduce collaboration`", file=sys.stderr)
                return 2
        for name, dest in (("collaboration.csv", DOC_CSV), ("collaboration.json", DOC_META)):
            write_text_atomic(args.docs / dest, (args.write_doc / name).read_text())
        png = args.write_doc / "collaboration-curves.png"
        if png.exists():
            (args.docs / "img").mkdir(exist_ok=True)
            (args.docs / "img" / "results-collaboration.png").write_bytes(png.read_bytes())
    page = page_path.read_text()
    try:
        new = render_page(page, doc_block(args.docs))
    except ValueError as e:
        print(f"{page_path}: {e}", file=sys.stderr)
        return 2
    if args.check:
        if new != page:
            print(f"{page_path}: its collaboration section is not the rendering of {args.docs / DOC_CSV}; run "
                  "python -m swarmgen.train.collaboration --write-doc STUDY", file=sys.stderr)
            return 1
        return 0
    if new != page:
        write_text_atomic(page_path, new)
        print(f"wrote {page_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
