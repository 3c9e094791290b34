"""The atmosphere: homogeneous extinction (Koschmieder's law) on the ray distance of every pixel.

Applied to the renderer's output values where a :class:`~.view.View` is completed
(:func:`.view.make_view`), so what is stored is the result.  MuJoCo writes its lit
colours without a gamma step, so the stored values / 255 are the linear quantities
the law speaks of; there is no tone curve after it.  Per pixel and channel:

    out = rint(lit * t + 255 * airlight * (1 - t)),   t = exp(-beta * range)

* ``lit``      : the rendered value (uint8, 0..255) of the clear-air render,
* ``airlight`` : linear RGB in [0, 1] (the condition's), ``beta`` = 3.912 / visibility (1/m),
* ``range``    : the distance along the pixel's ray, ``depth * |K^-1 [u, v, 1]|``, with
  ``depth`` the stored planar z-depth (metres) and (u, v) = (column, row) the pixel
  centre (:mod:`swarmgen.flight.camera`); pixels with depth 0 (sky, beyond the far
  plane) have infinite range: t = 0, they take the airlight.
* rounding: to the nearest integer (``np.rint``, halves to even), so
  ``|out - (lit * t + 255 * airlight * (1 - t))| <= 0.5`` (plus float32 error, ~1e-4 of
  a level: t and the blend are computed in float32).

beta = 0 (visibility inf) returns ``rgb`` unchanged (no work, bit-identical).
This is physics on the 3-D scene (distance-dependent), unlike the ``fog`` corruption,
which paints a 2-D plasma pattern over the image regardless of depth.
"""

from __future__ import annotations

import numpy as np

from ..flight.camera import intrinsics


def ray_length_factor(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) float32 ``|K^-1 [u, v, 1]|``: range = depth * factor (u = column, v = row)."""
    Kinv = np.linalg.inv(np.asarray(K, float))
    v, u = np.mgrid[0:height, 0:width].astype(float)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ Kinv.T
    return np.linalg.norm(rays, axis=-1).astype(np.float32)


def transmittance(depth: np.ndarray, factor: np.ndarray, beta: float) -> np.ndarray:
    """(H, W) float32 t = exp(-beta * depth * factor); 0 where depth == 0 (no hit)."""
    t = depth.astype(np.float32, copy=False) * factor
    t *= np.float32(-beta)
    np.exp(t, out=t)
    t[depth <= 0] = 0.0
    return t


def blend(rgb: np.ndarray, t: np.ndarray, airlight) -> np.ndarray:
    """(H, W, 3) uint8 rint(rgb * t + 255 * airlight * (1 - t)) (see the module doc).

    Computed as a + (rgb - a) * t in float32 with OpenCV's element-wise operations
    (NumPy's broadcast over the channel axis costs ~4x more here); a convex combination
    of values in 0..255, so no clipping is needed."""
    import cv2

    a = tuple(255.0 * float(c) for c in airlight)
    x = rgb.astype(np.float32)
    cv2.subtract(x, a, dst=x)
    cv2.multiply(x, cv2.merge([t, t, t]), dst=x)
    cv2.add(x, a, dst=x)
    np.rint(x, out=x)
    return x.astype(np.uint8)


def apply_atmosphere(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, beta: float,
                     airlight) -> np.ndarray:
    """The atmosphere on one view (pure array function, see the module doc).

    rgb      : (H, W, 3) uint8 rendered (clear-air) colours
    depth    : (H, W) float32 planar depth, metres (0 = nothing hit)
    K        : (3, 3) intrinsics (pixels)
    beta     : extinction coefficient, 1/m (>= 0; 0 returns ``rgb``)
    airlight : (3,) linear RGB in [0, 1]
    returns  : (H, W, 3) uint8
    """
    if beta == 0:
        return rgb
    h, w = depth.shape
    return blend(rgb, transmittance(depth, ray_length_factor(K, h, w), beta), airlight)


class Atmosphere:
    """:func:`apply_atmosphere` for one camera and condition, the ray factors computed
    once (a renderer holds one; same results as the pure function)."""

    def __init__(self, condition, K: np.ndarray, height: int, width: int):
        self.beta = float(condition.beta)
        self.airlight = tuple(condition.airlight)
        self.factor = ray_length_factor(K, height, width)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        return blend(rgb, transmittance(depth, self.factor, self.beta), self.airlight)


def atmosphere_for(condition, camera) -> Atmosphere | None:
    """The :class:`Atmosphere` of ``condition`` seen by ``camera`` (a CameraConfig), or
    None for clear air (beta = 0: nothing to apply)."""
    if condition.beta == 0:
        return None
    return Atmosphere(condition, intrinsics(camera.width, camera.height, camera.fov),
                      camera.height, camera.width)
