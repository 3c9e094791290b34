r"""``late``: late fusion, the baseline that shares finished predictions instead of features.

Every drone runs the network alone (its vector path is exactly ``none``'s), then sends
its predicted depth and class map; each receiver forward-splats its neighbours'
predictions into its own view and merges them with its own by confidence.

**The message** (one per directed edge j -> i, the same payload to every neighbour),
per pixel of the prediction at ``stride`` s (default 2, half resolution)::

    depth        float16  2 bytes   metres, planar, the nearest surface of the s x s block (min-pool)
    class        uint8    1 byte    argmax of the block's mean logits
    confidence   uint8    1 byte    round(255 p) of that class's softmax probability p
    ------------------------------
    4 bytes / pixel x (H / s) x (W / s)  + POSE_BYTES (28: the sender's pose estimate)

so 9,244 bytes at 96 x 96 input and 50,204 at 224 x 224 (s = 2); s = 1 sends 4x the
pixels.  Half resolution is the default because it costs exactly what ``sweep``'s default
message costs, a stride-8 map of 16 float32 channels (16 x 4 x (H / 8)(W / 8) =
4 x (H / 2)(W / 2) bytes, equally 32 float16 channels), so ``late`` and the map fusion are
compared at equal bandwidth; nearest splatting from a half-resolution grid into the
receiver's half-resolution grid leaves few holes between views of similar scale, and
the merged result is upsampled (nearest) to the full grid.  The payload is already quantised, so ``compression`` does not change it;
the receiver computes with exactly the decoded values (float16 depth, confidence in
steps of 1/255), and gradients pass straight through the rounding.

**Placement** (``swarmgen.models.reproject``): sender j's depth, backprojected with its
K at stride s, is moved by the *communicated* relative pose ``pose_own[i]^-1
pose_sent[j]`` (a ``CommModel``'s pose noise, loss and latency act on it) and splatted
nearest-pixel with a z-buffer over all of i's incoming edges (the nearest surface
wins).  The predictions sent are each drone's prediction of its current view, with the
pose it sent; ``merge`` takes the predictions of the views the drones sent separately
(``depth_sent``, ``logits_sent``) when the caller decodes those (under latency: then
prediction and pose are of the same, older frame); without them, under latency the
sent pose is older than the prediction it places, and latency acts as a pose error.

**Merge**, per receiver pixel where a neighbour's splat landed (confidence c_j, class
k_j, receiver-frame depth z_j) and c_j > c_i (c_i = the receiver's own softmax max):
the depth becomes z_j, and the logit of class k_j gains the neighbour's log-odds
``log(c_j (K - 1) / (1 - c_j))`` (c_j clamped to [1/K, 1 - 1/510]), i.e. the merged
class posterior is the receiver's own times the neighbour's message read as "k_j with
probability c_j, the rest shared equally".  Elsewhere the receiver's own prediction is
kept unchanged.  Which pixels are replaced is a hard choice; the merged values are
differentiable in both drones' predictions (z_j in the sender's depth, the boost in
the sender's confidence, the rest in the receiver's own outputs), so a loss on the
merged outputs trains the shared network through sender and receiver.

**Bad input**: an edge whose sender pose is not finite or not rigid, whose sender or
receiver K does not fit the map, a self-loop, an empty neighbour set, or a sender
whose every pixel lands outside the receiver's image contributes nothing: that
receiver keeps its own prediction exactly (no NaN).  A receiver whose own pose is not
finite or not rigid takes nothing from anyone.  Predictions whose depth map does not
have the context's image size raise ValueError (the K would not fit).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .context import SwarmContext, scaled_intrinsics
from .graph_fusion import NoFusion
from .registry import register_fusion
from .reproject import splat_edges

#: largest decoded confidence used for the log-odds boost (half a uint8 step below 1)
MAX_CONFIDENCE = 1.0 - 0.5 / 255.0


def _straight_through(x: torch.Tensor, decoded: torch.Tensor) -> torch.Tensor:
    """``decoded`` in value, ``x``'s gradient (identity) in backward."""
    return x + (decoded.to(x.dtype) - x).detach()


