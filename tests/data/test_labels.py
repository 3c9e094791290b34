"""The loader's detection labels: ``classes="fine"`` serves the fine ids and
their table, ``boxes`` the per-view 2-D boxes / occlusion / truncation and the frame's
3-D boxes from the vehicle table, ``bev`` the top-down maps.  Served values are compared
with the stored arrays read by the store's own reader (tests/data/_labels.py); 2-D boxes
with the bounds of the stored instance masks; resized projected boxes with an independent
projection of the 3-D box corners through the rescaled K; batches with their frames;
workers with the main process; missing labels give one-line errors naming the option."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from swarmgen.config import ConfigError
from swarmgen.data import SwarmDataset, SwarmLoader, bev_maps, collate, frame_stack
from swarmgen.data import transforms as T
from swarmgen.pipeline.render import render_dataset
from tests.data._chain import chain
from tests.data._labels import BEV, F, H, N, W, config, stored

BOXES_N = ("box2d", "box2d_projected", "box_visible", "visible_pixels", "silhouette_pixels", "visible_fraction",
           "truncation")
VEHICLE = ("vehicle_id", "vehicle_class", "vehicle_moving", "vehicle_valid", "box3d", "vehicle_velocity")
IDX = [3, 0, 2]
RAW = T.Compose([])


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """4 drones x 4 frames at 48x40 in 2 shards, moving traffic, the three labels."""
    out = tmp_path_factory.mktemp("labels") / "labels"
    render_dataset(config(), out, progress=False)
    return out


@pytest.fixture(scope="module")
def st(root):
    return stored(root)


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """The same flight rendered without the labels (2 frames)."""
    out = tmp_path_factory.mktemp("labels") / "plain"
    render_dataset(config(modalities=("rgb", "depth", "segmentation", "instance"), frames=2), out, progress=False)
    return out


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    """The scene without traffic (only the parked vehicles): a different vehicle count."""
    out = tmp_path_factory.mktemp("labels") / "other"
    render_dataset(config(traffic="none", frames=2), out, progress=False)
    return out


def same(a, b, msg=""):
    """Exact equality of two samples / batches, NaN == NaN (the boxes' 'undefined')."""
    da, db = a.to_dict(), b.to_dict()
    assert sorted(da) == sorted(db), msg
    for k in da:
        if torch.is_tensor(da[k]):
            assert da[k].dtype == db[k].dtype and da[k].shape == db[k].shape, (msg, k)
            torch.testing.assert_close(da[k], db[k], rtol=0, atol=0, equal_nan=True, msg=f"{msg} {k}")
        else:
            assert da[k] == db[k], (msg, k)


def corners(c, size, yaw):
    """(V, 8, 3) world corners of boxes centred at c (V, 3), size (V, 3) l, w, h, yaw (V,)."""
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64) / 2
    local = s[None] * size[:, None]
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = local[..., 0] * cos - local[..., 1] * sin
    y = local[..., 0] * sin + local[..., 1] * cos
    return np.stack([x, y, local[..., 2]], -1) + c[:, None]


# --- fine classes -----------------------------------------------------------------------------

def test_fine_classes_are_the_stored_fine_ids_and_their_table(root, st):
    fine = SwarmDataset(root, split="all", modalities=("segmentation",), classes="fine", transform=RAW)
    coarse = SwarmDataset(root, split="all", modalities=("segmentation",), transform=RAW)
    import h5py

    with h5py.File(root / "shard-00000.h5", "r") as f:
        table = sorted(json.loads(f.attrs["fine_classes"]), key=lambda c: c["id"])
        coarse_table = sorted(json.loads(f.attrs["classes"]), key=lambda c: c["id"])
    assert fine.classes == table and fine.num_classes == len(table) >= 12
    assert fine.class_names == [c["name"] for c in table] and "car" in fine.class_names
    assert coarse.num_classes == 5 and coarse.classes == coarse_table and coarse.class_table == "coarse"
    lut = np.zeros(256, np.int64)
    for c in table:
        lut[c["id"]] = c["coarse"]
    n_fine = set()
    for f in range(F):
        a, b = fine[f].segmentation.numpy(), coarse[f].segmentation.numpy()
        np.testing.assert_array_equal(a, st["segmentation_fine"][f])
        np.testing.assert_array_equal(b, st["segmentation"][f])
        np.testing.assert_array_equal(lut[a], b)  # the table's coarse column maps fine onto coarse
        n_fine |= set(np.unique(a).tolist())
    assert len(n_fine) > len(np.unique(st["segmentation"]))  # finer than the coarse ids


