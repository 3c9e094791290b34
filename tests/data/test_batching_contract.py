"""The one place swarmgen writes PyG's private Batch bookkeeping (batching.set_batch_key)
stays true to what PyG itself records: fails loudly when a PyG release changes it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import torch
import torch_geometric
from torch_geometric.data import Batch, Data

from swarmgen.data import batching
from swarmgen.data.batching import PYG_TESTED, assemble, check_pyg, set_batch_key


def frames():
    g = torch.Generator().manual_seed(0)
    out = []
    for n, e in ((3, 4), (5, 7), (2, 1)):
        out.append(Data(num_nodes=n, x=torch.rand(n, 2, generator=g), pose=torch.rand(n, 4, 4, generator=g),
                        edge_index=torch.randint(0, n, (2, e), generator=g), edge_attr=torch.rand(e, 10, generator=g),
                        frame=torch.tensor([len(out)])))
    return out


def test_installed_pyg_is_in_the_tested_range_and_records_what_we_write():
    check_pyg()
    major, minor = map(int, torch_geometric.__version__.split(".")[:2])
    assert PYG_TESTED[0] <= (major, minor) < PYG_TESTED[1]
    data = frames()
    ref = Batch.from_data_list(data)
    # rebuild the batch the way the loader does: small keys collated, the rest attached
    small = [Data(num_nodes=d.num_nodes, frame=d.frame) for d in data]
    got = assemble(small, {"x": torch.cat([d.x for d in data]), "pose": torch.cat([d.pose for d in data])})
    counts = [d.edge_index.shape[1] for d in data]
    slices = torch.tensor([0] + list(torch.tensor(counts).cumsum(0)))
    ei = torch.cat([d.edge_index + int(ref.ptr[b]) for b, d in enumerate(data)], 1)
    set_batch_key(got, "edge_index", ei, slices, ref.ptr[:-1].clone())
    set_batch_key(got, "edge_attr", torch.cat([d.edge_attr for d in data]), slices.clone(), torch.zeros(3, dtype=torch.long))
    assert set(got._slice_dict) == set(ref._slice_dict) and set(got._inc_dict) == set(ref._inc_dict)
    for k in ref._slice_dict:
        torch.testing.assert_close(got._slice_dict[k], ref._slice_dict[k], msg=k)
        torch.testing.assert_close(got._inc_dict[k], ref._inc_dict[k], msg=k)
    for b in range(3):  # PyG's own readers of the bookkeeping give the frames back
        a, r = got.get_example(b), ref.get_example(b)
        for k in r.keys():
            torch.testing.assert_close(a[k], r[k], msg=k)
    assert [d.num_nodes for d in got.to_data_list()] == [3, 5, 2]


def test_pyproject_pins_the_tested_range():
    spec = tomllib.loads((Path(__file__).parents[2] / "pyproject.toml").read_text())
    deps = spec["project"]["optional-dependencies"]["data"]
    pin = next(d for d in deps if d.startswith("torch_geometric"))
    lo, hi = PYG_TESTED
    assert re.fullmatch(rf"torch_geometric>={lo[0]}\.{lo[1]},<{hi[0]}\.{hi[1]}", pin), pin


def test_an_untested_pyg_is_refused(monkeypatch):
    monkeypatch.setattr(torch_geometric, "__version__", "3.0.0")
    with pytest.raises(RuntimeError, match="untested"):
        check_pyg()
    monkeypatch.setattr(torch_geometric, "__version__", "2.8.1")

    def from_data_list(data_list, *a, **kw):  # a PyG that keeps the bookkeeping elsewhere
        return Data(x=torch.cat([d.x for d in data_list]))

    monkeypatch.setattr(batching.Batch, "from_data_list", staticmethod(from_data_list))
    with pytest.raises(RuntimeError, match="no longer records"):
        check_pyg()
