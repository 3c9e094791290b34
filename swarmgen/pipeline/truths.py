"""Optional render truths: the registry behind ``swarmgen render --modalities``.

A truth is a named function of a shard's rendered arrays, its flight and its scene
(:class:`TruthContext`) returning arrays of :data:`swarmgen.store.EXTRA_SCHEMA`.  It runs
inside the shard task, after the views are rendered, so a shard stays a pure function
of (config, shard index); a truth that needs a frame outside the shard (flow at the
shard's first / last frame) asks :meth:`TruthContext.neighbour`, which renders that
frame's depth rather than borrowing it from another shard.

Register one (:mod:`.truth_base`) with::

    @register_truth("normals", datasets=("normals",), cost_bytes=6)
    def normals(ctx: TruthContext) -> dict[str, np.ndarray]: ...

The names are those of :data:`swarmgen.config.render.TRUTH_MODALITIES` (the config
validates names without importing this module; a test keeps the two equal).
"""

from __future__ import annotations

import numpy as np

from ..render.truth.flow import instance_motion, optical_flow
from ..render.truth.visibility import bits_dtype, covisibility
from . import labels  # noqa: F401  (registers segmentation_fine, boxes, bev)
from .truth_base import TRUTHS, Truth, TruthContext, frame_faces, planes_of, register_truth

__all__ = ["TRUTHS", "Truth", "TruthContext", "compute_truths", "frame_faces", "planes_of", "register_truth"]


def compute_truths(names, ctx: TruthContext, progress=None) -> dict[str, np.ndarray]:
    """The arrays of truths ``names`` (in registry order) for one shard."""
    out: dict[str, np.ndarray] = {}
    for name in TRUTHS:  # TRUTH_MODALITIES' order (truth_base keeps the registry in it)
        if name in names:
            arrays = TRUTHS[name].compute(ctx)
            assert set(arrays) <= set(TRUTHS[name].datasets), (name, sorted(arrays))
            out.update(arrays)
    return out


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
    F, N, H, W = ctx.depth.shape
    dt = bits_dtype(N)
    overlap = np.zeros((F, N, N), np.float32)
    bits = np.zeros((F, N, H, W), dt) if dt is not None else None
    for f in range(F):
        b, overlap[f] = covisibility(ctx.depth[f], ctx.world_from_camera[f], ctx.K, with_bits=dt is not None)
        if bits is not None:
            bits[f] = b
    return {"overlap": overlap} if bits is None else {"covisibility": bits, "overlap": overlap}

