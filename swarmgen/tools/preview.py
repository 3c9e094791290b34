"""Contact sheet of every drone at one frame: RGB, depth, segmentation (``swarmgen preview``).

Layout (like the paper's Fig. 6): drones in columns (at most :data:`MAX_COLS` per band),
each band three rows -- RGB (or a stored corrupted variant), depth through a colour map
with a shared scale bar (invalid pixels white), classes in their palette colours with a
legend.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .palette import DEPTH_CMAP, colorize_depth, colorize_segmentation, depth_range
from .sheet import TileSheet, tile_size
from .views import FrameViews, read_frame

MAX_COLS = 8
ROWS = ("RGB", "depth", "classes")


def sheet_grid(n_drones: int, max_cols: int = MAX_COLS) -> tuple[int, int]:
    """(bands, columns) of a sheet of ``n_drones``; drone d is in band d // cols, column d % cols."""
    cols = min(n_drones, max_cols)
    return math.ceil(n_drones / cols), cols


def contact_sheet(views: FrameViews, title: str = "", max_cols: int = MAX_COLS) -> TileSheet:
    """The contact sheet of ``views``; drone d's RGB is tile (3 * (d // cols), d % cols),
    its depth the tile below, its classes the one below that."""
    n, h, w = views.rgb.shape[:3]
    bands, cols = sheet_grid(n, max_cols)
    sheet = TileSheet(3 * bands, cols, tile_size(h, w), title=title)
    vmin, vmax = depth_range(views.depth)
    depth_rgb = colorize_depth(views.depth, vmin, vmax)
    seg_rgb = colorize_segmentation(views.segmentation, views.classes)
    rgb_label = "RGB" if views.variant is None else f"RGB {views.variant}"
    for d in range(n):
        b, c = divmod(d, cols)
        sheet.put(3 * b, c, views.rgb[d], f"drone {d}")
        sheet.put(3 * b + 1, c, depth_rgb[d], f"drone {d}")
        sheet.put(3 * b + 2, c, seg_rgb[d], f"drone {d}")
    for b in range(bands):
        for k, label in enumerate((rgb_label, "depth", "classes")):
            sheet.row_label(3 * b + k, label)
    sheet.depth_bar(vmin, vmax, DEPTH_CMAP)
    sheet.class_legend(views.classes)
    return sheet


def default_path(directory: str | os.PathLike, kind: str, frame: int | None = None, suffix: str = ".png") -> Path:
    """``<dataset name>-<kind>[-f<frame>].png`` in the current directory."""
    name = Path(directory).resolve().name
    tail = f"-f{frame:05d}" if frame is not None else ""
    return Path(f"{name}-{kind}{tail}{suffix}")


def preview(directory: str | os.PathLike, frame: int | None = None, variant: str | None = None,
            out: str | os.PathLike | None = None) -> Path:
    """Write the contact sheet of ``frame`` (default: a middle frame) of dataset ``directory``;
    ``variant`` (``"mb/3"``) shows a stored corrupted RGB set.  Returns the PNG path."""
    views = read_frame(directory, frame, variant)
    where = Path(directory).resolve().name
    title = f"{where}: frame {views.frame} (t = {views.time:.2f} s), {views.n_drones} drones"
    if variant:
        title += f", RGB corrupted {variant}"
    sheet = contact_sheet(views, title)
    tag = "preview" if variant is None else f"preview-{variant.replace('/', '-')}"
    return sheet.save(out or default_path(directory, tag, views.frame))
