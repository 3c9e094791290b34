"""SwarmNet: shared encoder, node vectors, graph fusion, per-drone combine, depth and segmentation decoders.

Data flow for M = B*N drone images (B frames of N drones)::

    images (M, 3, H, W) --MobileNetV2--> skips at /2 /4 /8 /16, bottleneck (M, 1280, H/32, W/32)
    bottleneck --1x1 conv, BN, ReLU--> map (M, hidden, h, w) --mean over h, w--> node (M, hidden)
    node --fusion(edge_index, edge_attr, batch)--> fused (M, out_dim)
    concat(map, fused broadcast over h, w) --1x1 conv, BN, ReLU--> combined (M, hidden, h, w)
    combined + skips --UNetDecoder--> depth (M, 1, H, W) metres;  --UNetDecoder--> logits (M, n_classes, H, W)

Each drone keeps its own spatial features and gains its fused message through the
broadcast concat (the published model replaced node features with one edge's message).

With ``images_comm`` (M, 3, H, W), the views the drones *sent* (``rgb_comm`` of a
batch under latency), those are encoded too (one encoder pass over both) and their
node vectors are what neighbours receive: ``fusion(node, ..., x_sent=node_comm)``;
the decoders see only the drone's own view.  Without it nothing changes.  What a
fusion sends, and its size in bytes: ``swarmgen.models.messages``
(``net.fusion.message_bytes()`` after a forward).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .decoder import UNetDecoder
from .encoder import MobileNetV2Encoder, load_backbone
from .pose import EDGE_DIM
from .registry import fusion_class

MIN_DEPTH = 1e-3  # metres added to the softplus so depth stays > 0 even where softplus underflows


class ModelOutput(NamedTuple):
    """depth (M, 1, H, W) float32 metres, > 0; logits (M, n_classes, H, W) (autocast dtype under autocast)."""

    depth: torch.Tensor
    logits: torch.Tensor


class SwarmNet(nn.Module):
    """The multi-drone perception network (see the module docstring).

    forward(images (M, 3, H, W) float, ImageNet-normalised, H and W multiples of 32,
            edge_index (2, E) int64 (column (j, i) = j sends to i, block-diagonal over frames),
            edge_attr (E, 10) float (pose of j in i's camera frame),
            batch (M,) int64 frame of each image,
            images_comm (M, 3, H, W) or None: the views the drones sent) -> ModelOutput
    """

    def __init__(self, fusion: nn.Module, n_classes: int, *, hidden: int = 128, out_dim: int = 64,
                 depth_scale: float = 50.0) -> None:
        super().__init__()
        self.encoder = MobileNetV2Encoder()
        skip_ch, bott_ch = self.encoder.channels[:-1], self.encoder.channels[-1]
        self.project = nn.Sequential(nn.Conv2d(bott_ch, hidden, 1, bias=False), nn.BatchNorm2d(hidden),
                                     nn.ReLU(inplace=True))
        self.fusion = fusion
        self.combine = nn.Sequential(nn.Conv2d(hidden + out_dim, hidden, 1, bias=False), nn.BatchNorm2d(hidden),
                                     nn.ReLU(inplace=True))
        self.depth_decoder = UNetDecoder(hidden, skip_ch, 1)
        self.seg_decoder = UNetDecoder(hidden, skip_ch, n_classes)
        self.depth_scale = float(depth_scale)
        self.n_classes = n_classes
        self.backbone_source = "random initialisation"
        # start at depth_scale metres everywhere: softplus(log(e - 1)) = 1
        nn.init.zeros_(self.depth_decoder.head.weight)
        nn.init.constant_(self.depth_decoder.head.bias, math.log(math.e - 1.0))

    def forward(self, images: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor,
                batch: torch.Tensor, images_comm: torch.Tensor | None = None) -> ModelOutput:
        _check_inputs(images, edge_index, edge_attr, batch)
        if images_comm is not None and getattr(self.fusion, "communicates", True):
            if images_comm.shape != images.shape:
                raise ValueError(f"images_comm must have the shape of images {tuple(images.shape)}, "
                                 f"got {tuple(images_comm.shape)}")
            m = images.shape[0]
            *skips, bottleneck = self.encoder(torch.cat([images, images_comm.to(images.dtype)]))
            skips = [s[:m] for s in skips]
            both = self.project(bottleneck)
            fmap = both[:m]                                               # (M, hidden, h, w) own view
            node = fmap.mean(dim=(2, 3))                                  # (M, hidden)
            sent = both[m:].mean(dim=(2, 3))                              # (M, hidden) what each drone sent
            fused = self.fusion(node, edge_index, edge_attr, batch, x_sent=sent)
        else:
            *skips, bottleneck = self.encoder(images)
            fmap = self.project(bottleneck)                               # (M, hidden, h, w)
            node = fmap.mean(dim=(2, 3))                                  # (M, hidden)
            fused = self.fusion(node, edge_index, edge_attr, batch)       # (M, out_dim)
        fused = fused.to(fmap.dtype)[:, :, None, None].expand(-1, -1, *fmap.shape[2:])
        combined = self.combine(torch.cat([fmap, fused], dim=1))
        raw = self.depth_decoder(combined, skips)
        depth = self.depth_scale * F.softplus(raw.float()) + MIN_DEPTH
        logits = self.seg_decoder(combined, skips)
        return ModelOutput(depth, logits)


def _check_inputs(images, edge_index, edge_attr, batch) -> None:
    if images.dim() != 4 or images.shape[1] != 3:
        raise ValueError(f"images must be (M, 3, H, W), got {tuple(images.shape)}")
    if images.shape[2] % 32 or images.shape[3] % 32:
        raise ValueError(f"image height and width must be multiples of 32, got {tuple(images.shape[2:])}")
    if edge_index.dim() != 2 or edge_index.shape[0] != 2:
        raise ValueError(f"edge_index must be (2, E), got {tuple(edge_index.shape)}")
    if edge_attr.shape != (edge_index.shape[1], EDGE_DIM):
        raise ValueError(f"edge_attr must be (E, {EDGE_DIM}) with E = {edge_index.shape[1]}, "
                         f"got {tuple(edge_attr.shape)}")
    if batch.shape != (images.shape[0],):
        raise ValueError(f"batch must be ({images.shape[0]},), one frame index per image, got {tuple(batch.shape)}")


def build_model(fusion: str = "gat", n_classes: int = 5, *, hidden: int = 128, heads: int = 8, out_dim: int = 64,
                dropout: float = 0.1, edge_dim: int = EDGE_DIM, depth_scale: float = 50.0,
                backbone_weights: str | None = None, compression: str = "none") -> SwarmNet:
    """Build a SwarmNet with the named fusion (one of ``fusion_names()``).

    ``backbone_weights``: path of a torchvision MobileNetV2 state dict to start the
    encoder from (never downloaded); None = random initialisation, recorded in
    ``net.backbone_source``.  ValueError (one line) for an unknown fusion, bad sizes, or a
    missing, unreadable or ill-fitting weights file.  ``compression``: none, fp16 or int8
    quantisation of the sent features (``swarmgen.models.messages``; settable later with
    ``net.fusion.set_compression``).
    """
    cls = fusion_class(fusion)
    for name, value in (("n_classes", n_classes), ("hidden", hidden), ("heads", heads), ("out_dim", out_dim)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if hidden % heads:
        raise ValueError(f"hidden ({hidden}) must be a multiple of heads ({heads})")
    if not 0.0 <= dropout < 1.0:
        raise ValueError(f"dropout must be in [0, 1), got {dropout!r}")
    if edge_dim != EDGE_DIM:
        raise ValueError(f"edge_dim must be {EDGE_DIM} (the relative pose of swarmgen.data.graph), got {edge_dim!r}")
    if not (isinstance(depth_scale, (int, float)) and math.isfinite(depth_scale) and depth_scale > 0):
        raise ValueError(f"depth_scale must be a positive number of metres, got {depth_scale!r}")
    module = cls(hidden, hidden, out_dim, heads=heads, dropout=dropout, edge_dim=edge_dim)
    module.set_compression(compression)
    net = SwarmNet(module, n_classes, hidden=hidden, out_dim=out_dim, depth_scale=depth_scale)
    if backbone_weights is not None:
        net.backbone_source = load_backbone(net.encoder, backbone_weights)
    return net
