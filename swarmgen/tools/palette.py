"""Colours for pictures: depth through a colour map, class ids through the class table.

Arrays in, (..., 3) uint8 RGB out, so every picture (contact sheet, video frame,
prediction sheet, AirSim segmentation PNG) colours the same data the same way.
"""

from __future__ import annotations

import numpy as np

DEPTH_CMAP = "turbo"
INVALID_DEPTH_RGB = (255, 255, 255)  # white: not in the turbo map, reads as "nothing"
UNKNOWN_CLASS_RGB = (255, 0, 255)    # magenta: an id the class table does not name


def depth_range(*depths: np.ndarray) -> tuple[float, float]:
    """(min, max) metres over the valid (> 0, finite) pixels of all arrays; (0, 1) if none."""
    vals = [d[(d > 0) & np.isfinite(d)] for d in map(np.asarray, depths)]
    vals = [v for v in vals if v.size]
    if not vals:
        return 0.0, 1.0
    lo, hi = float(min(v.min() for v in vals)), float(max(v.max() for v in vals))
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def depth_lut(cmap: str = DEPTH_CMAP, n: int = 256) -> np.ndarray:
    """(n, 3) uint8 RGB samples of matplotlib colour map ``cmap`` (near = index 0)."""
    import matplotlib

    return np.round(matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, n))[:, :3] * 255).astype(np.uint8)


def colorize_depth(depth: np.ndarray, vmin: float, vmax: float, cmap: str = DEPTH_CMAP,
                   invalid: np.ndarray | None = None) -> np.ndarray:
    """Depth (..., H, W) metres -> (..., H, W, 3) uint8 through ``cmap`` over [vmin, vmax].

    Pixels with depth <= 0 or not finite (or ``invalid`` True) get :data:`INVALID_DEPTH_RGB`.
    The map is sampled at 256 levels: level = round((d - vmin) / (vmax - vmin) * 255), clipped.
    """
    d = np.asarray(depth, np.float64)
    bad = ~((d > 0) & np.isfinite(d))
    if invalid is not None:
        bad |= np.asarray(invalid, bool)
    span = max(vmax - vmin, 1e-12)
    level = np.clip(np.round((np.where(bad, vmin, d) - vmin) / span * 255.0), 0, 255).astype(np.intp)
    out = depth_lut(cmap)[level]
    out[bad] = INVALID_DEPTH_RGB
    return out


def class_lut(classes: list[dict]) -> np.ndarray:
    """(256, 3) uint8: colour of each class id 0..255; ids not in the table are magenta."""
    lut = np.tile(np.array(UNKNOWN_CLASS_RGB, np.uint8), (256, 1))
    for c in classes:
        lut[int(c["id"])] = c["color"]
    return lut


def colorize_segmentation(seg: np.ndarray, classes: list[dict]) -> np.ndarray:
    """Class ids (..., H, W) -> (..., H, W, 3) uint8 class colours (unknown ids magenta)."""
    s = np.asarray(seg)
    ids = np.clip(s, 0, 255).astype(np.intp)
    out = class_lut(classes)[ids]
    out[(s < 0) | (s > 255)] = UNKNOWN_CLASS_RGB
    return out