def test_fine_ids_resize_like_the_labels(root, st):
    h, w = 20, 24
    ds = SwarmDataset(root, split="all", classes="fine", transform=T.Compose([T.Resize((h, w)), T.LongLabels()]))
    rows = np.floor((np.arange(h) + 0.5) * H / h).astype(int)
    cols = np.floor((np.arange(w) + 0.5) * W / w).astype(int)
    s = ds[1]
    assert s.segmentation.dtype == torch.int64
    np.testing.assert_array_equal(s.segmentation.numpy(), st["segmentation_fine"][1][:, rows[:, None], cols[None]])


# --- boxes -----------------------------------------------------------------------------------

def test_boxes_are_served_as_stored_with_the_vehicle_table(root, st):
    ds = SwarmDataset(root, split="all", modalities=("boxes",), transform=RAW)
    assert ds.labels == ("segmentation_fine", "boxes", "bev") and ds.truths == ()
    V = st["box2d"].shape[2]
    assert V > 0 and ds.max_vehicles == V and st["vehicles/moving"].any()
    for f in range(F):
        s = ds[f]
        for k in ("box2d", "box2d_projected", "visible_pixels", "silhouette_pixels", "visible_fraction", "truncation"):
            assert s[k].shape[:2] == (N, V), k
            np.testing.assert_array_equal(s[k].numpy(), st[k][f], err_msg=k)
        assert s.box2d.dtype == torch.float32 and s.visible_pixels.dtype == torch.int32
        np.testing.assert_array_equal(s.box_visible.numpy(), st["visible_pixels"][f] > 0)
        np.testing.assert_array_equal(s.box_visible.numpy(), np.isfinite(st["box2d"][f]).all(-1))
        np.testing.assert_array_equal(s.vehicle_id.numpy(), st["vehicles/instance_id"].astype(np.int64))
        np.testing.assert_array_equal(s.vehicle_class.numpy(), st["vehicles/class_id"].astype(np.int64))
        np.testing.assert_array_equal(s.vehicle_moving.numpy(), st["vehicles/moving"] > 0)
        assert s.vehicle_valid.all() and s.num_vehicles.tolist() == [V]
        want = np.concatenate([st["vehicles/position"][f], st["vehicles/size"], st["vehicles/heading"][f][:, None]], 1)
        np.testing.assert_array_equal(s.box3d.numpy(), want.astype(np.float32))
        np.testing.assert_array_equal(s.vehicle_velocity.numpy(), st["vehicles/velocity"][f].astype(np.float32))
    # the moving vehicles move between frames, the parked ones do not
    b0, b3 = ds[0].box3d.numpy(), ds[3].box3d.numpy()
    moved = np.linalg.norm(b3[:, :2] - b0[:, :2], axis=1) > 0.1
    np.testing.assert_array_equal(moved, st["vehicles/moving"] > 0)


def test_tight_boxes_bound_the_stored_instance_pixels(root, st):
    ds = SwarmDataset(root, split="all", modalities=("boxes",), transform=RAW)
    seen = 0
    for f in range(F):
        s = ds[f]
        for i in range(N):
            for v, iid in enumerate(s.vehicle_id.tolist()):
                r, c = np.nonzero(st["instance"][f, i] == iid)
                assert int(s.visible_pixels[i, v]) == len(r)
                if len(r):  # pixel edges in K's coordinates: c_min - 0.5 .. c_max + 0.5
                    np.testing.assert_array_equal(s.box2d[i, v].numpy(),
                                                  [c.min() - 0.5, r.min() - 0.5, c.max() + 0.5, r.max() + 0.5])
                    seen += 1
                else:
                    assert torch.isnan(s.box2d[i, v]).all()
    assert seen >= 5  # the fixture shows vehicles


