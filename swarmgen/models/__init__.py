"""Multi-drone perception models: shared MobileNetV2 encoder, graph fusion registry, U-Net decoders.

    from swarmgen.models import build_model, fusion_names
    net = build_model("gat", n_classes=5)
    out = net(images, edge_index, edge_attr, batch)   # out.depth (M,1,H,W) metres, out.logits (M,C,H,W)
    net = build_model("sweep", n_classes=5)           # a feature-map fusion needs the geometry:
    out = net(images, edge_index, edge_attr, batch, context=context_from_batch(pyg_batch))

Imports torch and torch_geometric (this subpackage is the model side; ``import swarmgen``
alone stays light).  Depends on no other swarmgen subpackage.
"""

from __future__ import annotations

from . import cross_attention, graph_fusion, sweep  # noqa: F401  (register the fusions)
from .context import SwarmContext, context_from_batch, scaled_intrinsics
from .messages import COMPRESSIONS, POSE_BYTES, feature_bytes, map_bytes, message_edges
from .model import FUSION_KINDS, ModelOutput, SwarmNet, build_model
from .pose import EDGE_DIM, IDENTITY_EDGE
from .registry import FUSIONS, fusion_class, fusion_names, register_fusion

__all__ = ["COMPRESSIONS", "EDGE_DIM", "FUSIONS", "FUSION_KINDS", "POSE_BYTES", "feature_bytes", "map_bytes",
           "message_edges", "IDENTITY_EDGE", "ModelOutput", "SwarmContext", "SwarmNet", "build_model",
           "context_from_batch", "fusion_class", "fusion_names", "register_fusion", "scaled_intrinsics"]
