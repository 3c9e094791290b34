"""``swarmgen eval``: a checkpoint on the test split under the paper's scenarios.

Scenarios (swarmgen.data.EvalPolicy): ``none`` (clean), ``partial`` (a fixed, seeded
33 % of the drones corrupted), ``full`` (all), with the run's corruption types and
intensities; ``blind`` (one blind drone in 8: max(1, round(N/8)) drones of each frame
lose their image, ``blackout`` at intensity 5, whatever the run's corruptions), where a
blind drone can only predict from its neighbours' messages.  Every model sees identical
inputs.  ``all`` names the paper's three (none, partial, full); ``blind`` is asked for
by name (or in a list of names).  Every result also holds ``split``: the metrics within
``data.eval_cap_m`` metres, on all, co-visible and the other pixels
(:func:`swarmgen.train.loop.evaluate_loader`).  Beside the model, the trivial
baselines on the same pixels: a constant depth (the mean valid training depth) and
the majority training class, so "learning" has a floor to beat.

Sweeps (``swarmgen eval CKPT --sweep pose_noise=0,0.1,0.5,1.0 --sweep drop=0,0.25,0.5
--sweep latency=0,1,3``): each axis is varied alone, the others kept at the run's
``data.comm`` (all zero unless it was trained under a communication model):
``pose_noise`` v sets ``xyz_std = v`` metres and ``rpy_std = v`` degrees, ``drop`` the
message-loss probability, ``latency`` the delay in frames (neighbours' messages are
then encoded from the views they sent, ``rgb_comm``), ``shuffle`` 1 replaces every
sent pose by another drone's of the frame (``swarmgen.data.transforms.ShufflePoses``,
a control: a fusion that uses geometry should lose its gain), 0 keeps them.  Every point reports the metrics
and the bandwidth (bytes per message and per frame, ``swarmgen.models.messages``).
The test split follows the run's ``data.split_by`` and ``result["split_protocol"]``
says which (scene-held-out or within-scene).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import torch

from ..config import ConfigError, TrainConfig
from ..config.train import sweep_comm
from ..tools.figures import prediction_sheet
from . import checkpoint as ckpt
from .loop import build_datasets, build_net, evaluate_loader, run_split
from .metrics import Metrics

SCENARIOS = ("none", "partial", "full", "blind")
PAPER_SCENARIOS = ("none", "partial", "full")   # what ``all`` names


def scenarios_of(name: str | Sequence[str]) -> tuple[str, ...]:
    """The scenarios named by ``name``: one of :data:`SCENARIOS`, ``all`` (the paper's
    three), or a sequence of names (each once, in the given order)."""
    names = [name] if isinstance(name, str) else list(name)
    out: list[str] = []
    for n in names:
        if n == "all":
            got = PAPER_SCENARIOS
        elif n in SCENARIOS:
            got = (n,)
        else:
            raise ConfigError(f"unknown scenario {n!r}; valid: {', '.join(SCENARIOS + ('all',))}")
        out += [g for g in got if g not in out]
    if not out:
        raise ConfigError(f"no scenario given; name one of {', '.join(SCENARIOS + ('all',))}")
    return tuple(out)


@torch.no_grad()
def baselines(cfg: TrainConfig, roots, n_classes: int, max_batches: int | None = None) -> dict:
    """Metrics of the constant-mean-depth / majority-class predictor on the test split's
    targets (statistics from the clean training split).  It never looks at an image, so
    one result serves every scenario; only depth and classes are read."""
    from ..data import SwarmLoader

    ds = build_datasets(cfg, roots, splits=("train", "test"), modalities=("depth", "segmentation"))
    depth_sum = count = 0.0
    hist = torch.zeros(n_classes, dtype=torch.float64)
    for batch in SwarmLoader(ds["train"], batch_size=cfg.batch_size):
        depth_sum += float(batch.depth[batch.depth_valid].double().sum())
        count += float(batch.depth_valid.sum())
        hist += torch.bincount(batch.segmentation.reshape(-1).long(), minlength=n_classes).double()
    mean_depth, majority = depth_sum / max(count, 1.0), int(hist.argmax())
    m = Metrics(n_classes)
    for i, batch in enumerate(SwarmLoader(ds["test"], batch_size=cfg.batch_size)):
        if max_batches is not None and i >= max_batches:
            break
        depth, valid, seg = batch.depth[:, 0], batch.depth_valid[:, 0], batch.segmentation.long()
        m.update(torch.full_like(depth, mean_depth), depth, valid, torch.full_like(seg, majority), seg)
    out = m.compute()
    out.update(mean_depth=mean_depth, majority_class=majority)
    return out


def evaluate(checkpoint: str | Path, roots: Sequence[str | Path] | None = None,
             scenario: str | Sequence[str] = "all", *,
             device: str | None = None, workers: int = 0, max_batches: int | None = None,
             with_baselines: bool = True, visualize: int = 0, vis_dir: str | Path | None = None,
             sweeps: dict[str, Sequence[float]] | None = None, sweep_scenarios: Sequence[str] | None = None,
             compression: str | None = None, log: Callable[[str], None] = print) -> dict:
    """{"scenarios": {name: metrics}, "baseline": metrics or None, "classes": [...],
    "checkpoint": str, "epoch": int, "figures": [paths], "split_protocol": str,
    "fusion": str, "compression": str, "sweeps": [rows]} on the test split.

    ``scenario``: a name, ``all`` or a sequence of names (:func:`scenarios_of`).
    ``sweeps``: {axis: values} (module docstring); each row is {"scenario", "axis",
    "value", **metrics}.  ``compression``: evaluate with this message compression
    instead of the run's (none, fp16, int8)."""
    from ..data import EvalPolicy, SwarmLoader

    names = scenarios_of(scenario)
    state, cfg = ckpt.load(checkpoint)
    if roots is None:
        roots = [d["path"] for d in state.get("data", [])]
    roots = [Path(r) for r in roots]
    device = device or ("cuda" if cfg.device.startswith("cuda") and torch.cuda.is_available() else "cpu")
    if not (device == "cpu" or device == "cuda" or device.startswith("cuda:")):
        raise ConfigError(f"--device: must be cpu, cuda or cuda:N, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("--device cuda: no CUDA GPU is visible to PyTorch here; use --device cpu")
    dev = torch.device(device)
    classes = state["classes"]
    scale = state.get("depth_scale") or cfg.model.depth_scale
    if scale is None:
        raise ConfigError(f"{checkpoint}: has no depth scale (written by an older swarmgen); retrain it")
    net = build_net(cfg, len(classes), scale)
    net.load_state_dict(state["model"])
    net.to(dev).channels_last()
    if compression is not None:
        try:
            net.fusion.set_compression(compression)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    result = {"checkpoint": str(checkpoint), "epoch": state["epoch"], "classes": classes,
              "fusion": cfg.model.fusion, "compression": net.fusion.compression,
              "split_protocol": run_split(cfg, roots)["protocol"],
              "scenarios": {}, "baseline": None, "figures": [], "sweeps": []}
    for name in names:
        policy = EvalPolicy(name, types=cfg.data.corruption_types, levels=cfg.data.corruption_levels, seed=cfg.seed)
        test = build_datasets(cfg, roots, splits=("test",), policy=policy)["test"]
        if test.classes != classes:
            raise ConfigError(f"{roots[0]}: its class table differs from the checkpoint's; evaluate on the "
                              "dataset the model was trained for")
        loader = SwarmLoader(test, batch_size=cfg.batch_size, num_workers=workers)
        keep = []

        def grab(batch, out, keep=keep, n=visualize):
            if len(keep) < n:
                keep.append((batch, out))

        result["scenarios"][name] = evaluate_loader(net, loader, dev, cfg, len(classes), max_batches,
                                                    on_batch=grab if visualize else None)
        if visualize:
            result["figures"] += _figures(keep, visualize, classes, Path(vis_dir or Path(checkpoint).parent), name)
        done = {cfg.data.comm: result["scenarios"][name]}
        for axis, values in (sweeps or {}).items() if sweep_scenarios is None or name in sweep_scenarios else ():
            for value in values:
                comm = sweep_comm(cfg.data.comm, axis, value)
                if comm not in done:
                    ds = build_datasets(cfg, roots, splits=("test",), policy=policy, comm=comm)["test"]
                    done[comm] = evaluate_loader(net, SwarmLoader(ds, batch_size=cfg.batch_size, num_workers=workers),
                                                 dev, cfg, len(classes), max_batches)
                m = done[comm]
                log(f"{name} {axis}={value:g}: AbsRel {m['abs_rel']:.3f} (per image {m['per_image']['abs_rel']:.3f})"
                    f" mIoU {m['miou']:.3f}  {m['bytes_per_frame']:.0f} B/frame")
                result["sweeps"].append({"scenario": name, "axis": axis, "value": value, **m})
    if with_baselines:
        result["baseline"] = baselines(cfg, roots, len(classes), max_batches)
    return result


def _figures(kept, n: int, classes, out_dir: Path, scenario: str) -> list[str]:
    """One input / ground truth / prediction sheet per test frame (first ``n`` frames)."""
    paths = []
    for batch, out in kept:
        for b in range(batch.num_graphs):
            if len(paths) >= n:
                return paths
            sel = batch.batch == b
            frame = int(batch.frame[b])
            rgb = batch.rgb[sel].permute(0, 2, 3, 1).cpu().numpy()
            path = out_dir / f"eval-{scenario}-source{int(batch.source[b])}-frame{frame:05d}.png"
            prediction_sheet(rgb, batch.depth[sel][:, 0].numpy(), batch.segmentation[sel].long().numpy(),
                             out.depth[sel.to(out.depth.device)][:, 0].float().cpu().numpy(),
                             out.logits[sel.to(out.logits.device)].argmax(1).cpu().numpy(), classes, path)
            paths.append(str(path))
    return paths
