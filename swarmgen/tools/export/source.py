"""Every view of a dataset in frame order, with its stored variants, block by block."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...config import SwarmgenError
from ...store import Manifest, ShardData, ShardError, ShardReader, identity_difference, read_variant

BLOCK = 8  # frames decoded at once (bounded memory whatever the shard size)


@dataclass(frozen=True, eq=False)
class Block:
    """Frames ``frames`` (global) of shard ``shard``: ``data`` all modalities, ``variants``
    key -> (F, N, H, W, 3) uint8, ``classes`` the class table."""

    shard: int
    frames: np.ndarray
    data: ShardData
    variants: dict
    classes: list


def complete_manifest(m: Manifest, directory) -> None:
    """Refuse to export a dataset with unrendered shards, unfinished variants, or a shard
    that is not what the manifest says (against the format's spec, or another dataset's).

    Every shard is opened (``ShardReader`` checks each dataset's dtype and shape on open)
    and its identity attributes compared with the manifest before anything is written,
    so a bad file is refused with OUT untouched rather than after half an export."""
    missing = [i for i in range(m.n_shards) if i not in m.shards]
    if missing:
        raise SwarmgenError(f"{directory}: shard {missing[0]} is not rendered yet; finish the dataset "
                            "(rerun `swarmgen render` with the same --out) before exporting")
    for key, v in m.variants.items():
        if len(v["shards"]) != m.n_shards:
            raise SwarmgenError(f"{directory}: variant {key} is incomplete; rerun `swarmgen corrupt` first")
    for i, rec in sorted(m.shards.items()):
        path = Path(directory) / rec["file"]
        with ShardReader(path) as r:
            differs = identity_difference(r.attrs, m.shard_identity(i))
            if differs is not None:
                raise ShardError(f"{path}: attribute {differs} (a shard of another dataset?); delete it and rerun "
                                 "`swarmgen render` with the same --out")


def blocks(directory: str | Path, m: Manifest) -> Iterator[Block]:
    directory = Path(directory)
    for i in sorted(m.shards):
        rec = m.shards[i]
        with ShardReader(directory / rec["file"]) as r:
            classes = json.loads(r.attrs["classes"])
            for k in range(0, rec["frame_stop"] - rec["frame_start"], BLOCK):
                sel = slice(k, min(k + BLOCK, rec["frame_stop"] - rec["frame_start"]))
                data = r.read(frames=sel)
                var = {key: read_variant(directory / v["shards"][i]["file"], frames=sel).rgb
                       for key, v in sorted(m.variants.items())}
                yield Block(i, np.arange(rec["frame_start"] + sel.start, rec["frame_start"] + sel.stop),
                            data, var, classes)
