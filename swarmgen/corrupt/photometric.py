"""Photometric corruptions after ImageNet-C (Hendrycks & Dietterich, 2019).

Severity constants are those of ``imagecorruptions`` 1.1.2; the operations are
reimplemented with OpenCV / NumPy on float32 (0..255 scale for the output) and
rounded with :func:`to_uint8` (the reference truncates with ``np.uint8``).
"""

from __future__ import annotations

import cv2
import numpy as np

from .registry import register, to_uint8

BRIGHTNESS = (0.1, 0.2, 0.3, 0.4, 0.5)        # added to HSV value (0..1)
CONTRAST = (0.4, 0.3, 0.2, 0.1, 0.05)         # factor on the deviation from the channel mean
GAUSSIAN_NOISE = (0.08, 0.12, 0.18, 0.26, 0.38)  # noise std as a fraction of 255


@register("brightness", "ImageNet-C brightness: HSV value raised by 0.1..0.5 (clipped at 1)")
def brightness(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    c = BRIGHTNESS[severity - 1]
    # Float HSV in OpenCV: H in degrees, S and V in 0..1, same model as skimage's.
    hsv = cv2.cvtColor(image.astype(np.float32) * np.float32(1 / 255), cv2.COLOR_RGB2HSV)
    v = hsv[..., 2]
    np.minimum(v + np.float32(c), 1.0, out=v)
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return to_uint8(rgb * np.float32(255)), {}


@register("contrast", "ImageNet-C contrast: deviation from the per-channel mean scaled by 0.4..0.05")
def contrast(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    c = np.float32(CONTRAST[severity - 1])
    means = np.asarray(cv2.mean(image)[:3], dtype=np.float32)  # per-channel, double accumulation
    x = image.astype(np.float32)
    return to_uint8((x - means) * c + means), {}


@register("gaussian_noise", "ImageNet-C gaussian noise: additive N(0, sigma), sigma = 0.08..0.38 of full scale")
def gaussian_noise(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    sigma = np.float32(GAUSSIAN_NOISE[severity - 1] * 255.0)
    noise = rng.standard_normal(image.shape, dtype=np.float32)
    noise *= sigma
    noise += image
    return to_uint8(noise), {}
