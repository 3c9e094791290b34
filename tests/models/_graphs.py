"""Hand-made swarm graphs for the model tests (block-diagonal batches, PyG conventions), and a
made-up swarm geometry for the fusions that need one."""

from __future__ import annotations

import numpy as np
import torch


def complete(n: int) -> torch.Tensor:
    """(2, n(n-1)) edges j -> i for every ordered pair i != j, sorted by target."""
    i, j = torch.meshgrid(torch.arange(n), torch.arange(n), indexing="ij")
    keep = i != j
    return torch.stack([j[keep], i[keep]])


def batch_graphs(graphs: list[tuple[int, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Concatenate (n_nodes, edge_index) graphs into one block-diagonal edge_index and batch vector."""
    edges, batch, offset = [], [], 0
    for b, (n, ei) in enumerate(graphs):
        edges.append(ei + offset)
        batch.append(torch.full((n,), b, dtype=torch.long))
        offset += n
    return torch.cat(edges, dim=1), torch.cat(batch)


def sparse_with_isolated() -> tuple[int, torch.Tensor]:
    """5 drones: a directed ring 0->1->2->3->0 plus 1->3, and drone 4 with no edges at all."""
    src = torch.tensor([0, 1, 2, 3, 1])
    dst = torch.tensor([1, 2, 3, 0, 3])
    return 5, torch.stack([src, dst])


def looking_down(ei: torch.Tensor, batch: torch.Tensor, size: int = 64, seed: int = 0):
    """A SwarmContext of drones 30 m up looking straight down, spread over 20 m (OpenCV axes:
    camera x east, y south, z down), 90 deg field of view, true depth 30 m everywhere."""
    from swarmgen.models import SwarmContext

    rng = np.random.default_rng(seed)
    m = len(batch)
    pose = np.tile(np.eye(4), (m, 1, 1))
    pose[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:, :3, 3] = np.c_[rng.uniform(-10, 10, (m, 2)), np.full(m, 30.0)]
    K = np.array([[size / 2, 0, (size - 1) / 2], [0, size / 2, (size - 1) / 2], [0, 0, 1]])
    p = torch.as_tensor(pose, dtype=torch.float32)
    return SwarmContext(ei, batch, p, p.clone(), torch.as_tensor(np.tile(K, (m, 1, 1)), dtype=torch.float32),
                        (size, size), torch.full((m, 1, size, size), 30.0),
                        torch.ones(m, 1, size, size, dtype=torch.bool))
