"""The full config of a rendered dataset, and the seeding rule."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from .base import require, to_dict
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


# config keys added after datasets were first made: left out of a dataset's identity
# while they hold their default, so a dataset that does not use them keeps the identity
# (config hash, resumability) it had before they existed
ADDED_KEYS = (
    "render.modalities", "render.labels",                          # optional truths and labels
    "scene.terrain", "scene.downtown", "scene.rural",              # terrain, districts
    "scene.neighborhood.roof_styles", "scene.neighborhood.garage_probability",
    "scene.neighborhood.porch_probability", "scene.neighborhood.varied_materials",
    "trajectory.dynamics", "trajectory.quadrotor", "trajectory.path.altitude_reference",
    "scene.neighborhood.streets", "trajectory.swarm",              # street networks, swarm modes
    *(f"trajectory.quadrotor.wind.{k}" for k in                     # gusts and shear of the wind
      ("gusts", "gust_amplitude", "gust_length", "shear", "shear_height", "shear_exponent", "roughness")),
)

#: render options that change how a view is computed, never what it holds (their
#: arrays are bit-identical either way, tested): left out of a dataset's identity
NON_IDENTITY_RENDER_KEYS = ("gl", "culling")


def identity_dict(config: dict) -> dict:
    """The part of a dataset config (plain dict, as saved) that decides its arrays: what
    a rerun must match and what the config hash covers.

    The GL platform and the other :data:`NON_IDENTITY_RENDER_KEYS` are left out (EGL and
    OSMesa give bit-identical output, so a dataset may be resumed on another machine with
    the other platform; culling draws less, never differently), and so is every key of
    :data:`ADDED_KEYS` that holds its default, so a default dataset keeps the identity
    (and config hash) it had before those options existed.  Returns a new dict.
    """
    import json

    d = json.loads(json.dumps(config))
    for key in NON_IDENTITY_RENDER_KEYS:
        d.get("render", {}).pop(key, None)
    defaults = to_dict(DatasetConfig())
    for path in ADDED_KEYS:
        *parents, key = path.split(".")
        node, default = d, defaults
        for k in parents:
            node, default = node.get(k, {}), default[k]
        if key in node and node[key] == default[key]:
            del node[key]
    return d


def rng_for(seed: int, stream: str) -> np.random.Generator:
    """The generator of one named random stream (``"scene"``, ``"flight"``, ...).

    Streams are independent children of ``seed`` (numpy SeedSequence spawn keys), so
    adding a new stream never changes the numbers another stream draws.
    """
    key = zlib.crc32(stream.encode())
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(key,))))