def test_a_drone_subset_keeps_its_views_boxes(root, st):
    drones = [3, 1]
    ds = SwarmDataset(root, split="all", drones=drones, modalities=("boxes",), classes="fine", transform=RAW)
    fine = {c["name"]: c["id"] for c in ds.classes}
    kinds = ["car", "truck"]
    for f in (0, 3):
        s = ds[f]
        for k in ("box2d", "visible_fraction", "truncation"):
            np.testing.assert_array_equal(s[k].numpy(), st[k][f][drones], err_msg=k)
        # the fine class of a vehicle is its kind's; the fine table maps it onto the coarse class_id
        want = [fine[kinds[k]] for k in st["vehicles/kind"]]
        np.testing.assert_array_equal(s.vehicle_class.numpy(), want)
        coarse = {c["id"]: c["coarse"] for c in ds.classes}
        np.testing.assert_array_equal([coarse[c] for c in want], st["vehicles/class_id"])


@pytest.mark.parametrize("size", [(20, 24), (13, 16), (80, 72)])
def test_resize_scales_the_2d_boxes_per_axis(root, st, size):
    h, w = size
    sx, sy = w / W, h / H
    raw = SwarmDataset(root, split="all", modalities=("boxes",), transform=RAW)
    ds = SwarmDataset(root, split="all", modalities=("depth", "boxes", "bev"), transform=T.Compose([T.Resize(size)]))
    checked = 0
    for f in (0, 3):
        a, b = raw[f], ds[f]
        # independent: the 3-D box corners projected through the rescaled K and the pose
        K = b.intrinsics[0].double().numpy()
        box = st["vehicles/position"][f], st["vehicles/size"], st["vehicles/heading"][f]
        cw = corners(*box)
        for i in range(N):
            T_ = st["world_from_camera"][f, i]
            cam = (cw - T_[:3, 3]) @ T_[:3, :3]
            front = (cam[..., 2] > 0.5).all(1)
            u = K[0, 0] * cam[..., 0] / cam[..., 2] + K[0, 2]
            v = K[1, 1] * cam[..., 1] / cam[..., 2] + K[1, 2]
            proj = np.stack([u.min(1), v.min(1), u.max(1), v.max(1)], -1)
            got = b.box2d_projected[i].numpy()
            near = front & (np.abs(proj).max(1) < 5 * max(h, w))
            np.testing.assert_allclose(got[near], proj[near], atol=2e-3 * max(sx, sy, 1))
            checked += int(near.sum())
        for k in ("box2d", "box2d_projected"):
            x = a[k].numpy().astype(np.float64)
            want = np.stack([(x[..., 0] + 0.5) * sx - 0.5, (x[..., 1] + 0.5) * sy - 0.5,
                             (x[..., 2] + 0.5) * sx - 0.5, (x[..., 3] + 0.5) * sy - 0.5], -1)
            np.testing.assert_allclose(b[k].numpy(), want, rtol=1e-6, atol=1e-5, equal_nan=True, err_msg=k)
        for k in ("visible_pixels", "visible_fraction", "truncation", "box3d"):
            np.testing.assert_array_equal(b[k].numpy(), a[k].numpy(), err_msg=k)
        np.testing.assert_array_equal(b.bev.numpy(), SwarmDataset(root, split="all", modalities=("bev",),
                                                                  transform=RAW)[f].bev.numpy())
    assert checked >= 10


# --- BEV -------------------------------------------------------------------------------------

def test_bev_is_served_as_stored(root, st):
    coarse = SwarmDataset(root, split="all", modalities=("bev",), transform=RAW)
    fine = SwarmDataset(root, split="all", modalities=("bev",), classes="fine", transform=RAW)
    lut = np.zeros(256, np.uint8)
    for c in fine.classes:
        lut[c["id"]] = c["coarse"]
    Y, X = BEV.bev_shape
    assert (Y, X) == (48, 64)
    for f in range(F):
        a, b = coarse[f], fine[f]
        assert b.bev.shape == (Y, X) and b.bev.dtype == torch.uint8 and b.bev_vehicle.dtype == torch.int64
        np.testing.assert_array_equal(b.bev.numpy(), st["bev_fine"][f])
        np.testing.assert_array_equal(a.bev.numpy(), lut[st["bev_fine"][f]])
        np.testing.assert_array_equal(a.bev_vehicle.numpy(), st["bev_vehicle"][f].astype(np.int64))
        np.testing.assert_array_equal(a.bev_origin.numpy(), st["bev_origin"][f][None])
        assert a.bev_cell.tolist() == [BEV.bev_cell]
        assert bev_maps(a).shape == (1, Y, X)
    assert len(np.unique(st["bev_fine"])) >= 3 and (st["bev_vehicle"] > 0).any()


