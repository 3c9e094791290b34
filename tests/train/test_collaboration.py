"""``reproduce collaboration``: rows and their aggregation over seeds, the criteria (a)-(f) on
rows whose outcome is known by hand, the docs/results.md section against the committed CSV,
the parts the study needs refused by name before anything is written, and the quick study
end to end (resumed without retraining)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from swarmgen.config import ConfigError, TrainConfig
from swarmgen.train import collaboration as co
from swarmgen.train.robustness import METRICS, csv_text

ROOT = Path(__file__).resolve().parents[2]

# hand-chosen co-visible / rest / all numbers per (model, condition, value): AbsRel, mIoU
BASE = {"none": dict(cov_a=0.30, rest_a=0.25, all_a=0.27, cov_m=0.40, rest_m=0.45, all_m=0.43),
        "sweep": dict(cov_a=0.25, rest_a=0.24, all_a=0.245, cov_m=0.46, rest_m=0.46, all_m=0.46),
        "early_oracle": dict(cov_a=0.20, rest_a=0.22, all_a=0.21, cov_m=0.52, rest_m=0.50, all_m=0.51)}
SEED_JITTER = {0: 0.0, 1: 0.004, 2: -0.004}


def _result(v: dict, bytes_per_message: float) -> dict:
    split = {s: {"abs_rel": v[f"{p}_a"], "rmse": 10 * v[f"{p}_a"], "delta1": 1 - v[f"{p}_a"], "miou": v[f"{p}_m"],
                 "pixel_acc": 0.8, "valid_pixels": n}
             for s, p, n in (("all", "all", 1000), ("covisible", "cov", 600), ("rest", "rest", 400))}
    r = {"abs_rel": v["all_a"], "per_image": {"abs_rel": v["all_a"], "rmse": 9.0}, "rmse": 11.0, "delta1": 0.7,
         "log10": 0.1, "miou": v["all_m"], "pixel_acc": 0.8, "bytes_per_message": bytes_per_message,
         "messages_per_frame": 44.0, "bytes_per_frame": 44.0 * bytes_per_message, "split": split}
    r["split"]["cap_m"] = 200.0
    if "blind_a" in v:  # the blind drones' co-visible pixels (only where a drone is blind)
        r["split"]["corrupted_covisible"] = {"abs_rel": v["blind_a"], "rmse": 10 * v["blind_a"],
                                             "delta1": 1 - v["blind_a"], "miou": v["blind_m"], "pixel_acc": 0.7,
                                             "valid_pixels": 75}
    return r


def _condition(model: str, condition: str, value, seed: int) -> dict:
    v = dict(BASE[model])
    for k in v:
        v[k] += SEED_JITTER[seed] * (1 if k.endswith("_a") else -1)
    if model == "sweep":
        if condition == "shuffle" and value == 1:
            v.update(cov_a=0.29, cov_m=0.41)
        if condition == "drop" and value == 1.0:
            v.update(all_a=BASE["none"]["all_a"] + 0.001, all_m=BASE["none"]["all_m"] - 0.001)
        if condition == "pose_noise":
            v["cov_a"] = {0.0: 0.25, 0.1: 0.252, 0.5: 0.265, 1.0: 0.28, 2.0: 0.30}[value]
        if condition == "blind":
            v.update(cov_a=0.26, cov_m=0.45, blind_a=0.33, blind_m=0.32)
    if model == "none" and condition == "blind":
        v.update(cov_a=0.31, cov_m=0.39, blind_a=0.40, blind_m=0.20)
    if model == "early_oracle" and condition == "blind":
        v.update(blind_a=0.25, blind_m=0.45)
    return _result(v, 0.0 if model == "none" else 4636.0)


def _eval(model: str, seed: int) -> dict:
    return {"split_protocol": "scene-held-out: test on 1 unseen run(s) (s3)",
            "scenarios": {"none": _condition(model, "clean", "", seed), "blind": _condition(model, "blind", "", seed)},
            "sweeps": [{"scenario": "none", "axis": axis, "value": value, **_condition(model, axis, value, seed)}
                       for axis, values in co.SWEEPS.items() for value in values]}


def _rows(models=("none", "sweep", "early_oracle"), seeds=(0, 1, 2)) -> list[dict]:
    per_run = {(m, s): _eval(m, s) for m in models for s in seeds}
    return co.read_rows(csv_text(co.study_rows(per_run, models, seeds), co.FIELDS))


def test_rows_hold_the_mean_and_std_over_seeds_and_every_seed():
    rows = _rows()
    assert len(rows) == 3 * len(co.CONDITIONS) * 4
    mean = next(r for r in rows if r["model"] == "sweep" and r["condition"] == "clean" and r["seed"] == "mean")
    per_seed = [0.25 + SEED_JITTER[s] for s in (0, 1, 2)]
    assert mean["split.covisible.abs_rel"] == pytest.approx(np.mean(per_seed))
    assert mean["split.covisible.abs_rel_std"] == pytest.approx(np.std(per_seed, ddof=1))
    one = next(r for r in rows if r["model"] == "sweep" and r["condition"] == "clean" and r["seed"] == 1)
    assert one["split.covisible.abs_rel"] == pytest.approx(0.254) and math.isnan(one["split.covisible.abs_rel_std"])
    assert {k for k, _ in METRICS} <= set(co.METRIC_KEYS)
    shuffled = next(r for r in rows if r["model"] == "sweep" and r["condition"] == "shuffle" and r["value"] == 1.0
                    and r["seed"] == "mean")
    assert shuffled["split.covisible.abs_rel"] == pytest.approx(0.29)


def test_criteria_pass_on_rows_built_to_pass():
    got = {c["id"]: c for c in co.criteria(_rows())}
    assert list(got) == ["a", "b", "c", "d", "e", "f"]
    assert all(c["status"] == "PASS" for c in got.values()), got
    # the numbers behind them, computed here by hand: gains 0.050 AbsRel / 0.060 mIoU on seed 0
    assert "0.050" in got["a"]["text"] and "0.060" in got["a"]["text"]
    assert "20 %" in got["c"]["text"]                       # shuffled keeps 0.010 of 0.050
    assert "0.015" in got["d"]["text"] and "0.002" in got["d"]["text"]   # costs at 0.5 and 0.1
    assert "0.120 mIoU and 0.070 AbsRel" in got["e"]["text"]


def test_criteria_fail_and_say_so():
    rows = _rows()
    for r in rows:
        if r["model"] == "sweep" and r["condition"] == "pose_noise" and r["value"] == 0.1:
            r["split.covisible.abs_rel"] += 0.004                  # 0.1 m now costs 0.006 > 0.003
        if r["model"] == "sweep" and r["condition"] == "clean" and r["seed"] == 2:
            r["split.covisible.abs_rel"] = 0.29                    # seed 2 gains only 0.006 (< 0.02)
        if r["model"] == "sweep" and r["condition"] == "drop" and r["value"] == 1.0:
            r["split.all.abs_rel"] = 0.20                          # far beyond none's std
    got = {c["id"]: c for c in co.criteria(rows)}
    assert got["a"]["status"] == got["c"]["status"] == got["d"]["status"] == "FAIL"
    assert got["b"]["status"] == got["e"]["status"] == got["f"]["status"] == "PASS"
    assert "0.006" in got["a"]["text"]
    missing = {c["id"]: c for c in co.criteria(_rows(models=("none", "sweep")))}
    assert missing["f"]["status"] == "NOT EVALUATED" and "early_oracle" in missing["f"]["text"]
    assert {c["status"] for c in co.criteria(_rows(models=("none", "early_oracle")))} == {"NOT EVALUATED"}


def _meta(rows, seeds=(0, 1, 2)) -> dict:
    return {"protocol": "scene-held-out: test on 1 unseen run(s) (s3)", "models": ["none", "sweep", "early_oracle"],
            "seeds": list(seeds), "quick": False, "cap_m": 200.0, "size": [96, 96], "epochs": 3, "batch_size": 4,
            "threshold_m": 25.0, "max_steps_per_epoch": None, "corruption_types": ["mb", "mb+sn", "blackout"],
            "corruption_levels": [1, 3, 5], "train_s": {"none-s0": 120.0}, "eval_s": {"none-s0": 60.0},
            "render_s": 300.0, "wall_s": 480.0, "criteria": co.criteria(rows),
            "machine": {"cpu": "x", "cores": 2, "torch": "2", "device": "cpu", "date": "2026-01-01 00:00 UTC"}}


def test_results_page_section_is_the_committed_csv():
    """docs/results.md's collaboration block is exactly what the committed CSV and JSON render to."""
    docs = ROOT / "docs"
    page = (docs / "results.md").read_text()
    assert co.render_page(page, co.doc_block(docs)) == page, \
        "docs/results.md is not generated from docs/results-collaboration.csv: run python -m " \
        "swarmgen.train.collaboration --write-doc STUDY"
    assert co.main(["--check", "--docs", str(docs)]) == 0
    if (docs / co.DOC_CSV).exists():              # a recorded study: its criteria lines are in the page
        rows = co.read_rows((docs / co.DOC_CSV).read_text())
        for c in co.criteria(rows):
            assert f"({c['id']}) **{c['status']}**: {c['text']}" in page


