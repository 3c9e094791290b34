"""What both backends compute the same way: the focal length and the id-pass decoding.

Both backends draw an id pass in which every part is flat-coloured with a 24-bit code,
``code = R | G << 8 | B << 16`` (0 = background, nothing drawn), and map each code to
a part index with a lookup table: MuJoCo's code is the index of the geom in its
``mjvScene`` + 1 (its table maps that to the part), pyrender's is part index + 1
(:func:`id_colors`).  A code past the end of the table (no geometry was drawn with it:
a driver or read-back fault) decodes to -1, "nothing hit", never to a real part.
"""

from __future__ import annotations

import numpy as np

from ..config import CameraConfig
from ..flight.camera import intrinsics


def focal_length(camera: CameraConfig) -> float:
    """Focal length in pixels, f = (width / 2) / tan(fov / 2) (``fov`` horizontal, degrees):
    ``K[0, 0]`` of :func:`swarmgen.flight.intrinsics`, the K stored in every shard."""
    return float(intrinsics(camera.width, camera.height, camera.fov)[0, 0])


def id_colors(n_vertices_per_part) -> np.ndarray:
    """(V, 4) uint8 per-vertex RGBA: (part index + 1) in 24-bit little-endian RGB."""
    code = np.repeat(np.arange(1, len(n_vertices_per_part) + 1, dtype=np.int64),
                     n_vertices_per_part)
    return np.stack([code & 255, (code >> 8) & 255, (code >> 16) & 255,
                     np.full_like(code, 255)], axis=1).astype(np.uint8)


def decode_ids(idc: np.ndarray, part_of_code: np.ndarray) -> np.ndarray:
    """Part index per pixel of an id pass.

    idc          : (H, W, 3) uint8 id colours (rows in any order; the result keeps it)
    part_of_code : (C,) int, the part index of codes 0 .. C - 1; -1 for codes that are
                   no part (code 0, the background, and e.g. non-part MuJoCo geoms)
    returns      : (H, W) int64 part index, -1 for no part and for unknown codes (>= C)
    """
    c = idc.astype(np.int64)
    code = c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)
    lut = np.append(np.asarray(part_of_code, np.int64), -1)  # codes >= C clamp onto this -1
    return lut[np.minimum(code, len(lut) - 1)]
