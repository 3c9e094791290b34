"""Contact sheet of every drone at one frame: RGB, depth, segmentation (``swarmgen preview``).

Layout (like the paper's Fig. 6): drones in columns (at most :data:`MAX_COLS` per band),
each band three rows -- RGB (or a stored corrupted variant), depth through a colour map
with a shared scale bar (invalid pixels white), classes in their palette colours with a
legend -- and one more row per optional truth the dataset holds: surface normals as
RGB ((n + 1) / 2), forward flow on the Middlebury colour wheel (one scale for the
sheet, invalid flow white), and how many other drones see each pixel (co-visibility
count, 0..N-1 through viridis).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .palette import (
    DEPTH_CMAP,
    colorize_count,
    colorize_depth,
    colorize_flow,
    colorize_normals,
    colorize_segmentation,
    depth_range,
)
from .sheet import TileSheet, tile_size
from .views import FrameViews, read_frame

MAX_COLS = 8
ROWS = ("RGB", "depth", "classes")


def sheet_grid(n_drones: int, max_cols: int = MAX_COLS) -> tuple[int, int]:
    """(bands, columns) of a sheet of ``n_drones``; drone d is in band d // cols, column d % cols."""
    cols = min(n_drones, max_cols)
    return math.ceil(n_drones / cols), cols


def truth_rows(views: FrameViews) -> list[tuple[str, np.ndarray]]:
    """The extra rows of the optional truths ``views`` holds: (label, (N, H, W, 3) uint8)."""
    rows = []
    t = views.truths
    if "normals" in t:
        rows.append(("normals", colorize_normals(t["normals"])))
    if "flow_forward" in t:
        valid = t["flow_valid"][..., 0] == 7 if "flow_valid" in t else views.depth > 0
        flow = np.where(valid[..., None], t["flow_forward"], 0)
        top = float(np.linalg.norm(flow, axis=-1).max()) if flow.size else 0.0
        rows.append((f"flow to t+1 (wheel: {top:.1f} px)", colorize_flow(flow, top, invalid=~valid)))
    if "covisibility" in t:
        n = views.n_drones
        bits = t["covisibility"].astype(np.uint64)
        count = sum((bits >> np.uint64(j)) & np.uint64(1) for j in range(n))  # popcount (numpy < 2 too)
        rows.append((f"seen by (0..{n - 1} others)", colorize_count(count, n - 1, invalid=views.depth <= 0)))
    return rows


def contact_sheet(views: FrameViews, title: str = "", max_cols: int = MAX_COLS) -> TileSheet:
    """The contact sheet of ``views``; with R rows per band (3, plus one per optional
    truth), drone d's RGB is tile (R * (d // cols), d % cols), its depth the tile below,
    its classes the one below that, then its truths (:func:`truth_rows`)."""
    n, h, w = views.rgb.shape[:3]
    bands, cols = sheet_grid(n, max_cols)
    extra = truth_rows(views)
    R = 3 + len(extra)
    sheet = TileSheet(R * bands, cols, tile_size(h, w), title=title)
    vmin, vmax = depth_range(views.depth)
    depth_rgb = colorize_depth(views.depth, vmin, vmax)
    seg_rgb = colorize_segmentation(views.segmentation, views.classes)
    rgb_label = "RGB" if views.variant is None else f"RGB {views.variant}"
    images = [views.rgb, depth_rgb, seg_rgb] + [img for _, img in extra]
    labels = [rgb_label, "depth", "classes"] + [label for label, _ in extra]
    for d in range(n):
        b, c = divmod(d, cols)
        for k, img in enumerate(images):
            sheet.put(R * b + k, c, img[d], f"drone {d}")
    for b in range(bands):
        for k, label in enumerate(labels):
            sheet.row_label(R * b + k, label)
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
