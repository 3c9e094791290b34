"""Optional render truths: the registry behind ``swarmgen render --modalities``.

A truth is a named function of a shard's rendered arrays, its flight and its scene
(:class:`TruthContext`) returning arrays of :data:`swarmgen.store.EXTRA_SCHEMA`.  It runs
inside the shard task, after the views are rendered, so a shard stays a pure function
of (config, shard index); a truth that needs a frame outside the shard (flow at the
shard's first / last frame) asks :meth:`TruthContext.neighbour`, which renders that
frame's depth rather than borrowing it from another shard.

Register one with::

    @register_truth("normals", datasets=("normals",), cost_bytes=6)
    def normals(ctx: TruthContext) -> dict[str, np.ndarray]: ...

The names are those of :data:`swarmgen.config.render.TRUTH_MODALITIES` (the config
validates names without importing this module; a test keeps the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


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


def compute_truths(names, ctx: TruthContext, progress=None) -> dict[str, np.ndarray]:
    """The arrays of truths ``names`` (in registry order) for one shard."""
    out: dict[str, np.ndarray] = {}
    for name in TRUTHS:
        if name in names:
            arrays = TRUTHS[name].compute(ctx)
            assert set(arrays) <= set(TRUTHS[name].datasets), (name, sorted(arrays))
            out.update(arrays)
    return out


_PLANES: dict = {}


def planes_of(scene):
    """The :class:`~swarmgen.render.truth.faces.PlaneTable` of ``scene``, built once per process."""
    from ..render.truth.faces import PlaneTable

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
    from ..render.truth.faces import hit_faces

    key = ("faces", f)
    if key in ctx.cache and not with_normals:
        return ctx.cache[key]
    face, normal = hit_faces(ctx.scene, float(ctx.times[f]), ctx.depth[f], ctx.instance[f],
                             ctx.world_from_camera[f], ctx.K, planes_of(ctx.scene))
    ctx.cache[key] = face.astype(np.int32)
    return (ctx.cache[key], normal) if with_normals else ctx.cache[key]


@register_truth("normals", datasets=("normals",), cost_bytes=6,
                description="unit surface normal of the face hit, camera frame, float16")
def _normals(ctx: TruthContext) -> dict[str, np.ndarray]:
    F, N, H, W = ctx.depth.shape
    out = np.zeros((F, N, H, W, 3), np.float16)
    for f in range(F):
        out[f] = frame_faces(ctx, f, with_normals=True)[1]
    return {"normals": out}


@register_truth("flow", datasets=("flow_forward", "flow_backward", "flow_valid"), cost_bytes=18,
                description="optical flow to the next and from the previous frame, with validity flags")
def _flow(ctx: TruthContext) -> dict[str, np.ndarray]:
    from ..render.truth.flow import instance_motion, optical_flow

    F, N, H, W = ctx.depth.shape
    fwd = np.zeros((F, N, H, W, 2), np.float32)
    bwd = np.zeros((F, N, H, W, 2), np.float32)
    valid = np.zeros((F, N, H, W, 2), np.uint8)
    for f in range(F):
        g = ctx.start + f
        for out, k, o in ((fwd, 0, g + 1), (bwd, 1, g - 1)):
            other = ctx.frame(o)
            if other is None:  # the flight's first / last frame: no flow that way
                out[f], valid[f, ..., k] = optical_flow(ctx.depth[f], ctx.instance[f], ctx.world_from_camera[f],
                                                        ctx.world_from_camera[f], ctx.K, None)
                continue
            T2, t2, d2, _ = other
            motion = instance_motion(ctx.scene, float(ctx.times[f]), t2)
            out[f], valid[f, ..., k] = optical_flow(ctx.depth[f], ctx.instance[f], ctx.world_from_camera[f], T2,
                                                    ctx.K, d2, motion)
    return {"flow_forward": fwd, "flow_backward": bwd, "flow_valid": valid}


@register_truth("covisibility", datasets=("covisibility", "overlap"), cost_bytes=8,
                description="which other drones see each pixel (bits), and the per-frame overlap matrix")
def _covisibility(ctx: TruthContext) -> dict[str, np.ndarray]:
    from ..render.truth.visibility import bits_dtype, covisibility

    F, N, H, W = ctx.depth.shape
    dt = bits_dtype(N)
    overlap = np.zeros((F, N, N), np.float32)
    bits = np.zeros((F, N, H, W), dt) if dt is not None else None
    for f in range(F):
        b, overlap[f] = covisibility(ctx.depth[f], ctx.world_from_camera[f], ctx.K, with_bits=dt is not None)
        if bits is not None:
            bits[f] = b
    return {"overlap": overlap} if bits is None else {"covisibility": bits, "overlap": overlap}


from . import labels  # noqa: E402,F401  (registers segmentation_fine, boxes, bev)
