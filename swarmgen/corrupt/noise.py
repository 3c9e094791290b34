"""Shot noise (ImageNet-C) with an exact, fast Poisson sampler, and mb+sn.

Shot noise is ``Poisson(x * c) / c`` on intensities x in [0, 1] (c = 60, 25, 12, 5, 3
per severity).  An 8-bit image has only 256 distinct rates per severity, so the
sampler inverts each rate's cumulative distribution (float64, from SciPy) with a
guide table: U ~ Uniform[0, 1) picks a starting count from a 4096-bucket table
(:data:`_BUCKETS` per pixel value) and a few vectorised steps finish the search.
This is inverse-transform sampling, exact up to float64 rounding of the CDF; it only
uses a different (seeded) uniform stream than NumPy's Poisson sampler, so the
statistics are Poisson's, not an approximation.  Output pixels are rounded,
rint(min(k / c, 1) * 255), where imagecorruptions truncates (``np.uint8``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .blur import motion_blur
from .registry import register

SHOT_NOISE = [60, 25, 12, 5, 3]
_BUCKETS = 4096


@lru_cache(maxsize=None)
def _tables(c: float):
    """Sampling tables for rates v/255*c, v = 0..255 (row = pixel value).

    cdf   (256 * K,) float64  Poisson CDF of counts 0..K-1 (the < 1e-20 tail folded
                              into the last count)
    guide (256 * B,) int16    for U in bucket [j/B, (j+1)/B): the count, when the CDF
                              does not cross inside the bucket (then exact without a
                              search), else -(first candidate + 1)
    lut   (K,) uint8          output pixel of a count: rint(min(k/c, 1) * 255)
    """
    from scipy.stats import poisson

    lam = np.arange(256) / 255.0 * c
    K = int(c + 12 * np.sqrt(c) + 12)  # P(count >= K) < 1e-20 for every rate
    cdf = poisson.cdf(np.arange(K)[None, :], lam[:, None])
    cdf[:, -1] = 1.0
    edges = np.arange(_BUCKETS + 1) / _BUCKETS
    first = np.stack([np.searchsorted(row, edges, side="left") for row in cdf])  # (256, B+1)
    lo, hi = first[:, :-1], np.minimum(first[:, 1:], K - 1)
    guide = np.where(lo == hi, lo, -(lo + 1)).astype(np.int16)
    lut = np.rint(np.minimum(np.arange(K) / c, 1.0) * 255).astype(np.uint8)
    return cdf.ravel(), guide.ravel(), lut, K


def _sample(values: np.ndarray, c: float, rng: np.random.Generator) -> np.ndarray:
    """Poisson counts (int32, flat) for uint8 ``values``: inverse-CDF with a guide table."""
    cdf, guide, _, K = _tables(float(c))
    v = values.ravel().astype(np.int32)
    u = rng.random(v.size)
    k = guide[(u * _BUCKETS).astype(np.int32) + v * _BUCKETS].astype(np.int32)
    todo = np.flatnonzero(k < 0)  # buckets where the CDF crosses: finish the search
    if todo.size:
        kk = -k[todo] - 1
        base = v[todo] * K
        uu = u[todo]
        step = np.flatnonzero(uu > cdf[base + kk])
        while step.size:
            kk[step] += 1
            step = step[uu[step] > cdf[base[step] + kk[step]]]
        k[todo] = kk
    return k


def poisson_counts(values: np.ndarray, c: float, rng: np.random.Generator) -> np.ndarray:
    """Exact Poisson(values/255 * c) samples for uint8 ``values`` (any shape), int32."""
    return _sample(values, c, rng).reshape(values.shape)


def shot_noise(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    c = SHOT_NOISE[severity - 1]
    lut = _tables(float(c))[2]
    return lut[_sample(image, c, rng)].reshape(image.shape), {}


def motion_blur_shot_noise(image, severity, rng):
    """Motion blur, then shot noise on the blurred image (the paper's "mb+sn" set)."""
    blurred, params = motion_blur(image, severity, rng)
    noisy, _ = shot_noise(blurred, severity, rng)
    return noisy, params


register("sn", "shot noise (ImageNet-C): Poisson(x*c)/c, exact sampler")(shot_noise)
register("mb+sn", "motion blur followed by shot noise at the same intensity (the paper's second set)",
         params=("angle",))(motion_blur_shot_noise)