def test_write_doc_and_check_catch_an_edit(tmp_path):
    docs = tmp_path / "docs"
    docs.mkdir()
    shutil.copy(ROOT / "docs" / "results.md", docs / "results.md")
    for name in (co.DOC_CSV, co.DOC_META):
        (docs / name).unlink(missing_ok=True)
    page = (docs / "results.md").read_text()
    start, end = page.index(co.BEGIN), page.index(co.END) + len(co.END)
    (docs / "results.md").write_text(page[:start] + co.doc_block(docs) + page[end:])   # the empty block
    study = tmp_path / "study"
    study.mkdir()
    rows = _rows()
    (study / "collaboration.csv").write_text(csv_text(rows, co.FIELDS))
    (study / "collaboration.json").write_text(json.dumps(_meta(rows)))
    assert co.main(["--check", "--docs", str(docs)]) == 0
    assert co.main(["--write-doc", str(study), "--docs", str(docs)]) == 0
    page = (docs / "results.md").read_text()
    assert "(a) **PASS**" in page and "early_oracle (oracle: true depth)" in page and "≤ 200 m" in page
    assert page.count(co.BEGIN) == 1 and page.count(co.END) == 1
    assert co.main(["--check", "--docs", str(docs)]) == 0
    edited = co.read_rows((docs / co.DOC_CSV).read_text())
    edited[0]["split.all.abs_rel"] += 0.01                             # a number changed, the page not regenerated
    (docs / co.DOC_CSV).write_text(csv_text(edited, co.FIELDS))
    assert co.main(["--check", "--docs", str(docs)]) == 1
    assert co.main(["--write-doc", str(tmp_path / "nothing"), "--docs", str(docs)]) == 2


