"""The loader (``SwarmDataset`` one frame at a time and in batches, ``SwarmLoader``)
refuses every hostile shard it reads with one ``ShardError``: the file's path, and

* a file that is not a shard of this dataset: what is wrong (the attribute);
* a dataset against the format: its name, expected and found (dtype and shape);
* a compressed chunk that does not decode: the dataset's name;
* a per-sample invariant (poses finite and rigid, class ids in the class table): the
  global frame (``frame 3``, not the shard-local 1) and the drone.

The loader reads the files as they are (no checksums): signed or not, the same error.
Each load runs in a forked child (tests/hostile/isolate.py): a loader that writes past
its buffers fails the test instead of ending the session.
"""

from __future__ import annotations

import pytest

from swarmgen.data import SwarmDataset, SwarmLoader
from swarmgen.data import transforms as T
from tests.hostile.isolate import in_child
from tests.hostile.mutations import BY_NAME, DRONE, FRAME, ISSUE_EIGHT, MUTATIONS, F, normalise

MODALITIES = ("rgb", "depth", "segmentation", "instance")
LOADED = [m for m in MUTATIONS if m.layer is not None]


def dataset(root) -> SwarmDataset:
    return SwarmDataset(root, frames=list(range(F)), modalities=MODALITIES, transform=T.Compose([]))


def one_by_one(root) -> None:
    ds = dataset(root)
    for i in range(len(ds)):
        ds[i]


def batches(root, workers: int = 0) -> None:
    for _ in SwarmLoader(dataset(root), batch_size=2, num_workers=workers):
        pass


def refused(read, root, *args) -> str:
    """The message of the ShardError that ``read(root, *args)`` raises (in a child)."""
    kind, msg = in_child(read, root, *args)
    assert kind == "ShardError", f"{kind}: {msg}" if kind else "the loader served it"
    assert "\n" not in msg, msg
    return msg


def assert_names_it(msg: str, path, mutation) -> None:
    assert str(path) in msg, msg
    if mutation.layer == "file":
        assert mutation.names in msg, msg
    elif mutation.layer == "chunk":
        assert mutation.dataset in msg, msg
    elif mutation.layer == "spec":
        assert mutation.dataset in msg and "expected" in msg and "found" in msg, msg
        expected, found = msg.split("expected ", 1)[1].split("found ", 1)
        assert normalise(mutation.expected) in normalise(expected), msg
        assert any(normalise(f) in normalise(found) for f in mutation.found), msg
    elif mutation.layer == "sample":
        assert f"frame {FRAME}" in msg and f"drone {DRONE}" in msg, msg


@pytest.mark.parametrize("read", [one_by_one, batches], ids=["items", "batches"])
@pytest.mark.parametrize("mutation", LOADED, ids=str)
def test_loader_refuses_it(hostile, mutation, read):
    root, path = hostile(mutation, resign=True)
    assert_names_it(refused(read, root), path, mutation)


@pytest.mark.parametrize("mutation", [BY_NAME[n] for n in ISSUE_EIGHT], ids=str)
def test_loader_refuses_it_unsigned(hostile, mutation):
    root, path = hostile(mutation, resign=False)
    assert_names_it(refused(batches, root), path, mutation)


@pytest.mark.parametrize("name", ["depth_float64", "pose_nan"])
def test_loader_refuses_it_in_a_worker(hostile, name):
    """Through a worker process the error is still a ShardError naming the file."""
    root, path = hostile(BY_NAME[name])
    assert str(path) in refused(batches, root, 1)


def test_the_valid_dataset_loads(valid_dataset):
    assert in_child(one_by_one, valid_dataset) == (None, "")
    assert in_child(batches, valid_dataset) == (None, "")
