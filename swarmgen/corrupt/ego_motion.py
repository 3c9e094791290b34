"""Physically grounded motion blur: the drone's own motion during the exposure.

Unlike ImageNet-C's ``mb`` (a random line kernel), ``mb_ego`` blurs each pixel along
the path its scene point traces in the image while the shutter is open, computed
from the stored metric depth and the exact camera poses of the flight at times
inside the exposure (the scene is static).  For pixel q with depth z the world
point is X = T(0) (z K^-1 q~); at time s in the exposure it projects to
q_s = pi(K T(s)^-1 X).  The blurred pixel averages the clean image at q - (q_s - q)
(what q saw at time s, to first order) over S evenly spaced times, with S chosen so
successive samples are at most half a pixel apart.  Sky / invalid depth is treated
as infinitely far (rotation-only motion).

Intensities set the exposure time (seconds), centred on the frame time.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from ..config import ConfigError
from .registry import register

EXPOSURE = [1 / 250, 1 / 125, 1 / 60, 1 / 30, 1 / 15]  # seconds, severity 1..5
FAR = 1.0e6  # metres used for invalid depth (sky): motion is then pure rotation


def _project(points: np.ndarray, world_from_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W, 3) world points -> (H, W, 2) float32 pixel coordinates (OpenCV convention)."""
    R, t = world_from_camera[:3, :3], world_from_camera[:3, 3]
    cam = (points - t) @ R  # R^T (X - t) for row vectors
    z = np.maximum(cam[..., 2:3], 1e-6)
    uv = cam[..., :2] / z * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
    return uv.astype(np.float32)


def ego_motion_blur(image: np.ndarray, depth: np.ndarray, K: np.ndarray,
                    poses_at: Callable[[np.ndarray], np.ndarray], exposure: float,
                    max_samples: int = 64) -> tuple[np.ndarray, dict]:
    """Blur ``image`` by the camera motion over ``exposure`` seconds.

    image    : (H, W, 3) uint8
    depth    : (H, W) float32 planar metres, 0 = invalid
    K        : (3, 3) intrinsics
    poses_at : offsets (S,) seconds from the frame time -> (S, 4, 4) world_from_camera
    Returns the (H, W, 3) uint8 image and {"exposure": s, "max_flow": pixels, "samples": S}.
    """
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    z = np.where(depth > 0, depth, FAR).astype(np.float64)
    ray = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    T0 = poses_at(np.zeros(1))[0]
    world = (ray * z[..., None]) @ T0[:3, :3].T + T0[:3, 3]
    q = np.stack([u, v], -1).astype(np.float32)
    ends = poses_at(np.array([-exposure / 2, exposure / 2]))
    flow = max(float(np.abs(_project(world, T, K) - q).max()) for T in ends)
    samples = int(np.clip(np.ceil(2 * 2 * flow) + 1, 2, max_samples))  # <= 0.5 px apart
    acc = np.zeros(image.shape, np.float32)
    for T in poses_at(np.linspace(-exposure / 2, exposure / 2, samples)):
        src = 2 * q - _project(world, T, K)  # q - (q_s - q)
        acc += cv2.remap(image, src[..., 0], src[..., 1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    out = cv2.convertScaleAbs(acc / samples)
    return out, {"exposure": float(exposure), "max_flow": flow, "samples": float(samples)}


def mb_ego(image: np.ndarray, severity: int, rng: np.random.Generator, context: dict | None = None):
    if context is None or not {"depth", "K", "poses_at"} <= set(context):
        raise ConfigError("mb_ego needs the view's depth, intrinsics and flight poses; "
                          "use it through `swarmgen corrupt` or pass context=dict(depth=, K=, poses_at=)")
    return ego_motion_blur(image, context["depth"], context["K"], context["poses_at"], EXPOSURE[severity - 1])


register("mb_ego", "physically grounded motion blur from depth and the drone's real motion over an "
         "exposure of 1/250..1/15 s (needs a rendered dataset)", params=("exposure", "max_flow", "samples"),
         needs_context=True)(mb_ego)
