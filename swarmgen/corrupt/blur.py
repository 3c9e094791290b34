"""Motion blur, as ImageNet-C / imagecorruptions define it, computed fast.

The reference blurs with a one-sided Gaussian line kernel: ``width = 2*radius + 1``
taps ``k_i = exp(-i^2 / (2 sigma^2)) / sum``, tap i reading the pixel offset by
``(-dx_i, -dy_i)`` with ``dx_i = -ceil(i cos(a) - 0.5)``, ``dy_i = -ceil(i sin(a) - 0.5)``
(edge pixels replicated), the angle a drawn uniformly in [-45, 45] degrees.

The reference shifts and accumulates the whole image once per tap in float64.  Here
taps landing on the same offset are merged and grouped by row offset; a long group
(near-horizontal lines) is one horizontal FIR pass (OpenCV, SIMD) over a
replicate-padded float32 copy, a short one a fused multiply-add per tap on views of
that copy (no per-tap image copies).  Same sums, float32
accumulation: results agree with the reference to ~1e-4 before rounding.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .registry import register

MOTION_BLUR = [(10, 3), (15, 5), (15, 8), (15, 12), (20, 15)]  # (radius, sigma) per severity
FIR_MIN_TAPS = 6  # measured: below this many taps in a row, per-tap scaleAdd beats a FIR call


def line_taps(radius: int, sigma: float, angle: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights (T,) float64 and source offsets (rows (T,), cols (T,)) int of the blur line.

    Output pixel (r, c) is ``sum_i w_i * image[clamp(r + rows_i), clamp(c + cols_i)]``.
    """
    width = 2 * radius + 1
    i = np.arange(width)
    w = np.exp(-(i ** 2) / (2.0 * sigma ** 2))
    w /= w.sum()
    s, c = math.sin(math.radians(angle)), math.cos(math.radians(angle))
    rows = np.ceil(i * s - 0.5).astype(int)  # = -dy_i
    cols = np.ceil(i * c - 0.5).astype(int)  # = -dx_i
    return w, rows, cols


def line_blur(image: np.ndarray, radius: int, sigma: float, angle: float) -> np.ndarray:
    """(H, W, C) uint8 -> (H, W, C) float32 motion-blurred (0..255, not rounded)."""
    w, rows, cols = line_taps(radius, sigma, angle)
    H, W = image.shape[:2]
    keep = (np.abs(rows) < H) & (np.abs(cols) < W)  # the reference stops at the image size
    if not keep.all():
        stop = int(np.argmin(keep))
        w, rows, cols = w[:stop], rows[:stop], cols[:stop]
    top, bottom = max(0, -rows.min()), max(0, rows.max())
    right = max(0, cols.max())
    pad = cv2.copyMakeBorder(image, top, bottom, 0, right, cv2.BORDER_REPLICATE).astype(np.float32)
    offsets, inverse = np.unique(np.stack([rows, cols], 1), axis=0, return_inverse=True)
    weights = np.bincount(inverse.ravel(), weights=w)  # taps landing on one pixel merged
    out = np.zeros(image.shape, np.float32)
    for r in np.unique(offsets[:, 0]):
        sel = offsets[:, 0] == r
        band = pad[top + r: top + r + H]  # source rows shifted by r
        if sel.sum() >= FIR_MIN_TAPS:  # a long horizontal run: one FIR pass
            kernel = np.zeros((1, offsets[sel, 1].max() + 1), np.float32)
            kernel[0, offsets[sel, 1]] = weights[sel]
            out += cv2.filter2D(band, -1, kernel, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[:, :W]
        else:  # a few taps: one fused multiply-add pass per tap
            for c, wt in zip(offsets[sel, 1], weights[sel]):
                cv2.scaleAdd(band[:, c: c + W], float(wt), out, dst=out)
    return out


def motion_blur(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    radius, sigma = MOTION_BLUR[severity - 1]
    angle = float(rng.uniform(-45, 45))
    # values lie in [0, 255]: convertScaleAbs rounds to nearest (as np.rint) and
    # saturates in one SIMD pass, the same result as to_uint8
    return cv2.convertScaleAbs(line_blur(image, radius, sigma, angle)), {"angle": angle}


register("mb", "motion blur (ImageNet-C): one-sided Gaussian line kernel, random angle in +-45 deg",
         params=("angle",))(motion_blur)
