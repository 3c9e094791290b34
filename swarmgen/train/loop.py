"""The reference trainer: one readable loop (in the spirit of nanoGPT).

    from swarmgen.config import TrainConfig
    from swarmgen.train import train
    summary = train(TrainConfig(), ["data/nh16"], "runs/gat25")

Per epoch: corruption-robust training on the ``train`` split (the dataset's
TrainPolicy draws 0..50 % corrupted drones per sample, new each epoch), then validation
on the clean ``val`` split; ``last.pt`` is written after every epoch and ``best.pt``
when the selected validation metric improves.  Rerunning with the same ``out``
resumes from ``last.pt`` (exactly: model, optimiser, scaler and RNG states are
restored, and shuffling and corruptions are pure functions of seed and epoch).
Under ``torchrun`` the model is wrapped in DistributedDataParallel and each process
trains on its DistributedSampler share; rank 0 validates and writes checkpoints.

Timing, as the paper reports it: seconds per epoch (train + validation, data loading
included) and in total, split into time waiting for data and compute, plus the fusion
module's own forward and backward time (module hooks).  On CUDA, ``timing: true``
synchronises after every step and around the fusion module so those figures are wall
time; by default it does not (it slows training), and they are launch times, while the
epoch times stay exact.
"""

from __future__ import annotations

import json
import math
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Callable, Sequence

import torch
import torch.nn.functional as F

from ..config import ConfigError, TrainConfig, to_dict
from ..models import build_model, context_from_batch, message_edges
from ..store import load_manifest
from ..store.atomic import write_text_atomic
from . import checkpoint as ckpt
from .distributed import Dist
from .metrics import Metrics, covisible_pixels


def comm_model(cfg: TrainConfig, comm=None):
    """The run's ``swarmgen.data.CommModel`` (``data.comm``), ``comm`` (a CommConfig or a
    CommModel) instead when given; None when nothing is configured (exact poses, no delay,
    no loss: the loader then runs without one)."""
    from ..data import CommModel

    c = cfg.data.comm if comm is None else comm
    if isinstance(c, CommModel):
        return c
    if not c.active:
        return None
    return CommModel(xyz_std=c.xyz_std, rpy_std=c.rpy_std, xyz_bias=c.xyz_bias, bias_period=c.bias_period,
                     latency=c.latency, latency_ms=c.latency_ms, drop=c.drop, burst=c.burst,
                     range_loss=None if c.range_loss is None else tuple(c.range_loss), seed=c.seed,
                     position_error=c.position_error)


def run_split(cfg: TrainConfig, roots: Sequence[str | Path]) -> dict:
    """Which dataset directories serve which split, and the protocol's label.

    ``data.split_by: frames`` (within-scene): every run is cut into frame blocks
    (``data.fractions``, ``block``, ``gap``); train, val and test frames come from the same
    flights.  ``runs`` (scene-held-out, the protocol of every reported result): the last
    ``data.test_runs`` runs (campaign manifest order, or the order the directories were
    given) are the test split, whole; train and val are frame blocks of the other runs
    with the train/val fractions renormalised, so checkpoints are selected on seen scenes
    and tested on unseen ones.  Returns {"train": [dirs], "val": [dirs], "test": [dirs],
    "protocol": str, "train_fractions": (f_train, f_val, 0) or None}."""
    from ..data.dataset import expand_roots

    runs, _ = expand_roots(list(roots), None)
    d = cfg.data
    if d.split_by == "frames":
        return {"train": runs, "val": runs, "test": runs, "train_fractions": None,
                "protocol": f"within-scene: frame blocks of {len(runs)} run(s) (block {d.block}, gap {d.gap}, "
                            f"fractions {tuple(d.fractions)})"}
    if len(runs) <= d.test_runs:
        raise ConfigError(f"data.split_by runs: {len(runs)} run(s) given, {d.test_runs} held out for test; give a "
                          "campaign or more dataset directories, or lower data.test_runs")
    seen, unseen = runs[:-d.test_runs], runs[-d.test_runs:]
    f_train, f_val = d.fractions[0], d.fractions[1]
    if f_val <= 0:
        raise ConfigError("data.split_by runs: data.fractions gives val 0; the val split (frame blocks of the "
                          "training runs) needs a positive share")
    fr = (f_train / (f_train + f_val), f_val / (f_train + f_val), 0.0)
    return {"train": seen, "val": seen, "test": unseen, "train_fractions": fr,
            "protocol": f"scene-held-out: test on {len(unseen)} unseen run(s) "
                        f"({', '.join(Path(r).name for r in unseen)}), train/val on frame blocks of the other "
                        f"{len(seen)}"}


