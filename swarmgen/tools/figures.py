"""Input / ground truth / prediction sheet of a model's output (``swarmgen eval --visualize``).

:func:`prediction_sheet` takes arrays only (no dataset, no torch), so the trainer calls
it with whatever its model predicted.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .palette import DEPTH_CMAP, colorize_depth, colorize_segmentation, depth_range
from .preview import MAX_COLS, sheet_grid
from .sheet import TileSheet, tile_size

ROWS = ("input RGB", "ground truth depth", "predicted depth", "ground truth classes", "predicted classes")


def _check(name: str, a: np.ndarray, shape: tuple) -> np.ndarray:
    a = np.asarray(a)
    if a.shape != shape:
        raise ValueError(f"prediction_sheet: {name} must have shape {shape}, got {a.shape}")
    return a


def prediction_grid(rgb, gt_depth, gt_seg, pred_depth, pred_seg, classes: list[dict], title: str = "",
                    max_cols: int = MAX_COLS) -> TileSheet:
    """The sheet of :func:`prediction_sheet` (not saved): drone d is in band
    b = d // cols, column d % cols; band b's rows 5b .. 5b+4 are :data:`ROWS`."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 4 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"prediction_sheet: rgb must be (N, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    n, h, w = rgb.shape[:3]
    gt_depth = _check("gt_depth", gt_depth, (n, h, w)).astype(np.float64)
    pred_depth = _check("pred_depth", pred_depth, (n, h, w)).astype(np.float64)
    gt_seg = _check("gt_seg", gt_seg, (n, h, w))
    pred_seg = _check("pred_seg", pred_seg, (n, h, w))
    vmin, vmax = depth_range(gt_depth, pred_depth)  # one scale for truth and prediction
    gt_d = colorize_depth(gt_depth, vmin, vmax)
    pr_d = colorize_depth(pred_depth, vmin, vmax)
    gt_s = colorize_segmentation(gt_seg, classes)
    pr_s = colorize_segmentation(pred_seg, classes)
    bands, cols = sheet_grid(n, max_cols)
    sheet = TileSheet(5 * bands, cols, tile_size(h, w), title=title)
    for d in range(n):
        b, c = divmod(d, cols)
        for k, img in enumerate((rgb[d], gt_d[d], pr_d[d], gt_s[d], pr_s[d])):
            sheet.put(5 * b + k, c, img, f"drone {d}")
    for b in range(bands):
        for k, label in enumerate(ROWS):
            sheet.row_label(5 * b + k, label)
    sheet.depth_bar(vmin, vmax, DEPTH_CMAP, "white = invalid ground truth")
    sheet.class_legend(classes)
    return sheet


def prediction_sheet(rgb: np.ndarray, gt_depth: np.ndarray, gt_seg: np.ndarray, pred_depth: np.ndarray,
                     pred_seg: np.ndarray, classes: list[dict], path: str | os.PathLike,
                     title: str = "") -> Path:
    """Write a PNG of rows input / ground truth / prediction for each drone.

    rgb : (N, H, W, 3) uint8 input views
    gt_depth : (N, H, W) float metres, 0 = invalid (drawn white)
    gt_seg, pred_seg : (N, H, W) int class ids (ids outside ``classes`` drawn magenta)
    pred_depth : (N, H, W) float metres, drawn on the same colour scale as gt_depth
    classes : [{"id", "name", "color"}] (a shard's ``classes`` attribute)
    Returns ``path``; ValueError on mismatched shapes.
    """
    return prediction_grid(rgb, gt_depth, gt_seg, pred_depth, pred_seg, classes, title).save(path)
