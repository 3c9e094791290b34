"""Fixtures of the tools tests: the small dataset of tests/tools/_data.py, another
dataset with a different seed, and private copies to damage."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.tools._data import LEVELS, TYPES, small_config


@pytest.fixture(scope="session")
def dataset(tmp_path_factory) -> Path:
    """The shared small dataset (read-only: copy it with ``fresh_copy`` to damage it)."""
    from swarmgen.pipeline.corrupt import corrupt_dataset
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("tools") / "ds"
    render_dataset(small_config(), out, progress=False)
    corrupt_dataset(out, list(TYPES), list(LEVELS), progress=False)
    return out


@pytest.fixture(scope="session")
def other_dataset(tmp_path_factory) -> Path:
    """Another dataset with the same layout and a different seed (its shards are foreign)."""
    from swarmgen.pipeline.render import render_dataset

    out = tmp_path_factory.mktemp("tools") / "other"
    render_dataset(small_config(seed=4), out, progress=False)
    return out


@pytest.fixture
def fresh_copy(dataset, tmp_path) -> Path:
    """A private copy of the small dataset that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(dataset, dst)
    return dst
