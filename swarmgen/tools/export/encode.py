"""Image and array files as bytes (OpenCV PNG encoder, NumPy .npy)."""

from __future__ import annotations

import io

import numpy as np


def png_bytes(image: np.ndarray) -> bytes:
    """PNG of (H, W, 3) uint8 RGB, (H, W) uint8 grey or (H, W) uint16 grey."""
    import cv2

    a = np.ascontiguousarray(image)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise ValueError(f"png_bytes: OpenCV could not encode an array of {a.shape} {a.dtype}")
    return buf.tobytes()


def npy_bytes(array: np.ndarray) -> bytes:
    """The .npy file of ``array`` (numpy.load reads it)."""
    f = io.BytesIO()
    np.save(f, np.ascontiguousarray(array), allow_pickle=False)
    return f.getvalue()
