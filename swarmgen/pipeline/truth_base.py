"""The registry of optional render truths and what a truth sees of its shard.

Kept apart from the truths themselves (:mod:`.truths`: normals, flow, covisibility;
:mod:`.labels`: fine classes, boxes, BEV), so that both modules register here without
importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config.render import TRUTH_MODALITIES
from ..render.truth.faces import PlaneTable, hit_faces


@dataclass(frozen=True)
class Truth:
    name: str
    datasets: tuple[str, ...]
    compute: Callable
    cost_bytes: int  # stored bytes per pixel of one view (for the memory check)
    description: str


TRUTHS: dict[str, Truth] = {}


def register_truth(name: str, datasets: tuple[str, ...], cost_bytes: int, description: str = ""):
    def deco(fn):
        if name in TRUTHS:
            raise ValueError(f"truth {name!r} is registered twice")
        TRUTHS[name] = Truth(name, tuple(datasets), fn, cost_bytes, description or (fn.__doc__ or "").strip())
        # the registry lists truths in TRUTH_MODALITIES' order, whichever module registered first
        order = sorted(TRUTHS, key=lambda t: TRUTH_MODALITIES.index(t) if t in TRUTH_MODALITIES else len(TRUTHS))
        for t in order:
            TRUTHS[t] = TRUTHS.pop(t)
        return fn
    return deco


@dataclass
class TruthContext:
    """What a truth sees of one shard (F frames ``start..stop``, N drones, H x W).

    depth (F, N, H, W) float32 metres, segmentation (F, N, H, W) uint8, instance
    (F, N, H, W) uint16: the shard's rendered arrays; world_from_camera (F, N, 4, 4),
    times (F,) s, K (3, 3): its flight; vehicles: its vehicle table (or None).
    """

    cfg: object
    scene: object
    start: int
    stop: int
    times: np.ndarray
    world_from_camera: np.ndarray
    K: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    instance: np.ndarray
    vehicles: dict | None
    render_frame: Callable  # global frame -> (world_from_camera (N,4,4), time, depth (N,H,W), instance)
    cache: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.stop - self.start

    def frame(self, g: int):
        """(world_from_camera (N, 4, 4), time s, depth (N, H, W), instance (N, H, W)) of
        global frame ``g``: from the shard when inside it, else rendered (and cached);
        None when ``g`` lies outside the flight."""
        if not 0 <= g < self.cfg.trajectory.frames:
            return None
        if self.start <= g < self.stop:
            f = g - self.start
            return self.world_from_camera[f], float(self.times[f]), self.depth[f], self.instance[f]
        if g not in self.cache:
            self.cache[g] = self.render_frame(g)
        return self.cache[g]

    def shared(self, key, make):
        """A value computed once per shard task and shared by the truths (e.g. faces)."""
        if key not in self.cache:
            self.cache[key] = make()
        return self.cache[key]


_PLANES: dict = {}


def planes_of(scene):
    """The :class:`~swarmgen.render.truth.faces.PlaneTable` of ``scene``, built once per process."""
    key = id(scene)
    if key not in _PLANES:
        _PLANES.clear()  # one scene per process at a time (as the render cache)
        _PLANES[key] = (scene, PlaneTable(scene))
    return _PLANES[key][1]


def frame_faces(ctx: TruthContext, f: int, with_normals: bool = False):
    """The face hit by every pixel of the shard's frame ``f``: (N, H, W) int32 index
    into its part's faces, -1 where nothing was hit (see :mod:`..render.truth.faces`);
    with ``with_normals`` also the (N, H, W, 3) float32 unit normals in each camera's
    frame (facing the camera).  Face indices are cached for the shard (4 bytes per pixel), so the truths
    that need the face hit (normals, fine classes) find it once."""
    key = ("faces", f)
    if key in ctx.cache and not with_normals:
        return ctx.cache[key]
    face, normal = hit_faces(ctx.scene, float(ctx.times[f]), ctx.depth[f], ctx.instance[f],
                             ctx.world_from_camera[f], ctx.K, planes_of(ctx.scene))
    ctx.cache[key] = face.astype(np.int32)
    return (ctx.cache[key], normal) if with_normals else ctx.cache[key]
