"""Batches of swarm frames with PyG's public API, without copying the images.

The reader decodes the node tensors of all B frames of a batch into batch-sized buffers
(``rgb`` (B*N, 3, H, W), ``depth`` ...) and hands out each frame's rows as views.
``Batch.from_data_list`` would concatenate those views into new memory (~30 MB per
batch of 4 uint8 frames of 16 drones).  :func:`collate` instead recognises a key whose
frames are consecutive rows of one tensor, lets ``Batch.from_data_list`` record the
frames' row counts from zero-width stand-ins (``(n, 0)`` tensors: nothing to copy),
and then sets the whole tensor on the batch (``batch[key] = tensor``).  The result is
the batch ``Batch.from_data_list`` of the frames gives (``get_example``,
``to_data_list``, ``.to()``; tested), built only with public PyG calls.

Across processes: a DataLoader worker pickles what its ``collate_fn`` returns, and
torch sends every tensor's storage as its own file descriptor, through a connection to
the worker's resource-sharer thread (file_descriptor sharing).  A PyG ``Batch`` holds ~60
tensors (its keys and their slice records), ~60 such round trips per batch, each
waiting for the worker's busy thread.  So in a worker :class:`SwarmLoader` collates
and returns a :class:`Packed` batch: the same ``Batch``, its big tensors sent as their
(shared) storages and every small tensor copied into one shared byte arena, a few
descriptors per batch; the main process only unpickles it.
"""

from __future__ import annotations

import io
import math
import pickle

import torch
from torch_geometric.data import Batch

from ..store import ShardError

ALIGN = 64  # bytes: start of each tensor in an arena (SIMD loads, any dtype's alignment)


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


