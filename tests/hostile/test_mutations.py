"""The mutation library does what it says: the valid dataset is valid for every layer,
each mutation changes the shard's bytes, and re-signing makes the checksums agree
again (so that only the content checks can see it)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from swarmgen.store import load_manifest, read_shard, sha256_file
from swarmgen.tools.verify import verify_dataset
from tests.hostile.mutations import BY_NAME, FPS, ISSUE_EIGHT, MUTATIONS, SHARD, shard_path


def test_the_valid_dataset_is_valid(valid_dataset):
    assert verify_dataset(valid_dataset).ok, verify_dataset(valid_dataset).text()
    for i in range(2):
        data = read_shard(shard_path(valid_dataset, i))
        assert data.n_frames == FPS and data.vehicles is not None  # a vehicle table to mutate


def test_the_issue_mutations_are_in_the_library():
    assert set(ISSUE_EIGHT) <= set(BY_NAME) and len(MUTATIONS) >= 2 * len(ISSUE_EIGHT)


@pytest.mark.parametrize("mutation", MUTATIONS, ids=str)
def test_mutation_changes_the_shard_and_resigning_records_it(hostile, valid_dataset, mutation):
    before = sha256_file(shard_path(valid_dataset))
    root, path = hostile(mutation, resign=False)
    assert sha256_file(path) != before
    assert load_manifest(root).shards[SHARD]["sha256"] == before  # unsigned: the manifest still says the old
    root, path = hostile(mutation, resign=True)
    rec = load_manifest(root).shards[SHARD]
    assert rec["sha256"] == sha256_file(path) and rec["bytes"] == path.stat().st_size


@pytest.mark.parametrize("name", ["depth_chunk_corrupt", "segmentation_chunk_corrupt"])
def test_a_corrupt_chunk_does_not_decode(hostile, name):
    """The flipped bits are inside the compressed stream: HDF5 fails to decode the view,
    the other views still decode (the mutation is local)."""
    _, path = hostile(BY_NAME[name])
    dataset = name.split("_")[0]
    with h5py.File(path) as f:
        with pytest.raises(OSError):
            f[dataset][1, 0]
        assert np.asarray(f[dataset][0]).shape[0] == 4
