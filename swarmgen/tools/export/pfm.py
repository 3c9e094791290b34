"""Portable Float Map (PFM) files, as the format's specification says.

Header lines ``Pf`` (one channel; ``PF`` = three), ``<width> <height>``, then the scale:
negative for little-endian data, its magnitude a scale factor (1 here).  The pixel data
are float32, rows from the BOTTOM of the image to the top.  Neither OpenCV nor Pillow
writes single-channel PFM with a chosen byte order, hence these few lines.

AirSim's own PFM writers (the recorder's C++ ``writePFMfile`` and the Python client's
``write_pfm``) write the image buffer's first row first, top row first, and the Python client's
``read_pfm`` returns the rows as stored, without flipping.  ``top_down=True`` writes and
reads that order instead of the specification's.
"""

from __future__ import annotations

import numpy as np


def pfm_bytes(image: np.ndarray, top_down: bool = False) -> bytes:
    """PFM encoding of a (H, W) (or (H, W, 3)) float image given with row 0 at the top,
    little-endian; pixel rows stored bottom row first (the specification), or top row first
    when ``top_down`` (AirSim's writers)."""
    a = np.asarray(image, dtype="<f4")
    if a.ndim == 2:
        kind = b"Pf"
    elif a.ndim == 3 and a.shape[2] == 3:
        kind = b"PF"
    else:
        raise ValueError(f"pfm_bytes: expected (H, W) or (H, W, 3), got {a.shape}")
    h, w = a.shape[:2]
    header = kind + b"\n" + f"{w} {h}\n".encode() + b"-1.0\n"
    return header + np.ascontiguousarray(a if top_down else a[::-1]).tobytes()


def read_pfm(data: bytes, top_down: bool = False) -> np.ndarray:
    """Decode PFM bytes into a float32 array with row 0 at the top (either byte order);
    ``top_down``: the file stores the top row first (as AirSim's writers do)."""
    lines, pos = [], 0
    while len(lines) < 3:  # three whitespace-terminated header tokens groups
        end = data.index(b"\n", pos)
        lines.append(data[pos:end].strip())
        pos = end + 1
    kind, (w, h), scale = lines[0], map(int, lines[1].split()), float(lines[2])
    channels = {b"Pf": 1, b"PF": 3}[kind]
    dtype = "<f4" if scale < 0 else ">f4"
    a = np.frombuffer(data, dtype=dtype, count=w * h * channels, offset=pos)
    a = a.reshape((h, w, channels) if channels == 3 else (h, w))
    return (a if top_down else a[::-1]).astype(np.float32)
