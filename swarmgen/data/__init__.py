"""PyTorch-side data: SwarmDataset, swarm graphs, leak-free splits, corruption policies.

Importing this subpackage imports torch (``import swarmgen`` alone does not).
"""

from .batching import SwarmLoader, collate
from .dataset import IMAGENET_MEAN, IMAGENET_STD, SwarmDataset, attention_mask, normalize
from .graph import EDGE_DIM, dense_mask, edge_features, knn_graph, radius_graph, relative_poses
from .policy import SCENARIOS, EvalPolicy, TrainPolicy
from .splits import block_splits

__all__ = ["EDGE_DIM", "IMAGENET_MEAN", "IMAGENET_STD", "SCENARIOS", "EvalPolicy", "SwarmDataset", "SwarmLoader",
           "TrainPolicy", "attention_mask", "block_splits", "collate", "dense_mask", "edge_features", "knn_graph",
           "normalize", "radius_graph", "relative_poses"]
