"""Fusion cost vs swarm size: graph attention (``gat``) against dense cross-attention (``ca``).

Usage::

    .venv/bin/python bench/fusion.py [--drones 16 64 256 1024] [--frames 4] [--degree 8]
                                     [--repeats 5] [--model-drones 16 64] [--model-size 64]
                                     [--device cpu|cuda] [--quick] [--json PATH]

``--quick`` (what ``make bench`` uses): swarms of at most 256 drones, whole-model step
at 16 drones only.

For each swarm size N, ``--frames`` frames (the trainer's batch, default 4) of N drones
at random positions (a 200 m x 200 m square, 40-60 m altitude, random yaw, 45-70 deg
pitch) form one block-diagonal batch.  The distance threshold is chosen per size so
that the mean in-degree is ``--degree`` (the threshold that admits N x degree directed
pairs in each frame); the achieved mean degree is printed.  Edge features are the
dataset's relative poses (``swarmgen.data.graph.edge_features``).

Timed (median of ``--repeats`` after one warm-up, all measurements of one repeat run
interleaved so machine noise hits all alike):

* ``gat`` and ``ca`` fusion modules alone (``build_model`` defaults: input 128, hidden
  128, 8 heads, output 64): forward + backward of ``sum(out * w)`` with the node
  vectors requiring grad, on the fixed-degree graph;
* ``ca`` on the complete graph too (classic all-to-all cross-attention);
* ``--threads`` (default 1) CPU threads: on a 2-core machine shared with other jobs,
  two OpenMP threads spin against them and every measurement becomes noise;
* the whole model step (encoder + fusion + both decoders, forward + backward of a
  depth L1 + cross-entropy loss) for ``--model-drones`` at ``--model-size`` pixels
  square, so the share of the step spent in fusion is visible.

The growth ratio is t(4N) / t(N): 4 is linear in the swarm size, 16 quadratic.

Spatial fusions (``--map-drones``, default 8 16 64; ``--map-size`` input pixels, default
96): the fusions whose messages are feature maps or predictions, alone, forward +
backward, on ``--map-frames`` frames of the same random swarms with the same mean
degree, every drone's intrinsics those of a 90-degree camera at ``--map-size``:

* ``sweep`` (kind ``map``): ``fuse_map`` of (M, 32, S/8, S/8) encoder maps (the stride-8
  skip) with the swarm's poses as sent;
* ``late`` (kind ``late``): ``merge`` of full-resolution depth (M, 1, S, S) and logits
  (M, 5, S, S);

per frame: milliseconds, the megabytes autograd saves for the backward pass (every
tensor packed by ``saved_tensors_hooks``, a device-independent memory figure; on CUDA
also the peak allocated), bytes per message (``message_bytes()``), messages and bytes
per frame.  ``sweep`` is also timed at 8 / 16 / 32 depth planes (16 drones) when its
constructor takes a planes argument, so the cost per plane is visible.  A fusion that
is not registered in ``swarmgen.models`` is named on a ``skipped`` line.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.append(str(ROOT / "bench"))
from benchlib import Report, add_common_args, rotated  # noqa: E402

from swarmgen.data.graph import edge_features, radius_graph  # noqa: E402
from swarmgen.models import build_model, fusion_class, fusion_names, message_edges  # noqa: E402
from swarmgen.models.context import SwarmContext  # noqa: E402

MAP_FUSIONS = ("sweep", "late")
N_CLASSES = 5


def random_poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) world_from_camera: positions in a 200 m square at 40-60 m, looking 45-70 deg down."""
    pos = np.column_stack([rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), rng.uniform(40, 60, n)])
    yaw, pitch = rng.uniform(-np.pi, np.pi, n), np.radians(rng.uniform(45, 70, n))
    fwd = np.column_stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
    right = np.column_stack([np.sin(yaw), -np.cos(yaw), np.zeros(n)])
    down = np.cross(fwd, right)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = right, down, fwd, pos  # OpenCV axes x right, y down, z fwd
    return T


def threshold_for_degree(pos: np.ndarray, degree: float) -> float:
    """Distance admitting n * degree directed pairs (i != j) of one frame."""
    n = len(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)[~np.eye(n, dtype=bool)]
    k = min(round(n * degree), d.size)
    return float(np.sort(d)[k - 1])


