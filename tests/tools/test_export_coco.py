"""The COCO export read back by pycocotools: COCO() loads it, annToMask gives exactly the
stored instance masks, boxes and areas are those of the masks, COCOeval of the ground truth
against itself (as detections with score 1) gives AP = 1; images, poses and 3-D boxes are
the stored ones; a killed export resumes, a foreign OUT is refused, the marker comes last."""

from __future__ import annotations

import contextlib
import io
import json

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils  # the `test` and `tools` extras install it
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from swarmgen.config import SwarmgenError
from swarmgen.store import load_manifest, read_shard
from swarmgen.tools.export import coco as coco_mod
from swarmgen.tools.export.coco import ANNOTATIONS, export_coco
from swarmgen.tools.export.target import MARKER, ExportDir
from tests.support import run_cli
from tests.tools._data import LEVELS, TYPES, F, N

# pycocotools' own decoder under NumPy 2 (not ours)
pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation doesn't accept a copy keyword")

THINGS = ("building", "vehicle")  # the issue: buildings and vehicles are objects; road, ground, lawn are not


def quiet(fn, *a):
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*a)


@pytest.fixture(scope="module")
def stored(dataset):
    m = load_manifest(dataset)
    shards = [read_shard(dataset / m.shards[i]["file"]) for i in range(m.n_shards)]
    cat = {k: np.concatenate([getattr(s, k) for s in shards])
           for k in ("rgb", "segmentation", "instance", "world_from_camera", "time")}
    cat["veh"] = {k: np.concatenate([s.vehicles[k] for s in shards]) for k in ("position", "heading", "velocity")}
    cat["veh"].update({k: shards[0].vehicles[k] for k in ("instance_id", "size", "class_id")})
    cat["K"], cat["classes"] = shards[0].intrinsics, json.loads(shards[0].attrs["classes"])
    return cat


