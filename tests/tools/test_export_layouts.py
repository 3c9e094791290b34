"""Exports: PFM against independent readers, the AirSim layout (header, columns, files,
NED poses that project world points onto the same pixels), plain PNG/NPY files, and the
output directory rules (refuse foreign, resume after a crash, skip when complete)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from swarmgen.config import SwarmgenError
from swarmgen.flight import pixel_rays, project
from swarmgen.store import load_manifest, read_shard, read_variant
from swarmgen.tools.export import export_dataset
from swarmgen.tools.export.airsim import HEADER, airsim_project, read_airsim_rec
from swarmgen.tools.export.ned import FRD_FROM_CV, NED_FROM_WORLD, airsim_pose
from swarmgen.tools.export.pfm import pfm_bytes, read_pfm
from swarmgen.tools.export.target import MARKER
from swarmgen.tools.palette import colorize_segmentation
from tests.tools._data import FPS, LEVELS, F, N


def stored(root):
    m = load_manifest(root)
    shards = [read_shard(root / m.shards[i]["file"]) for i in range(m.n_shards)]
    cat = {k: np.concatenate([getattr(s, k) for s in shards])
           for k in ("rgb", "depth", "segmentation", "instance", "world_from_camera", "position", "quaternion", "time")}
    cat["K"], cat["classes"] = shards[0].intrinsics, json.loads(shards[0].attrs["classes"])
    cat["variants"] = {k: np.concatenate([read_variant(root / v["shards"][i]["file"]).rgb for i in range(m.n_shards)])
                       for k, v in m.variants.items()}
    return cat


@pytest.fixture(scope="module")
def data(dataset):
    return stored(dataset)


@pytest.fixture(scope="module")
def airsim(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "airsim"
    summary = export_dataset(dataset, out, "airsim")
    return out, summary


def test_pfm_against_independent_readers(tmp_path):
    img = np.random.default_rng(0).uniform(0, 300, (5, 7)).astype(np.float32)
    img[0, 0] = 0.0
    raw = pfm_bytes(img)
    header = b"Pf\n7 5\n-1.0\n"
    assert raw.startswith(header) and len(raw) == len(header) + 5 * 7 * 4
    body = np.frombuffer(raw[len(header):], dtype="<f4").reshape(5, 7)
    assert np.array_equal(body[0], img[-1]) and np.array_equal(body[::-1], img)  # bottom row first
    (tmp_path / "x.pfm").write_bytes(raw)
    assert np.array_equal(cv2.imread(str(tmp_path / "x.pfm"), cv2.IMREAD_UNCHANGED), img)  # OpenCV's reader
    assert np.array_equal(read_pfm(raw), img)


def test_ned_matrices_are_the_documented_axis_swaps():
    assert np.linalg.det(NED_FROM_WORLD) == 1 and np.linalg.det(FRD_FROM_CV) == 1
    assert (NED_FROM_WORLD @ [1, 0, 0]).tolist() == [0, 1, 0]  # east -> NED y (east)
    assert (NED_FROM_WORLD @ [0, 0, 1]).tolist() == [0, 0, -1]  # up -> -down
    assert (FRD_FROM_CV @ [0, 0, 1]).tolist() == [1, 0, 0]  # optical axis -> forward
    assert (FRD_FROM_CV @ [0, 1, 0]).tolist() == [0, 0, 1]  # image down -> body down


def test_airsim_files_and_columns(dataset, data, airsim):
    out, summary = airsim
    m = load_manifest(dataset)
    assert summary.written == N * F * (3 + len(m.variants)) + N and summary.skipped == 0
    for d in (0, N - 1):
        header, rows = read_airsim_rec(out / f"Drone{d}" / "airsim_rec.txt")
        first = (out / f"Drone{d}" / "airsim_rec.txt").read_text().splitlines()[0]
        assert first == "VehicleName\tTimeStamp\tPOS_X\tPOS_Y\tPOS_Z\tQ_W\tQ_X\tQ_Y\tQ_Z\tImageFile"
        assert tuple(header) == HEADER and len(rows) == F
        for f, row in enumerate(rows):
            assert row["VehicleName"] == f"Drone{d}" and row["TimeStamp"] == round(data["time"][f] * 1000)
            names = [f"{out.resolve()}/Drone{d}/images/img_Drone{d}_{t}_{f}.{e}" for t, e in ((0, "png"), (1, "pfm"),
                                                                                             (5, "png"))]
            assert row["ImageFile"] == names
            rgb = cv2.cvtColor(cv2.imread(names[0]), cv2.COLOR_BGR2RGB)
            assert np.array_equal(rgb, data["rgb"][f, d])
            assert np.array_equal(cv2.imread(names[1], cv2.IMREAD_UNCHANGED), data["depth"][f, d])
            seg = cv2.cvtColor(cv2.imread(names[2]), cv2.COLOR_BGR2RGB)
            assert np.array_equal(seg, colorize_segmentation(data["segmentation"][f, d], data["classes"]))
            for key, folder in (("mb/1", "corrupt_motion_blur_1"), ("mb+sn/3", "corrupt_shot_noise_3")):
                v = cv2.imread(str(out / f"Drone{d}" / folder / f"img_Drone{d}_0_{f}.png"))
                assert np.array_equal(cv2.cvtColor(v, cv2.COLOR_BGR2RGB), data["variants"][key][f, d])
    folders = sorted(p.name for p in (out / "Drone0").iterdir())
    assert folders == sorted(["airsim_rec.txt", "images"] + [f"corrupt_{n}_{s}" for n in ("motion_blur", "shot_noise")
                                                             for s in LEVELS])


def test_airsim_pose_projects_world_points_onto_the_same_pixels(data, airsim):
    """Back-project stored pixels to world points with swarmgen's pose; project them with the
    exported NED pose under AirSim's camera convention: same pixel, x_body = planar depth."""
    out, _ = airsim
    K = data["K"]
    rng = np.random.default_rng(5)
    for d in (1, 4):
        _, rows = read_airsim_rec(out / f"Drone{d}" / "airsim_rec.txt")
        for f in (0, 7):
            r, c = rng.integers(0, data["depth"].shape[2], 20), rng.integers(0, data["depth"].shape[3], 20)
            depth = data["depth"][f, d, r, c].astype(np.float64)
            keep = depth > 0
            T = data["world_from_camera"][f, d]
            o, dirs, per = pixel_rays(K, T, r[keep], c[keep])
            pts = o + dirs * (depth[keep] / per)[:, None]  # world points seen at those pixels
            uv_sg, z_sg = project(pts, T, K)
            assert np.allclose(uv_sg, np.stack([c[keep], r[keep]], -1), atol=1e-6)
            row = rows[f]
            pos = np.array([row["POS_X"], row["POS_Y"], row["POS_Z"]])
            q = np.array([row["Q_W"], row["Q_X"], row["Q_Y"], row["Q_Z"]])
            assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[0] >= 0
            uv_as, x_body = airsim_project(pts @ NED_FROM_WORLD.T, pos, q, K)
            assert np.allclose(uv_as, uv_sg, atol=1e-6) and np.allclose(x_body, depth[keep], atol=1e-6)
            # NED: down is minus the altitude; north is swarmgen's y
            p = data["position"][f, d]
            assert np.allclose(pos, [p[1], p[0], -p[2]])


