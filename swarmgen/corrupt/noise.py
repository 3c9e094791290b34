"""Shot noise (ImageNet-C) with an exact, fast Poisson sampler, and mb+sn.

Shot noise is ``Poisson(x * c) / c`` on intensities x in [0, 1] (c = 60, 25, 12, 5, 3
per severity).  An 8-bit image has only 256 distinct rates per severity, so the
sampler inverts each rate's cumulative distribution (float64, from SciPy) with a
guide table: U ~ Uniform[0, 1) picks a starting count from a 1024-bucket table and a
few vectorised steps finish the search.  This is inverse-transform sampling, exact up
to float64 rounding of the CDF; it only uses a different (seeded) uniform stream
than NumPy's Poisson sampler, so the statistics are Poisson's, not an approximation.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .blur import motion_blur
from .registry import register, to_uint8

SHOT_NOISE = [60, 25, 12, 5, 3]
_BUCKETS = 1024


@lru_cache(maxsize=None)
def _tables(c: float) -> tuple[np.ndarray, np.ndarray, int]:
    """CDF table (256 * K,) float64 and guide table (256 * _BUCKETS,) int64, row = pixel value."""
    from scipy.stats import poisson

    lam = np.arange(256) / 255.0 * c
    K = int(c + 12 * np.sqrt(c) + 12)  # P(count >= K) < 1e-20 for every rate
    cdf = poisson.cdf(np.arange(K)[None, :], lam[:, None])
    cdf[:, -1] = 1.0  # the (< 1e-20) tail lands on the last count
    guide = np.stack([np.searchsorted(row, np.arange(_BUCKETS) / _BUCKETS, side="left") for row in cdf])
    return cdf.ravel(), guide.ravel().astype(np.int64), K


def poisson_counts(values: np.ndarray, c: float, rng: np.random.Generator) -> np.ndarray:
    """Exact Poisson(values/255 * c) samples for uint8 ``values`` (any shape), int64."""
    cdf, guide, K = _tables(float(c))
    v = values.ravel().astype(np.int64)
    u = rng.random(v.size)
    k = guide[v * _BUCKETS + (u * _BUCKETS).astype(np.int64)]
    base = v * K
    todo = np.flatnonzero(u > cdf[base + k])  # first count whose CDF reaches u
    while todo.size:
        k[todo] += 1
        todo = todo[u[todo] > cdf[base[todo] + k[todo]]]
    return k.reshape(values.shape)


def shot_noise(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    c = SHOT_NOISE[severity - 1]
    counts = poisson_counts(image, c, rng)
    return to_uint8(np.minimum(counts * (255.0 / c), 255.0)), {}


def motion_blur_shot_noise(image, severity, rng):
    """Motion blur, then shot noise on the blurred image (the paper's "mb+sn" set)."""
    blurred, params = motion_blur(image, severity, rng)
    noisy, _ = shot_noise(blurred, severity, rng)
    return noisy, params


register("sn", "shot noise (ImageNet-C): Poisson(x*c)/c, exact sampler")(shot_noise)
register("mb+sn", "motion blur followed by shot noise at the same intensity (the paper's second set)",
         params=("angle",))(motion_blur_shot_noise)
