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
import torch_geometric
from torch_geometric.data import Batch, Data

# Batch bookkeeping written here (and only here): ``Batch._slice_dict`` / ``_inc_dict``,
# the per-key slices and increments that ``Batch.from_data_list`` records and that
# ``get_example`` / ``to_data_list`` read back.  PyG has no public API to attach a
# pre-batched tensor, so these private attributes are written directly; the versions
# below are the ones tested (tests/data/test_batching_contract.py fails loudly when a
# PyG release records them differently).  pyproject.toml pins the same range.
PYG_TESTED = ((2, 5), (2, 9))  # [min, max) of torch_geometric major.minor


def _pyg_version() -> tuple[int, int]:
    major, minor = torch_geometric.__version__.split(".")[:2]
    return int(major), int(minor)


def check_pyg() -> None:
    """Raise if the installed PyG is outside the tested range or keeps its batch
    bookkeeping elsewhere (so a change never corrupts batches silently)."""
    lo, hi = PYG_TESTED
    v = _pyg_version()
    if not lo <= v < hi:
        raise RuntimeError(f"torch_geometric {torch_geometric.__version__} is untested with swarmgen's in-place "
                           f"batches (tested: >={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}); install a tested version")
    probe = Batch.from_data_list([Data(x=torch.zeros(2, 1), num_nodes=2)])
    if not (isinstance(getattr(probe, "_slice_dict", None), dict) and isinstance(getattr(probe, "_inc_dict", None), dict)
            and "x" in probe._slice_dict and "x" in probe._inc_dict):
        raise RuntimeError(f"torch_geometric {torch_geometric.__version__} no longer records Batch._slice_dict/"
                           "_inc_dict; swarmgen's in-place batches need updating")


_checked = False


def drop_batch_key(data, key: str) -> None:
    """Remove ``key`` from a frame or a batch (its bookkeeping too, for a batch)."""
    if key in data:
        del data[key]
    if isinstance(data, Batch):
        data._slice_dict.pop(key, None)
        data._inc_dict.pop(key, None)


def key_slices(batch: Batch, key: str) -> torch.Tensor:
    """(B + 1,) where each frame's part of ``key`` starts and ends in ``batch``."""
    return batch._slice_dict[key]


def set_batch_key(batch: Batch, key: str, value: torch.Tensor, slices: torch.Tensor, inc: torch.Tensor) -> None:
    """Attach ``value`` to ``batch`` as PyG's collation would have.

    value  : the concatenation of every frame's tensor along its cat dimension
    slices : (B + 1,) int64, frame b's part is ``value[slices[b]:slices[b + 1]]``
    inc    : (B,) int64, what collation added to frame b's values (node offsets for
             ``edge_index``, zeros for features)
    """
    batch[key] = value
    batch._slice_dict[key] = slices
    batch._inc_dict[key] = inc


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
    global _checked
    if not _checked:
        check_pyg()
        _checked = True
    batch = Batch.from_data_list(small)
    slices = batch.ptr.clone()
    zeros = torch.zeros(len(small), dtype=torch.int64)  # node-level keys are never incremented
    for key, value in nodes.items():
        if value.shape[0] != int(slices[-1]):
            raise ValueError(f"{key}: {value.shape[0]} rows for {int(slices[-1])} nodes")
        set_batch_key(batch, key, value, slices, zeros)
    return batch


def complete_bookkeeping(batch: Batch) -> None:
    """Record the slices of tensors a transform added to ``batch`` without them: a
    tensor with one row per node is node-level (frame b's rows at ``ptr[b]:ptr[b+1]``,
    never incremented).  Anything else a batched transform must record itself
    (:func:`set_batch_key`)."""
    n = int(batch.ptr[-1])
    for key in list(batch.keys()):
        if key in batch._slice_dict or key in ("batch", "ptr", "num_nodes"):
            continue
        value = batch[key]
        if torch.is_tensor(value) and value.dim() > 0 and value.shape[0] == n:
            set_batch_key(batch, key, value, batch.ptr.clone(), torch.zeros(batch.num_graphs, dtype=torch.int64))
        else:
            raise ValueError(f"a transform added {key!r} to a batch without its slices; record them with "
                             "swarmgen.data.batching.set_batch_key")


def frame_slices(batch) -> list[tuple[int, int]]:
    """[(first row, end row)] of each frame's nodes in a batch."""
    ptr = batch.ptr.tolist()
    return list(zip(ptr[:-1], ptr[1:]))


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
