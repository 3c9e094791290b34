"""Sun geometry and shadows baked into the ground texture.

The scene and the sun are static, so the shadows that objects cast on the ground
are computed once per scene: every object triangle is projected along the sun
direction onto the ground plane and the projections are rasterised (OpenCV) into a
shadow mask.  This is exact for shadows on the ground layer (most of what a
down-looking camera sees) and costs nothing per frame; shadows that objects cast on
other objects are left to the renderer's shadow map (``--shadows map``).
"""

from __future__ import annotations

import cv2
import numpy as np

from .textures import GroundMap


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector from the scene towards the sun; azimuth clockwise from north (+y)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def ground_shadow_mask(triangles: np.ndarray, sun_dir: np.ndarray, ground: GroundMap,
                       plane_z: float = 0.1) -> np.ndarray:
    """Fraction of sun blocked at each ground texel.

    triangles : (T, 3, 3) float64 world corners of every shadow-casting triangle
    sun_dir   : (3,) unit vector towards the sun (z > 0)
    Returns (H, W) float32 in [0, 1] (1 = full shadow), slightly blurred (penumbra).
    """
    t = (triangles[..., 2] - plane_z) / sun_dir[2]  # distance along -sun to the plane
    xy = triangles[..., :2] - t[..., None] * sun_dir[:2]
    px = np.round(ground.to_px(xy) * 16).astype(np.int32)  # 4 fractional bits
    mask = np.zeros(ground.shape, np.uint8)
    # one call per triangle: cv2.fillPoly over many polygons uses an even-odd rule,
    # which would cancel overlapping triangles
    for tri in px:
        cv2.fillConvexPoly(mask, tri, 255, lineType=cv2.LINE_8, shift=4)
    soft = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (0, 0), sigmaX=0.8)
    return np.clip(soft, 0, 1)
