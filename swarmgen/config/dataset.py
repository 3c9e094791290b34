"""The full config of a rendered dataset, and the seeding rule."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from .base import require
from .render import RenderConfig
from .scene import SceneConfig
from .trajectory import TrajectoryConfig


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that determines a dataset's arrays: seed, scene, flight, rendering.

    Saved (as canonical JSON) in the manifest and in every shard; a rerun into the
    same directory must have an equal config.
    """

    seed: int = 0
    scene: SceneConfig = field(default_factory=SceneConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self):
        require(0 <= self.seed < 2**63, f"seed: must be a non-negative integer below 2**63, got {self.seed}")

    @property
    def scene_seed(self) -> int:
        """The scene's own seed if the scene spec fixes one, else the dataset seed."""
        return self.seed if self.scene.seed is None else self.scene.seed

    @property
    def n_shards(self) -> int:
        return -(-self.trajectory.frames // self.render.frames_per_shard)


def identity_dict(config: dict) -> dict:
    """The part of a dataset config (plain dict, as saved) that decides its arrays: what
    a rerun must match and what the config hash covers.

    The GL platform is left out (EGL and OSMesa give bit-identical output, so a dataset
    may be resumed on another machine with the other platform), and so are the default
    modalities and label settings, so a default dataset keeps the identity (and config
    hash) it had before optional truths existed.  Returns a new dict.
    """
    import json

    from .base import to_dict
    from .labels import LabelConfig
    from .render import BASE_MODALITIES

    d = json.loads(json.dumps(config))
    render = d.get("render", {})
    render.pop("gl", None)
    if tuple(render.get("modalities", BASE_MODALITIES)) == BASE_MODALITIES:
        render.pop("modalities", None)
    if render.get("labels", to_dict(LabelConfig())) == to_dict(LabelConfig()):
        render.pop("labels", None)
    return d


def rng_for(seed: int, stream: str) -> np.random.Generator:
    """The generator of one named random stream (``"scene"``, ``"flight"``, ...).

    Streams are independent children of ``seed`` (numpy SeedSequence spawn keys), so
    adding a new stream never changes the numbers another stream draws.
    """
    key = zlib.crc32(stream.encode())
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))
