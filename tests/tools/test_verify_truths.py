"""verify checks the optional truths (``--modalities all``): each kind of damage to a
copy of a small dataset is reported as one line naming it; the intact dataset verifies
clean, and a dataset rendered with truths whose shard lacks one is reported."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from swarmgen.config import RenderConfig
from swarmgen.tools.verify import verify_dataset
from tests.tools._data import small_config
from tests.tools.test_verify_vehicles import edit

FRAMES, FPS, DRONES = 4, 2, 3


@pytest.fixture(scope="module")
def truths_dataset(tmp_path_factory):
    from swarmgen.pipeline.render import render_dataset

    cfg = small_config()
    cfg = dataclasses.replace(cfg, trajectory=dataclasses.replace(cfg.trajectory, drones=DRONES, frames=FRAMES,
                                                                  duration=FRAMES * 0.1),
                              render=RenderConfig(frames_per_shard=FPS, modalities=("all",)))
    out = tmp_path_factory.mktemp("truths") / "all"
    render_dataset(cfg, out, progress=False)
    return out


@pytest.fixture
def copy(truths_dataset, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(truths_dataset, dst)
    return dst


def test_intact_dataset_is_clean(truths_dataset):
    r = verify_dataset(truths_dataset)
    assert r.ok, r.text()


def _set(name, fn):
    def apply(f):
        a = f[name][()]
        fn(a)
        f[name][...] = a
    return apply


def _normal(a):
    a[0, 0, 20, 20] = (0.5, 0.5, 0.0)


def _bit(a):
    a[1, 0, 20, 20] |= 1 << DRONES  # a drone the swarm does not have


def _own(a):
    a[0, 2, 20, 20] |= 1 << 2


@pytest.mark.parametrize("name,fn,message", [
    ("normals", _normal, "normal not of unit length"),
    ("covisibility", _bit, "co-visibility bit of a drone beyond the swarm"),
    ("covisibility", _own, "co-visibility bit of the pixel's own drone"),
    ("overlap", lambda a: a.__setitem__((0, 0, 1), 1.5), "overlap outside [0, 1]"),
    ("overlap", lambda a: a.__setitem__((1, 2, 2), 0.5), "overlap diagonal not 1"),
    ("flow_forward", lambda a: a.__setitem__((0, 1, 5, 5, 0), np.nan), "flow_forward not finite"),
    ("flow_valid", lambda a: a.__setitem__((0, 1, 5, 5, 1), 9), "flow flags beyond 7"),
    # the detection labels: a fine id whose coarse class is not the pixel's class, a fraction above 1
    ("segmentation_fine", lambda a: a.__setitem__((0, 0, 20, 20), 0 if a[0, 0, 20, 20] else 2),
     "fine class's coarse class differs from segmentation"),
    ("visible_fraction", lambda a: a.__setitem__((1, 0, 0), 1.5), "visible_fraction outside [0, 1]"),
])
def test_damage_is_reported(copy, name, fn, message):
    path = edit(copy, [1], _set(name, fn))
    r = verify_dataset(copy)
    lines = [p for p in r.problems if message in p]
    assert not r.ok and len(lines) == 1 and str(path) in lines[0], r.text()


def test_missing_truth_is_reported(copy):
    path = edit(copy, [0], lambda f: f.__delitem__("normals"))
    r = verify_dataset(copy)
    assert any(p.startswith(f"{path}: dataset 'normals': expected float16 ") and "the dataset is missing" in p
               and p.endswith("[check: spec]") for p in r.problems), r.text()
