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


def colorize_normals(normals: np.ndarray) -> np.ndarray:
    """Unit normals (..., 3) in the camera frame -> (..., 3) uint8 RGB = round((n + 1) / 2 * 255)
    (the common normal-map coding: x right -> red, y down -> green, z forward -> blue);
    zero vectors (nothing hit) get :data:`INVALID_DEPTH_RGB`."""
    n = np.asarray(normals, np.float64)
    out = np.clip(np.round((n + 1.0) * 127.5), 0, 255).astype(np.uint8)
    out[~np.any(n != 0, axis=-1)] = INVALID_DEPTH_RGB
    return out


def _flow_wheel() -> np.ndarray:
    """(55, 3) float64 colours of the Middlebury flow colour wheel (Baker et al., 2011):
    red -> yellow -> green -> cyan -> blue -> magenta -> red in 15 + 6 + 4 + 11 + 13 + 6 steps."""
    RY, YG, GC, CB, BM, MR = 15, 6, 4, 11, 13, 6
    ramps = [(RY, (255, 0, 0), (255, 255, 0)), (YG, (255, 255, 0), (0, 255, 0)), (GC, (0, 255, 0), (0, 255, 255)),
             (CB, (0, 255, 255), (0, 0, 255)), (BM, (0, 0, 255), (255, 0, 255)), (MR, (255, 0, 255), (255, 0, 0))]
    rows = []
    for n, a, b in ramps:
        t = np.floor(255 * np.arange(n) / n)[:, None] / 255
        rows.append(np.asarray(a, float) + t * (np.asarray(b, float) - np.asarray(a, float)))
    return np.concatenate(rows)


def colorize_flow(flow: np.ndarray, max_norm: float | None = None, invalid: np.ndarray | None = None) -> np.ndarray:
    """Optical flow (..., H, W, 2) pixels -> (..., H, W, 3) uint8 on the Middlebury colour
    wheel: hue = direction, saturation = length / ``max_norm`` (default: the largest
    length over the whole array; lengths beyond it are darkened, as in the reference
    code).  Written here because torchvision's ``flow_to_image`` (the reference the tests
    compare with) needs torch, which the tools do not; ``invalid`` pixels are white."""
    f = np.asarray(flow, np.float32)  # float32 throughout, like the reference
    u, v = f[..., 0], f[..., 1]
    norm = np.sqrt(u * u + v * v)
    if max_norm is None:
        max_norm = float(norm.max()) if norm.size else 0.0
    eps = np.finfo(np.float32).eps
    u, v = u / np.float32(max_norm + eps), v / np.float32(max_norm + eps)
    wheel = _flow_wheel().astype(np.float32)
    ncols = len(wheel)
    rad = np.sqrt(u * u + v * v)
    a = np.arctan2(-v, -u) / np.float32(np.pi)
    fk = (a + 1) / 2 * (ncols - 1)
    k0 = np.floor(fk).astype(np.int32)
    k1 = k0 + 1
    k1[k1 == ncols] = 0
    w = (fk - k0)[..., None]
    col = (1 - w) * wheel[k0] / 255.0 + w * wheel[k1] / 255.0
    inside = (rad <= 1)[..., None]
    col = np.where(inside, 1 - rad[..., None] * (1 - col), col * 0.75)
    out = np.floor(255 * col).astype(np.uint8)
    if invalid is not None:
        out[np.asarray(invalid, bool)] = INVALID_DEPTH_RGB
    return out


COVIS_CMAP = "viridis"


def colorize_count(count: np.ndarray, vmax: int, invalid: np.ndarray | None = None, cmap: str = COVIS_CMAP) -> np.ndarray:
    """Counts (..., H, W) 0..vmax (e.g. how many other drones see a pixel) -> (..., H, W, 3)
    uint8 through ``cmap`` (level round(count / vmax * 255)); ``invalid`` pixels white."""
    c = np.asarray(count, np.float64)
    level = np.clip(np.round(c / max(vmax, 1) * 255), 0, 255).astype(np.intp)
    out = depth_lut(cmap)[level]
    if invalid is not None:
        out[np.asarray(invalid, bool)] = INVALID_DEPTH_RGB
    return out