@pytest.fixture(scope="module")
def exported(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("coco") / "out"
    target = export_coco(dataset, out)
    return out, target, quiet(COCO, str(out / ANNOTATIONS))


def test_images_and_view_fields(stored, exported):
    out, target, gt = exported
    assert target.written == N * F * (1 + len(TYPES) * len(LEVELS)) + 1 and target.skipped == 0
    assert len(gt.imgs) == N * F
    for f in (0, 7, F - 1):
        for d in (0, N - 1):
            img = gt.imgs[f * N + d + 1]
            assert (img["frame"], img["drone"], img["width"], img["height"]) == (f, d, 48, 40)
            rgb = cv2.cvtColor(cv2.imread(str(out / "images" / img["file_name"])), cv2.COLOR_BGR2RGB)
            assert np.array_equal(rgb, stored["rgb"][f, d])
            assert np.array_equal(img["world_from_camera"], stored["world_from_camera"][f, d])
            assert np.array_equal(img["intrinsics"], stored["K"]) and img["time"] == stored["time"][f]
            assert (out / "variants" / "mb+sn-3" / img["file_name"]).is_file()


def test_categories_are_the_coarse_classes(stored, exported):
    _, _, gt = exported
    cats = gt.loadCats(gt.getCatIds())
    assert [(c["id"], c["name"], c["supercategory"]) for c in cats] == \
        [(c["id"], c["name"], c["name"]) for c in stored["classes"]]
    assert {c["name"] for c in cats if c["isthing"]} == set(THINGS)


def test_masks_boxes_and_areas_are_the_stored_instances(stored, exported):
    """Every thing instance with a pixel in a view is annotated, and only those; annToMask is
    its stored mask exactly; bbox and area are the mask's (computed here with NumPy)."""
    _, _, gt = exported
    things = {c["id"] for c in stored["classes"] if c["name"] in THINGS}
    n_vehicles = 0
    for f in range(F):
        for d in range(N):
            inst, seg = stored["instance"][f, d], stored["segmentation"][f, d]
            want = {int(i) for i in np.unique(inst) if i and int(seg[inst == i][0]) in things}
            anns = gt.loadAnns(gt.getAnnIds(imgIds=[f * N + d + 1]))
            assert {a["instance_id"] for a in anns} == want and len(anns) == len(want)
            for a in anns:
                m = inst == a["instance_id"]
                got = gt.annToMask(a)
                assert got.shape == m.shape and np.array_equal(got.astype(bool), m)
                rows, cols = np.nonzero(m)
                box = [cols.min(), rows.min(), cols.max() - cols.min() + 1, rows.max() - rows.min() + 1]
                assert a["bbox"] == [float(x) for x in box]
                assert np.allclose(mask_utils.toBbox(gt.annToRLE(a)), box)
                assert a["area"] == m.sum() == mask_utils.area(gt.annToRLE(a))
                assert a["iscrowd"] == 0 and np.all(seg[m] == a["category_id"])
                v = np.flatnonzero(stored["veh"]["instance_id"] == a["instance_id"])
                if len(v):  # a vehicle: its 3-D box at that frame from the vehicle table
                    n_vehicles += 1
                    b = a["box3d"]
                    assert a["category_id"] == stored["veh"]["class_id"][v[0]]
                    assert np.array_equal(b["center"], stored["veh"]["position"][f, v[0]])
                    assert np.array_equal(b["size"], stored["veh"]["size"][v[0]])
                    assert b["heading"] == stored["veh"]["heading"][f, v[0]]
                else:
                    assert "box3d" not in a
    assert n_vehicles > 0


@pytest.mark.parametrize("iou", ["segm", "bbox"])
def test_cocoeval_of_ground_truth_against_itself_is_perfect(exported, iou):
    _, _, gt = exported
    dets = [{"image_id": a["image_id"], "category_id": a["category_id"], "score": 1.0,
             "segmentation": a["segmentation"], "bbox": a["bbox"]} for a in gt.dataset["annotations"]]
    dt = quiet(gt.loadRes, dets)
    ev = COCOeval(gt, dt, iou)
    quiet(ev.evaluate)
    quiet(ev.accumulate)
    quiet(ev.summarize)
    assert ev.stats[0] == pytest.approx(1.0) and ev.stats[1] == pytest.approx(1.0)
    # and a detector that misses every vehicle scores below 1: the evaluation can fail
    vehicle = [c["id"] for c in gt.loadCats(gt.getCatIds()) if c["name"] == "vehicle"][0]
    dt = quiet(gt.loadRes, [x for x in dets if x["category_id"] != vehicle])
    ev = COCOeval(gt, dt, iou)
    for step in (ev.evaluate, ev.accumulate, ev.summarize):
        quiet(step)
    assert ev.stats[0] < 0.75


def test_a_killed_export_resumes_and_the_marker_comes_last(dataset, tmp_path, monkeypatch, stored):
    out = tmp_path / "c"
    real, calls = coco_mod.png_bytes, []

    def dying(img):
        calls.append(1)
        if len(calls) > 10:
            raise KeyboardInterrupt  # killed after 10 images
        return real(img)

    monkeypatch.setattr(coco_mod, "png_bytes", dying)
    with pytest.raises(KeyboardInterrupt):
        export_coco(dataset, out)
    assert json.loads((out / MARKER).read_text())["complete"] is False and not (out / ANNOTATIONS).exists()
    monkeypatch.setattr(coco_mod, "png_bytes", real)
    order = []
    write, mark = ExportDir.write, ExportDir._mark
    monkeypatch.setattr(ExportDir, "write", lambda self, rel, *a, **k: order.append(rel) or write(self, rel, *a, **k))
    monkeypatch.setattr(ExportDir, "_mark", lambda self, c: order.append(("marker", c)) or mark(self, c))
    t = export_coco(dataset, out)
    total = N * F * (1 + len(TYPES) * len(LEVELS))
    assert (t.skipped, t.written) == (10, total - 10 + 1)
    assert order[-2:] == [ANNOTATIONS, ("marker", True)]
    assert json.loads((out / MARKER).read_text())["complete"] is True
    gt = quiet(COCO, str(out / ANNOTATIONS))
    first = gt.imgs[1]
    rgb = cv2.cvtColor(cv2.imread(str(out / "images" / first["file_name"])), cv2.COLOR_BGR2RGB)
    assert np.array_equal(rgb, stored["rgb"][0, 0])
    again = export_coco(dataset, out)
    assert again.written == again.skipped == 0  # complete: nothing to do


def test_foreign_out_is_refused(dataset, other_dataset, exported, tmp_path):
    out, _, _ = exported
    with pytest.raises(SwarmgenError, match="another dataset"):
        export_coco(other_dataset, out)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    with pytest.raises(SwarmgenError, match="not empty and not a swarmgen export") as e:
        export_coco(dataset, junk)
    assert "\n" not in str(e.value) and sorted(p.name for p in junk.iterdir()) == ["notes.txt"]


# --- through the CLI (`swarmgen export DIR --format coco --out OUT`)

def test_cli_export_coco(dataset, other_dataset, tmp_path, capsys):
    out = tmp_path / "c"
    rc, text, err = run_cli(capsys, "export", dataset, "--format", "coco", "--out", out, "--no-progress")
    assert rc == 0, err
    assert f"wrote {out} (coco)" in text and quiet(COCO, str(out / ANNOTATIONS)).imgs
    rc, text, err = run_cli(capsys, "export", dataset, "--format", "coco", "--out", out, "--no-progress")
    assert rc == 0 and "nothing to do" in text
    rc, text, err = run_cli(capsys, "export", other_dataset, "--format", "coco", "--out", out, "--no-progress")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "another dataset" in err
    rc, text, err = run_cli(capsys, "export", dataset, "--format", "opencood", "--out", out, "--no-progress")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "another dataset, format" in err


def test_cli_bad_format_lists_the_valid_ones(dataset, tmp_path, capsys):
    rc, text, err = run_cli(capsys, "export", dataset, "--format", "kitti", "--out", tmp_path / "o")
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert all(f"'{f}'" in err for f in ("airsim", "png", "coco", "opencood")) and "--format" in err
    assert not (tmp_path / "o").exists()


def test_fine_table_categories_take_the_coarse_name_as_supercategory():
    from swarmgen.config.scene import DEFAULT_CLASSES, FINE_CLASSES
    from swarmgen.tools.export.coco import categories

    coarse = [{"id": c.id, "name": c.name, "color": list(c.color)} for c in DEFAULT_CLASSES]
    ids = {c.name: c.id for c in DEFAULT_CLASSES}
    fine = [{"id": c.id, "name": c.name, "color": list(c.color), "coarse": ids[c.coarse]} for c in FINE_CLASSES]
    cats = categories(fine, coarse)
    assert [(c["id"], c["name"], c["supercategory"]) for c in cats] == [(c.id, c.name, c.coarse) for c in FINE_CLASSES]
    assert {c["name"] for c in cats if c["isthing"]} == {c.name for c in FINE_CLASSES if c.coarse in THINGS}