def swarm_batch(n: int, frames: int, degree: float | None, rng: np.random.Generator, device, poses: list | None = None):
    """Block-diagonal batch of ``frames`` random frames of n drones. degree None = complete graph.

    Returns (edge_index, edge_attr, batch, mean in-degree, median threshold in metres);
    ``poses``, when given, receives each frame's (n, 4, 4) world_from_camera.
    """
    eis, eas, thresholds, offset = [], [], [], 0
    for _ in range(frames):
        T = random_poses(n, rng)
        if poses is not None:
            poses.append(T)
        r = np.inf if degree is None else threshold_for_degree(T[:, :3, 3], degree)
        ei = radius_graph(T[:, :3, 3], r)
        eis.append(ei + offset)
        eas.append(edge_features(T, ei))
        thresholds.append(r)
        offset += n
    ei = torch.from_numpy(np.concatenate(eis, axis=1)).to(device)
    ea = torch.from_numpy(np.concatenate(eas)).to(device)
    batch = torch.arange(frames, device=device).repeat_interleave(n)
    return ei, ea, batch, ei.shape[1] / (n * frames), float(np.median(thresholds))


class FusionStep:
    """Forward + backward of one fusion module on one batch."""

    def __init__(self, name: str, graph, n_nodes: int, device, seed: int):
        torch.manual_seed(seed)
        self.module = build_model(name, n_classes=2).fusion.to(device).train()
        self.ei, self.ea, self.batch = graph[:3]
        g = torch.Generator().manual_seed(seed)
        self.x = torch.randn(n_nodes, 128, generator=g).to(device).requires_grad_()
        self.w = torch.randn(n_nodes, 64, generator=g).to(device)

    def __call__(self) -> None:
        self.module.zero_grad(set_to_none=True)
        self.x.grad = None
        out = self.module(self.x, self.ei, self.ea, self.batch)
        (out * self.w).sum().backward()


class ModelStep:
    """Forward + backward of the whole SwarmNet (depth L1 + CE) on one batch of images."""

    def __init__(self, name: str, graph, n_nodes: int, size: int, device, seed: int):
        torch.manual_seed(seed)
        self.net = build_model(name, n_classes=5).to(device).train()
        self.ei, self.ea, self.batch = graph[:3]
        g = torch.Generator().manual_seed(seed)
        self.images = torch.randn(n_nodes, 3, size, size, generator=g).to(device)
        self.images = self.images.contiguous(memory_format=torch.channels_last)
        self.depth = (20 + 40 * torch.rand(n_nodes, 1, size, size, generator=g)).to(device)
        self.labels = torch.randint(0, 5, (n_nodes, size, size), generator=g).to(device)

    def __call__(self) -> None:
        self.net.zero_grad(set_to_none=True)
        out = self.net(self.images, self.ei, self.ea, self.batch)
        (F.l1_loss(out.depth, self.depth) + F.cross_entropy(out.logits, self.labels)).backward()


def camera_K(size: int) -> np.ndarray:
    """(3, 3) intrinsics of a 90-degree square camera of ``size`` pixels (pixel centres at integers)."""
    f = size / 2.0
    return np.array([[f, 0.0, (size - 1) / 2.0], [0.0, f, (size - 1) / 2.0], [0.0, 0.0, 1.0]])


def swarm_context(n: int, frames: int, degree: float, size: int, rng, device) -> tuple[SwarmContext, float]:
    """The SwarmContext of ``frames`` random frames of n drones (poses as sent = true), and the mean degree."""
    poses: list = []
    ei, _, batch, deg, _ = swarm_batch(n, frames, degree, rng, device, poses)
    T = torch.from_numpy(np.concatenate(poses)).float().to(device)
    K = torch.from_numpy(camera_K(size)).float().expand(n * frames, 3, 3).contiguous().to(device)
    return SwarmContext(ei, batch, T, T.clone(), K, (size, size)), deg


def plane_argument(cls) -> str | None:
    """The name of the constructor argument that sets a fusion's number of depth planes, if any."""
    import inspect

    for name, p in inspect.signature(cls.__init__).parameters.items():
        if "plane" in name and isinstance(p.default, int):
            return name
    return None


