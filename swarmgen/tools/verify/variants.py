"""The checks of a stored variant file (``swarmgen corrupt``): made from this shard,
key and seed, of the dataset's format version, its rgb of the shard's dtype and shape,
every chunk readable, finite parameters."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np

from ...store import dtype_text, shape_text
from .context import VariantContext


def check_identity(ctx: VariantContext) -> Iterator[str]:
    """The corruption, intensity, shard index and seed the manifest records for this file."""
    a = ctx.attrs
    got = (a.get("corruption"), a.get("intensity"), a.get("shard_index"), a.get("seed"))
    if got != (ctx.v["corruption"], ctx.v["intensity"], ctx.index, ctx.m.seed):
        yield (f"foreign (holds {got[0]}/{got[1]} of shard {got[2]}, seed {got[3]}; the manifest expects "
               f"{ctx.key} of shard {ctx.index}, seed {ctx.m.seed})")


def check_format_version(ctx: VariantContext) -> Iterator[str]:
    """The dataset's format version."""
    if ctx.attrs.get("format_version") != ctx.m.format_version:
        yield f"format_version {ctx.attrs.get('format_version')} != the dataset's {ctx.m.format_version}"


def expected_rgb(ctx: VariantContext) -> tuple[int, ...] | None:
    rec = ctx.m.shards.get(ctx.index)
    if rec is None:
        return None
    cam = ctx.m.config["trajectory"]["camera"]
    return (rec["frame_stop"] - rec["frame_start"], ctx.m.n_drones, cam["height"], cam["width"], 3)


def check_spec(ctx: VariantContext) -> Iterator[str]:
    """rgb: uint8 of the shard's (F, N, H, W, 3)."""
    shape = expected_rgb(ctx)
    if shape is None:
        return
    ds = ctx.f.get("rgb")
    if ds is None or not hasattr(ds, "dtype"):
        yield f"dataset 'rgb': expected uint8 {shape_text(shape)}, found nothing (the dataset is missing)"
    elif ds.shape != shape or ds.dtype != np.uint8:
        yield f"dataset 'rgb': expected uint8 {shape_text(shape)}, found {dtype_text(ds.dtype)} {shape_text(ds.shape)}"


def check_decode(ctx: VariantContext) -> Iterator[str]:
    """Every rgb chunk decodes; the stored parameters are finite."""
    shape = expected_rgb(ctx)
    if shape is None:
        return
    for k in range(shape[0]):
        ctx.f["rgb"][k]
    try:
        names = json.loads(ctx.attrs.get("params", "[]"))
        for name in names:
            if not np.isfinite(ctx.f[name][()]).all():
                yield f"NaN/infinite values in parameter {name!r}"
    except (KeyError, ValueError) as e:
        yield f"unreadable parameters ({e})"
