"""Weather corruptions after ImageNet-C: fog (plasma fractal) and snow.

Severity constants and the order of the random draws follow ``imagecorruptions``
1.1.2; every random number comes from the view's ``rng``.  Resampling uses NumPy
(linear, corner-aligned as ``scipy.ndimage.zoom(order=1)``) and the snow streaks
one ``cv2.filter2D`` with the line kernel of the reference's shift-and-add motion
blur (replicated border).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .blur import line_taps
from .registry import register, to_uint8

FOG = ((1.5, 2.0), (2.0, 2.0), (2.5, 1.7), (2.5, 1.5), (3.0, 1.4))  # (strength, wibble decay)
# (mean, std, zoom, threshold, blur radius, blur sigma, image weight)
SNOW = ((0.1, 0.3, 3, 0.5, 10, 4, 0.8),
        (0.2, 0.3, 2, 0.5, 12, 4, 0.7),
        (0.55, 0.3, 4, 0.9, 12, 8, 0.7),
        (0.55, 0.3, 4.5, 0.85, 12, 8, 0.65),
        (0.55, 0.3, 2.5, 0.85, 12, 12, 0.55))


# ---------------------------------------------------------------- fog

def plasma_fractal(mapsize: int, decay: float, rng: np.random.Generator) -> np.ndarray:
    """Periodic diamond-square height map, (mapsize, mapsize) float64 in 0..1.

    ``mapsize`` is a power of two.  At each level the new points are the mean of
    their four neighbours (wrapping around) plus ``w * U(-w, w)``; ``w`` starts at
    100 and is divided by ``decay`` per level (ImageNet-C's recipe)."""
    if mapsize < 2 or mapsize & (mapsize - 1):
        raise ValueError(f"mapsize must be a power of two >= 2, got {mapsize}")
    m = np.zeros((mapsize, mapsize), dtype=np.float64)
    w = 100.0
    step = mapsize
    while step >= 2:
        h = step // 2
        grid = m[0::step, 0::step]                       # known points
        # square step: centre of each cell from its four corners
        acc = grid + np.roll(grid, -1, axis=0)
        acc = acc + np.roll(acc, -1, axis=1)
        m[h::step, h::step] = acc / 4 + w * rng.uniform(-w, w, acc.shape)
        # diamond step: edge midpoints from two corners and two centres
        cen = m[h::step, h::step]
        top = (cen + np.roll(cen, 1, axis=0)) + (grid + np.roll(grid, -1, axis=1))
        m[0::step, h::step] = top / 4 + w * rng.uniform(-w, w, top.shape)
        left = (cen + np.roll(cen, 1, axis=1)) + (grid + np.roll(grid, -1, axis=0))
        m[h::step, 0::step] = left / 4 + w * rng.uniform(-w, w, left.shape)
        step = h
        w /= decay
    m -= m.min()
    m /= m.max()
    return m


def _next_pow2(n: int) -> int:
    return max(2, 1 << (int(n) - 1).bit_length())


@register("fog", "ImageNet-C fog: diamond-square plasma fractal added, image darkened to keep range",
          params=("mapsize",))
def fog(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    strength, decay = FOG[severity - 1]
    h, w = image.shape[:2]
    mapsize = _next_pow2(max(h, w))  # 256 for 224x224; larger images get a larger map
    frac = plasma_fractal(mapsize, decay, rng)[:h, :w].astype(np.float32)
    x = image.astype(np.float32) * np.float32(1 / 255)
    peak = float(x.max())
    scale = np.float32(255.0 * peak / (peak + strength))
    x += np.float32(strength) * frac[..., None]
    return to_uint8(np.minimum(x * scale, 255.0)), {"mapsize": float(mapsize)}


# ---------------------------------------------------------------- snow

def _zoom_linear(a: np.ndarray, out_shape: tuple[int, int]) -> np.ndarray:
    """Bilinear resize with corner-aligned grids (``scipy.ndimage.zoom(order=1)``)."""
    def axis(n_in: int, n_out: int):
        pos = np.arange(n_out) * ((n_in - 1) / (n_out - 1)) if n_out > 1 else np.zeros(1)
        lo = np.minimum(np.floor(pos).astype(np.intp), n_in - 1)
        hi = np.minimum(lo + 1, n_in - 1)
        return lo, hi, pos - lo
    y0, y1, fy = axis(a.shape[0], out_shape[0])
    x0, x1, fx = axis(a.shape[1], out_shape[1])
    rows = a[y0] * (1 - fy)[:, None] + a[y1] * fy[:, None]
    return rows[:, x0] * (1 - fx) + rows[:, x1] * fx


def _centre_zoom(a: np.ndarray, z: float) -> np.ndarray:
    """Crop the centre 1/z of ``a`` and zoom it by ``z``; the result may be a pixel
    or two larger than ``a`` (cropped by the caller, as in ImageNet-C)."""
    h, w = a.shape
    ch, cw = int(math.ceil(h / z)), int(math.ceil(w / z))
    top, left = (h - ch) // 2, (w - cw) // 2
    return _zoom_linear(a[top:top + ch, left:left + cw], (int(round(ch * z)), int(round(cw * z))))


def line_kernel(radius: int, sigma: float, angle: float) -> tuple[np.ndarray, tuple[int, int]]:
    """The motion-blur line (:func:`swarmgen.corrupt.blur.line_taps`) as a dense kernel
    and anchor for one ``cv2.filter2D`` call (the snow layer is blurred once per image)."""
    wts, oy, ox = line_taps(radius, sigma, angle)
    x0, y0 = ox.min(), oy.min()
    k = np.zeros((oy.max() - y0 + 1, ox.max() - x0 + 1), dtype=np.float32)
    np.add.at(k, (oy - y0, ox - x0), wts)
    return k, (int(-x0), int(-y0))


@register("snow", "ImageNet-C snow: zoomed thresholded noise flakes, motion-blurred, over a whitened image",
          params=("angle",))
def snow(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    mean, std, zoom, thresh, radius, sigma, keep = SNOW[severity - 1]
    h, w = image.shape[:2]
    x = image.astype(np.float32) * np.float32(1 / 255)

    layer = rng.normal(mean, std, size=(h, w))
    layer = _centre_zoom(layer, zoom)
    layer[layer < thresh] = 0
    np.clip(layer, 0, 1, out=layer)
    angle = float(rng.uniform(-135, -45))
    kernel, anchor = line_kernel(radius, sigma, angle)
    layer = cv2.filter2D(layer.astype(np.float32), -1, kernel, anchor=anchor,
                         borderType=cv2.BORDER_REPLICATE)
    layer = np.rint(layer[:h, :w] * 255) * np.float32(1 / 255)  # 8-bit flakes, as the reference
    flakes = (layer + layer[::-1, ::-1])[..., None]

    gray = cv2.cvtColor(x, cv2.COLOR_RGB2GRAY)[..., None]
    x = np.float32(keep) * x + np.float32(1 - keep) * np.maximum(x, gray * np.float32(1.5) + np.float32(0.5))
    x += flakes
    return to_uint8(np.clip(x, 0, 1) * np.float32(255)), {"angle": angle}
