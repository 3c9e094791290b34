"""The paper's default dataset keeps its identity: its config hash is the one it had
before the optional truths, labels, districts, terrain and physical flight existed, so
such datasets still resume (a JSON hash of the config: code the project owns, the same
on every machine)."""

from __future__ import annotations

import dataclasses

from swarmgen.config import DatasetConfig, RenderConfig
from swarmgen.pipeline.render import identity
from swarmgen.store import config_hash

DEFAULT_IDENTITY = "44fbd8c07e43a13fdd14f987aa4ec74ed78b38901eeea2a720d7d2496fc692be"


def test_default_dataset_identity_is_kept():
    assert config_hash(identity(DatasetConfig())) == DEFAULT_IDENTITY
    # a non-default value of an added key is part of the identity
    cfg = dataclasses.replace(DatasetConfig(), render=RenderConfig(modalities=("normals",)))
    assert config_hash(identity(cfg)) != DEFAULT_IDENTITY
