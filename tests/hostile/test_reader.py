"""The readers refuse every hostile shard with one ShardError naming the file.

* The store's reader (``swarmgen.store.ShardReader`` / ``read_shard``, used by the
  exporters and tools): every dataset's dtype and shape against the format on open,
  before any data is read (dataset, expected and found in the message); a chunk that
  does not decode names its dataset; what is read passes the per-frame invariants (poses
  finite and rigid, class ids in the class table: global frame and drone).
* The loader's view reader (``swarmgen.data.reader.ViewReader``): a view whose stored
  dtype or shape is not the destination's is refused before anything is copied into
  the destination, naming file, dataset, expected and found.
"""

from __future__ import annotations

import multiprocessing

import h5py
import hdf5plugin  # noqa: F401  (blosc filter)
import numpy as np
import pytest

from swarmgen.data.reader import ViewReader  # imported before the forks: the children share it
from swarmgen.store import ShardError, ShardReader, read_shard
from tests.hostile.mutations import DRONE, FRAME, IMAGE, LOCAL, MUTATIONS, normalise

# a shard alone does not say which dataset it belongs to: that is the loader's and verify's
# check against the manifest (tests/hostile/test_loader.py, test_verify.py)
NEEDS_MANIFEST = ("seed_of_another_dataset",)
STORE = [m for m in MUTATIONS if (m.layer is not None or m.check == "spec") and m.name not in NEEDS_MANIFEST]


def assert_spec_message(msg: str, mutation) -> None:
    assert f"dataset '{mutation.dataset}'" in msg, msg
    expected, found = msg.split("expected ", 1)[1].split(", found ", 1)
    if mutation.expected is not None:
        assert normalise(expected).startswith(normalise(mutation.expected)), msg
        assert any(normalise(f) in normalise(found) for f in mutation.found), msg


@pytest.mark.parametrize("resign", [True, False], ids=["signed", "unsigned"])
@pytest.mark.parametrize("mutation", STORE, ids=str)
def test_store_reader_refuses_it(hostile, mutation, resign):
    _, path = hostile(mutation, resign=resign)
    with pytest.raises(ShardError) as e:
        read_shard(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    if mutation.check == "spec":
        assert_spec_message(msg, mutation)
        with pytest.raises(ShardError):  # on open, before any data is read
            ShardReader(path)
    elif mutation.layer == "chunk":
        assert f"'{mutation.dataset}'" in msg, msg
    elif mutation.layer == "sample":
        assert f"dataset '{mutation.dataset}': frame {FRAME}, drone {DRONE}" in msg, msg
    elif mutation.layer == "file":
        assert mutation.names in msg, msg


@pytest.mark.parametrize("mutation", [m for m in MUTATIONS if m.layer == "sample"], ids=str)
def test_store_reader_reads_the_other_frames(hostile, mutation):
    """A per-frame finding is the frame's: the shard's other frame reads."""
    _, path = hostile(mutation)
    read_shard(path, frames=[1 - LOCAL])


VIEWS = [m for m in MUTATIONS if m.image and m.layer in ("spec", "chunk")]


def _read_views(path: str, name: str, frame: int, conn) -> None:
    """In a forked child: read frame ``frame``'s views of ``name`` into a destination of
    the format's shape and dtype; send (error type, message, destination untouched)."""
    dtype, shape = IMAGE[name]
    out = np.full(shape[1:], 7, dtype)            # the loader's destination: one frame's N views, as specified
    try:
        with h5py.File(path, "r") as f:
            ViewReader(f[name]).read(frame, None, out)
        conn.send((None, "", bool((out == 7).all())))
    except Exception as e:
        conn.send((type(e).__name__, str(e), bool((out == 7).all())))


@pytest.mark.parametrize("mutation", VIEWS, ids=str)
def test_view_reader_refuses_it_before_copying(hostile, mutation):
    """Run in a forked process: a reader that trusts the stored sizes writes past its
    destination (a crash, reported as such, not the end of the test session)."""
    _, path = hostile(mutation)
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_read_views, args=(str(path), mutation.dataset, LOCAL, child))
    p.start()
    child.close()
    got = parent.recv() if parent.poll(60) else None
    p.join(10)
    assert p.exitcode == 0 and got is not None, f"the view reader crashed (exit {p.exitcode}): it wrote past its " \
                                                "destination or failed to decode"
    kind, msg, untouched = got
    assert kind == "ShardError", f"{kind}: {msg}"
    assert str(path) in msg and f"'{mutation.dataset}'" in msg and "\n" not in msg, msg
    if mutation.layer == "spec":
        assert "expected" in msg and "found" in msg, msg
        assert untouched, "the destination was written before the stored dtype / shape was checked"