def test_airsim_pose_of_a_level_camera_looking_north():
    """Hand case: a camera looking north, level, image right = east: AirSim body = NED axes."""
    R = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # columns: cam x (right) = east, y (down) = -up, z = north
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [3.0, 4.0, 10.0]
    pos, q = airsim_pose(T)
    assert np.allclose(pos, [4.0, 3.0, -10.0]) and np.allclose(q, [1, 0, 0, 0])


def test_airsim_resume_and_refusals(dataset, other_dataset, airsim, tmp_path):
    out, _ = airsim
    again = export_dataset(dataset, out, "airsim")
    assert again.already_complete and "nothing to do" in again.text()
    with pytest.raises(SwarmgenError, match="another dataset"):
        export_dataset(other_dataset, out, "airsim")
    with pytest.raises(SwarmgenError, match="another dataset, format"):
        export_dataset(dataset, out, "png")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    with pytest.raises(SwarmgenError, match="not empty and not a swarmgen export"):
        export_dataset(dataset, junk, "airsim")
    assert sorted(p.name for p in junk.iterdir()) == ["notes.txt"]


def test_airsim_resume_after_a_crash(dataset, tmp_path, data):
    out = tmp_path / "a"
    export_dataset(dataset, out, "airsim")
    marker = json.loads((out / MARKER).read_text())
    marker["complete"] = False  # as if killed before the end
    (out / MARKER).write_text(json.dumps(marker))
    lost = [out / "Drone2" / "images" / "img_Drone2_1_5.pfm", out / "Drone0" / "corrupt_shot_noise_1" / "img_Drone0_0_3.png"]
    for p in lost:
        p.unlink()
    (out / "Drone3" / "images" / ".img_Drone3_0_1.png.tmp-999999999-abcdef12").write_bytes(b"partial")
    s = export_dataset(dataset, out, "airsim")
    assert s.written == len(lost) + N  # the two lost files and the rewritten airsim_rec.txt files
    assert np.array_equal(read_pfm(lost[0].read_bytes()), data["depth"][5, 2])
    assert json.loads((out / MARKER).read_text())["complete"] is True
    assert not list(out.rglob(".*.tmp-*"))