@register_fusion("late", rank=7)
class LateFusion(NoFusion):
    """Late fusion: send depth + class + confidence maps, splat them into the receiver's view, merge by
    confidence (module docstring).  ``stride``: resolution of the sent maps (2 = half)."""

    kind = "late"
    oracle = False
    communicates = True
    sends_pose = True

    def __init__(self, in_dim: int, hidden: int, out_dim: int, *, stride: int = 2, **extra: object) -> None:
        super().__init__(in_dim, hidden, out_dim, **extra)
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
            raise ValueError(f"late fusion stride must be a positive integer (1 = full resolution), got {stride!r}")
        self.stride = stride
        self.last_replaced: torch.Tensor | None = None

    def extra_repr(self) -> str:
        return f"stride={self.stride}, message=depth fp16 + class uint8 + confidence uint8 per pixel"

    def _message(self, depth: torch.Tensor, logits: torch.Tensor):
        """What every drone sends: decoded (depth (M, h, w), confidence (M, h, w), class (M, h, w) int64)
        and the bytes of one message's maps."""
        s = self.stride
        d = depth.float()
        lg = logits.float()
        if s > 1:
            d = -F.max_pool2d(-d, s)                                   # nearest surface of each block
            lg = F.avg_pool2d(lg, s)
        conf, cls = torch.softmax(lg, dim=1).max(dim=1)                # (M, h, w) each
        depth16 = d[:, 0].detach().to(torch.float16)
        conf8 = torch.round(conf.detach() * 255.0).clamp_(0, 255).to(torch.uint8)
        cls8 = cls.to(torch.uint8)
        h, w = depth16.shape[-2:]
        per_row = (depth16.element_size() + conf8.element_size() + cls8.element_size()) * h * w
        d_dec = _straight_through(d[:, 0], depth16.float())
        c_dec = _straight_through(conf, conf8.float() / 255.0)
        return d_dec, c_dec, cls8.long(), per_row

    def merge(self, depth: torch.Tensor, logits: torch.Tensor, ctx: SwarmContext, *,
              depth_sent: torch.Tensor | None = None, logits_sent: torch.Tensor | None = None):
        """Merge each drone's prediction with its neighbours' (module docstring).

        depth  : (M, 1, H, W) metres, each drone's own prediction
        logits : (M, K, H, W) its class logits (K <= 256: the class travels as uint8)
        ctx    : the batch's :class:`SwarmContext` (``image_size`` must be (H, W))
        depth_sent, logits_sent : what the drones sent if not these (e.g. predictions of
                 the views they sent under latency), same shapes; default: ``depth``, ``logits``
        returns (depth (M, 1, H, W), logits (M, K, H, W) in ``logits``' dtype)
        """
        if depth.dim() != 4 or depth.shape[1] != 1:
            raise ValueError(f"late fusion: depth must be (M, 1, H, W), got {tuple(depth.shape)}")
        m, k, H, W = logits.shape
        if depth.shape != (m, 1, H, W):
            raise ValueError(f"late fusion: depth {tuple(depth.shape)} and logits {tuple(logits.shape)} "
                             f"must share M, H, W")
        if (H, W) != tuple(ctx.image_size):
            raise ValueError(f"late fusion: predictions are {H}x{W} but the context's K is for "
                             f"{ctx.image_size[0]}x{ctx.image_size[1]} images: merge at the input resolution")
        if H % self.stride or W % self.stride:
            raise ValueError(f"late fusion: image size {H}x{W} must be a multiple of stride {self.stride}")
        if k > 256:
            raise ValueError(f"late fusion sends the class as uint8: at most 256 classes, got {k}")
        depth_sent = depth if depth_sent is None else depth_sent
        logits_sent = logits if logits_sent is None else logits_sent
        if depth_sent.shape != depth.shape or logits_sent.shape != logits.shape:
            raise ValueError("late fusion: depth_sent and logits_sent must have the shapes of depth and logits")

        d_dec, c_dec, cls, per_row = self._message(depth_sent, logits_sent)
        self.log.clear()
        self.log.rounds.append(int(per_row))

        K_s = scaled_intrinsics(ctx.intrinsics.float(), self.stride)
        values = torch.stack([c_dec, cls.float()], dim=1)                           # (M, 2, h, w)
        valid = torch.ones_like(d_dec, dtype=torch.bool)
        sp = splat_edges(values, d_dec, valid, ctx.edge_index, ctx.pose_own.float(), ctx.pose_sent.float(), K_s)
        vals = torch.cat([sp.values, sp.z], dim=1)                                  # (M, 3, h, w): c, k, z_j
        hit = sp.hit.float()                                                        # (M, 1, h, w)
        if self.stride > 1:
            vals = F.interpolate(vals, scale_factor=self.stride, mode="nearest")
            hit = F.interpolate(hit, scale_factor=self.stride, mode="nearest")
        c_nb, k_nb, z_nb = vals[:, 0], vals[:, 1].round().long().clamp_(0, k - 1), vals[:, 2]

        lg = logits.float()
        c_own = torch.softmax(lg, dim=1).amax(dim=1)                                # (M, H, W)
        take = (hit[:, 0] > 0.5) & (c_nb.detach() > c_own.detach())                 # (M, H, W) bool
        self.last_replaced = take.float().mean(dim=(1, 2)).detach()
        merged_depth = torch.where(take[:, None], z_nb[:, None].to(depth.dtype), depth)
        if k < 2:
            return merged_depth, logits
        c = c_nb.clamp(1.0 / k, MAX_CONFIDENCE)
        boost = torch.log(c) - torch.log((1.0 - c) / (k - 1))                       # (M, H, W) log-odds
        boost = torch.where(take, boost, torch.zeros_like(boost))
        merged_logits = lg.scatter_add(1, k_nb[:, None], boost[:, None])
        return merged_depth, merged_logits.to(logits.dtype)
