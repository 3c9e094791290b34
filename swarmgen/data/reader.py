"""Whole views of one shard array, decoded straight into the caller's buffer.

h5py reads a blosc-compressed chunk by running HDF5's filter pipeline into a chunk
buffer and then scattering it into a new NumPy array, which the loader would copy a
third time into its batch.  Shards store one view per chunk (``(1, 1, H, W[, C])``, see
docs/format.md), so a view *is* a chunk: :class:`ViewReader` fetches the compressed
bytes with ``read_direct_chunk`` and lets c-blosc (python-blosc, the library HDF5's
blosc filter wraps) decompress them into the destination slot.  HDF5 has no API that
decodes a filtered chunk into caller memory, hence this small module.  Any other
layout or filter (``--compression none|lzf|gzip``, frame-sized chunks, a chunk the
filter skipped) takes h5py's ``read_direct`` into the same buffer, so the result is
the same bytes either way (tests compare the two paths).
"""

from __future__ import annotations

import h5py
import numpy as np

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
        self.view_shape = tuple(dset.shape[2:])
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
        if not self.direct:
            if drones is None:
                self.dset.read_direct(out, np.s_[frame])
            else:
                for i, n in enumerate(drones):
                    self.dset.read_direct(out, np.s_[frame, int(n)], np.s_[i])
            return
        order = range(self.dset.shape[1]) if drones is None else drones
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
                raise OSError(f"chunk ({frame}, {n}) of {self.dset.name} is damaged "
                              f"(header says {nbytes} bytes, view has {self.view_bytes})")
            try:
                blosc.decompress_ptr(raw, dest.ctypes.data)
            except Exception as e:  # python-blosc raises its own error type (an Exception)
                raise OSError(f"chunk ({frame}, {n}) of {self.dset.name} is damaged ({e})") from None
