"""Disk space: what a directory can still take, what a job will need, and the error a
full disk raises.

* :func:`free_bytes` -- the bytes an unprivileged writer can still put under a path
  (``statvfs``: ``f_bavail * f_frsize``; the nearest existing ancestor of a path not
  made yet).
* :func:`stored_bytes` -- the estimated size on disk of arrays of a given raw size under
  a shard compression: raw bytes times :data:`STORED_FRACTION`.
* :class:`DiskFullError` -- raised by the atomic writers (:mod:`.atomic`) when a write
  fails for want of space (``ENOSPC``, or ``EDQUOT``: a quota); the temporary file is
  gone by then.  Jobs re-raise it naming their output directory, the space they still
  need and how to resume; the CLI prints it as one line with exit status 1 (the job
  failed; its input was fine).
* :class:`InsufficientSpaceError` -- a job refused before writing anything because its
  estimated size exceeds the free space (bad input for this disk: exit status 2).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from swarmgen.config.base import SwarmgenError

FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})

# Stored size of a shard over the raw bytes of its arrays, per compression (measured
# on the default scene at 224 x 224 and on a 96 x 64 shard with every truth modality,
# blosc / gzip / lzf / none: 0.57-0.58 / 0.54-0.57 / 0.61-0.67 / 1.01-1.02 of the raw
# bytes, whole files), rounded up: textured scenes compress alike, a bare one better.
STORED_FRACTION = {"none": 1.05, "lzf": 0.70, "gzip": 0.60, "blosc": 0.62}


def mb(n: float) -> str:
    """``n`` bytes as megabytes for messages ("12.3 MB")."""
    return f"{n / 1e6:.1f} MB"


def free_bytes(path: str | os.PathLike) -> int:
    """Bytes a writer without privileges can still store under ``path`` (an existing
    ancestor is asked when ``path`` does not exist yet)."""
    p = Path(path).absolute()
    while not p.exists() and p.parent != p:
        p = p.parent
    st = os.statvfs(p)
    return st.f_bavail * st.f_frsize


def stored_bytes(raw: float, compression: str) -> float:
    """Estimated bytes on disk of arrays totalling ``raw`` bytes, HDF5-compressed with
    ``compression`` (a shard compression name; see :data:`STORED_FRACTION`)."""
    return raw * STORED_FRACTION.get(compression, 1.05)


def is_disk_full(exc: BaseException | None) -> bool:
    """Whether ``exc`` (or an exception it was raised from or during) is a write that
    found no space: ``OSError`` with ``ENOSPC``/``EDQUOT``, or HDF5's report of one."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, DiskFullError):
            return True
        if isinstance(exc, OSError) and exc.errno in FULL_ERRNOS:
            return True
        if "No space left on device" in str(exc) or "errno = 28," in str(exc):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


class DiskFullError(SwarmgenError):
    """A write found no space left in ``directory`` (see module doc).

    ``needed``: the bytes the job still needs there, when known; ``resume``: what to
    do (default: free space and rerun the same command).  The message is one line."""

    exit_code = 1

    def __init__(self, directory: str | os.PathLike, needed: float | None = None,
                 resume: str = "free space and rerun the same command to resume"):
        self.directory, self.needed, self.resume = str(directory), needed, resume
        try:
            self.free = free_bytes(directory)
        except OSError:
            self.free = None
        super().__init__(self.directory, needed, resume)

    def __reduce__(self):  # rebuilt from its arguments (raised in worker processes)
        return (type(self), (self.directory, self.needed, self.resume))

    def __str__(self) -> str:
        free = "" if self.free is None else f"{mb(self.free)} free"
        need = "" if self.needed is None else f"~{mb(self.needed)} still needed"
        amounts = ", ".join(s for s in (free, need) if s)
        return f"{self.directory}: no space left on device{f' ({amounts})' if amounts else ''}; {self.resume}"


class InsufficientSpaceError(SwarmgenError):
    """A job refused before writing: its estimated size exceeds the free space."""


def disk_full(e: BaseException, directory, needed: float | None, command: str, kept: str) -> DiskFullError:
    """The one-line error of a job (``command``, e.g. ``swarmgen render``) whose writes
    found the disk full (``e``; its directory when it says one, else ``directory``):
    how much it still needs and how to resume, keeping ``kept`` (e.g. "finished shards")."""
    where = e.directory if isinstance(e, DiskFullError) else directory
    return DiskFullError(where, needed, f"free space there and rerun the same `{command}` command to resume "
                                        f"({kept} are kept)")
