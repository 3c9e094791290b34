"""verify's check registry, and the checks no other test reaches: each damage to a
copy of the tools dataset (re-signed: only the content checks can see it) is one
finding of exactly its check."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from swarmgen.store import load_manifest, record_variant
from swarmgen.tools.verify import FRAME_CHECKS, SHARD_CHECKS, VARIANT_CHECKS, Problem, verify_dataset
from tests.tools.test_verify_inspect import resign_edit


def test_the_registry():
    """Unique names; every check says what it checks; a check only needs earlier ones."""
    names = [c.name for c in SHARD_CHECKS] + [c.name for c in FRAME_CHECKS] + [c.name for c in VARIANT_CHECKS]
    assert len(names) == len(set(names))
    assert all(c.doc for c in SHARD_CHECKS + VARIANT_CHECKS)
    assert all(c.fn.__doc__ for c in FRAME_CHECKS)
    for i, c in enumerate(SHARD_CHECKS):
        assert set(c.needs) <= {d.name for d in SHARD_CHECKS[:i]}, c.name
    assert str(Problem("/x/shard-00000.h5", "spec", "dataset 'depth': ...", "fix it")) == \
        "/x/shard-00000.h5: dataset 'depth': ...; fix it [check: spec]"


def only_check(root, check, needle):
    r = verify_dataset(root)
    assert [p.check for p in r.findings] == [check], r.text()
    assert needle in r.problems[0], r.problems
    return r.findings[0]


def test_depth_instance(fresh_copy):
    def put(f):
        d = f["depth"][1]
        inst = f["instance"][1]
        k = tuple(np.argwhere(inst > 0)[0])
        d[k] = 0.0  # nothing hit, but an instance there
        f["depth"][1] = d
    resign_edit(fresh_copy, 2, put)
    only_check(fresh_copy, "depth_instance", "pixel(s) with depth == 0 differs from instance == 0 (first at frame 9,")


def test_position(fresh_copy):
    def put(f):
        p = f["position"][()]
        p[3, 5, 2] += 0.5
        f["position"][...] = p
    resign_edit(fresh_copy, 1, put)
    only_check(fresh_copy, "position", "position disagrees with world_from_camera's translation at frame 7, drone 5")


def test_fine_table(fresh_copy):
    def put(f):
        f.create_dataset("segmentation_fine", data=f["segmentation"][()])  # no fine_classes beside it
    resign_edit(fresh_copy, 0, put)
    only_check(fresh_copy, "fine_table", "no readable fine_classes attribute beside segmentation_fine")


def _variant(root, key="mb/3", i=1):
    m = load_manifest(root)
    v = m.variants[key]
    return v, root / v["shards"][i]["file"]


def _edit_variant(root, fn, key="mb/3", i=1):
    v, p = _variant(root, key, i)
    with h5py.File(p, "r+") as f:
        fn(f)
    record_variant(root, v["corruption"], v["intensity"], i, p)
    return p


def test_variant_identity(fresh_copy):
    p = _edit_variant(fresh_copy, lambda f: f.attrs.__setitem__("intensity", 5))
    line = only_check(fresh_copy, "variant_identity", "foreign (holds mb/5 of shard 1")
    assert line.path == p


def test_variant_format_version(fresh_copy):
    _edit_variant(fresh_copy, lambda f: f.attrs.__setitem__("format_version", 99))
    only_check(fresh_copy, "variant_format_version", "format_version 99 != the dataset's 1")


@pytest.mark.parametrize("change,found", [(lambda a: a.astype(np.uint16), "found uint16 (4, 6, 40, 48, 3)"),
                                          (lambda a: a[:, :-1], "found uint8 (4, 5, 40, 48, 3)")])
def test_variant_spec(fresh_copy, change, found):
    def put(f):
        a = change(f["rgb"][()])
        del f["rgb"]
        f["rgb"] = a
    _edit_variant(fresh_copy, put)
    only_check(fresh_copy, "variant_spec", f"dataset 'rgb': expected uint8 (4, 6, 40, 48, 3), {found}")


def test_variant_decode(fresh_copy):
    def put(f):
        name = json.loads(f.attrs["params"])[0]
        a = f[name][()]
        a.flat[0] = np.nan
        f[name][...] = a
    _edit_variant(fresh_copy, put)
    only_check(fresh_copy, "variant_decode", "NaN/infinite values in parameter")