# --- batches, workers ------------------------------------------------------------------------

CHAINS = {
    "raw": [],
    "resize+labels+graph": [T.Resize((20, 24)), T.Normalize(), T.LongLabels(), T.RadiusGraph(30.0), T.PoseFeatures()],
    "upscale": [T.Resize((80, 72)), T.KNNGraph(2)],
    "per frame": [T.Resize((20, 24)), lambda d: d],  # not batched: frame by frame, then PyG
}


@pytest.mark.parametrize("classes", ["coarse", "fine"])
@pytest.mark.parametrize("name", sorted(CHAINS))
def test_a_batch_equals_its_frames(root, st, name, classes):
    ds = SwarmDataset(root, split="all", modalities=("rgb", "segmentation", "boxes", "bev"), classes=classes,
                      transform=T.Compose(CHAINS[name]))
    got = collate(ds.__getitems__(IDX))
    ref = Batch.from_data_list([ds[i] for i in IDX])
    same(got, ref)
    assert got._slice_dict.keys() == ref._slice_dict.keys()
    for k in ref._slice_dict:
        torch.testing.assert_close(got._slice_dict[k], ref._slice_dict[k], msg=k)
        torch.testing.assert_close(got._inc_dict[k], ref._inc_dict[k], msg=k)
    for b, i in enumerate(IDX):
        same(got.get_example(b), ds[i], str(b))
    V, (Y, X) = st["box2d"].shape[2], BEV.bev_shape
    assert got.box2d.shape == (len(IDX) * N, V, 4)  # node-level: rows of the frames' drones
    assert got.box3d.shape == (len(IDX) * V, 7) and got.bev.shape == (len(IDX) * Y, X)
    assert frame_stack(got, "box3d").shape == (len(IDX), V, 7)
    maps = bev_maps(got, "bev_vehicle")
    for b, f in enumerate(IDX):
        np.testing.assert_array_equal(maps[b].numpy(), st["bev_vehicle"][f])
        np.testing.assert_array_equal(frame_stack(got, "vehicle_velocity")[b].numpy(),
                                      st["vehicles/velocity"][f].astype(np.float32))


def test_workers_give_the_same_batches(root):
    ds = SwarmDataset(root, split="all", modalities=("rgb", "segmentation", "boxes", "bev"), classes="fine", transform=chain(size=(20, 24), dtype="uint8"))
    n = 0
    for a, b in zip(SwarmLoader(ds, batch_size=3, num_workers=2), SwarmLoader(ds, batch_size=3)):
        same(a, b)
        n += 1
    assert n == 2


def test_different_vehicle_counts_pad_or_say_so(root, other, st):
    both = SwarmDataset([root, other], split="all", modalities=("boxes",), transform=RAW)
    V, V2 = both._vehicle_counts
    assert V != V2 and both.max_vehicles == max(V, V2)
    with pytest.raises(ConfigError, match="vehicles in one batch .*pad_vehicles=ds.max_vehicles"):
        both.__getitems__([0, F])
    with pytest.raises(ConfigError, match="vehicles in one batch"):
        SwarmDataset([root, other], split="all", modalities=("boxes",),
                     transform=T.Compose([lambda d: d])).__getitems__([0, F])
    n = max(V, V2) + 2
    pad = SwarmDataset([root, other], split="all", modalities=("boxes",), pad_vehicles=n,
                       transform=T.Compose([T.Resize((20, 24))]))
    got = collate(pad.__getitems__([0, F, 1]))
    ref = Batch.from_data_list([pad[i] for i in (0, F, 1)])
    same(got, ref)
    s = pad[0]
    assert s.box2d.shape == (N, n, 4) and s.num_vehicles.tolist() == [n]
    np.testing.assert_array_equal(s.vehicle_valid.numpy(), np.arange(n) < V)
    assert torch.isnan(s.box2d[:, V:]).all() and torch.isnan(s.box3d[V:]).all()
    assert not s.box_visible[:, V:].any() and (s.vehicle_class[V:] == -1).all() and (s.vehicle_id[V:] == 0).all()
    assert (s.truncation[:, V:] == 1).all() and (s.visible_fraction[:, V:] == 0).all()
    np.testing.assert_array_equal(s.visible_pixels[:, :V].numpy(), st["visible_pixels"][0])
    with pytest.raises(ConfigError, match=f"has {max(V, V2)} vehicles, more than pad_vehicles=1"):
        SwarmDataset([root, other], split="all", modalities=("boxes",), pad_vehicles=1, transform=chain())