class SpatialStep:
    """Forward + backward of a spatial fusion alone (``fuse_map`` or ``merge``) on one swarm batch."""

    def __init__(self, name: str, ctx: SwarmContext, size: int, device, seed: int, **extra):
        torch.manual_seed(seed)
        cls = fusion_class(name)
        self.module = cls(128, 128, 64, heads=8, dropout=0.1, edge_dim=10, **extra).to(device).train()
        self.kind = getattr(self.module, "kind", "vector")
        self.ctx = ctx
        m = ctx.batch.numel()
        g = torch.Generator().manual_seed(seed)
        if self.kind == "map":
            h = size // self.module.stride
            self.inputs = [torch.randn(m, 32, h, h, generator=g).to(device).requires_grad_()]
        elif self.kind == "late":
            self.inputs = [(20 + 40 * torch.rand(m, 1, size, size, generator=g)).to(device).requires_grad_(),
                           torch.randn(m, N_CLASSES, size, size, generator=g).to(device).requires_grad_()]
        else:
            raise ValueError(f"{name}: kind {self.kind!r}, not a spatial fusion")
        self.saved_bytes = 0

    def forward(self):
        if self.kind == "map":
            x = self.inputs[0]
            return [self.module.fuse_map(x, x, self.ctx)]
        return list(self.module.merge(self.inputs[0], self.inputs[1], self.ctx))

    def __call__(self) -> None:
        self.module.zero_grad(set_to_none=True)
        for x in self.inputs:
            x.grad = None
        total = [0]

        def pack(t):
            total[0] += t.numel() * t.element_size()
            return t

        with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            outs = self.forward()
        self.saved_bytes = total[0]
        loss = sum((o.float() * torch.linspace(0.5, 1.5, o.numel(), device=o.device).view_as(o)).sum()
                   for o in outs if o.requires_grad)
        if isinstance(loss, torch.Tensor):
            loss.backward()


