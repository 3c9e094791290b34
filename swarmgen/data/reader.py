"""Shard files as the loader reads them: opened once per process, every dataset checked
against the store's spec before a byte is copied, whole views decoded straight into the
caller's buffer.

:class:`ShardFiles` opens each HDF5 file once per process (DataLoader workers
included), checks its identity attributes against the manifest, and checks every dataset
it hands out against :data:`swarmgen.store.SCHEMA` (and ``EXTRA_SCHEMA``,
``BODY_SCHEMA``, ``VEHICLE_SCHEMA``, ``SENSOR_SCHEMA``): dtype (byte order included) and
shape with the shard's F, N, H, W.  A mismatch is one :class:`swarmgen.store.ShardError`
naming the file, the dataset and expected vs found, so a damaged or foreign file never
reaches an index or a copy.

h5py reads a blosc-compressed chunk by running HDF5's filter pipeline into a chunk
buffer and then scattering it into a new NumPy array, which the loader would copy a
third time into its batch.  Shards store one view per chunk (``(1, 1, H, W[, C])``, see
docs/format.md), so a view *is* a chunk: :class:`ViewReader` fetches the compressed
bytes with ``read_direct_chunk`` and lets c-blosc (python-blosc, the library HDF5's
blosc filter wraps) decompress them into the destination slot, after checking the
chunk header's size and the slot's ``nbytes`` against the view.  HDF5 has no API that
decodes a filtered chunk into caller memory, hence this small module.  Any other
layout or filter (``--compression none|lzf|gzip``, frame-sized chunks, a chunk the
filter skipped) takes h5py's ``read_direct`` into the same buffer, so the result is
the same bytes either way (tests compare the two paths).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from .. import FORMAT_VERSION
from ..config.dataset import identity_dict
from ..store import ShardError
from ..store.shard import REQUIRED_ATTRS
from ..store.spec import check_dataset_spec, dtype_text

REMAKE = "delete it and rerun the command that makes it"

BLOSC_FILTER = 32001  # the registered HDF5 filter id of blosc (hdf5plugin / hdf5-blosc)


def _blosc_only(dset: h5py.Dataset) -> bool:
    plist = dset.id.get_create_plist()
    return plist.get_nfilters() == 1 and plist.get_filter(0)[0] == BLOSC_FILTER


class ViewReader:
    """Reads views ``dset[frame, drone]`` of an ``(F, N, H, W[, C])`` shard array.

    Parameters
    ----------
    dset : h5py.Dataset
        An image array of a shard (``rgb``, ``depth``, ``segmentation``, ``instance``)
        or of a variant file.
    """

    def __init__(self, dset: h5py.Dataset):
        self.dset = dset
        self.where = f"{dset.file.filename}: dataset {dset.name.lstrip('/')!r}"
        self.shape = tuple(dset.shape)  # (h5py asks HDF5 on every .shape)
        self.view_shape = self.shape[2:]
        self.view_bytes = int(np.prod(self.view_shape)) * dset.dtype.itemsize
        chunks = dset.chunks
        self.direct = (chunks is not None and chunks[:2] == (1, 1) and tuple(chunks[2:]) == self.view_shape
                       and _blosc_only(dset))
        if self.direct:
            import blosc

            blosc.set_nthreads(1)  # one view is ~50-600 KB: threads cost more than they save
            self._blosc = blosc
            self._zeros = (0,) * len(self.view_shape)

    def read(self, frame: int, drones: np.ndarray | None, out: np.ndarray) -> None:
        """Write views of ``frame`` into ``out``.

        Parameters
        ----------
        frame : int
            Frame index local to the shard.
        drones : (n,) int array or None
            Drone indices, or None for all drones in order.
        out : (n, H, W[, C]) array of the dataset's dtype, C-contiguous
            Destination (a slice of a batch buffer).
        """
        n = self.shape[1] if drones is None else len(drones)
        want = (n,) + self.view_shape
        if (out.dtype != self.dset.dtype or tuple(out.shape) != want
                or out.nbytes != n * self.view_bytes):  # checked before any byte is copied
            raise ShardError(f"{self.where}: expected a destination of {dtype_text(self.dset.dtype)} "
                             f"{want} ({n * self.view_bytes} bytes), found {dtype_text(out.dtype)} "
                             f"{tuple(out.shape)} ({out.nbytes} bytes)")
        bad_drones = drones is not None and len(drones) and not (0 <= int(np.min(drones))
                                                                 and int(np.max(drones)) < self.shape[1])
        if not 0 <= frame < self.shape[0] or bad_drones:
            shown = "all" if drones is None else [int(x) for x in drones]
            raise ShardError(f"{self.where}: expected frame < {self.shape[0]} and drones < "
                             f"{self.shape[1]}, found frame {frame}, drones {shown}")
        if not self.direct:
            if drones is None:
                self.dset.read_direct(out, np.s_[frame])
            else:
                for i, n in enumerate(drones):
                    self.dset.read_direct(out, np.s_[frame, int(n)], np.s_[i])
            return
        order = range(self.shape[1]) if drones is None else drones
        dsid, blosc = self.dset.id, self._blosc
        for i, n in enumerate(order):
            mask, raw = dsid.read_direct_chunk((frame, int(n)) + self._zeros)
            dest = out[i]
            if mask != 0:  # the filter was skipped for this chunk: let HDF5 decode it
                self.dset.read_direct(out, np.s_[frame, int(n)], np.s_[i])
                continue
            # c-blosc trusts the sizes in the chunk header: check them against the slot
            # first, so a damaged file raises instead of writing past the buffer
            nbytes, cbytes, _ = blosc.get_cbuffer_sizes(raw)
            if nbytes != self.view_bytes or cbytes != len(raw) or not dest.flags.c_contiguous:
                raise ShardError(f"{self.where}: chunk ({frame}, {n}) is damaged: expected {self.view_bytes} "
                                 f"bytes, found a header of {nbytes} ({cbytes} compressed, {len(raw)} stored)")
            try:
                blosc.decompress_ptr(raw, dest.ctypes.data)
            except Exception as e:  # python-blosc raises its own error type (an Exception)
                raise ShardError(f"{self.where}: chunk ({frame}, {n}) is damaged ({e})") from None


class ShardFiles:
    """The HDF5 files a dataset reads, opened once per process; datasets checked once.

    ``dims(path)`` gives the symbols of a file's shape templates (F, N, H, W, ...),
    usually bound from the manifest before the file is opened."""

    def __init__(self, dims):
        self.dims = dims
        self._reset(None)

    def _reset(self, pid) -> None:
        self._files: dict[str, h5py.File] = {}
        self._checked: dict[str, dict] = {}
        self._readers: dict[tuple[str, str], ViewReader] = {}
        self.cache: dict[str, dict] = {}  # per file: small arrays read once (poses, labels, ...)
        self._pid = pid

    def __getstate__(self):
        return {"dims": self.dims}  # handles never cross processes

    def __setstate__(self, state):
        self.dims = state["dims"]
        self._reset(None)

    def file(self, path: Path, expect: dict | None = None) -> h5py.File:
        """Open ``path`` once per process; ``expect`` = attributes it must have."""
        if self._pid != os.getpid():  # a fresh (worker) process: never share HDF5 handles
            self._reset(os.getpid())
        key = str(path)
        if key not in self._files:
            import hdf5plugin  # noqa: F401  (registers the blosc filter; heavy, only where files are read)

            try:
                f = h5py.File(path, "r")
            except FileNotFoundError:
                raise ShardError(f"{path}: missing; rerun the command that makes it "
                                 "(`swarmgen render --out DIR` / `swarmgen corrupt DIR`)") from None
            except OSError:
                raise ShardError(f"{path}: not a readable HDF5 file (truncated or foreign); delete it "
                                 "and rerun the command that makes it") from None
            version = f.attrs.get("format_version")
            version = version.item() if hasattr(version, "item") else version
            shard = "corruption" not in f.attrs  # a variant file holds its own attributes
            missing = [k for k in REQUIRED_ATTRS if k not in f.attrs] if shard else []
            if missing or not isinstance(version, int) or version > FORMAT_VERSION:
                f.close()
                raise ShardError(f"{path}: " + (f"not a complete swarmgen shard (missing attribute {missing[0]!r}); "
                                                "delete it and rerun the command that makes it" if missing else
                                                f"format_version {version!r} is not one this swarmgen reads (<= "
                                                f"{FORMAT_VERSION}); upgrade swarmgen, or delete it and rerun"))
            for k, v in (expect or {}).items():
                if k == "config":  # compare what decides the arrays: seed, scene, trajectory
                    try:
                        cfg = identity_dict(json.loads(f.attrs.get("config", "{}")))  # the manifest's form
                    except (ValueError, AttributeError, KeyError, TypeError):
                        cfg = {}
                    got = {n: cfg.get(n) for n in v}
                else:
                    got = f.attrs.get(k)
                    got = got.item() if hasattr(got, "item") else got
                if got != v:
                    f.close()
                    what = k if k == "config" else f"{k} = {got!r}, expected {v!r}"
                    raise ShardError(f"{path}: belongs to another dataset or shard ({what} differs); "
                                     "delete it and rerun the command that makes it")
            self._files[key] = f
            self._checked[key] = dict(self.dims(path))
            self.cache[key] = {}
        return self._files[key]

    def has(self, path: Path, name: str) -> bool:
        """Whether ``path`` holds dataset ``name`` (looked up once per process and file)."""
        f = self.file(path)
        held = self.cache[str(path)].setdefault("has", {})
        if name not in held:
            held[name] = isinstance(f.get(name), h5py.Dataset)
        return held[name]

    def dataset(self, path: Path, name: str, expect: dict | None = None) -> h5py.Dataset:
        """Dataset ``name`` of ``path``, checked against the spec (once per process)."""
        f = self.file(path, expect)
        dims = self._checked[str(path)]
        marker = "checked/" + name
        if marker not in dims:
            check_dataset_spec(path, name, f.get(name), dims, fix=REMAKE)
            dims[marker] = True
        return f[name]

    def array(self, path: Path, name: str, expect: dict | None = None) -> np.ndarray:
        """The whole (small) dataset ``name`` of ``path`` as an array, checked first."""
        dset = self.dataset(path, name, expect)
        try:
            return dset[()]
        except (OSError, ValueError) as e:
            raise ShardError(f"{path}: dataset {name!r}: unreadable ({e}); delete it and rerun the command "
                             "that makes it") from None

    def views(self, path: Path, name: str, expect: dict | None = None) -> ViewReader:
        """A :class:`ViewReader` of image dataset ``name`` of ``path``, checked first."""
        key = (str(path), name)
        if self._pid != os.getpid() or key not in self._readers:
            self._readers[key] = ViewReader(self.dataset(path, name, expect))
        return self._readers[key]
