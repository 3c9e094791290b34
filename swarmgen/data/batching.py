"""Batches of swarm frames built in place: one PyG ``Batch``, no collation copy.

PyG's ``Batch.from_data_list`` concatenates every node tensor of B samples into new
memory (~30 MB per batch of 4 uint8 frames of 16 drones, ~80 MB in float), and a
DataLoader worker then copies the result again into shared memory to hand it over.
:class:`SwarmDataset.__getitems__ <swarmgen.data.SwarmDataset.__getitems__>` instead
decodes the images of all B frames straight into batch-sized buffers (in shared memory
when it runs in a worker, so the hand-over is a file descriptor, as for torch's
``default_collate``), collates only the small per-frame tensors with PyG, and attaches
the buffers with the slice bookkeeping PyG would have computed.  The result is a
genuine ``torch_geometric.data.Batch`` (``get_example``, ``to_data_list``, ``.to()``),
equal to ``Batch.from_data_list`` of the single samples (tested).

:class:`SwarmLoader` is ``torch.utils.data.DataLoader`` with :func:`collate`, which
passes such a batch through.  PyG's own ``DataLoader`` also works with the dataset (its
collater sees a sequence of ``Data`` and re-collates them), only slower.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch_geometric.data import Batch, Data


def empty(shape: tuple[int, ...], dtype: torch.dtype, shared: bool) -> torch.Tensor:
    """An uninitialised tensor, allocated in shared memory when ``shared`` (in a
    DataLoader worker, so sending it to the main process copies nothing)."""
    if not shared:
        return torch.empty(shape, dtype=dtype)
    itemsize = torch.empty(0, dtype=dtype).element_size()
    storage = torch.UntypedStorage._new_shared(max(1, math.prod(shape)) * itemsize)
    return torch.empty(0, dtype=dtype).set_(storage, 0, shape)


def in_worker() -> bool:
    return torch.utils.data.get_worker_info() is not None


def assemble(small: list[Data], nodes: dict[str, torch.Tensor]) -> Batch:
    """One ``Batch`` from per-frame ``small`` graphs plus pre-batched node tensors.

    small : B ``Data`` objects with ``num_nodes`` set, holding every key except ``nodes``
    nodes : {key: (sum of num_nodes, ...) tensor}, frame b's rows at ``ptr[b]:ptr[b+1]``
    """
    batch = Batch.from_data_list(small)
    counts = torch.tensor([d.num_nodes for d in small], dtype=torch.int64)
    slices = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    for key, value in nodes.items():
        if value.shape[0] != int(slices[-1]):
            raise ValueError(f"{key}: {value.shape[0]} rows for {int(slices[-1])} nodes")
        batch[key] = value
        batch._slice_dict[key] = slices  # what PyG records for a node-level key...
        batch._inc_dict[key] = torch.zeros(len(small), dtype=torch.int64)  # ...never incremented
    return batch


class Prebatched(Sequence):
    """What ``__getitems__`` returns: a finished ``Batch`` that still reads as the
    sequence of its frames (so any collate function that expects ``Data`` items works)."""

    def __init__(self, batch: Batch):
        self.batch = batch

    def __len__(self) -> int:
        return self.batch.num_graphs

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self.batch.get_example(j) for j in range(len(self))[i]]
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return self.batch.get_example(i % len(self))


def collate(items) -> Batch:
    """``collate_fn`` for :class:`SwarmLoader`: a prebatched batch as is, else PyG's."""
    if isinstance(items, Prebatched):
        return items.batch
    return Batch.from_data_list(list(items))


class SwarmLoader(torch.utils.data.DataLoader):
    """``torch.utils.data.DataLoader`` that yields PyG ``Batch`` graphs built in place.

    Same arguments as torch's DataLoader (``batch_size``, ``shuffle``, ``sampler`` e.g.
    ``DistributedSampler``, ``num_workers``, ``persistent_workers``, ...); ``collate_fn``
    is fixed.
    """

    def __init__(self, dataset, batch_size: int = 1, shuffle: bool = False, **kwargs):
        if "collate_fn" in kwargs:
            raise TypeError("SwarmLoader fixes collate_fn; use torch.utils.data.DataLoader for your own")
        super().__init__(dataset, batch_size=batch_size, shuffle=shuffle, collate_fn=collate, **kwargs)