def test_missing_parts_are_refused_by_name_before_anything_is_written(tmp_path, monkeypatch):
    out = tmp_path / "study"
    with pytest.raises(ConfigError, match="fusion 'no_such' is not registered"):
        co.reproduce_collaboration(out, base=TrainConfig(), models=("none", "no_such"), log=lambda _: None)
    monkeypatch.setattr(co, "SCENARIOS", ("none", "partial", "full"))
    with pytest.raises(ConfigError, match="scenario 'blind' is not available"):
        co.reproduce_collaboration(out, base=TrainConfig(), models=("none",), log=lambda _: None)
    monkeypatch.setattr(co, "SCENARIOS", ("none", "partial", "full", "blind"))
    monkeypatch.setattr(co, "SWEEP_AXES", {"pose_noise": "", "drop": "", "latency": ""})
    with pytest.raises(ConfigError, match="sweep axis 'shuffle' is not available"):
        co.reproduce_collaboration(out, base=TrainConfig(), models=("none",), log=lambda _: None)
    monkeypatch.setattr(co, "SWEEP_AXES", {"shuffle": ""})
    monkeypatch.setattr(co, "corruption_names", lambda: ["mb", "mb+sn"])
    with pytest.raises(ConfigError, match="corruption 'blackout' is not registered"):
        co.reproduce_collaboration(out, base=TrainConfig(), models=("none",), log=lambda _: None)
    assert not out.exists()                                          # nothing rendered, nothing half-written


def test_cli_refuses_an_unknown_model_in_one_line(tmp_path, capsys):
    from swarmgen.cli.main import main

    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(["reproduce", "collaboration", "--out", str(tmp_path / "s"), "--models", "bogus"]))
    assert e.value.code == 2
    assert "bogus" in capsys.readouterr().err and not (tmp_path / "s").exists()


