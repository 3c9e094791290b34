"""Crash-safe file writing and per-directory locking.

* :func:`atomic_write` -- a file appears under its final name only when complete: the
  body writes a temporary sibling ``.{name}.tmp-{pid}-{random}.{host}``, which is fsynced and
  ``os.replace``-d onto the final name on clean exit and removed on exception.  A process
  killed mid-write leaves only the temporary file, which :func:`clean_stale_temps`
  removes later.
* :func:`hdf5_file` -- an HDF5 file opened for writing over a file object that stops
  at the first failed write (a full disk) instead of passing the failure to HDF5: HDF5
  then never meets a write error, so its handles close in order and nothing is left
  for h5py's deallocators to flush at exit; closing reports the failure as
  :class:`~.space.DiskFullError`, and :func:`atomic_write` deletes the temporary file.
  A write that finds the disk full anywhere in :func:`atomic_write` raises
  :class:`~.space.DiskFullError` naming the directory, with no temporary file left.
* :class:`DirLock` -- an exclusive advisory lock (``fcntl.flock`` on ``DIR/.swarmgen.lock``)
  so two renders into one dataset directory serialise their manifest updates.  The
  kernel drops the lock when the holder dies, so a crash never leaves it stuck.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import secrets
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from swarmgen.config.base import SwarmgenError

from .space import DiskFullError, is_disk_full

LOCK_NAME = ".swarmgen.lock"
_TEMP_RE = re.compile(r"^\.(?P<final>.+)\.tmp-(?P<pid>\d+)-(?P<rand>[0-9a-f]+)(\.(?P<host>[0-9a-f]{8}))?$")


def _host_tag() -> str:
    """8 hex digits naming this machine: a pid means nothing on another host, so temp
    files on shared storage are judged stale only by the host that wrote them."""
    import socket
    import zlib

    return f"{zlib.crc32(socket.gethostname().encode()):08x}"


class DatasetLockedError(SwarmgenError):
    """Another process holds the directory lock (non-blocking or timed-out attempt)."""


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_path_for(final_path: str | os.PathLike) -> Path:
    """A fresh temporary sibling of ``final_path``: ``.{name}.tmp-{pid}-{8 hex}.{host tag}``."""
    final = Path(final_path)
    return final.with_name(f".{final.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}.{_host_tag()}")


@contextmanager
def atomic_write(final_path: str | os.PathLike, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; publish it as ``final_path`` on clean exit.

    The body must create the file at the yielded path and close it.  On clean exit the
    file and its directory are fsynced around ``os.replace`` (atomic on POSIX: readers see
    the old file or the complete new one, never a partial one).  On any exception
    (including KeyboardInterrupt) the temporary file is removed and the error re-raised;
    one caused by a full disk (``ENOSPC``, ``EDQUOT``) as :class:`~.space.DiskFullError`
    naming the directory.  ``fsync=False`` skips the two fsyncs, for writers of many small files that flush
    once at the end (the rename is still atomic).
    """
    final = Path(final_path)
    tmp = temp_path_for(final)
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, final)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if is_disk_full(e) and not isinstance(e, DiskFullError):
            raise DiskFullError(final.parent) from e
        raise
    if fsync:
        _fsync_dir(final.parent)


class _StopWhenFull:
    """A raw binary file for h5py's file-object driver whose first failed write
    (``OSError``) is kept in :attr:`error` instead of raised; later writes and
    truncations are dropped.  What has been written is garbage then: the caller deletes
    the file.  Short writes are completed (HDF5's driver does not check the count)."""

    def __init__(self, path: Path):
        self._f = open(path, "w+b", buffering=0)
        self.error: OSError | None = None

    def write(self, b) -> int:
        view = memoryview(b).cast("B")
        if self.error is None:
            done = 0
            try:
                while done < len(view):
                    done += self._f.write(view[done:])
            except OSError as e:
                self.error = e
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._f.truncate(size)
            except OSError as e:
                self.error = e
        return self._f.tell() if size is None else size

    def readinto(self, b) -> int:
        return self._f.readinto(b)

    def read(self, n: int = -1) -> bytes:
        return self._f.read(n)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


@contextmanager
def hdf5_file(path: str | os.PathLike, **kwargs) -> Iterator:
    """``h5py.File`` created at ``path`` (a temporary of :func:`atomic_write`), written
    through a file object that absorbs the first failed write (see module doc); closed
    on exit, after which a failed write raises :class:`~.space.DiskFullError` (or the
    write's own ``OSError`` when the disk was not full).  ``kwargs`` go to ``h5py.File``."""
    import h5py

    path = Path(path)
    raw = _StopWhenFull(path)
    try:
        with h5py.File(raw, "w", **kwargs) as f:
            yield f
    except Exception:  # the body's error, unless a write had found the disk full first
        if raw.error is not None and is_disk_full(raw.error):
            raise DiskFullError(path.parent) from raw.error
        raise
    finally:
        raw.close()
    if raw.error is not None:
        if is_disk_full(raw.error):
            raise DiskFullError(path.parent) from raw.error
        raise raw.error


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def clean_stale_temps(directory: str | os.PathLike) -> list[Path]:
    """Remove temp files left in ``directory`` by dead processes; return what was removed.

    Only names matching :func:`atomic_write`'s pattern, written on this host (or with no
    host tag), whose pid is no longer running are touched; temps of live writers and of
    other hosts sharing the directory are left alone.
    """
    removed = []
    directory = Path(directory)
    if not directory.is_dir():
        return removed
    here = _host_tag()
    for p in directory.iterdir():
        m = _TEMP_RE.match(p.name)
        if m and m["host"] in (None, here) and not _pid_alive(int(m["pid"])):
            try:
                p.unlink()
                removed.append(p)
            except FileNotFoundError:  # another cleaner got there first
                pass
    return removed


class DirLock:
    """Exclusive advisory lock on a directory (``flock`` on ``DIR/.swarmgen.lock``).

    ``with DirLock(dir): ...`` blocks until the lock is free.  With ``blocking=False`` a
    held lock raises :class:`DatasetLockedError` at once; with ``timeout`` (seconds) it
    polls and raises after that long.  Separate ``DirLock`` objects exclude each other
    even within one process.  Not reentrant.  The holder's pid is written into the lock
    file for error messages.
    """

    def __init__(self, directory: str | os.PathLike, blocking: bool = True, timeout: float | None = None):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.blocking = blocking
        self.timeout = timeout
        self._fd: int | None = None

    @property
    def locked(self) -> bool:
        """Whether this object currently holds the lock."""
        return self._fd is not None

    def _busy(self, fd: int) -> DatasetLockedError:
        try:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
        except OSError:
            holder = ""
        who = f" (pid {holder})" if holder.isdigit() else ""
        return DatasetLockedError(
            f"{self.directory} is locked by another swarmgen process{who}; "
            "wait for it to finish or choose another --out"
        )

    def acquire(self) -> "DirLock":
        if self._fd is not None:
            raise RuntimeError(f"{self.path}: DirLock is not reentrant")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if self.blocking and self.timeout is None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            else:
                deadline = time.monotonic() + (self.timeout or 0.0)
                while True:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        break
                    except OSError as e:
                        if e.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                            raise
                        if not self.blocking or time.monotonic() >= deadline:
                            raise self._busy(fd) from None
                        time.sleep(0.02)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self) -> "DirLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
