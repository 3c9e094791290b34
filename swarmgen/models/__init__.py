"""Multi-drone perception models: shared MobileNetV2 encoder, graph fusion registry, U-Net decoders.

    from swarmgen.models import build_model, fusion_names
    net = build_model("gat", n_classes=5)
    out = net(images, edge_index, edge_attr, batch)   # out.depth (M,1,H,W) metres, out.logits (M,C,H,W)

Imports torch and torch_geometric (this subpackage is the model side; ``import swarmgen``
alone stays light).  Depends on no other swarmgen subpackage.
"""

from __future__ import annotations

from . import cross_attention, graph_fusion  # noqa: F401  (register the fusions)
from .messages import COMPRESSIONS, POSE_BYTES, feature_bytes, message_edges
from .model import ModelOutput, SwarmNet, build_model
from .pose import EDGE_DIM, IDENTITY_EDGE
from .registry import FUSIONS, fusion_class, fusion_names, register_fusion

__all__ = ["COMPRESSIONS", "EDGE_DIM", "FUSIONS", "POSE_BYTES", "feature_bytes", "message_edges", "IDENTITY_EDGE", "ModelOutput", "SwarmNet", "build_model", "fusion_class",
           "fusion_names", "register_fusion"]