def build_datasets(cfg: TrainConfig, roots: Sequence[str | Path], splits=("train", "val"), policy=None,
                   modalities=("rgb", "depth", "segmentation"), comm=None):
    """SwarmDatasets of ``splits`` with the run's protocol (uint8 images, normalised on
    the device; :func:`run_split` for which runs serve which split).  ``policy``
    overrides the corruption policy of non-train splits; without rgb in ``modalities``
    no split is corrupted.  ``comm`` (CommConfig or CommModel) replaces ``data.comm``.

    The chain (:func:`transform_chain`): depth cap, resize, the graph (``data.graph``:
    radius, or the stored overlap), the CommModel, shuffled sent poses when
    ``comm.shuffle_poses``, the overlap edge weights when the overlap is read, pose
    features.  The ``test`` split of a model evaluation (rgb and depth read) also reads
    ``covisibility`` when every test run stores it, for the co-visible / rest metrics
    of :func:`evaluate_loader`."""
    from ..data import SwarmDataset, TrainPolicy

    d = cfg.data
    plan = run_split(cfg, roots)
    chain = transform_chain(cfg, comm)
    common = dict(block=d.block, gap=d.gap, split_seed=cfg.seed, variants=d.variants, classes=d.classes,
                  transform=chain)
    out = {}
    for split in splits:
        corruption = (TrainPolicy(types=d.corruption_types, levels=d.corruption_levels,
                                  max_fraction=d.max_corrupt_fraction, seed=cfg.seed)
                      if split == "train" else policy) if "rgb" in modalities else None
        if plan["train_fractions"] is None:
            make = dict(root=list(plan[split]), split=split, corruption=corruption, fractions=d.fractions)
        elif split == "test":
            make = dict(root=list(plan[split]), split="all", corruption=corruption)
        else:
            make = dict(root=list(plan[split]), split=split, corruption=corruption, fractions=plan["train_fractions"])
        out[split] = SwarmDataset(modalities=tuple(modalities), **make, **common)
        if split == "test" and {"rgb", "depth"} <= set(modalities) and "covisibility" in out[split].truths \
                and "covisibility" not in modalities:
            out[split] = SwarmDataset(modalities=tuple(modalities) + ("covisibility",), **make, **common)
        out[split].protocol = plan["protocol"]
        if len(out[split]) == 0:
            raise ConfigError(f"the {split} split of {', '.join(map(str, roots))} is empty; render more frames "
                              "or change data.fractions / data.block")
    return out


def transform_chain(cfg: TrainConfig, comm=None):
    """The run's transform chain (:func:`build_datasets`).  With the defaults (radius
    graph, no edge overlap, no shuffle) it is exactly DepthCap?, Resize?, RadiusGraph,
    CommModel?, PoseFeatures; ``comm`` (CommConfig or CommModel) replaces ``data.comm``."""
    from ..data import transforms as T

    d = cfg.data
    c = d.comm if comm is None else comm
    graph = (T.OverlapGraph(d.overlap_threshold) if d.graph == "overlap"
             else T.RadiusGraph(math.inf if d.threshold is None else d.threshold))
    shuffle = T.ShufflePoses(c.seed) if getattr(c, "shuffle_poses", False) else None
    # edge weights for a gate's supervision (SwarmContext.overlap); OverlapGraph weighs its own edges
    weights = T.OverlapWeight() if d.graph == "radius" and reads_overlap(cfg) else None
    return T.Compose([T.DepthCap(d.depth_cap) if d.depth_cap is not None else None,
                      T.Resize(d.size) if d.size is not None else None,
                      graph, comm_model(cfg, comm), shuffle, weights, T.PoseFeatures(pose_scale(cfg))])


