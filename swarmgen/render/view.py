"""The one record a render returns, and the renderer interface."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class View:
    """What one camera sees.

    rgb          : (H, W, 3) uint8, the renderer's output values (textures are sRGB-coded,
                   lighting is applied to them without a gamma step), with the
                   condition's atmosphere applied (:mod:`.atmosphere`)
    depth        : (H, W) float32, metres, planar z-depth along the optical axis;
                   0.0 = invalid (sky, or beyond the camera's far range)
    segmentation : (H, W) uint8 semantic class id (sky = background class 0)
    instance     : (H, W) uint16 instance id of the part hit (0 = none, e.g. sky)
    """

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    instance: np.ndarray


class Renderer(Protocol):
    """A backend bound to one scene and one camera model (intrinsics, range).

    ``render(world_from_camera, time)`` takes a (4, 4) float64 pose with OpenCV camera
    axes (x right, y down, z forward) in the world frame and the frame's time in
    seconds, which poses the moving vehicles (``scene.traffic``; a static scene ignores
    it), and returns a :class:`View`.
    """

    def render(self, world_from_camera: np.ndarray, time: float = 0.0) -> View: ...

    def close(self) -> None: ...


def render_into(renderer, world_from_camera: np.ndarray, time: float, rgb: np.ndarray, depth: np.ndarray,
                segmentation: np.ndarray, instance: np.ndarray) -> None:
    """Render one view straight into caller-owned arrays (e.g. one view's slices of a
    shard's arrays): the backend's own ``render_into`` where it has one (no View
    allocated; same values), else ``render`` copied in.

    rgb (H, W, 3) uint8, depth (H, W) float32, segmentation (H, W) uint8, instance
    (H, W) uint16: writable arrays (views are fine) receiving the :class:`View`'s fields.
    """
    into = getattr(renderer, "render_into", None)
    if into is not None:
        into(world_from_camera, time, rgb, depth, segmentation, instance)
        return
    v = renderer.render(world_from_camera, time=time)
    rgb[...], depth[...], segmentation[...], instance[...] = v.rgb, v.depth, v.segmentation, v.instance


def ids_to_labels(part_index: np.ndarray, instance_of_part: np.ndarray,
                  class_of_part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map per-pixel part indices (-1 = nothing hit) to (class ids, instance ids).

    part_index : (H, W) int, -1 for no geometry
    instance_of_part, class_of_part : (n_parts,) lookup tables
    """
    hit = part_index >= 0
    idx = np.where(hit, part_index, 0)
    seg = np.where(hit, class_of_part[idx], 0).astype(np.uint8)
    inst = np.where(hit, instance_of_part[idx], 0).astype(np.uint16)
    return seg, inst


def make_view(rgb: np.ndarray, part_index: np.ndarray, depth: np.ndarray, far: float,
              instance_of_part: np.ndarray, class_of_part: np.ndarray, atmosphere=None) -> View:
    """Assemble a View from a backend's raw buffers (rows already top-first).

    Pixels with no geometry or at/after the far plane get depth 0, class 0 and
    instance 0 together, so ``depth == 0`` exactly where ``instance == 0``.
    ``atmosphere`` (an :class:`.atmosphere.Atmosphere`, or None for clear air) is
    applied to ``rgb`` with the final (stored) depth.
    """
    part = np.where(depth >= far * 0.9999, -1, part_index)
    seg, inst = ids_to_labels(part, instance_of_part, class_of_part)
    depth = np.where(part < 0, 0.0, depth).astype(np.float32)
    if atmosphere is not None:
        rgb = atmosphere(rgb, depth)
    return View(rgb, depth, seg, inst)
