r"""``early_oracle``: the ORACLE early-fusion upper bound (it is given the TRUE depth of the senders).

An ORACLE, not a deployable model: each neighbour j sends its raw RGB together with
its **true** per-pixel depth (``ctx.depth_true`` / ``ctx.depth_valid``, the rendered
ground truth, which no real drone has), and the receiver reprojects those pixels
into its own view before its network sees anything.  What it bounds is the value of
the neighbours' pixels themselves, placed with perfect geometry: a fusion that has to
*estimate* where a neighbour's pixels go (``late``, ``sweep``) should not beat it.

**Input** (``in_channels`` = 8), built by :meth:`EarlyOracleFusion.prepare` from the
receiver's normalised image and its neighbours' messages::

    0..2  the receiver's own image (normalised as given)
    3..5  the splatted neighbour RGB (normalised the same way; 0 where nothing landed)
    6     the splatted inverse depth, depth_ref / z (z: receiver-frame planar depth in
          metres of the winning pixel, depth_ref = 10 m; 0 where nothing landed)
    7     hit mask: 1 where a neighbour's pixel landed, else 0

Pixels are placed with ``swarmgen.models.reproject``: nearest pixel, one z-buffer over
all of the receiver's incoming edges (the nearest surface wins).  Poses are the
*communicated* ones (``pose_own[i]`` and ``pose_sent[j]``): exact without a
``CommModel``, so the oracle is perfect in the clean rows, while the study's pose-noise,
shuffled-pose and latency rows act on it as on every other fusion (only the depth is
oracle).  The images and depths are the current frame's (the batch holds no depth of
the frame a drone sent under latency), so under latency the sent pose is older than the
pixels it places: latency acts on the oracle as a pose error.

**The message** per directed edge: RGB as uint8 (3 bytes / pixel: the stored image
before normalisation, so sending it is lossless) + depth as float16 (2 bytes / pixel;
the receiver uses the float16-rounded value) at full resolution, + POSE_BYTES (28)::

    5 x H x W + 28 bytes: 46,108 at 96 x 96, 250,908 at 224 x 224

Sky and other pixels without a surface (``depth_valid`` False) are not splatted.

**Bad input**: a sender pose that is not finite or not rigid, a K that does not fit
the image, a self-loop, an empty neighbour set, or a sender whose pixels all land
outside: that neighbour contributes nothing (channels 3..7 stay 0 where nobody else
lands); a receiver whose own pose is bad gets channels 3..7 all 0.  The output is
always finite.  ``prepare`` without ``ctx.depth_true`` (a context built without
``oracle=True``) raises ValueError.
"""

from __future__ import annotations

import torch

from .context import SwarmContext
from .graph_fusion import NoFusion
from .registry import register_fusion
from .reproject import splat_edges

#: metres: the inverse-depth channel is DEPTH_REF / z, so a surface DEPTH_REF away reads 1
DEPTH_REF = 10.0


@register_fusion("early_oracle", rank=8)
class EarlyOracleFusion(NoFusion):
    """ORACLE early fusion: neighbours' RGB with their TRUE depth, reprojected into the receiver's view
    and stacked onto its image (8 input channels; module docstring).  An upper bound, not a model a
    real swarm could run.  Its vector path is ``none``'s."""

    kind = "early"
    oracle = True
    in_channels = 8
    communicates = True
    sends_pose = True

    def __init__(self, in_dim: int, hidden: int, out_dim: int, *, depth_ref: float = DEPTH_REF,
                 **extra: object) -> None:
        super().__init__(in_dim, hidden, out_dim, **extra)
        self.depth_ref = float(depth_ref)

    def extra_repr(self) -> str:
        return ("ORACLE: neighbours' RGB with their TRUE depth, reprojected into the receiver's view; "
                f"in_channels={self.in_channels}, depth_ref={self.depth_ref} m")

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor | None = None,
                edge_attr: torch.Tensor | None = None, batch: torch.Tensor | None = None,
                x_sent: torch.Tensor | None = None) -> torch.Tensor:
        """``none``'s MLP on each drone alone; the message log stays the one :meth:`prepare` wrote for
        this forward (the messages are the pixels, sent before encoding)."""
        return self.mlp(x)

    def prepare(self, images: torch.Tensor, ctx: SwarmContext) -> torch.Tensor:
        """(M, 8, H, W): the receiver's image with its neighbours' reprojected pixels (module docstring).

        images : (M, 3, H, W) float, normalised, the drones' current views
        ctx    : :class:`SwarmContext` with ``depth_true`` (M, 1, H, W) metres and ``depth_valid``
        """
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"early_oracle: images must be (M, 3, H, W), got {tuple(images.shape)}")
        m, _, H, W = images.shape
        if (H, W) != tuple(ctx.image_size):
            raise ValueError(f"early_oracle: images are {H}x{W} but the context's K is for "
                             f"{ctx.image_size[0]}x{ctx.image_size[1]} images")
        if ctx.depth_true is None:
            raise ValueError("early_oracle is an oracle and needs the true depth: build the context with "
                             "context_from_batch(batch, oracle=True)")
        depth = ctx.depth_true.reshape(m, H, W).float()
        valid = ctx.depth_valid.reshape(m, H, W).bool() if ctx.depth_valid is not None else depth > 0
        valid = valid & torch.isfinite(depth) & (depth > 0)
        depth16 = torch.where(valid, depth, torch.zeros_like(depth)).to(torch.float16)
        rgb_bytes = 3 * H * W                                          # uint8 RGB, lossless for the stored image
        self.log.clear()
        self.log.rounds.append(int(rgb_bytes + depth16.element_size() * H * W))
        depth = depth16.float()
        valid = valid & torch.isfinite(depth) & (depth > 0)

        sp = splat_edges(images.detach().float(), depth, valid, ctx.edge_index, ctx.pose_own.float(),
                         ctx.pose_sent.float(), ctx.intrinsics.float())
        inv_depth = torch.where(sp.hit, self.depth_ref / sp.z.clamp_min(1e-6), torch.zeros_like(sp.z))
        return torch.cat([images, sp.values.to(images.dtype), inv_depth.to(images.dtype),
                          sp.hit.to(images.dtype)], dim=1)
