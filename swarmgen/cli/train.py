"""``swarmgen train``, ``swarmgen eval`` (``--sweep``), ``swarmgen reproduce table1``, ``reproduce robustness``
and ``reproduce collaboration``."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from ..config import ConfigError, TrainConfig, load_yaml
from ..config.train import COMPRESSIONS, SWEEP_AXES, parse_sweep
from ..pipeline.pool import default_workers
from .args import (
    RENDER_MODULES,
    TRAIN_MODULES,
    Parser,
    finite_float,
    nonneg_float,
    positive_float,
    positive_int,
    require,
    seed_int,
)

_metres = finite_float(0.0, False, "a positive distance in metres or 'inf'")

# the names of swarmgen.models.fusion_names(), listed here so building the parser does not
# import torch (tests/cli check the two agree)
FUSION_NAMES = ("gat", "ca", "none", "gatv2", "gcn", "sage", "sweep", "late", "early_oracle")
# the models of `reproduce collaboration` (swarmgen.train.collaboration.MODELS, restated: no torch import)
COLLABORATION_MODELS = ("none", "gat", "ca", "sweep", "late", "early_oracle")


def _threshold(text: str) -> float | None:
    if text.lower() in ("inf", "all", "none"):
        return None
    return _metres(text)


def _size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(t) for t in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HxW, e.g. 224x224, got {text!r}") from None
    return h, w


def _add_data_option(p) -> None:
    # the datasets as an option: an older spelling of the DIR arguments, still accepted (docs/cli.md)
    p.add_argument("--data", dest="data_opt", type=Path, nargs="+", default=[], metavar="DIR", help=argparse.SUPPRESS)


def _data_dirs(args) -> list[Path]:
    """The dataset directories of the DIR arguments and ``--data``, in the order given."""
    return list(args.data) + list(args.data_opt)


def _add_device(p, config: bool = True) -> None:
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the config's, cpu)")
    p.add_argument("--workers", type=seed_int, default=None,
                   help="data loader worker processes (default: the CPUs this process may use"
                   + (", or a --config file's data.workers" if config else "")
                   + "; 0 loads in the training process). The samples do not depend on it")


def _workers(args) -> int:
    """``--workers``, else a ``--config`` file's own ``data.workers``, else :func:`default_workers`."""
    if args.workers is not None:
        return args.workers
    path = getattr(args, "config", None)
    if path is not None:
        import yaml

        try:
            data = (yaml.safe_load(Path(path).read_text()) or {}).get("data") or {}
        except (OSError, yaml.YAMLError, AttributeError):
            data = {}  # load_yaml has already reported what is wrong with the file
        if isinstance(data, dict) and "workers" in data:
            return load_yaml(TrainConfig, path).data.workers
    return default_workers()


