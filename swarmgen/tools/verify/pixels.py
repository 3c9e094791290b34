"""The per-pixel checks of a shard's views, run frame by frame (constant memory).

Each frame check is a small function ``fn(ctx, k, views)`` of local frame ``k`` whose
``views`` hold the frame's (N, H, W) ``depth``, ``segmentation`` and ``instance``;
it returns ``(kind, mask)`` pairs, mask (N, ...) True at the offending pixels (or
drones).  :func:`check_pixels` runs them all over every frame (decoding every image
chunk, rgb too) and reports each kind once: its count and first place, by global
frame number.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .contents import class_ids, fine_coarse
from .context import RENDER_FIX, ShardContext

NORMAL_TOL = 2e-3  # |n| of a stored float16 unit normal is within 1 +- 2e-3
Flags = list[tuple[str, np.ndarray]]


def depth_values(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Depth is finite and >= 0 metres (0 = invalid)."""
    d = v["depth"]
    return [("depth NaN", np.isnan(d)), ("depth infinite", np.isinf(d)), ("depth negative", d < 0)]


def class_id_values(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Every segmentation id is in the class table (attribute classes)."""
    if "class_ids" not in ctx.cache:
        ctx.cache["class_ids"] = class_ids(ctx)
    return [("segmentation class id not in the class table", ~np.isin(v["segmentation"], ctx.cache["class_ids"]))]


def instance_id_values(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Every instance id is in the instance table (attribute instance_classes, where present)."""
    if "n_instances" not in ctx.cache:
        table = ctx.json_attr("instance_classes")
        ctx.cache["n_instances"] = None if table is None else len(table)
    n = ctx.cache["n_instances"]
    return [] if n is None else [("instance id beyond the instance table", v["instance"] >= n)]


def depth_instance_agree(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Depth is 0 exactly where nothing was hit (instance 0)."""
    return [("depth == 0 differs from instance == 0", (v["depth"] == 0) != (v["instance"] == 0))]


def normals(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Unit normals where something was hit, zero elsewhere."""
    if "normals" not in ctx.f:
        return []
    hit = v["depth"] > 0
    length = np.linalg.norm(ctx.f["normals"][k].astype(np.float32), axis=-1)
    return [("normal not of unit length", (np.abs(length - 1) > NORMAL_TOL) & hit),
            ("normal where nothing was hit", (length > 0) & ~hit)]


def flow(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Finite flow; flags 0..7 whose surface bit is depth > 0."""
    if "flow_valid" not in ctx.f:
        return []
    valid = ctx.f["flow_valid"][k]                                       # (N, H, W, 2)
    out = [("flow flags beyond 7", (valid > 7).any(-1)),
           ("flow surface flag differs from depth > 0", ((valid & 1) != (v["depth"] > 0)[..., None]).any(-1))]
    return out + [(f"{name} not finite", ~np.isfinite(ctx.f[name][k]).all(-1))
                  for name in ("flow_forward", "flow_backward") if name in ctx.f]


def covisibility(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Co-visibility bits of drones 0..N-1 other than the pixel's own, none where nothing was hit."""
    if "covisibility" not in ctx.f:
        return []
    N = ctx.m.n_drones
    bits = ctx.f["covisibility"][k].astype(np.uint64)                   # (N, H, W)
    own = (bits >> np.arange(N, dtype=np.uint64)[:, None, None]) & np.uint64(1)
    beyond = (bits >> np.uint64(N)) != 0 if N < 64 else np.zeros(bits.shape, bool)
    return [("co-visibility bit of a drone beyond the swarm", beyond),
            ("co-visibility bit of the pixel's own drone", own == 1),
            ("co-visibility where nothing was hit", (bits != 0) & ~(v["depth"] > 0))]


def overlap(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Overlap fractions in [0, 1] with a unit diagonal."""
    if "overlap" not in ctx.f:
        return []
    o = ctx.f["overlap"][k]                                              # (N, N)
    return [("overlap outside [0, 1]", ~((o >= 0) & (o <= 1))), ("overlap diagonal not 1", (np.diag(o) != 1)[:, None])]


def fine_classes(ctx: ShardContext, k: int, v: dict) -> Flags:
    """Fine class ids in the fine table whose coarse class is the pixel's segmentation id."""
    if "segmentation_fine" not in ctx.f:
        return []
    if "coarse_of_fine" not in ctx.cache:
        ctx.cache["coarse_of_fine"] = fine_coarse(ctx)
    lut = ctx.cache["coarse_of_fine"]
    fine = ctx.f["segmentation_fine"][k]
    return [("fine class id not in the fine table", fine >= len(lut)),
            ("fine class's coarse class differs from segmentation",
             lut[np.minimum(fine, len(lut) - 1)] != v["segmentation"])]


def label_fractions(ctx: ShardContext, k: int, v: dict) -> Flags:
    """visible_fraction and truncation in [0, 1]."""
    out = []
    for name in ("visible_fraction", "truncation"):
        if name in ctx.f:
            x = ctx.f[name][k]
            out.append((f"{name} outside [0, 1]", ~((x >= 0) & (x <= 1))))
    return out


@dataclass(frozen=True)
class FrameCheck:
    name: str
    fn: Callable[[ShardContext, int, dict], Flags]


FRAME_CHECKS: tuple[FrameCheck, ...] = (
    FrameCheck("depth_values", depth_values),
    FrameCheck("class_ids", class_id_values),
    FrameCheck("instance_ids", instance_id_values),
    FrameCheck("depth_instance", depth_instance_agree),
    FrameCheck("normals", normals),
    FrameCheck("flow", flow),
    FrameCheck("covisibility", covisibility),
    FrameCheck("overlap", overlap),
    FrameCheck("fine_classes", fine_classes),
    FrameCheck("label_fractions", label_fractions),
)
VIEWS = ("depth", "segmentation", "instance", "rgb")


def check_pixels(ctx: ShardContext) -> Iterator[tuple[str, str, str]]:
    """Every view decodes (rgb included) and passes :data:`FRAME_CHECKS`, frame by frame;
    yields (check name, message, fix) per kind of finding."""
    seen: dict[tuple[str, str], list] = {}
    for k in range(ctx.n_frames):
        views = {}
        for name in VIEWS:
            try:
                views[name] = ctx.f[name][k]
            except OSError as e:
                yield "decode", f"unreadable data in dataset {name!r} at frame {ctx.frame_start + k} ({e})", RENDER_FIX
                return
        for c in FRAME_CHECKS:
            try:
                flags = c.fn(ctx, k, views)
            except OSError as e:
                yield "decode", f"unreadable data at frame {ctx.frame_start + k} ({c.name}: {e})", RENDER_FIX
                return
            for kind, mask in flags:
                if mask.any():
                    entry = seen.setdefault((c.name, kind), [0, ctx.at(mask, local=k)])
                    entry[0] += int(mask.sum())
    for (name, kind), (count, where) in seen.items():
        yield name, f"{count} pixel(s) with {kind} (first at {where})", RENDER_FIX
