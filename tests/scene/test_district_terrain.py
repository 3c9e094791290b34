"""Terrain under the ``downtown`` and ``rural`` districts (docs/terrain.md, docs/districts.md).

With ``terrain.relief`` 0 both generators build the scenes they built before terrain
reached them, byte for byte (digests recorded from the code before the change).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from swarmgen.config import SceneConfig, rng_for
from swarmgen.config.scene import TerrainConfig
from swarmgen.scene import build_scene

#: sha256 of the default-size maps, moving traffic, scene seed 1 (scene_digest below),
#: recorded from the flat-only generators (commit 2f197d4) before terrain reached them
FLAT_DIGESTS = {"downtown": "660eb32ac347fe223c97ce7c20572740273add78f7c6635c310c4d68c2747844",
                "rural": "555d0efe660222f5e38cbc24695783304ad6ebd04ce3aa7a0a42d9a4b7feef3b"}


def scene_digest(s) -> str:
    """sha256 over every part (name, ids, vertices, faces, uv, fine ids, texture key),
    the textures with their baked shadows, the bounds and the vehicle states at 0 and 9.7 s."""
    h = hashlib.sha256()
    for p in s.parts:
        h.update(p.name.encode())
        h.update(np.int64([p.class_id, p.instance_id]).tobytes())
        for a in (p.vertices, p.faces, p.uv, p.fine):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(p.texture.encode())
    for k in sorted(s.textures):
        h.update(s.textures[k].tobytes())
        h.update(s.shadowed_textures.get(k, np.zeros(0)).tobytes())
    h.update(s.bounds.tobytes())
    if s.traffic is not None:
        st = s.traffic.states([0.0, 9.7])
        for k in sorted(st):
            h.update(st[k].tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("generator", ["downtown", "rural"])
@pytest.mark.parametrize("terrain", [TerrainConfig(), TerrainConfig(relief=0.0, scale=55.0, cell=2.0)],
                         ids=["default", "relief0-other-keys"])
def test_flat_districts_unchanged(generator, terrain):
    s = build_scene(SceneConfig(generator=generator, traffic="moving", terrain=terrain), rng_for(1, "scene"))
    assert scene_digest(s) == FLAT_DIGESTS[generator]