def reads_overlap(cfg: TrainConfig) -> bool:
    """Whether the run reads the stored overlap matrix: the overlap graph, ``data.edge_overlap``,
    or a model with a neighbour gate supervised by it (``model.gate`` and ``model.gate_weight`` > 0)."""
    d, m = cfg.data, cfg.model
    return d.graph == "overlap" or d.edge_overlap or (m.gate and m.gate_weight > 0)


def pose_scale(cfg: TrainConfig) -> float:
    """Metres that divide the edge features' translations: ``data.pose_scale``, else the
    graph threshold (every edge then has |t| <= 1, the scale of the rotation entries),
    else 50 m for a complete graph (the paper's largest threshold)."""
    d = cfg.data
    if d.pose_scale is not None:
        return float(d.pose_scale)
    return 50.0 if d.threshold is None or math.isinf(d.threshold) else float(d.threshold)


def train_depth_scale(dataset, samples: int = 64) -> float:
    """Mean valid depth (metres) over up to ``samples`` frames spread over ``dataset``.

    The network starts there (depth = scale * softplus(raw), raw = 0 at init), and the
    scale also sets how far one step moves the depth.  The median (the best constant
    under L1) was tried: side by side on data/nh16 (64 x 64, 240 steps) it ended at val
    loss 69.3 / AbsRel 0.314 against 60.2 / 0.242 with the mean (docs/training.md)."""
    idx = sorted({int(i) for i in torch.linspace(0, len(dataset) - 1, min(samples, len(dataset)))})
    total = count = 0.0
    for i in idx:
        s = dataset[i]
        total += float(s.depth[s.depth_valid].double().sum())
        count += float(s.depth_valid.sum())
    if count == 0:
        raise ConfigError("the training split has no valid depth pixels (all sky?); check the dataset")
    return total / count


def build_net(cfg: TrainConfig, n_classes: int, depth_scale: float):
    """The run's SwarmNet (``model`` config; the sweep_* and gate fields reach the fusions that
    take them, ``swarmgen.models.build_model``'s ``options``); ConfigError for a bad combination."""
    m = cfg.model
    options = {"planes": m.sweep_planes, "near": m.sweep_near, "far": m.sweep_far, "stride": m.sweep_stride,
               "channels": m.sweep_channels, "gate": m.gate}
    try:
        return build_model(m.fusion, n_classes, hidden=m.hidden, heads=m.heads, out_dim=m.out_dim,
                           dropout=m.dropout, depth_scale=depth_scale, backbone_weights=m.backbone_weights,
                           compression=m.compression, options=options)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def forward(net, batch, device, amp: bool):
    """Model outputs and targets of a batch on ``device``.

    Returns (out, depth (B*N, 1, H, W), valid (B*N, 1, H, W) bool, seg (B*N, H, W) int64).
    With ``rgb_comm`` in the batch (a CommModel with latency) the network receives the
    views the drones sent as ``images_comm``: neighbours' messages are encoded from them.
    A fusion of a kind other than ``vector`` also receives the batch's geometry,
    ``context_from_batch(batch, oracle=fusion.oracle)`` (communicated poses, K, graph,
    the overlap edge weights when the batch has them; true depth for oracles only).
    ``net`` may be wrapped in DistributedDataParallel.
    """
    from ..data import normalize

    x = normalize(batch.rgb.to(device, non_blocking=True))          # (B*N, 3, H, W) float, channels-last
    edge_index = batch.edge_index.to(device, non_blocking=True)        # (2, E)
    edge_attr = batch.edge_attr.to(device, non_blocking=True)          # (E, 10)
    nodes = batch.batch.to(device, non_blocking=True)                  # (B*N,)
    sent = normalize(batch.rgb_comm.to(device, non_blocking=True)) if "rgb_comm" in batch else None
    fusion = getattr(net, "module", net).fusion
    extra = {}
    if getattr(fusion, "kind", "vector") != "vector":
        extra["context"] = context_from_batch(batch, oracle=bool(getattr(fusion, "oracle", False))).to(device)
    with autocast(device, amp):
        out = (net(x, edge_index, edge_attr, nodes, **extra) if sent is None
               else net(x, edge_index, edge_attr, nodes, sent, **extra))
    depth = batch.depth.to(device, non_blocking=True)                  # (B*N, 1, H, W) metres
    valid = batch.depth_valid.to(device, non_blocking=True)
    seg = batch.segmentation.to(device, non_blocking=True).long()      # (B*N, H, W)
    return out, depth, valid, seg


