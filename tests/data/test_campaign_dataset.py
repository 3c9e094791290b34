"""SwarmDataset over a campaign directory: all runs served, filters on run parameters,
splits by whole runs, mixed drone counts in one PyG batch, unfinished runs refused."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch
from torch_geometric.data import Batch

from swarmgen.campaign import load_campaign, load_runs, run_campaign
from swarmgen.config import ConfigError
from swarmgen.data import SwarmDataset, SwarmLoader, collate
from swarmgen.store import ShardError
from tests.data._chain import chain

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def camp(tmp_path_factory) -> Path:
    """campaigns/tiny.yaml: 2 scene seeds x {3, 4} drones, 4 frames of 32x24 each."""
    out = tmp_path_factory.mktemp("camp") / "tiny"
    run_campaign(load_campaign(ROOT / "campaigns" / "tiny.yaml"), out, executor="local", workers=1, progress=False)
    return out


def test_all_runs_are_served_with_their_parameters(camp):
    runs = load_runs(camp)
    ds = SwarmDataset(camp, split="all", transform=chain(dtype="uint8"))
    assert len(ds.roots) == len(runs) == 4 and len(ds) == sum(r.n_frames for r in runs)
    assert [p["run"] for p in ds.run_params] == [r.id for r in runs]
    for i in range(len(ds)):
        s = ds[i]
        run = runs[int(s.source)]
        assert s.num_nodes == run.params["drones"] == ds.run_params[int(s.source)]["drones"]
        alone = SwarmDataset(run.path, frames=[int(s.frame)], transform=chain(dtype="uint8"))[0]
        torch.testing.assert_close(s.rgb, alone.rgb, rtol=0, atol=0)
        torch.testing.assert_close(s.edge_attr, alone.edge_attr, rtol=0, atol=0)


def test_runs_with_different_drone_counts_batch_into_one_graph(camp):
    ds = SwarmDataset(camp, split="all", transform=chain())
    three = next(i for i in range(len(ds)) if ds.run_params[ds.index[i][0]]["drones"] == 3)
    four = next(i for i in range(len(ds)) if ds.run_params[ds.index[i][0]]["drones"] == 4)
    samples = [ds[three], ds[four]]
    for batch in (collate(ds.__getitems__([three, four])), next(iter(SwarmLoader(ds, batch_size=2,
                                                                             sampler=[three, four])))):
        assert batch.ptr.tolist() == [0, 3, 7] and batch.rgb.shape[0] == 7
        want = torch.cat([samples[0].edge_index, samples[1].edge_index + 3], 1)
        torch.testing.assert_close(batch.edge_index, want)
        ref = Batch.from_data_list(samples)
        torch.testing.assert_close(batch.rgb, ref.rgb, rtol=0, atol=0)
        torch.testing.assert_close(batch.depth, ref.depth, rtol=0, atol=0)


@pytest.mark.parametrize("where, keep", [
    ({"drones": 4}, lambda p: p["drones"] == 4),
    ({"scene_seed": [1]}, lambda p: p["scene_seed"] == 1),
    ({"scene_seed": range(0, 1), "drones": 3}, lambda p: p["scene_seed"] == 0 and p["drones"] == 3),
    ({"drones": lambda n: n > 3}, lambda p: p["drones"] > 3),
])
def test_where_filters_runs_by_parameters(camp, where, keep):
    runs = load_runs(camp)
    ds = SwarmDataset(camp, split="all", where=where, transform=chain())
    assert [p["run"] for p in ds.run_params] == [r.id for r in runs if keep(r.params)]


def test_bad_filters_are_one_line_errors(camp, tmp_path):
    with pytest.raises(ConfigError, match="no run parameter 'altitude'.*drones, scene_seed"):
        SwarmDataset(camp, where={"altitude": 50}, transform=chain())
    with pytest.raises(ConfigError, match="matches none of the 4 runs"):
        SwarmDataset(camp, where={"drones": 99}, transform=chain())
    with pytest.raises(ConfigError, match="single dataset"):
        SwarmDataset(load_runs(camp)[0].path, where={"drones": 3}, transform=chain())


def test_split_by_runs_holds_out_whole_flights(camp):
    fr = (0.5, 0.25, 0.25)
    parts = {s: SwarmDataset(camp, split=s, split_by="runs", fractions=fr, transform=chain()) for s in ("train", "val", "test")}
    used = {s: {ds.run_params[src]["run"] for src, _ in ds.index} for s, ds in parts.items()}
    assert [len(used[s]) for s in ("train", "val", "test")] == [2, 1, 1]
    assert not (used["train"] & used["val"]) and not (used["train"] & used["test"]) and not (used["val"] & used["test"])
    assert set().union(*used.values()) == {r.id for r in load_runs(camp)}
    for s, ds in parts.items():  # every frame of a held run, none of the others
        runs = {r.id: r for r in load_runs(camp)}
        assert len(ds) == sum(runs[i].n_frames for i in used[s])


def test_an_unfinished_run_is_refused_naming_it(camp, tmp_path):
    copy = tmp_path / "camp"
    shutil.copytree(camp, copy)
    run = load_runs(copy)[2]
    next(run.path.glob("shard-*.h5")).unlink()
    with pytest.raises(ShardError, match=f"campaign run {run.id} is not finished.*swarmgen campaign run"):
        SwarmDataset(copy, transform=chain())
    ok = SwarmDataset(copy, split="all", where={"drones": [d for d in (3, 4) if d != run.params["drones"]]}, transform=chain())
    assert run.id not in {p["run"] for p in ok.run_params}


def test_the_trainer_takes_a_campaign_directory(camp, tmp_path):
    from swarmgen.config import DataConfig, ModelConfig, TrainConfig
    from swarmgen.train import checkpoint as ckpt
    from swarmgen.train import train

    cfg = TrainConfig(epochs=1, batch_size=2, max_steps_per_epoch=1, max_val_batches=1,
                      data=DataConfig(size=(32, 32), block=1, gap=0),
                      model=ModelConfig(hidden=16, heads=2, out_dim=16))
    train(cfg, [camp], tmp_path / "run", log=lambda s: None)
    state, _ = ckpt.load(tmp_path / "run" / "last.pt")
    assert [d["path"] for d in state["data"]] == [str(r.path.resolve()) for r in load_runs(camp)]