def test_png_export(dataset, data, tmp_path):
    out = tmp_path / "png"
    s = export_dataset(dataset, out, "png")
    assert s.written == N * F * (4 + len(data["variants"])) + 2
    for f, d in ((0, 0), (11, 5)):
        stem = out / f"drone{d:02d}" / f"{f:06d}"
        assert np.array_equal(cv2.cvtColor(cv2.imread(f"{stem}_rgb.png"), cv2.COLOR_BGR2RGB), data["rgb"][f, d])
        assert np.array_equal(np.load(f"{stem}_depth.npy"), data["depth"][f, d])
        assert np.array_equal(cv2.imread(f"{stem}_seg.png", cv2.IMREAD_UNCHANGED), data["segmentation"][f, d])
        inst = cv2.imread(f"{stem}_instance.png", cv2.IMREAD_UNCHANGED)
        assert inst.dtype == np.uint16 and np.array_equal(inst, data["instance"][f, d])
        v = cv2.imread(str(out / "variants" / "mb-3" / f"drone{d:02d}" / f"{f:06d}_rgb.png"))
        assert np.array_equal(cv2.cvtColor(v, cv2.COLOR_BGR2RGB), data["variants"]["mb/3"][f, d])
    poses = np.loadtxt(out / "poses.csv", delimiter=",", skiprows=1)
    assert poses.shape == (F * N, 10)
    assert np.array_equal(poses[:, 3:6], data["position"].reshape(-1, 3))
    assert np.array_equal(poses[:, 6:], data["quaternion"].reshape(-1, 4))
    cams = json.loads((out / "cameras.json").read_text())
    assert np.array_equal(cams["K"], data["K"]) and cams["classes"] == data["classes"]


def test_export_refuses_an_unfinished_dataset(fresh_copy, tmp_path):
    m = load_manifest(fresh_copy)
    text = (fresh_copy / "manifest.json").read_text()
    d = json.loads(text)
    del d["shards"]["1"]
    (fresh_copy / "manifest.json").write_text(json.dumps(d))
    with pytest.raises(SwarmgenError, match="shard 1 is not rendered yet"):
        export_dataset(fresh_copy, tmp_path / "o", "png")
    assert not (tmp_path / "o").exists()
    assert m.n_shards == F // FPS