def autocast(device: torch.device, amp: bool):
    if not amp:
        return nullcontext()
    return torch.autocast(device.type, dtype=torch.float16 if device.type == "cuda" else torch.bfloat16)


def loss_terms(out, depth, valid, seg, cfg: TrainConfig):
    """(total, L1 depth on valid pixels in metres, cross-entropy); float32.  The total adds
    ``model.gate_weight`` x the fusion's auxiliary loss (``out.aux``, a learned gate's BCE
    against the stored overlap) when the forward produced one."""
    pred = out.depth.float()
    l1 = (pred[valid] - depth[valid]).abs().mean() if bool(valid.any()) else pred.sum() * 0.0
    ce = F.cross_entropy(out.logits.float(), seg)
    total = cfg.depth_weight * l1 + cfg.seg_weight * ce
    aux = getattr(out, "aux", None)
    if aux is not None:
        total = total + cfg.model.gate_weight * aux.float()
    return total, l1, ce


class FusionTimer:
    """Wall time of the fusion module's forward and backward passes (hooks)."""

    def __init__(self, module: torch.nn.Module, device: torch.device, sync: bool = True):
        self.fwd = self.bwd = 0.0
        self._sync = torch.cuda.synchronize if device.type == "cuda" and sync else (lambda: None)
        self._t = 0.0

        def start(*_):  # validation (eval mode) is not training time: not counted
            if module.training:
                self._sync()
                self._t = time.perf_counter()

        def stop_fwd(*_):
            if module.training:
                self._sync()
                self.fwd += time.perf_counter() - self._t

        def stop_bwd(*_):
            if module.training:
                self._sync()
                self.bwd += time.perf_counter() - self._t

        module.register_forward_pre_hook(start)
        module.register_forward_hook(stop_fwd)
        module.register_full_backward_pre_hook(start)
        module.register_full_backward_hook(stop_bwd)

    def take(self) -> tuple[float, float]:
        out, (self.fwd, self.bwd) = (self.fwd, self.bwd), (0.0, 0.0)
        return out


