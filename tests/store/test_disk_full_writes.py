"""The store's writers on a full disk: DiskFullError, no temporary file, HDF5 closed.

HDF5 files are written through ``atomic.hdf5_file``, whose file object absorbs the
first failed write, so HDF5 never meets a write error: no handle is left open for
h5py's deallocators to flush into the full disk at exit (which used to end in a
segmentation fault).  Tested on a small tmpfs (root only; skipped elsewhere with the
reason).
"""

from __future__ import annotations

import errno
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from swarmgen.config import SwarmgenError
from swarmgen.store import read_shard, write_shard, write_text_atomic
from swarmgen.store.space import DiskFullError, free_bytes, is_disk_full

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_shard import make_data  # noqa: E402  (tests/store is on sys.path)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def tiny_fs(tmp_path):
    """A 1 MB tmpfs (unmounted after)."""
    if os.geteuid() != 0:
        pytest.skip("needs root: the full-disk tests mount a small tmpfs (mount -t tmpfs)")
    p = tmp_path / "fs"
    p.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(p)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    yield p
    subprocess.run(["umount", "-l", str(p)], capture_output=True)


def big_data(seed=0):
    """A shard of ~2 MB of arrays (more than the 1 MB disk holds), stored uncompressed."""
    return make_data(F=4, N=4, H=96, W=128, seed=seed)


def test_a_shard_too_big_for_the_disk_raises_disk_full_and_leaves_nothing(tiny_fs):
    data = big_data()
    # (files other tests of this process hold open, e.g. a dataset's cached handles, are not ours)
    open_before = {i.name for i in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE)}
    with pytest.raises(DiskFullError) as e:
        write_shard(tiny_fs / "shard-00000.h5", data, "none")
    assert e.value.directory == str(tiny_fs) and e.value.exit_code == 1
    assert "\n" not in str(e.value) and str(e.value).startswith(f"{tiny_fs}: no space left on device")
    assert list(tiny_fs.iterdir()) == []  # no temporary file, no partial shard
    open_after = {i.name for i in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE)}
    assert open_after <= open_before  # no HDF5 file of ours left open for a deallocator to flush
    small = make_data()
    write_shard(tiny_fs / "small.h5", small, "none")  # the process writes on once there is room
    assert read_shard(tiny_fs / "small.h5").rgb.tobytes() == small.rgb.tobytes()


def test_a_text_file_on_a_full_disk_raises_disk_full_and_leaves_nothing(tiny_fs):
    with pytest.raises(DiskFullError):
        write_text_atomic(tiny_fs / "manifest.json", "x" * (2 << 20))
    assert list(tiny_fs.iterdir()) == []


def test_the_process_exits_normally_after_a_full_disk(tiny_fs):
    """The failure this guards against: errors from h5py's deallocators, then a segfault."""
    code = ("import sys; sys.path.insert(0, 'tests/store'); from test_shard import make_data; "
            "from swarmgen.store import write_shard; from swarmgen.store.space import DiskFullError\n"
            "try:\n    write_shard(sys.argv[1], make_data(F=4, N=4, H=96, W=128), 'none')\n"
            "except DiskFullError as e:\n    print('disk full:', e)\n")
    r = subprocess.run([sys.executable, "-c", code, str(tiny_fs / "shard-00000.h5")], capture_output=True, text=True,
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("disk full: ") and r.stderr == ""
    assert list(tiny_fs.iterdir()) == []


def test_disk_full_error_is_one_line_pickles_and_is_a_swarmgen_error(tmp_path):
    e = DiskFullError(tmp_path, 12.5e6, "free space and rerun")
    assert isinstance(e, SwarmgenError) and e.exit_code == 1
    back = pickle.loads(pickle.dumps(e))  # raised in worker processes
    assert type(back) is DiskFullError and (back.directory, back.needed, back.resume) == (str(tmp_path), 12.5e6,
                                                                                       "free space and rerun")
    assert "~12.5 MB still needed" in str(back) and "\n" not in str(back)


def test_free_bytes_is_what_the_filesystem_reports(tmp_path):
    want = shutil.disk_usage(tmp_path).free
    assert abs(free_bytes(tmp_path) - want) <= 64 << 20  # other writers may be busy between the two calls
    assert abs(free_bytes(tmp_path / "not" / "made" / "yet") - want) <= 64 << 20  # the nearest existing ancestor


def test_is_disk_full_follows_the_chain():
    full = OSError(errno.ENOSPC, "No space left on device")
    try:
        try:
            raise full
        except OSError:
            raise RuntimeError("Can't decrement id ref count") from None
    except RuntimeError as chained:
        assert is_disk_full(chained)
    assert is_disk_full(OSError(errno.EDQUOT, "Disk quota exceeded"))
    assert not is_disk_full(OSError(errno.EACCES, "Permission denied"))
    assert not is_disk_full(ValueError("bad"))
    assert not is_disk_full(None)
