"""JPEG re-encoding after ImageNet-C.

Qualities follow ``imagecorruptions`` 1.1.2, which saves with PIL (libjpeg-turbo,
4:2:0 chroma subsampling, baseline, islow DCT); here OpenCV's libjpeg-turbo is used
with the same quality and 4:2:0 subsampling, so the bytes agree up to library
versions.
"""

from __future__ import annotations

import cv2
import numpy as np

from .registry import register

JPEG_QUALITY = (25, 18, 15, 10, 7)


@register("jpeg", "ImageNet-C JPEG compression: re-encoded at quality 25..7 (4:2:0)")
def jpeg(image: np.ndarray, severity: int, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    q = JPEG_QUALITY[severity - 1]
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, q,
                                         cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                                         cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420])
    if not ok:
        raise RuntimeError("cv2.imencode failed to write a JPEG")
    out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return cv2.cvtColor(out, cv2.COLOR_BGR2RGB), {}