def add_commands(sub) -> None:
    t = sub.add_parser("train", help="train a multi-drone depth + segmentation model (GAT, CA, ...)",
                       description="Train on the train split with corruption-robust sampling, validate on the "
                       "clean val split every epoch, keep OUT/last.pt and OUT/best.pt. Rerun to resume. "
                       "Runs under torchrun for DistributedDataParallel.")
    t.add_argument("data", type=Path, nargs="*", metavar="DIR", help="dataset or campaign directories")
    _add_data_option(t)
    t.add_argument("--out", type=Path, required=True, help="run directory (checkpoints, summary.json)")
    t.add_argument("--config", type=Path, help="training YAML (TrainConfig keys); flags override it")
    t.add_argument("--fusion", help=f"fusion module: {', '.join(FUSION_NAMES)} (default gat)")
    t.add_argument("--threshold", type=_threshold, default=argparse.SUPPRESS,
                   help="communication radius in metres, or inf (default 25)")
    t.add_argument("--epochs", type=positive_int)
    t.add_argument("--batch-size", type=positive_int)
    t.add_argument("--lr", type=positive_float)
    t.add_argument("--weight-decay", type=nonneg_float)
    t.add_argument("--depth-weight", type=nonneg_float, help="weight of the L1 depth loss (default 1)")
    t.add_argument("--seg-weight", type=nonneg_float, help="weight of the cross-entropy (default 1)")
    t.add_argument("--seed", type=seed_int)
    t.add_argument("--amp", action="store_true", default=None, help="mixed precision")
    t.add_argument("--size", type=_size, help="resize inputs to HxW (multiples of 32)")
    t.add_argument("--depth-cap", type=positive_float, help="metres beyond which depth is invalid")
    t.add_argument("--variants", choices=("stored", "on_the_fly"), help="corrupted inputs: stored sets or computed")
    t.add_argument("--block", type=positive_int, help="frames per split block (default 50; see docs/loader.md)")
    t.add_argument("--gap", type=int, help="frames dropped at each split boundary (default 2)")
    t.add_argument("--backbone-weights", type=Path, help="torchvision MobileNetV2 state dict (default: random init)")
    t.add_argument("--max-steps-per-epoch", type=positive_int, help="cap on optimiser steps per epoch")
    t.add_argument("--max-val-batches", type=positive_int, help="cap on validation batches")
    t.add_argument("--split-by", choices=("frames", "runs"),
                   help="frames: within-scene frame blocks; runs: test on the last run(s), unseen (scene-held-out)")
    t.add_argument("--compression", choices=COMPRESSIONS, help="quantisation of the sent features (default none)")
    _add_device(t)
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="evaluate a checkpoint on the test split (depth + segmentation metrics)",
                       description="AbsRel, SqRel, RMSE, RMSE log, delta<1.25 on valid pixels (metres); mIoU, "
                       "pixel accuracy and per-class IoU from a dataset-level confusion matrix; beside the "
                       "constant-depth / majority-class baselines.")
    e.add_argument("checkpoint", type=Path, nargs="?", metavar="CHECKPOINT",
                   help="a .pt file from swarmgen train (RUN/best.pt)")
    e.add_argument("data", type=Path, nargs="*", metavar="DIR", help="datasets (default: the training ones)")
    # the checkpoint as an option (then every positional argument is a DIR): an older spelling (docs/cli.md)
    e.add_argument("--checkpoint", dest="checkpoint_opt", type=Path, metavar="CHECKPOINT", help=argparse.SUPPRESS)
    _add_data_option(e)
    e.add_argument("--scenario", choices=("none", "partial", "full", "all"), default="all",
                   help="corruption scenario of the test inputs (default all)")
    e.add_argument("--max-batches", type=positive_int, help="evaluate only this many batches")
    e.add_argument("--visualize", type=seed_int, default=0, metavar="N",
                   help="write input / ground truth / prediction sheets of N test frames")
    e.add_argument("--sweep", action="append", default=[], metavar="AXIS=V,V,...",
                   help="evaluate under communication conditions, one axis at a time: "
                   + "; ".join(f"{k}: {v}" for k, v in SWEEP_AXES.items())
                   + ". Repeatable. Writes sweep.md, sweep.csv, sweep.png (into --out)")
    # the directory of the sweep files alone: an older spelling of --out, still accepted (docs/cli.md)
    e.add_argument("--sweep-dir", dest="out", type=Path, default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    e.add_argument("--compression", choices=COMPRESSIONS, help="evaluate with this message compression")
    e.add_argument("--out", type=Path, metavar="DIR",
                   help=f"results directory: {EVAL_JSON}, the --visualize sheets and the --sweep tables (default: "
                   "the results are printed, sheets and sweep tables go beside the checkpoint)")
    # --json FILE named the results file: refused with the directory form (docs/cli.md)
    e.add_argument("--json", dest="old_json", type=Path, help=argparse.SUPPRESS)
    _add_device(e, config=False)
    e.set_defaults(func=cmd_eval)

    r = sub.add_parser("reproduce", help="reproduce the paper's experiments")
    rsub = r.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT", parser_class=Parser)
    t1 = rsub.add_parser("table1", help="GAT vs CA at thresholds 12/25/50 (Table I)")
    t1.add_argument("data", type=Path, nargs="*", metavar="DIR", help="rendered + corrupted dataset(s)")
    _add_data_option(t1)
    t1.add_argument("--out", type=Path, required=True, help="output directory (runs, table1.md, table1.csv)")
    t1.add_argument("--quick", action="store_true", help="tiny dataset and few steps: end to end in minutes on a CPU")
    t1.add_argument("--config", type=Path, help="training YAML for every cell")
    t1.add_argument("--epochs", type=positive_int)
    t1.add_argument("--scenario", choices=("none", "partial", "full", "all"), default="none")
    _add_device(t1)
    t1.set_defaults(func=cmd_table1)

    rb = rsub.add_parser("robustness", help="gat / ca / none under pose noise, message loss and latency, on an "
                         "unseen scene, mean ± std over seeds, bytes per frame")
    rb.add_argument("data", type=Path, nargs="*", metavar="DIR", help="a campaign (>= 4 runs: the last is the test "
                    "scene) or dataset directories (default: render 4 scenes x 8 drones x 48 frames at 64x64 into "
                    "OUT/data)")
    _add_data_option(rb)
    rb.add_argument("--out", type=Path, required=True, help="output directory (runs, robustness.md/.csv/.png)")
    rb.add_argument("--quick", action="store_true", help="tiny 4-scene campaign, 2 seeds, few steps: minutes")
    rb.add_argument("--config", type=Path, help="training YAML for every run")
    rb.add_argument("--epochs", type=positive_int, help="epochs per run (default 3, or the --config file's; --quick: 1)")
    rb.add_argument("--batch-size", type=positive_int)
    rb.add_argument("--size", type=_size, help="resize inputs to HxW (multiples of 32)")
    rb.add_argument("--max-steps-per-epoch", type=positive_int)
    rb.add_argument("--max-val-batches", type=positive_int)
    rb.add_argument("--seeds", type=seed_int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    rb.add_argument("--models", nargs="+", choices=FUSION_NAMES, default=["gat", "ca", "none"],
                    help="fusions to compare (default gat ca none)")
    rb.add_argument("--sweep", action="append", default=[], metavar="AXIS=V,V,...",
                    help="replace the default sweeps (pose_noise=0,0.1,0.5,1,2 drop=0,0.25,0.5 latency=0,1,3)")
    _add_device(rb)
    rb.set_defaults(func=cmd_robustness)

    co = rsub.add_parser("collaboration", help="none / gat / ca / sweep / late / early_oracle on an unseen scene: "
                         "clean, one blind drone, pose noise, shuffled poses, message loss, latency; co-visible vs "
                         "other pixels; PASS/FAIL criteria",
                         description="Train every model x seed scene-held-out, evaluate each under the conditions "
                         "and write OUT/collaboration.csv, .json, .md and -curves.png (mean ± std over seeds, "
                         "co-visible / rest split, bytes per frame, criteria (a)-(f)). Rerun to resume.")
    co.add_argument("data", type=Path, nargs="*", metavar="DIR", help="a campaign rendered with --modalities "
                    "covisibility (>= 2 runs: the last is the test scene; default: render 4 scenes x 8 drones x "
                    "48 frames at 96x96 into OUT/data)")
    co.add_argument("--out", type=Path, required=True, help="output directory (runs, collaboration.csv/.json/.md)")
    co.add_argument("--quick", action="store_true", help="tiny 3-scene campaign, 2 seeds, 2 steps: a smoke test")
    co.add_argument("--config", type=Path, help="training YAML for every run")
    co.add_argument("--epochs", type=positive_int, help="epochs per run (default 3, or the --config file's; "
                    "--quick: 1)")
    co.add_argument("--batch-size", type=positive_int)
    co.add_argument("--size", type=_size, help="resize inputs to HxW (multiples of 32)")
    co.add_argument("--max-steps-per-epoch", type=positive_int)
    co.add_argument("--max-val-batches", type=positive_int)
    co.add_argument("--seeds", type=seed_int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    co.add_argument("--models", nargs="+", choices=FUSION_NAMES, default=list(COLLABORATION_MODELS),
                    help=f"fusions to compare (default {' '.join(COLLABORATION_MODELS)})")
    _add_device(co)
    co.set_defaults(func=cmd_collaboration)


def train_config(args) -> TrainConfig:
    """TrainConfig of the YAML file (if any), then the flags."""
    cfg = load_yaml(TrainConfig, args.config) if getattr(args, "config", None) else TrainConfig()
    model = {k: v for k, v in (("fusion", getattr(args, "fusion", None)),
                                ("backbone_weights", getattr(args, "backbone_weights", None))) if v is not None}
    if "backbone_weights" in model:
        model["backbone_weights"] = str(model["backbone_weights"])
    if getattr(args, "compression", None) is not None and getattr(args, "func", None) is not cmd_eval:
        model["compression"] = args.compression
    data = {k: getattr(args, k) for k in ("size", "depth_cap", "variants", "block", "gap", "split_by")
            if getattr(args, k, None) is not None}
    if hasattr(args, "workers"):
        data["workers"] = _workers(args)
    if hasattr(args, "threshold"):
        data["threshold"] = args.threshold
    top = {k: getattr(args, k) for k in ("epochs", "batch_size", "lr", "weight_decay", "depth_weight", "seg_weight",
                                         "seed", "device", "amp", "max_steps_per_epoch", "max_val_batches")
           if getattr(args, k, None) is not None}
    try:
        return dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, **model),
                                   data=dataclasses.replace(cfg.data, **data), **top)
    except ConfigError:
        raise
    except TypeError as e:  # pragma: no cover - a flag without a config field
        raise ConfigError(str(e)) from None


def _check_fusion(cfg: TrainConfig) -> None:
    if cfg.model.fusion not in FUSION_NAMES:
        raise ConfigError(f"unknown fusion {cfg.model.fusion!r}; valid: {', '.join(FUSION_NAMES)}")


def cmd_train(args) -> int:
    data = _data_dirs(args)
    if not data:
        raise ConfigError("train: give the dataset directories: swarmgen train DIR [DIR ...] --out RUN")
    cfg = train_config(args)
    _check_fusion(cfg)
    require(*TRAIN_MODULES)
    from ..train import train

    summary = train(cfg, data, args.out)
    print(f"trained {summary['epochs']} epochs ({summary['steps']} steps) in {summary['total_s']:.1f} s "
          f"({summary['seconds_per_epoch']:.1f} s/epoch; data wait {summary['data_wait_s']:.1f} s, compute "
          f"{summary['compute_s']:.1f} s); best {summary['best']}; checkpoints in {args.out}")
    return 0


EVAL_JSON = "eval.json"  # the results file in eval's --out directory


def format_eval(result: dict) -> str:
    names = [c["name"] for c in result["classes"]]
    lines = [f"checkpoint {result['checkpoint']} (epoch {result['epoch']}), test split: "
             f"{result.get('split_protocol', '?')}; depth pooled over pixels (per image: Eigen/KITTI)",
             "| scenario | predictor | AbsRel | AbsRel/img | SqRel | RMSE | RMSE/img | RMSE log | log10 | d<1.25 | "
             "d<1.25² | d<1.25³ | mIoU | pixel acc | bytes/frame | "
             + " | ".join(f"IoU {n}" for n in names) + " |",
             "|" + "---|" * (15 + len(names))]
    rows = [(sc, "model", m) for sc, m in result["scenarios"].items()]
    if result["baseline"] is not None:  # never looks at the images: the same for every scenario
        rows.append(("any", "baseline", result["baseline"]))
    for sc, who, r in rows:
        iou = " | ".join("-" if v is None else f"{v:.3f}" for v in r["iou"])
        pi = r.get("per_image", {})
        bpf = f"{r['bytes_per_frame']:.0f}" if "bytes_per_frame" in r else "-"
        lines.append(f"| {sc} | {who} | {r['abs_rel']:.3f} | {pi.get('abs_rel', float('nan')):.3f} | "
                     f"{r['sq_rel']:.3f} | {r['rmse']:.3f} | {pi.get('rmse', float('nan')):.3f} | "
                     f"{r['rmse_log']:.3f} | {r['log10']:.3f} | {r['delta1']:.3f} | {r['delta2']:.3f} | "
                     f"{r['delta3']:.3f} | {r['miou']:.3f} | {r['pixel_acc']:.3f} | {bpf} | {iou} |")
    for p in result.get("figures", []):
        lines.append(f"wrote {p}")
    return "\n".join(lines)


def sweeps_of(texts) -> dict:
    """{axis: values} of repeated ``--sweep AXIS=V,...`` options; ConfigError (one line)."""
    out = {}
    for text in texts:
        axis, values = parse_sweep(text)
        if axis in out:
            raise ConfigError(f"--sweep {axis} is given twice; give each axis once")
        out[axis] = values
    return out


def cmd_eval(args) -> int:
    sweeps = sweeps_of(args.sweep)
    checkpoint, data = args.checkpoint, _data_dirs(args)
    if args.checkpoint_opt is not None:  # --checkpoint given: the positional arguments are all datasets
        checkpoint, data = args.checkpoint_opt, ([checkpoint] if checkpoint is not None else []) + data
    if checkpoint is None:
        raise ConfigError("eval: give the checkpoint: swarmgen eval RUN/best.pt [DIR ...]")
    out = getattr(args, "out", None)
    if args.old_json is not None:
        raise ConfigError(f"eval --json {args.old_json}: the results go into a directory now: --out "
                          f"{_dir_for(args.old_json)} (writes {_dir_for(args.old_json) / EVAL_JSON})")
    if out is not None and (out.is_file() or out.suffix.lower() == ".json"):
        raise ConfigError(f"eval --out {out}: --out is a directory (it receives {EVAL_JSON}, the sheets and sweep "
                          f"tables): give --out {_dir_for(out)}")
    require(*TRAIN_MODULES, *(("matplotlib",) if args.visualize or sweeps else ()))
    from ..store.atomic import write_text_atomic
    from ..train import evaluate

    workers = args.workers if args.workers is not None else default_workers()
    result = evaluate(checkpoint, data or None, args.scenario, device=args.device, workers=workers,
                      max_batches=args.max_batches, visualize=args.visualize, vis_dir=out, sweeps=sweeps or None,
                      compression=args.compression, log=lambda _: None)
    print(format_eval(result))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if sweeps:
        from ..train.robustness import write_sweep

        for p in write_sweep(result, out or Path(checkpoint).parent):
            print(f"wrote {p}")
    if out is not None:
        write_text_atomic(out / EVAL_JSON, json.dumps(result, indent=1) + "\n")
        print(f"wrote {out / EVAL_JSON}")
    return 0


def _dir_for(path: Path) -> Path:
    """The directory to give ``--out`` instead of the results file ``path``."""
    return path.with_suffix("") if path.suffix.lower() == ".json" else path.parent / f"{path.name}-eval"


def cmd_table1(args) -> int:
    require(*TRAIN_MODULES, *(RENDER_MODULES if args.quick and not _data_dirs(args) else ()))
    from ..train import reproduce_table1
    from ..train.table import markdown

    cfg = train_config(args)
    rows = reproduce_table1(args.out, _data_dirs(args) or None, base=cfg, scenario=args.scenario, quick=args.quick,
                            quick_epochs=args.epochs)
    print(markdown(rows))
    return 0



STUDY_EPOCHS = 3  # reproduce robustness / collaboration without --epochs or --config


def cmd_robustness(args) -> int:
    sweeps = sweeps_of(args.sweep) or None
    require(*TRAIN_MODULES, "matplotlib", *(RENDER_MODULES if not _data_dirs(args) else ()))
    from ..train.robustness import reproduce_robustness

    cfg = train_config(args)
    if args.epochs is None and args.config is None:   # the study's default length (docs/results.md)
        cfg = dataclasses.replace(cfg, epochs=STUDY_EPOCHS)
    reproduce_robustness(args.out, _data_dirs(args) or None, base=cfg, models=tuple(args.models),
                         seeds=tuple(args.seeds), sweeps=sweeps, quick=args.quick)
    print((args.out / "robustness.md").read_text())
    return 0


def cmd_collaboration(args) -> int:
    require(*TRAIN_MODULES, "matplotlib", *(RENDER_MODULES if not args.data else ()))
    from ..train.collaboration import reproduce_collaboration

    cfg = train_config(args)
    if args.epochs is None and args.config is None:   # the study's default length (docs/results.md)
        cfg = dataclasses.replace(cfg, epochs=STUDY_EPOCHS)
    reproduce_collaboration(args.out, args.data or None, base=cfg, models=tuple(args.models),
                            seeds=tuple(args.seeds), quick=args.quick)
    print((args.out / "collaboration.md").read_text())
    return 0
