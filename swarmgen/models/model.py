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

Fusion kinds (``fusion.kind``; the geometry comes in ``context``, a
``swarmgen.models.context.SwarmContext``, required by every kind but ``vector``)::

    vector  the data flow above; ``context`` is ignored (outputs bit-identical without it)
    map     the vector path of ``none`` (node -> MLP), and at the fusion's stride s
            skip_s += fusion.fuse_map(skip_s own view, skip_s sent view, context)
            (M, C_s, H/s, W/s): both decoders see the fused skip (the sent views, when
            given, go through the encoder only up to stride s)
    late    runs as ``none``, then depth, logits = fusion.merge(depth, logits, context);
            with ``images_comm`` the sent views are decoded too (one pass over both) and
            merge(..., depth_sent=, logits_sent=) receives their predictions
    early   images = fusion.prepare(images, context) (M, fusion.in_channels, H, W) before
            the encoder, whose first convolution takes ``fusion.in_channels`` planes;
            otherwise as ``none`` (``fusion.oracle``: the context carries the true depth)

``out.aux`` is ``fusion.aux_loss()`` of this forward (a learned gate's supervision) or
None; ``swarmgen.train.loop.loss_terms`` adds it to the loss.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .context import SwarmContext
from .decoder import UNetDecoder
from .encoder import STRIDES, MobileNetV2Encoder, load_backbone
from .pose import EDGE_DIM
from .registry import FUSIONS, fusion_class

MIN_DEPTH = 1e-3  # metres added to the softplus so depth stays > 0 even where softplus underflows


#: what ``fusion.kind`` may be (module docstring)
FUSION_KINDS = ("vector", "map", "late", "early")


class ModelOutput(NamedTuple):
    """depth (M, 1, H, W) float32 metres, > 0; logits (M, n_classes, H, W) (autocast dtype under autocast);
    aux: the fusion's auxiliary loss of this forward (scalar tensor) or None."""

    depth: torch.Tensor
    logits: torch.Tensor
    aux: torch.Tensor | None = None


class SwarmNet(nn.Module):
    """The multi-drone perception network (see the module docstring).

    forward(images (M, 3, H, W) float, ImageNet-normalised, H and W multiples of 32,
            edge_index (2, E) int64 (column (j, i) = j sends to i, block-diagonal over frames),
            edge_attr (E, 10) float (pose of j in i's camera frame),
            batch (M,) int64 frame of each image,
            images_comm (M, 3, H, W) or None: the views the drones sent,
            *, context: SwarmContext or None (required by map, late and early fusions;
            its edge_index must be the one given)) -> ModelOutput
    """

    def __init__(self, fusion: nn.Module, n_classes: int, *, hidden: int = 128, out_dim: int = 64,
                 depth_scale: float = 50.0) -> None:
        super().__init__()
        self.kind = getattr(fusion, "kind", "vector")
        if self.kind not in FUSION_KINDS:
            raise ValueError(f"fusion {type(fusion).__name__} has kind {self.kind!r}; "
                             f"a fusion's kind is one of {', '.join(FUSION_KINDS)}")
        if self.kind == "map" and getattr(fusion, "stride", None) not in STRIDES[:-1]:
            raise ValueError(f"map fusion stride must be one of {', '.join(map(str, STRIDES[:-1]))} (an encoder "
                             f"skip), got {getattr(fusion, 'stride', None)!r}")
        self.encoder = MobileNetV2Encoder(int(fusion.in_channels) if self.kind == "early" else 3)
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

    def channels_last(self) -> "SwarmNet":
        """Every 4-D parameter and buffer (the 2-D convolutions) in channels-last memory
        format, which CPU and cuDNN convolutions run fastest in; 5-D ones (``sweep``'s
        3-D convolutions) keep theirs (``Module.to(memory_format=...)`` refuses them)."""
        for t in list(self.parameters()) + list(self.buffers()):
            if t.dim() == 4:
                t.data = t.data.to(memory_format=torch.channels_last)  # as Module.to sets it (strides of size-1 dims too)
        return self

    def forward(self, images: torch.Tensor, edge_index: torch.Tensor, edge_attr: torch.Tensor,
                batch: torch.Tensor, images_comm: torch.Tensor | None = None, *,
                context: SwarmContext | None = None) -> ModelOutput:
        _check_inputs(images, edge_index, edge_attr, batch)
        kind = self.kind
        if kind != "vector":
            context = _check_context(context, images, edge_index, edge_attr,
                                     getattr(self.fusion, "fusion_name", type(self.fusion).__name__))
        if kind == "early":
            images = self.fusion.prepare(images, context)
        # the sent views are encoded for the fusions that read encoder features of them
        comm = (images_comm is not None and kind in ("vector", "map", "late")
                and getattr(self.fusion, "communicates", True))
        if comm and images_comm.shape != images.shape:
            raise ValueError(f"images_comm must have the shape of images {tuple(images.shape)}, "
                             f"got {tuple(images_comm.shape)}")
        sent_map, late_sent, m = None, False, images.shape[0]
        if comm and kind == "map":                                        # the sent views up to the fused stride
            sent_map = self.encoder(images_comm.to(images.dtype), upto=self.fusion.stride)[-1]
            comm = False
        if comm and kind == "late":                                       # predictions of the sent views too
            images = torch.cat([images, images_comm.to(images.dtype)])
            comm, late_sent = False, True
        if comm:
            *skips, bottleneck = self.encoder(torch.cat([images, images_comm.to(images.dtype)]))
            skips = [s[:m] for s in skips]
            both = self.project(bottleneck)
            fmap = both[:m]                                               # (M, hidden, h, w) own view
            node = fmap.mean(dim=(2, 3))                                  # (M, hidden)
        else:
            *skips, bottleneck = self.encoder(images)
            fmap = self.project(bottleneck)                               # (M, hidden, h, w)
            node = fmap.mean(dim=(2, 3))                                  # (M, hidden)
        if comm and kind == "vector":
            sent = both[m:].mean(dim=(2, 3))                              # (M, hidden) what each drone sent
            fused = self.fusion(node, edge_index, edge_attr, batch, x_sent=sent)
        else:
            fused = self.fusion(node, edge_index, edge_attr, batch)       # (M, out_dim)
        if kind == "map":
            k = STRIDES.index(self.fusion.stride)
            own = skips[k]
            skips[k] = own + self.fusion.fuse_map(own, own if sent_map is None else sent_map, context).to(own.dtype)
        fused = fused.to(fmap.dtype)[:, :, None, None].expand(-1, -1, *fmap.shape[2:])
        combined = self.combine(torch.cat([fmap, fused], dim=1))
        raw = self.depth_decoder(combined, skips)
        depth = self.depth_scale * F.softplus(raw.float()) + MIN_DEPTH
        logits = self.seg_decoder(combined, skips)
        if late_sent:
            depth, logits = self.fusion.merge(depth[:m], logits[:m], context, depth_sent=depth[m:],
                                              logits_sent=logits[m:])
        elif kind == "late":
            depth, logits = self.fusion.merge(depth, logits, context)
        return ModelOutput(depth, logits, self.fusion.aux_loss() if hasattr(self.fusion, "aux_loss") else None)


def _check_context(context, images, edge_index, edge_attr, name: str) -> SwarmContext:
    """The context a non-vector fusion needs, checked against the forward's inputs; with the
    forward's ``edge_attr`` filled in when the context has none."""
    if context is None:
        raise ValueError(f"fusion {name!r} needs the swarm's geometry: call net(..., context=SwarmContext) "
                         "(swarmgen.models.context.context_from_batch builds it from a batch)")
    m, (h, w) = images.shape[0], images.shape[2:]
    if tuple(context.image_size) != (h, w):
        raise ValueError(f"context.image_size {tuple(context.image_size)} does not match the images' {(h, w)}; "
                         "build the context from the batch the images come from")
    for key, shape in (("pose_own", (m, 4, 4)), ("pose_sent", (m, 4, 4)), ("intrinsics", (m, 3, 3)),
                       ("batch", (m,))):
        if tuple(getattr(context, key).shape) != shape:
            raise ValueError(f"context.{key} must be {shape} for {m} images, got {tuple(getattr(context, key).shape)}")
    if context.edge_index.shape != edge_index.shape or not torch.equal(context.edge_index.to(edge_index.device),
                                                                      edge_index):
        raise ValueError("context.edge_index differs from the edge_index given; build both from one batch")
    if context.overlap is not None and tuple(context.overlap.shape) != (edge_index.shape[1],):
        raise ValueError(f"context.overlap must be (E,) = ({edge_index.shape[1]},), got {tuple(context.overlap.shape)}")
    if getattr(context, "edge_attr", None) is None:
        context = dataclasses.replace(context, edge_attr=edge_attr)
    return context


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
                backbone_weights: str | None = None, compression: str = "none",
                options: dict | None = None) -> SwarmNet:
    """Build a SwarmNet with the named fusion (one of ``fusion_names()``).

    ``backbone_weights``: path of a torchvision MobileNetV2 state dict to start the
    encoder from (never downloaded); None = random initialisation, recorded in
    ``net.backbone_source``.  ValueError (one line) for an unknown fusion, bad sizes, or a
    missing, unreadable or ill-fitting weights file.  ``compression``: none, fp16 or int8
    quantisation of the sent features (``swarmgen.models.messages``; settable later with
    ``net.fusion.set_compression``).  ``options``: fusion-specific keyword arguments
    (e.g. ``sweep``'s planes, near, far, stride, channels, gate); each fusion receives
    those its class lists in ``options`` and the rest are ignored, except ``gate=True``
    for a fusion without a learned gate (ValueError).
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
    options = dict(options or {})
    takes = tuple(getattr(cls, "options", ()))
    if options.get("gate") and "gate" not in takes:
        gated = [n for n, c in FUSIONS.items() if "gate" in getattr(c, "options", ())]
        raise ValueError(f"fusion {fusion!r} has no learned gate: set gate false or use "
                         f"{' or '.join(gated) or 'a gated fusion'}")
    module = cls(hidden, hidden, out_dim, heads=heads, dropout=dropout, edge_dim=edge_dim,
                 **{k: v for k, v in options.items() if k in takes})
    module.set_compression(compression)
    net = SwarmNet(module, n_classes, hidden=hidden, out_dim=out_dim, depth_scale=depth_scale)
    if backbone_weights is not None:
        net.backbone_source = load_backbone(net.encoder, backbone_weights)
    return net
