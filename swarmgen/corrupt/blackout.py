"""A failed camera: the image lost (intensity 5) or a lens partly covered (1..4).

Intensity 5 is a lost image: every pixel 0 (a drone whose camera or link to its
camera failed still flies and talks; it has to predict from its neighbours' messages).

Intensities 1..4 are a lens cover, a dark soft-edged blob entering from one side of the
image and covering a fraction :data:`COVER` = 20 / 40 / 60 / 80 % of it:

- the side (0 top, 1 right, 2 bottom, 3 left) and the blob's place along it (a
  uniform 15..85 % of the side's length) are drawn from the view's generator, and so
  is the cover's grey level (uniform 0..10 of 255: a finger or a cap is near black,
  not exactly black);
- the blob is a disc whose centre lies outside the image, 30 % of the image's extent
  across that side beyond it, so its edge is a gentle curve; its opacity falls from 1
  to 0 across a soft band of :data:`SOFT` x min(H, W) pixels at the rim (out of focus:
  the cover is millimetres from the lens);
- the radius is found by bisection so that the mean opacity over the image equals the
  level's fraction (within 1e-4, for any image size); that measured mean is returned
  as ``coverage``.

Each output pixel is ``(1 - a) * image + a * grey`` rounded to uint8 (a = opacity).
Pixel centres follow ``swarmgen.flight.camera``: pixel (r, c) at (u, v) = (c, r), the
image spans -0.5 .. W - 0.5 by -0.5 .. H - 0.5.
"""

from __future__ import annotations

import numpy as np

from .registry import register, to_uint8

COVER = (0.2, 0.4, 0.6, 0.8)   # fraction of the image covered at intensities 1..4
SOFT = 0.08                    # width of the blob's soft rim, a fraction of min(H, W)
OUTSIDE = 0.3                  # disc centre beyond the side, a fraction of the image's extent across it
PLACE = (0.15, 0.85)           # centre along the side, fractions of its length
GREY = (0.0, 10.0)             # cover grey level range (0..255 scale)
TOL = 1e-4                     # bisection tolerance on the covered fraction


def cover_mask(h: int, w: int, side: int, place: float, fraction: float) -> np.ndarray:
    """(h, w) float32 opacity in [0, 1] of a cover from ``side`` (0 top, 1 right, 2
    bottom, 3 left) centred at ``place`` (0..1 along that side) whose mean is
    ``fraction`` (0 < fraction < 1) within :data:`TOL`."""
    soft = max(1.0, SOFT * min(h, w))
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    if side in (0, 2):   # top / bottom: the centre is beyond v = -0.5 or v = h - 0.5
        cu = -0.5 + place * w
        cv = -0.5 - OUTSIDE * h if side == 0 else h - 0.5 + OUTSIDE * h
    else:                # right / left
        cv = -0.5 + place * h
        cu = w - 0.5 + OUTSIDE * w if side == 1 else -0.5 - OUTSIDE * w
    dist = np.hypot(u - np.float32(cu), v - np.float32(cv))

    def opacity(radius: float) -> np.ndarray:
        return np.clip((np.float32(radius) - dist) / np.float32(soft) + np.float32(0.5), 0.0, 1.0)

    lo, hi = 0.0, float(dist.max()) + soft  # mean opacity 0 at lo, 1 at hi; monotone in between
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        m = float(opacity(mid).mean(dtype=np.float64))
        if abs(m - fraction) <= TOL:
            break
        lo, hi = (mid, hi) if m < fraction else (lo, mid)
    return opacity(mid)


@register("blackout", "failed camera: intensity 5 the image lost (all zeros), 1..4 a dark soft-edged lens "
          "cover from a random side over 20/40/60/80 % of the image", params=("side", "coverage"))
def blackout(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    if severity == 5:
        return np.zeros_like(image), {"side": float("nan"), "coverage": 1.0}
    side = int(rng.integers(0, 4))
    place = float(rng.uniform(*PLACE))
    grey = np.float32(rng.uniform(*GREY))
    h, w = image.shape[:2]
    a = cover_mask(h, w, side, place, COVER[severity - 1])
    out = image.astype(np.float32) * (1.0 - a)[..., None] + (grey * a)[..., None]
    return to_uint8(out), {"side": float(side), "coverage": float(a.mean(dtype=np.float64))}