# --- what the dataset says, errors -------------------------------------------------------------

def test_repr_lists_the_labels(root):
    text = repr(SwarmDataset(root, split="all", modalities=("rgb", "boxes", "bev"), classes="fine", transform=chain()))
    V, (Y, X) = stored(root)["box2d"].shape[2], BEV.bev_shape
    for part in ("modalities: rgb, boxes, bev", "stored truths: none", "stored labels: segmentation_fine, boxes, bev",
                 "classes: fine, 17 (none,",
                 "box2d, box2d_projected", f"V = {V}", f"{Y}x{X} cells", "bev_origin"):
        assert part in text, (part, text)
    assert "classes: coarse, 5 (background, building, road, vegetation, vehicle)" in repr(SwarmDataset(root, transform=chain()))


def one_line(excinfo) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg
    return msg


def test_labels_a_dataset_lacks_name_the_render_option(plain):
    with pytest.raises(ConfigError, match="rendered without fine classes.*`swarmgen render --modalities "
                                          "segmentation_fine`.*classes='coarse'") as e:
        SwarmDataset(plain, split="all", classes="fine", transform=chain())
    one_line(e)
    for modality in ("boxes", "bev"):
        with pytest.raises(ConfigError, match=f"rendered without '{modality}'.*`swarmgen render --modalities "
                                              f"{modality}`") as e:
            SwarmDataset(plain, split="all", modalities=("rgb", modality), transform=chain())
        one_line(e)
    with pytest.raises(ConfigError, match="classes must be 'coarse' .* or 'fine'.*got 'paper'") as e:
        SwarmDataset(plain, split="all", classes="paper", transform=chain())
    one_line(e)
    with pytest.raises(ConfigError, match="pad_vehicles must be a vehicle count"):
        SwarmDataset(plain, split="all", pad_vehicles=-1, transform=chain())
    with pytest.raises(ConfigError, match="max_vehicles counts the boxes"):
        _ = SwarmDataset(plain, split="all", transform=chain()).max_vehicles
    with pytest.raises(ConfigError, match="unknown modality 'box'; valid: .*boxes, bev"):
        SwarmDataset(plain, modalities=("box",), transform=chain())


def test_a_shard_without_the_labels_says_so_when_read(root, tmp_path):
    import dataclasses
    import shutil

    from swarmgen.store import load_manifest, read_shard, write_shard
    from swarmgen.store.manifest import record_shard

    part = tmp_path / "partial"
    shutil.copytree(root, part)
    m = load_manifest(part)
    path = part / m.shards[1]["file"]
    write_shard(path, dataclasses.replace(read_shard(path), extras=None))  # shard 1 loses every label
    record_shard(part, 1, path)
    for kw, match in ((dict(classes="fine"), "shard-00001.h5: rendered without fine classes.*segmentation_fine"),
                      (dict(modalities=("boxes",)), "shard-00001.h5: rendered without 'boxes'.*--modalities boxes"),
                      (dict(modalities=("bev",)), "shard-00001.h5: rendered without 'bev'.*--modalities bev")):
        ds = SwarmDataset(part, split="all", transform=RAW, **kw)
        ds[1]  # shard 0 still has them
        with pytest.raises(ConfigError, match=match) as e:
            ds[2]
        one_line(e)
