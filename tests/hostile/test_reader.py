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

import h5py
import hdf5plugin  # noqa: F401  (blosc filter)
import numpy as np
import pytest

from swarmgen.data.reader import ViewReader  # imported before the forks: the children share it
from swarmgen.store import ShardError, ShardReader, read_shard
from tests.hostile.isolate import in_child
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


def read_views(path: str, name: str, frame: int) -> None:
    """Read frame ``frame``'s views of ``name`` into a destination of the format's shape
    and dtype, as the loader does; raise ``AssertionError`` if the destination was
    written and the read still raised (a copy made before the check)."""
    dtype, shape = IMAGE[name]
    out = np.full(shape[1:], 7, dtype)            # the loader's destination: one frame's N views, as specified
    with h5py.File(path, "r") as f:
        try:
            ViewReader(f[name]).read(frame, None, out)
        except ShardError as e:
            if "expected" in str(e) and not (out == 7).all():
                raise AssertionError(f"the destination was written before the check: {e}") from None
            raise


@pytest.mark.parametrize("mutation", VIEWS, ids=str)
def test_view_reader_refuses_it_before_copying(hostile, mutation):
    _, path = hostile(mutation)
    kind, msg = in_child(read_views, str(path), mutation.dataset, LOCAL)
    assert kind == "ShardError", f"{kind}: {msg}"
    assert str(path) in msg and f"'{mutation.dataset}'" in msg and "\n" not in msg, msg
    if mutation.layer == "spec":
        assert "expected" in msg and "found" in msg, msg
