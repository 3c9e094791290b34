"""Defocus blur after ImageNet-C: a slightly anti-aliased disk kernel.

Kernel and severity constants follow ``imagecorruptions`` 1.1.2 (disk radius,
Gaussian anti-alias sigma); filtering is one ``cv2.filter2D`` over all three
channels with the default reflect-101 border, as in the reference.
"""

from __future__ import annotations

import cv2
import numpy as np

from .registry import register, to_uint8

DEFOCUS = ((3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5))  # (radius, alias blur sigma)


def disk_kernel(radius: float, alias_blur: float) -> np.ndarray:
    """Normalised binary disk of ``radius`` on a grid of half-width max(8, radius),
    smoothed by a 3x3 (radius <= 8) or 5x5 Gaussian of sigma ``alias_blur``."""
    half = 8 if radius <= 8 else int(radius)
    ksize = (3, 3) if radius <= 8 else (5, 5)
    ax = np.arange(-half, half + 1, dtype=np.float32)
    inside = (ax[None, :] ** 2 + ax[:, None] ** 2) <= radius ** 2
    k = inside.astype(np.float32)
    k /= k.sum()
    return cv2.GaussianBlur(k, ksize, sigmaX=alias_blur)


_KERNELS = {s: disk_kernel(r, a) for s, (r, a) in enumerate(DEFOCUS, start=1)}


@register("defocus_blur", "ImageNet-C defocus blur: anti-aliased disk kernel of radius 3..10 px")
def defocus_blur(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    # uint8 in, float32 out (0..255 scale): no separate conversion pass.
    out = cv2.filter2D(image, cv2.CV_32F, _KERNELS[severity], borderType=cv2.BORDER_REFLECT_101)
    return to_uint8(out), {}