def timed(fn, device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter() - t0


def growth(sizes, ms: dict) -> str:
    parts = []
    for a, b in itertools.pairwise(sizes):
        if a in ms and b in ms:
            ratio = ms[b] / ms[a]
            per4 = f" (per 4x: x{ratio ** (np.log(4) / np.log(b / a)):.2f})" if b != 4 * a else ""
            parts.append(f"{a}->{b}: x{ratio:.2f}{per4}")
    return ", ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[16, 64, 256, 1024])
    ap.add_argument("--frames", type=int, default=4, help="frames per batch (the trainer's batch size)")
    ap.add_argument("--degree", type=float, default=8.0, help="target mean in-degree of the thresholded graphs")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--model-drones", type=int, nargs="*", default=[16, 64])
    ap.add_argument("--model-size", type=int, default=64, help="image side for the whole-model step (multiple of 32)")
    ap.add_argument("--no-complete", action="store_true", help="skip ca on the complete graph")
    ap.add_argument("--map-drones", type=int, nargs="*", default=[8, 16, 64],
                    help="swarm sizes for the spatial fusions (sweep, late)")
    ap.add_argument("--map-frames", type=int, default=1, help="frames per batch for the spatial fusions")
    ap.add_argument("--map-size", type=int, default=96, help="input image side for the spatial fusions")
    ap.add_argument("--planes", type=int, nargs="*", default=[8, 16, 32],
                    help="depth-plane counts to time sweep at (16 drones, or the nearest --map-drones)")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--threads", type=int, default=1,
                    help="CPU threads for torch (default 1: on a shared 2-core machine two OpenMP threads "
                         "spin against other processes and run up to 100x slower)")
    ap.add_argument("--seed", type=int, default=0)
    add_common_args(ap)
    args = ap.parse_args(argv)
    if args.quick:  # what `make bench` uses
        args.drones = [n for n in args.drones if n <= 256]
        args.model_drones = [n for n in args.model_drones if n <= 16]
    rep = Report("fusion", argv)
    torch.set_num_threads(args.threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        print("--device cuda: no CUDA device visible to torch", file=sys.stderr)
        return 2
    device = torch.device(args.device)
    rng = np.random.default_rng(args.seed)
    sizes = sorted(args.drones)

    runs: dict[tuple, object] = {}
    info: dict[int, tuple] = {}
    for n in sizes:
        graph = swarm_batch(n, args.frames, args.degree, rng, device)
        info[n] = graph[3:]
        runs[("gat", n)] = FusionStep("gat", graph, n * args.frames, device, args.seed)
        runs[("ca", n)] = FusionStep("ca", graph, n * args.frames, device, args.seed)
        if not args.no_complete:
            full = swarm_batch(n, args.frames, None, rng, device)
            runs[("ca complete", n)] = FusionStep("ca", full, n * args.frames, device, args.seed)
        if n in args.model_drones:
            runs[("model gat", n)] = ModelStep("gat", graph, n * args.frames, args.model_size, device, args.seed)
            runs[("model ca", n)] = ModelStep("ca", graph, n * args.frames, args.model_size, device, args.seed)

    dev = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
    rep.print(f"device {dev}; torch {torch.__version__}; {args.frames} frames per batch; "
              f"1 warm-up + {args.repeats} interleaved repeats, median ms (forward + backward)")
    keys = list(runs)
    times: dict[tuple, list[float]] = {k: [] for k in keys}
    for rep_i in range(args.repeats + 1):
        for key in rotated(keys, rep_i):
            dt = timed(runs[key], device)
            if rep_i > 0:
                times[key].append(dt * 1000)
        print(f"  repeat {rep_i}{' (warm-up)' if rep_i == 0 else ''} done", flush=True)
    ms = {k: statistics.median(v) for k, v in times.items()}

    header = ["drones", "threshold (m)", "mean degree", "gat fusion ms", "ca fusion ms", "ca/gat"]
    if not args.no_complete:
        header.append("ca complete-graph ms")
    header += [f"model step gat ms ({args.model_size}px)", "gat share", "model step ca ms", "ca share"]
    rows = []
    for n in sizes:
        deg, thr = info[n]
        row = [n, rep.figure(f"{n}.threshold_m", thr, ".2f"), rep.figure(f"{n}.degree", deg, ".2f"),
               rep.figure(f"{n}.gat_ms", ms[("gat", n)], ".2f"), rep.figure(f"{n}.ca_ms", ms[("ca", n)], ".2f"),
               rep.figure(f"{n}.ca_per_gat", ms[("ca", n)] / ms[("gat", n)], ".2f")]
        if not args.no_complete:
            row.append(rep.figure(f"{n}.ca_complete_ms", ms[("ca complete", n)], ".2f"))
        for name in ("gat", "ca"):
            key = (f"model {name}", n)
            if key in ms:
                row += [rep.figure(f"{n}.model_{name}_ms", ms[key], ".0f"),
                        rep.figure(f"{n}.{name}_share_pct", 100 * ms[(name, n)] / ms[key], ".1f") + " %"]
            else:
                row += ["-", "-"]
        rows.append(row)
    rep.print()
    rep.table(header, rows)
    rep.print()
    cols = ["gat", "ca"] + ([] if args.no_complete else ["ca complete"])
    for col in cols:
        per = {n: ms[(col, n)] for n in sizes}
        rep.print(f"growth {col:12s} fusion: {growth(sizes, per)}")
    for name in ("gat", "ca"):
        per = {n: ms[(f"model {name}", n)] for n in sizes if (f"model {name}", n) in ms}
        if len(per) > 1:
            rep.print(f"growth model step {name:3s}: {growth(sorted(per), per)}")
    rep.print("(x4 per 4x drones = linear in swarm size, x16 = quadratic; 'share' = fusion alone / whole model step)")
    for col in cols:
        for a, b in itertools.pairwise(sizes):
            if b == 4 * a:
                rep.figure(f"growth.{col.replace(' ', '_')}.{a}_{b}", ms[(col, b)] / ms[(col, a)], ".2f")
    spatial(args, rep, rng, device)
    rep.figure("frames", args.frames)
    rep.figure("repeats", args.repeats)
    rep.save(args.json)
    return 0


def spatial(args, rep: Report, rng: np.random.Generator, device) -> None:
    """The spatial fusions' table, growth and plane lines (module docstring)."""
    registered = fusion_names()
    names = []
    for name in MAP_FUSIONS:
        if name in registered:
            names.append(name)
        else:
            rep.print(f"{name}: not registered in swarmgen.models (registered: {', '.join(registered)}); skipped")
    sizes = sorted(args.map_drones)
    if not names or not sizes:
        return
    runs: dict[tuple, SpatialStep] = {}
    info: dict[int, tuple] = {}
    for n in sizes:
        ctx, deg = swarm_context(n, args.map_frames, args.degree, args.map_size, rng, device)
        messages = float(message_edges(ctx.edge_index.cpu(), ctx.batch.cpu(), args.map_frames).double().mean())
        info[n] = (deg, messages)
        for name in names:
            runs[(name, n, None)] = SpatialStep(name, ctx, args.map_size, device, args.seed)
    plane_n = min(sizes, key=lambda n: abs(n - 16))
    arg = plane_argument(fusion_class("sweep")) if "sweep" in names else None
    if "sweep" in names and arg is None:
        rep.print("sweep: its constructor takes no depth-plane argument; the cost per plane is not measured")
    elif arg is not None:
        ctx = runs[("sweep", plane_n, None)].ctx
        for p in args.planes:
            runs[("sweep", plane_n, p)] = SpatialStep("sweep", ctx, args.map_size, device, args.seed, **{arg: p})
    keys = list(runs)
    times: dict[tuple, list[float]] = {k: [] for k in keys}
    peak: dict[tuple, float] = {}
    for rep_i in range(args.repeats + 1):
        for key in rotated(keys, rep_i):
            if device.type == "cuda":
                torch.cuda.reset_peak_memory_stats(device)
            dt = timed(runs[key], device)
            if device.type == "cuda":
                peak[key] = max(peak.get(key, 0.0), torch.cuda.max_memory_allocated(device) / 2**20)
            if rep_i > 0:
                times[key].append(dt * 1000)
    ms = {k: statistics.median(v) / args.map_frames for k, v in times.items()}
    rep.print()
    rep.print(f"spatial fusions alone, {args.map_size} x {args.map_size} input, {args.map_frames} frame(s) per batch; "
              "per frame: median ms (forward + backward), MB saved for backward, message sizes")
    header = ["map fusion", "drones", "mean degree", "ms per frame", "saved MB per frame", "bytes/message",
              "messages/frame", "bytes/frame"] + (["peak CUDA MB"] if device.type == "cuda" else [])
    rows = []
    for name in names:
        for n in sizes:
            step = runs[(name, n, None)]
            deg, messages = info[n]
            per_msg = step.module.message_bytes()
            row = [name, n, rep.figure(f"map.{name}.{n}.degree", deg, ".2f"),
                   rep.figure(f"map.{name}.{n}.ms", ms[(name, n, None)], ".2f"),
                   rep.figure(f"map.{name}.{n}.saved_mb", step.saved_bytes / args.map_frames / 2**20, ".1f"),
                   rep.figure(f"map.{name}.{n}.bytes_per_message", int(per_msg), ","),
                   rep.figure(f"map.{name}.{n}.messages", messages, ".1f"),
                   rep.figure(f"map.{name}.{n}.bytes_per_frame", int(round(per_msg * messages)), ",")]
            if device.type == "cuda":
                row.append(f"{peak[(name, n, None)]:.0f}")
            rows.append(row)
    rep.table(header, rows)
    for name in names:
        per = {n: ms[(name, n, None)] for n in sizes}
        rep.print(f"growth {name:6s} per frame: {growth(sizes, per)}")
    if arg is not None:
        base_p = min(args.planes)
        line = ", ".join(f"{p}: {rep.figure(f'map.sweep.planes{p}.ms', ms[('sweep', plane_n, p)], '.2f')} ms"
                         for p in args.planes)
        rep.print(f"sweep at {plane_n} drones by depth planes ({arg}): {line}; x"
                  f"{ms[('sweep', plane_n, max(args.planes))] / ms[('sweep', plane_n, base_p)]:.2f} from "
                  f"{base_p} to {max(args.planes)} planes")
    rep.print("(messages/frame: directed neighbour edges of a frame; a spatial message's bytes do not depend on the "
              "swarm size, so bytes per frame grow with the edges)")


if __name__ == "__main__":
    sys.exit(main())
