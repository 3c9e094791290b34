"""PyTorch-side data: SwarmDataset (a reader), composable transforms, swarm graphs,
leak-free splits, corruption policies.

    from swarmgen.data import SwarmDataset, SwarmLoader, TrainPolicy, transforms as T

Importing this subpackage imports torch (``import swarmgen`` alone does not).
"""

from . import transforms
from .batching import SwarmLoader, collate
from .comm import CommModel
from .dataset import SwarmDataset
from .graph import (
                    EDGE_DIM,
                    dense_mask,
                    edge_features,
                    knn_graph,
                    overlap_graph,
                    overlap_weights,
                    radius_graph,
                    relative_poses,
)
from .policy import SCENARIOS, EvalPolicy, TrainPolicy
from .sample import SwarmData, attention_mask, bev_maps, frame_stack, normalize, overlap_matrices
from .splits import block_splits
from .transforms import IMAGENET_MEAN, IMAGENET_STD

__all__ = ["CommModel", "EDGE_DIM", "IMAGENET_MEAN", "IMAGENET_STD", "SCENARIOS", "EvalPolicy", "SwarmData", "SwarmDataset",
           "SwarmLoader", "TrainPolicy", "attention_mask", "bev_maps", "block_splits", "collate", "dense_mask",
           "edge_features", "frame_stack", "knn_graph", "normalize", "overlap_graph", "overlap_matrices",
           "overlap_weights", "radius_graph", "relative_poses", "transforms"]
