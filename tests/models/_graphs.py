"""Hand-made swarm graphs for the model tests (block-diagonal batches, PyG conventions)."""

from __future__ import annotations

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
