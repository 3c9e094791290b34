"""Helpers of the campaign tests: paths, and comparing every array of two campaign directories."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (blosc filter for the image arrays)
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "campaigns" / "tiny.yaml"


def shard_contents(path: Path) -> dict:
    """Every dataset (as an array) and attribute of one shard file."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        out["attrs"] = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    return out


def assert_same_campaign_arrays(a: Path, b: Path) -> int:
    """Same runs (ids, params, order) and, shard by shard, equal arrays and attributes; returns
    the number of arrays compared."""
    ma, mb = (json.loads((p / "campaign.json").read_text()) for p in (a, b))
    assert [(r["id"], r["params"]) for r in ma["runs"]] == [(r["id"], r["params"]) for r in mb["runs"]]
    n = 0
    for r in ma["runs"]:
        ra, rb = a / r["path"], b / r["path"]
        shards = sorted(p.name for p in ra.glob("shard-*.h5"))
        assert shards and shards == sorted(p.name for p in rb.glob("shard-*.h5"))
        for name in shards:
            x, y = shard_contents(ra / name), shard_contents(rb / name)
            assert x.keys() == y.keys()
            assert x.pop("attrs") == y.pop("attrs")
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=f"{r['id']}/{name}/{k}")
                n += 1
    return n
