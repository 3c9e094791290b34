"""One view under every condition of its scene, side by side (``swarmgen plot conditions``).

Pure plotting: it takes the rendered views as arrays (the CLI renders them with
``swarmgen.pipeline.conditions.condition_views``; tools never import the renderer).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..sheet import TileSheet, tile_size

MAX_COLS = 3


def _caption(name: str, attrs: dict) -> str:
    vis = attrs.get("visibility", "inf")
    air = "clear air" if vis == "inf" else f"visibility {float(vis):g} m"
    sun = attrs.get("sun", {})
    return f"{name}: sun {sun.get('elevation', 0):g}° up, {air}"


def conditions_sheet(views: list[tuple[str, np.ndarray, dict]], title: str = "",
                     max_cols: int = MAX_COLS) -> TileSheet:
    """Tile k (row k // cols, column k % cols) is ``views[k]``: (condition name,
    rgb (H, W, 3) uint8, condition attrs as stored in a shard)."""
    if not views:
        raise ValueError("conditions_sheet: no views")
    h, w = np.asarray(views[0][1]).shape[:2]
    cols = min(len(views), max_cols)
    rows = math.ceil(len(views) / cols)
    sheet = TileSheet(rows, cols, tile_size(h, w), title=title, row_label_width=8, footer=False)
    for k, (name, rgb, attrs) in enumerate(views):
        r, c = divmod(k, cols)
        sheet.put(r, c, np.asarray(rgb, np.uint8), _caption(name, attrs))
    return sheet


def plot_conditions(views: list[tuple[str, np.ndarray, dict]], out: str | os.PathLike,
                    title: str = "") -> Path:
    """Write :func:`conditions_sheet` of ``views`` to PNG ``out``; returns the path."""
    return conditions_sheet(views, title).save(out)