def arena(specs: list[tuple[tuple[int, ...], torch.dtype]], shared: bool) -> list[torch.Tensor]:
    """Uninitialised tensors of ``specs`` [(shape, dtype)] carved from one byte buffer
    (one storage: one file descriptor when it crosses processes)."""
    sizes = [math.prod(s) * torch.empty(0, dtype=d).element_size() for s, d in specs]
    starts, total = [], 0
    for n in sizes:
        starts.append(total)
        total += -(-n // ALIGN) * ALIGN
    buf = empty((max(total, 1),), torch.uint8, shared)
    return [buf[a:a + n].view(d).view(s) for a, n, (s, d) in zip(starts, sizes, specs)]


def _rows_of_one_tensor(values: list[torch.Tensor]) -> torch.Tensor | None:
    """The tensor whose consecutive row blocks ``values`` are (same storage, dtype,
    strides, trailing shape; each block starting where the previous one ends), or None."""
    first = values[0]
    if first.dim() == 0 or first.numel() == 0:
        return None
    ptr, stride, tail = first.untyped_storage().data_ptr(), first.stride(), first.shape[1:]
    offset = first.storage_offset()
    rows = 0
    for v in values:
        if (v.dtype != first.dtype or v.stride() != stride or v.shape[1:] != tail or v.device != first.device
                or v.untyped_storage().data_ptr() != ptr or v.storage_offset() != offset + rows * stride[0]):
            return None
        rows += v.shape[0]
    return first.as_strided((rows,) + tuple(tail), stride, offset)


def collate(frames) -> Batch:
    """One ``Batch`` of ``frames`` (a sequence of ``Data``), equal to
    ``Batch.from_data_list(frames)``; node tensors that are consecutive rows of one
    tensor (the reader's batch buffers) are set as that tensor instead of copied."""
    frames = list(frames)
    if not frames:
        raise ValueError("no frames: a batch needs at least one")
    joined: dict[str, torch.Tensor] = {}
    first = frames[0]
    stores = [d.to_dict() for d in frames]  # plain dicts: PyG's item access is slow in a loop
    for key, value in stores[0].items():
        if not torch.is_tensor(value) or first.__cat_dim__(key, value) != 0 or first.__inc__(key, value) != 0:
            continue
        values = [st.get(key) for st in stores]
        if not all(torch.is_tensor(v) for v in values):
            continue
        whole = _rows_of_one_tensor(values)
        if whole is not None:
            joined[key] = whole
    if joined:
        # the frames lend themselves as the stand-ins for the call (fewer PyG item writes
        # than new Data objects) and get their tensors back
        try:
            for d, st in zip(frames, stores):
                for key in joined:
                    d[key] = torch.empty((st[key].shape[0], 0), dtype=st[key].dtype)
            batch = Batch.from_data_list(frames)
        finally:
            for d, st in zip(frames, stores):
                for key in joined:
                    d[key] = st[key]
        for key, value in joined.items():
            batch[key] = value
        return batch
    return Batch.from_data_list(frames)


class Packed:
    """A batch as it crosses from a DataLoader worker to the main process.

    The ``Batch`` is pickled with Python's ``persistent_id`` hook, which takes every
    tensor out of the pickle: tensors of 64 KiB or more travel as they are (the
    reader's buffers, already in shared memory; one descriptor per storage, however
    many tensors view it), every smaller one is copied into one shared byte arena.
    So a batch costs a few descriptors instead of one per tensor (see the module
    docstring); ``unpack()`` gives the ``Batch`` back, its tensors views of those."""

    BIG = 1 << 16  # bytes

    def __init__(self, batch: Batch):
        tensors: list[torch.Tensor] = []

        class _Pickler(pickle.Pickler):
            def persistent_id(self, obj):
                if torch.is_tensor(obj):
                    tensors.append(obj)
                    return len(tensors) - 1
                return None

        out = io.BytesIO()
        _Pickler(out, protocol=pickle.HIGHEST_PROTOCOL).dump(batch)
        self.pickled = out.getvalue()
        small = [i for i, t in enumerate(tensors) if t.numel() * t.element_size() < self.BIG]
        slots = arena([(tuple(tensors[i].shape), tensors[i].dtype) for i in small], in_worker())
        for i, slot in zip(small, slots):
            slot.copy_(tensors[i])
            tensors[i] = slot
        self.tensors = tensors

    def __getstate__(self):
        # each storage once, tensors as (storage, offset, shape, stride, dtype)
        bases, index, meta = [], {}, []
        for t in self.tensors:
            st = t.untyped_storage()
            if st.data_ptr() not in index:
                index[st.data_ptr()] = len(bases)
                bases.append(torch.empty(0, dtype=torch.uint8).set_(st, 0, (st.nbytes(),)))
            meta.append((index[st.data_ptr()], t.storage_offset(), tuple(t.shape), t.stride(), t.dtype))
        return {"pickled": self.pickled, "bases": bases, "meta": meta}

    def __setstate__(self, state):
        bases = state["bases"]
        self.pickled = state["pickled"]
        self.tensors = [torch.empty(0, dtype=dtype).set_(bases[i].untyped_storage(), offset, shape, stride)
                        for i, offset, shape, stride, dtype in state["meta"]]

    def unpack(self) -> Batch:
        tensors = self.tensors

        class _Unpickler(pickle.Unpickler):
            def persistent_load(self, pid):
                return tensors[pid]

        return _Unpickler(io.BytesIO(self.pickled)).load()


def _worker_collate(frames) -> Packed | Batch:
    batch = collate(frames)
    return Packed(batch) if in_worker() else batch


class SwarmLoader(torch.utils.data.DataLoader):
    """``torch.utils.data.DataLoader`` that yields PyG ``Batch`` graphs (:func:`collate`).

    Same arguments as torch's DataLoader (``batch_size``, ``shuffle``, ``sampler`` e.g.
    ``DistributedSampler``, ``num_workers``, ``persistent_workers``, ``worker_init_fn``,
    ...); ``collate_fn`` is fixed.  Workers hand batches over as :class:`Packed` (a few
    shared-memory descriptors per batch); torch runs each worker's own thread pool at
    one thread, and the reader's c-blosc decodes on one thread.
    """

    def __init__(self, dataset, batch_size: int = 1, shuffle: bool = False, **kwargs):
        if "collate_fn" in kwargs:
            raise TypeError("SwarmLoader fixes collate_fn; use torch.utils.data.DataLoader for your own")
        super().__init__(dataset, batch_size=batch_size, shuffle=shuffle, collate_fn=_worker_collate, **kwargs)

    def __iter__(self):
        try:
            for item in super().__iter__():
                yield item.unpack() if isinstance(item, Packed) else item
        except ShardError as e:
            # a worker's error comes back wrapped in torch's report (its traceback, many
            # lines); the user gets the one line the reader wrote, naming file and frame
            raise ShardError(worker_message(str(e))) from None


def worker_message(text: str) -> str:
    """The last ``ShardError: ...`` line of a worker's wrapped traceback, or ``text``."""
    lines = [line for line in text.splitlines() if "ShardError: " in line and not line.startswith(" ")]
    return lines[-1].split("ShardError: ", 1)[1] if lines else text
