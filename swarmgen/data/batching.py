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
(shared) storages and every small tensor copied into one byte arena that travels inside
the message, one descriptor per buffer; the main process only unpickles it.

Shared memory is also slow to *write* the first time: every 4 KiB page of a new
segment faults and is zeroed by the kernel, which for ~30 MB per batch doubles what a
worker spends reading it.  So a worker draws its shared buffers from a
:class:`SharedPool`: segments it keeps mapped and refills, each lent to the main
process with a batch and returned when the main process has dropped every tensor that
views it (a ``weakref.finalize`` on the batch's storage clears the segment's flag in a
small shared control array the worker reads).  A segment still held, however long the
user keeps the batch, is never refilled: the worker takes a new one.  The main process
keeps each segment mapped once it has received it (the control array says which), so
a segment crosses as a file descriptor once, not with every batch (each descriptor is
a round trip to the worker's resource-sharer thread, ~1.3 ms); a batch gets its own
storage over the mapped memory, not shared, so forwarding it to a further process
copies it as any private tensor is copied.
"""

from __future__ import annotations

import io
import math
import os
import pickle
import secrets
import weakref

import torch
from torch_geometric.data import Batch

from ..store import ShardError

ALIGN = 64  # bytes: start of each tensor in an arena (SIMD loads, any dtype's alignment)


class SharedPool:
    """The shared-memory segments of one DataLoader worker (see the module docstring).

    ``take(nbytes)`` gives a segment of at least ``nbytes``: a free one of the pool (the
    smallest that fits), else a new one while the pool has fewer than ``SLOTS``, else
    an unpooled new one.  A segment taken belongs to the batch being made; at hand-over
    (:class:`Packed`) the segments the batch views are lent to the main process and the
    rest return to the pool (a transform's scratch).

    ``control`` : (2, SLOTS) int64, shared with the main process (the loader's rows for
    this worker).  Row 0, per segment: 0 = free, -1 = taken for the batch being made,
    else the lend id of the batch that holds it.  Row 1: the generation of the segment
    the main process has mapped (it keeps a mapping of each segment once received, so a
    segment crosses as a file descriptor only the first time; later batches name it).
    Lend ids and generations are unique to this process (a random base), so a
    release arriving late from a batch of an earlier worker with the same row clears
    nothing of this one's (the main process clears a slot only while it holds that id)."""

    SLOTS = 12  # per worker: prefetched batches x segments per batch, with room
    TAKEN = -1

    def __init__(self, control: torch.Tensor, loader: str, worker: int):
        self.pid = os.getpid()
        self.control, self.loader, self.worker = control, loader, worker
        self.slots: list[torch.UntypedStorage | None] = [None] * control.shape[1]
        self.gens = [0] * control.shape[1]  # generation of each slot's segment
        self.taken: set[int] = set()  # taken for the batch being made
        # a random base: no two worker processes share ids, even a later one given a reused pid
        self.lends = self.made = secrets.randbits(31) << 32
        control[1].zero_()  # what the main process holds mapped was an earlier worker's

    def take(self, nbytes: int) -> torch.UntypedStorage:
        nbytes = max(1, nbytes)
        flags = self.control[0].numpy()
        free = [i for i, st in enumerate(self.slots) if st is not None and flags[i] == 0 and st.nbytes() >= nbytes]
        if free:
            i = min(free, key=lambda j: self.slots[j].nbytes())
        else:
            empty_slots = [i for i, st in enumerate(self.slots) if st is None or flags[i] == 0]
            if not empty_slots:
                return torch.UntypedStorage._new_shared(nbytes)
            i = empty_slots[0]
            self.slots[i] = None  # a free segment too small for this one: replaced
            self.slots[i] = torch.UntypedStorage._new_shared(nbytes)
            self.made += 1
            self.gens[i] = self.made
        flags[i] = self.TAKEN
        self.taken.add(i)
        return self.slots[i]

    def slot_of(self, storage: torch.UntypedStorage) -> int:
        """The pool index of ``storage``, or -1."""
        ptr = storage.data_ptr()
        for i, st in enumerate(self.slots):
            if st is not None and st.data_ptr() == ptr:
                return i
        return -1

    def mapped(self, slot: int) -> bool:
        """Whether the main process holds segment ``slot`` (its current generation) mapped."""
        return int(self.control[1, slot]) == self.gens[slot]

    def hand_over(self, lent: list[int]) -> list[int]:
        """The batch is made: ``lent`` go to the main process (their lend ids, returned),
        the other segments taken for it return to the pool."""
        flags = self.control[0].numpy()
        ids = []
        for i in lent:
            self.lends += 1
            flags[i] = self.lends
            ids.append(self.lends)
        for i in self.taken - set(lent):
            flags[i] = 0
        self.taken.clear()
        return ids


_POOL: SharedPool | None = None


def worker_pool() -> SharedPool | None:
    """This worker's pool: set up by :class:`SwarmLoader`'s workers, None elsewhere (a
    dataset read by another loader's workers allocates fresh segments)."""
    return _POOL if _POOL is not None and _POOL.pid == os.getpid() else None


class _WorkerInit:
    """SwarmLoader's ``worker_init_fn``: the worker's pool on its row of the loader's
    control array, then the user's ``worker_init_fn``."""

    def __init__(self, controls: torch.Tensor, key: str, user):
        self.controls, self.key, self.user = controls, key, user

    def __call__(self, worker_id: int) -> None:
        global _POOL
        _POOL = SharedPool(self.controls[worker_id], self.key, worker_id)
        if self.user is not None:
            self.user(worker_id)


class _LoaderState:
    """The main process's side of one SwarmLoader's pools: the control array and the
    segments it holds mapped, ``(worker, slot) -> (generation, uint8 tensor)``."""

    def __init__(self, controls: torch.Tensor):
        self.controls = controls
        self.segments: dict[tuple[int, int], tuple[int, torch.Tensor]] = {}


# the main process: each SwarmLoader's state, by the loader's key (batches name it)
_LOADERS: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def _release(control, slot: int, lend: int) -> None:
    """``control``: a worker's lend flags (a NumPy view of the shared row, or a tensor)."""
    if control[slot] == lend:  # still this batch's (see SharedPool)
        control[slot] = 0


def empty(shape: tuple[int, ...], dtype: torch.dtype, shared: bool) -> torch.Tensor:
    """An uninitialised tensor, allocated in shared memory when ``shared`` (in a
    DataLoader worker, so sending it to the main process copies nothing), from the
    worker's :class:`SharedPool`: valid until the batch being made is handed over."""
    if not shared:
        return torch.empty(shape, dtype=dtype)
    itemsize = torch.empty(0, dtype=dtype).element_size()
    nbytes = max(1, math.prod(shape)) * itemsize
    pool = worker_pool()
    storage = pool.take(nbytes) if pool is not None else torch.UntypedStorage._new_shared(nbytes)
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


# (module-level classes: a class made per call is a reference cycle, and would keep the
# batch's tensors, and so its segments, alive until the garbage collector runs)
class _TensorPickler(pickle.Pickler):
    """Pickles an object with its tensors taken out (``tensors``, by index)."""

    def __init__(self, file):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.tensors: list[torch.Tensor] = []

    def persistent_id(self, obj):
        if torch.is_tensor(obj):
            self.tensors.append(obj)
            return len(self.tensors) - 1
        return None


class _TensorUnpickler(pickle.Unpickler):
    def __init__(self, file, tensors: list[torch.Tensor]):
        super().__init__(file)
        self.tensors = tensors

    def persistent_load(self, pid):
        return self.tensors[pid]


class Packed:
    """A batch as it crosses from a DataLoader worker to the main process.

    The ``Batch`` is pickled with Python's ``persistent_id`` hook, which takes every
    tensor out of the pickle: tensors of 64 KiB or more in shared memory travel as
    they are (the reader's buffers; one descriptor per storage, however many tensors
    view it), other big ones are copied into a shared segment, and the small ones into
    one byte arena sent as bytes.  So a batch costs one descriptor per buffer instead
    of one per tensor (see the module docstring); ``unpack()``
    gives the ``Batch`` back, its tensors views of those.  In a worker the storages come
    from its :class:`SharedPool` and are lent: the main process returns each when the
    last tensor viewing it is gone."""

    BIG = 1 << 16  # bytes

    def __init__(self, batch: Batch):
        out = io.BytesIO()
        pickler = _TensorPickler(out)
        pickler.dump(batch)
        self.pickled, tensors = out.getvalue(), pickler.tensors
        shared = in_worker()
        small = [i for i, t in enumerate(tensors) if t.numel() * t.element_size() < self.BIG]
        big = [i for i, t in enumerate(tensors)
               if shared and not t.is_shared() and t.numel() * t.element_size() >= self.BIG]

        def copy_into(idx: list[int], into_shared: bool) -> int | None:
            """Copy tensors ``idx`` into one arena; its storage's address (None: no tensor)."""
            slots = arena([(tuple(tensors[i].shape), tensors[i].dtype) for i in idx], into_shared)
            for i, slot in zip(idx, slots):
                tensors[i] = slot.copy_(tensors[i])
            return slots[0].untyped_storage().data_ptr() if slots else None

        # small tensors travel as bytes inside the pickle (no descriptor, no segment); big
        # ones not yet in shared memory are copied into a pooled segment
        small_arena = copy_into(small, False)
        copy_into(big, shared)
        # each storage once, tensors as (storage, offset, shape, stride, dtype); the pool
        # slot of each storage (-1: not pooled).  The hand-over happens here, in the
        # worker's thread: the queue pickles in a thread of its own, while the worker
        # already makes the next batch.
        pool = worker_pool() if shared else None
        bases, index, meta, lent = [], {}, [], []
        for t in tensors:
            st = t.untyped_storage()
            if st.data_ptr() not in index:
                index[st.data_ptr()] = len(bases)
                whole = torch.empty(0, dtype=torch.uint8).set_(st, 0, (st.nbytes(),))
                slot = pool.slot_of(st) if pool is not None else -1
                if st.data_ptr() == small_arena:
                    whole = whole.numpy().tobytes()
                elif slot >= 0 and pool.mapped(slot):
                    whole = None  # the main process holds this segment: named, not sent
                bases.append(whole)
                lent.append(slot)
            meta.append((index[st.data_ptr()], t.storage_offset(), tuple(t.shape), t.stride(), t.dtype))
        self.state = {"pickled": self.pickled, "bases": bases, "meta": meta, "lent": [], "loader": None}
        if pool is not None:
            ids = iter(pool.hand_over([i for i in lent if i >= 0]))
            self.state["lent"] = [(i, next(ids), pool.gens[i]) if i >= 0 else None for i in lent]
            self.state["loader"] = (pool.loader, pool.worker)
        self.tensors = tensors

    def __getstate__(self):
        return self.state

    def __setstate__(self, state):
        bases = [torch.frombuffer(bytearray(b), dtype=torch.uint8) if isinstance(b, bytes) else b
                 for b in state["bases"]]
        self.pickled, self.state = state["pickled"], None
        if state["loader"] is not None:
            key, worker = state["loader"]
            loader = _LOADERS.get(key)
            if loader is None:
                raise RuntimeError("a SwarmLoader batch arrived after its loader was deleted")
            flags = loader.controls[worker, 0].numpy()
            for k, lend in enumerate(state["lent"]):
                if lend is None:
                    continue
                slot, lend_id, gen = lend
                if bases[k] is not None:  # first sight of this segment: keep it mapped
                    loader.segments[(worker, slot)] = (gen, bases[k])
                    loader.controls[worker, 1, slot] = gen
                held_gen, segment = loader.segments[(worker, slot)]
                if held_gen != gen:
                    raise RuntimeError(f"SwarmLoader worker {worker} named segment {slot} generation {gen}, "
                                       f"the main process holds {held_gen}")
                # the batch's own view of the segment (a new storage over the same memory),
                # whose end returns the segment to the worker
                bases[k] = torch.from_numpy(segment.numpy())
                weakref.finalize(bases[k].untyped_storage(), _release, flags, slot, lend_id)
        self.tensors = [torch.empty(0, dtype=dtype).set_(bases[i].untyped_storage(), offset, shape, stride)
                        for i, offset, shape, stride, dtype in state["meta"]]

    def unpack(self) -> Batch:
        return _TensorUnpickler(io.BytesIO(self.pickled), self.tensors).load()

    def pin_memory(self, device=None) -> Batch:
        """What DataLoader's ``pin_memory=True`` calls: the batch, in pinned memory."""
        return self.unpack().pin_memory()


def _worker_collate(frames) -> Packed | Batch:
    batch = collate(frames)
    return Packed(batch) if in_worker() else batch


class SwarmLoader(torch.utils.data.DataLoader):
    """``torch.utils.data.DataLoader`` that yields PyG ``Batch`` graphs (:func:`collate`).

    Same arguments as torch's DataLoader (``batch_size``, ``shuffle``, ``sampler`` e.g.
    ``DistributedSampler``, ``num_workers``, ``persistent_workers``, ``worker_init_fn``,
    ...); ``collate_fn`` is fixed.  Workers hand batches over as :class:`Packed` (one
    shared-memory descriptor per buffer) and draw their buffers from a
    :class:`SharedPool` (``worker_init_fn`` wraps the user's, which still runs); torch
    runs each worker's own thread pool at one thread, and the reader's c-blosc decodes
    on one thread.
    """

    def __init__(self, dataset, batch_size: int = 1, shuffle: bool = False, **kwargs):
        if "collate_fn" in kwargs:
            raise TypeError("SwarmLoader fixes collate_fn; use torch.utils.data.DataLoader for your own")
        if kwargs.get("num_workers", 0) > 0:
            # the workers' segment flags (SharedPool), one row per worker, made before they fork
            self._controls = torch.zeros((kwargs["num_workers"], 2, SharedPool.SLOTS), dtype=torch.int64)
            self._controls.share_memory_()
            self._pools = _LoaderState(self._controls)
            key = secrets.token_hex(8)
            _LOADERS[key] = self._pools
            kwargs["worker_init_fn"] = _WorkerInit(self._controls, key, kwargs.get("worker_init_fn"))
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