@pytest.mark.slow
def test_quick_study_end_to_end_and_resumed(tmp_path):
    out = tmp_path / "quick"
    rows = co.reproduce_collaboration(out, quick=True, log=lambda _: None)
    assert {p.name for p in out.iterdir()} >= {"collaboration.csv", "collaboration.json", "collaboration.md",
                                               "collaboration-curves.png", "data", "runs", "render-time.json"}
    assert len(rows) == len(co.MODELS) * len(co.CONDITIONS) * 3           # two seeds: the mean row + one each
    mean = {(r["model"], r["condition"], r["value"]): r for r in rows if r["seed"] == "mean"}
    for m in co.MODELS:
        clean = mean[(m, "clean", "")]
        assert clean["split.covisible.valid_pixels"] + clean["split.rest.valid_pixels"] == \
            clean["split.all.valid_pixels"] > 0
        assert clean["split.covisible.valid_pixels"] > 0                   # neighbours do see the same ground
        assert (clean["bytes_per_message"] == 0) == (m == "none")
        if m != "none":
            assert mean[(m, "drop", 1.0)]["bytes_per_frame"] == 0
    assert mean[("none", "blind", "")]["split.all.abs_rel"] != mean[("none", "clean", "")]["split.all.abs_rel"]
    page = (out / "collaboration.md").read_text()
    for cid in "abcdef":
        assert f"({cid}) **PASS**" in page or f"({cid}) **FAIL**" in page
    assert "smoke test" in page and "scene-held-out" in page
    kept = [p for p in out.glob("runs/*/*") if p.suffix == ".pt" or p.name == "eval.json"]
    assert len(kept) == 3 * len(co.MODELS) * 2
    stamp = {p: p.stat().st_mtime_ns for p in kept}
    co.reproduce_collaboration(out, quick=True, log=lambda _: None)       # resumed: nothing retrained or re-evaluated
    assert {p: p.stat().st_mtime_ns for p in kept} == stamp


def _extending_example() -> dict:
    """The feature-map fusion of docs/extending.md, executed (its registration left out, so
    the registry of this process is untouched)."""
    text = (ROOT / "docs" / "extending.md").read_text()
    code = text.split("# plane_mean.py\n", 1)[1].split("```", 1)[0]
    assert "from swarmgen.models import register_fusion\n" in code
    namespace = {"register_fusion": lambda name, rank: (lambda cls: cls)}
    exec(compile(code.replace("from swarmgen.models import register_fusion\n", ""), "extending.md", "exec"),
         namespace)
    return namespace


def test_the_feature_map_fusion_of_docs_extending_warps_as_computed_by_hand():
    import torch

    from swarmgen.models.context import SwarmContext

    cls = _extending_example()["PlaneMean"]
    fusion = cls(128, 128, 64, heads=8, dropout=0.1, edge_dim=10, depth=30.0)
    assert fusion.kind == "map" and fusion.stride == 8
    # a 96 x 96, 90-degree camera: f = 48 px, c = 47.5; at stride 8: f = 6, c = 5.5 (12 x 12 map)
    K = torch.tensor([[48.0, 0, 47.5], [0, 48.0, 47.5], [0, 0, 1]]).expand(2, 3, 3)
    own = torch.eye(4).repeat(2, 1, 1)
    sent = own.clone()
    sent[1, 0, 3] = 5.0           # drone 1 sent from 5 m to the right: at 30 m, 6 * 5 / 30 = 1 feature pixel
    edges = torch.tensor([[1, 0, 1], [0, 0, 1]])          # 1 -> 0, and two self-loops (never messages)
    ctx = SwarmContext(edges, torch.zeros(2, dtype=torch.long), own, sent, K, (96, 96))
    fmap = torch.randn(2, 32, 12, 12, generator=torch.Generator().manual_seed(0))
    got = fusion.gather(fmap, ctx)
    torch.testing.assert_close(got[0, :, :, 1:], fmap[1, :, :, :-1], atol=1e-4, rtol=0)
    assert got[0, :, :, 0].abs().max() == 0                  # column 0 falls outside drone 1's image
    assert got[1].abs().max() == 0                           # drone 1 hears nobody
    same = SwarmContext(edges, ctx.batch, own, own, K, (96, 96))
    torch.testing.assert_close(fusion.gather(fmap, same)[0], fmap[1], atol=1e-4, rtol=0)
    bad = sent.clone()
    bad[1, 0, 3] = float("nan")
    out = fusion.gather(fmap, SwarmContext(edges, ctx.batch, own, bad, K, (96, 96)))
    assert torch.isfinite(out).all() and out.abs().max() == 0   # a NaN pose: the neighbour is ignored
    fused = fusion.fuse_map(fmap, fmap, ctx)
    assert fused.shape == fmap.shape and fused.abs().max() == 0    # zero-initialised: starts as `none`
    assert fusion.message_bytes() == 32 * 12 * 12 * 4 + 28 == 18460