@torch.no_grad()
def evaluate_loader(net, loader, device, cfg: TrainConfig, n_classes: int, max_batches: int | None = None,
                    on_batch: Callable | None = None) -> dict:
    """Loss, metrics (pooled and per-image) and bandwidth of ``net`` over ``loader`` (eval mode).

    The top-level metrics are those of :class:`Metrics` on every valid pixel (the
    paper's protocol).  ``result["split"]`` holds the same metrics where collaboration
    can be seen: ``cap_m`` = ``data.eval_cap_m`` (metres), and :meth:`Metrics.compute`
    dicts over the valid pixels with true depth <= ``cap_m`` (sky is never valid),
    segmentation counted on those pixels only: ``all``; and, when the batches hold the
    ``covisibility`` modality, ``covisible`` (pixels of receiver i that a sender j != i
    of a delivered edge j -> i of the batch's graph sees, :func:`covisible_pixels`)
    and ``rest`` (the other capped valid pixels), and where some drone's own view was
    corrupted (``corruption`` >= 0: the blind drone of scenario ``blind``)
    ``corrupted_covisible``, the co-visible pixels of those drones alone (what a drone
    that cannot see recovers from its neighbours, undiluted by the drones that can).
    The pixel sets depend on the data
    and the graph after message loss only, never on a model's gate, so every model is
    scored on the same pixels.  Without the modality ``split`` holds ``all`` and
    ``unavailable`` (why).

    Bandwidth (``swarmgen.models.messages``): ``bytes_per_message`` (one directed message,
    from the tensors the fusion sent), ``messages_per_frame`` (directed non-self edges of a
    frame's graph, after any CommModel losses, and only those the fusion really sent when
    it exposes ``last_edge_mask``, an (E,) bool over the batch's edges or None = all) and
    ``bytes_per_frame`` = their product summed per frame, averaged over the frames evaluated."""
    net.eval()
    metrics = Metrics(n_classes, device)
    cap = float(cfg.data.eval_cap_m)
    parts = {"all": Metrics(n_classes, device), "covisible": Metrics(n_classes, device),
             "rest": Metrics(n_classes, device), "corrupted_covisible": Metrics(n_classes, device)}
    covis = None  # every batch held covisibility
    corrupted_any = False  # some drone's own view was corrupted (e.g. the blind scenario)
    total = n = 0.0
    sent_bytes = messages = 0
    per_message = 0
    for i, batch in enumerate(loader):
        if max_batches is not None and i >= max_batches:
            break
        out, depth, valid, seg = forward(net, batch, device, cfg.amp)
        per_message = net.fusion.message_bytes()
        sent = getattr(net.fusion, "last_edge_mask", None)
        edge_index = batch.edge_index if sent is None else batch.edge_index[:, sent.to("cpu", torch.bool)]
        edges = int(message_edges(edge_index, batch.batch, batch.num_graphs).sum())
        messages += edges
        sent_bytes += per_message * edges
        loss, _, _ = loss_terms(out, depth, valid, seg, cfg)
        pred_class = out.logits.argmax(1)
        pred, true, ok = out.depth.float()[:, 0], depth[:, 0], valid[:, 0]
        metrics.update(pred, true, ok, pred_class, seg)
        region = ok & (true <= cap)
        parts["all"].update(pred, true, region, pred_class, seg, region=region)
        covis = ("covisibility" in batch) if covis is None else covis and "covisibility" in batch
        if covis:
            seen = covisible_pixels(batch.covisibility, batch.edge_index, batch.batch).to(device)
            parts["covisible"].update(pred, true, region, pred_class, seg, region=region & seen)
            parts["rest"].update(pred, true, region, pred_class, seg, region=region & ~seen)
            if "corruption" in batch and bool((batch.corruption >= 0).any()):
                corrupted_any = True
                own = (batch.corruption >= 0).to(device)[:, None, None]      # (M, 1, 1): its own view corrupted
                parts["corrupted_covisible"].update(pred, true, region, pred_class, seg,
                                                    region=region & seen & own)
        total += loss.item() * batch.num_graphs
        n += batch.num_graphs
        if on_batch is not None:
            on_batch(batch, out)
    result = metrics.compute()
    result["loss"] = total / max(n, 1)
    result["samples"] = int(n)
    result["bytes_per_message"] = int(per_message)
    result["messages_per_frame"] = messages / max(n, 1)
    result["bytes_per_frame"] = sent_bytes / max(n, 1)
    split = {"cap_m": cap, "all": parts["all"].compute()}
    if covis:
        split.update(covisible=parts["covisible"].compute(), rest=parts["rest"].compute())
        if corrupted_any:  # the corrupted drones alone (the blind drone of the blind scenario)
            split["corrupted_covisible"] = parts["corrupted_covisible"].compute()
    else:
        split["unavailable"] = ("covisible / rest need the covisibility modality in the batches: the test split "
                                "reads it from data rendered with `swarmgen render --modalities covisibility` "
                                "(at most 64 drones)")
    result["split"] = split
    return result


def _all_runs(roots) -> list[Path]:
    from ..data.dataset import expand_roots

    return expand_roots(list(roots), None)[0]


def _data_identity(roots) -> list[dict]:
    return [{"path": str(Path(r).resolve()), "config_hash": load_manifest(r).config_hash} for r in roots]


def train(cfg: TrainConfig, roots: Sequence[str | Path], out: str | Path, *,
          log: Callable[[str], None] = print) -> dict:
    """Train (or resume) a run into ``out``; returns the summary also written to
    ``out/summary.json``."""
    from ..data import SwarmLoader

    roots = [Path(r) for r in ([roots] if isinstance(roots, (str, Path)) else roots)]
    out = Path(out)
    dist = Dist.from_env(cfg.device)
    device = dist.device
    ds = build_datasets(cfg, roots)
    classes = ds["train"].classes
    n_classes = len(classes)
    # the dataset directories used (campaign runs expanded; held-out test runs included)
    identity = _data_identity(_all_runs(roots))

    last = out / "last.pt"
    saved = saved_cfg = None
    if last.exists():
        saved, saved_cfg = ckpt.load(last)
    depth_scale = cfg.model.depth_scale or (saved["depth_scale"] if saved else train_depth_scale(
        build_datasets(cfg, roots, splits=("train",), modalities=("depth",))["train"]))
    torch.manual_seed(cfg.seed)  # the same initial weights on every rank
    net = build_net(cfg, n_classes, depth_scale).to(device).channels_last()
    torch.manual_seed(cfg.seed + 1 + dist.rank)  # then one dropout stream per process
    if dist.rank == 0:
        log(f"backbone: {net.backbone_source}; depth scale {depth_scale:.2f} m")
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    scaler = torch.amp.GradScaler("cuda") if cfg.amp and device.type == "cuda" else None

    state = {"epoch": 0, "step": 0, "best": None, "history": []}
    if saved is not None:  # resume
        ckpt.check_resume(out, saved, saved_cfg, cfg, identity, dist.world)
        net.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        if scaler is not None and saved.get("scaler"):
            scaler.load_state_dict(saved["scaler"])
        ckpt.set_rng_state(saved["rng"][dist.rank])
        state = {k: saved[k] for k in state}
        if dist.rank == 0:
            log(f"resuming {out} after epoch {state['epoch']} (step {state['step']})")
    model = dist.wrap(net)
    sync = device.type == "cuda" and cfg.timing  # wall-time figures cost a synchronisation per step
    timer = FusionTimer(net.fusion, device, sync)

    sampler_gen = torch.Generator()
    if dist.world > 1:
        sampler = torch.utils.data.DistributedSampler(ds["train"], dist.world, dist.rank, shuffle=True,
                                                      seed=cfg.seed)
    else:
        sampler = torch.utils.data.RandomSampler(ds["train"], generator=sampler_gen)
    workers = cfg.data.workers
    train_loader = SwarmLoader(ds["train"], batch_size=cfg.batch_size, sampler=sampler, num_workers=workers,
                               persistent_workers=workers > 0, pin_memory=device.type == "cuda")
    val_loader = SwarmLoader(ds["val"], batch_size=cfg.batch_size, num_workers=workers,
                             persistent_workers=workers > 0, pin_memory=device.type == "cuda")
    if dist.rank == 0:
        log(f"train {len(ds['train'])} samples, val {len(ds['val'])}; {n_classes} classes; fusion "
            f"{cfg.model.fusion}, threshold {cfg.data.threshold if cfg.data.threshold is not None else 'all'}; "
            f"device {device}{f' x {dist.world} processes' if dist.world > 1 else ''}")

    for epoch in range(state["epoch"], cfg.epochs):
        t_epoch = time.perf_counter()
        ds["train"].set_epoch(epoch)                 # this epoch's corruptions
        sampler_gen.manual_seed(cfg.seed * 1_000_003 + epoch)   # this epoch's order
        if dist.world > 1:
            sampler.set_epoch(epoch)
        model.train()
        wait = compute = loss_sum = 0.0
        seen = steps = 0
        t_ready = time.perf_counter()
        for batch in train_loader:
            t0 = time.perf_counter()
            wait += t0 - t_ready
            out_, depth, valid, seg = forward(model, batch, device, cfg.amp)
            loss, l1, ce = loss_terms(out_, depth, valid, seg, cfg)
            opt.zero_grad(set_to_none=True)
            if scaler is not None:
                scaler.scale(loss).backward()
                scaler.step(opt)
                scaler.update()
            else:
                loss.backward()
                opt.step()                           # one step per batch of B frames
            if sync:
                torch.cuda.synchronize()
            loss_sum += loss.item() * batch.num_graphs  # batch-size weighted: the mean loss per sample
            seen += batch.num_graphs
            steps += 1
            state["step"] += 1
            t_ready = time.perf_counter()
            compute += t_ready - t0
            if cfg.max_steps_per_epoch is not None and steps >= cfg.max_steps_per_epoch:
                break
        fusion_fwd, fusion_bwd = timer.take()
        train_time = time.perf_counter() - t_epoch
        loss_sum, seen_all = dist.sum(loss_sum), int(dist.sum(seen))
        record = {"epoch": epoch + 1, "step": state["step"], "train_loss": loss_sum / max(seen_all, 1),
                  "train_samples": seen_all, "data_wait_s": wait, "compute_s": compute,
                  "fusion_forward_s": fusion_fwd, "fusion_backward_s": fusion_bwd, "train_s": train_time}
        if dist.rank == 0:
            t_val = time.perf_counter()
            val = evaluate_loader(net, val_loader, device, cfg, n_classes, cfg.max_val_batches)
            record["val_s"] = time.perf_counter() - t_val
            record["val"] = val
        record["epoch_s"] = time.perf_counter() - t_epoch
        state["history"].append(record)
        state["epoch"] = epoch + 1
        rngs = dist.gather(ckpt.rng_state())  # every process's RNG, so a resume continues each stream
        if dist.rank == 0:
            improved = _improved(state["best"], cfg.select, record["val"])
            if improved:
                state["best"] = {"metric": cfg.select, "value": _metric(cfg.select, record["val"]),
                                 "epoch": epoch + 1}
            payload = {"config": to_dict(cfg), **state, "model": net.state_dict(), "optimizer": opt.state_dict(),
                       "scaler": scaler.state_dict() if scaler is not None else None, "rng": rngs,
                       "classes": classes, "data": identity, "depth_scale": depth_scale}
            if improved:  # best first: a crash in between leaves last.pt behind, so the epoch reruns
                ckpt.save(out / "best.pt", payload)
            ckpt.save(last, payload)
            v = record["val"]
            log(f"epoch {epoch + 1}/{cfg.epochs}  train loss {record['train_loss']:.4f}  val loss {v['loss']:.4f}  "
                f"AbsRel {v['abs_rel']:.3f}  RMSE {v['rmse']:.2f}  mIoU {v['miou']:.3f}  "
                f"{record['epoch_s']:.1f} s (data {wait:.1f}, compute {compute:.1f}, fusion fwd "
                f"{fusion_fwd:.2f} bwd {fusion_bwd:.2f}){'  *best*' if improved else ''}")
        dist.barrier()

    summary = summarize(cfg, state, identity)
    if dist.rank == 0:
        write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, allow_nan=True) + "\n")
    dist.close()
    return summary


def _metric(name: str, val: dict) -> float:
    return {"val_loss": val["loss"], "miou": val["miou"], "abs_rel": val["abs_rel"]}[name]


def _improved(best: dict | None, name: str, val: dict) -> bool:
    value = _metric(name, val)
    if math.isnan(value):
        return best is None
    if best is None or math.isnan(best["value"]):
        return True
    return value > best["value"] if name == "miou" else value < best["value"]


def summarize(cfg: TrainConfig, state: dict, identity) -> dict:
    h = state["history"]
    total = sum(r["epoch_s"] for r in h)
    return {"config": to_dict(cfg), "data": identity, "epochs": state["epoch"], "steps": state["step"],
            "best": state["best"], "seconds_per_epoch": total / max(len(h), 1), "total_s": total,
            "data_wait_s": sum(r["data_wait_s"] for r in h), "compute_s": sum(r["compute_s"] for r in h),
            "fusion_forward_s": sum(r["fusion_forward_s"] for r in h),
            "fusion_backward_s": sum(r["fusion_backward_s"] for r in h), "history": h}
