"""The OpenCOOD / OPV2V export read back with OpenCOOD's own parsing logic, re-stated here
(OpenCOOD is not installable in the tests' environment; see docs/export.md): its YAML loader,
its scenario / agent / timestamp indexing (BaseDataset), ``x_to_world`` / ``x1_to_x2``,
``create_bbx`` and the corner step of ``project_world_objects``.  The truths are swarmgen's
stored boxes and poses: box corners taken through the exported agent pose, extrinsic and
intrinsic land on the pixels where swarmgen's own projection puts them; the left-handed
CARLA world mirrors swarmgen's; the vehicles listed are those the agent sees."""

from __future__ import annotations

import dataclasses
import json
import os
import re
from collections import OrderedDict

import cv2
import numpy as np
import pytest
import yaml

from swarmgen.config import RenderConfig, SwarmgenError
from swarmgen.flight import project
from swarmgen.store import load_manifest, read_shard
from swarmgen.tools.export import opencood as oc_mod
from swarmgen.tools.export.opencood import export_opencood, vehicle_entry
from swarmgen.tools.export.target import MARKER, ExportDir
from tests.tools._data import small_config

FRAMES, FPS, DRONES = 6, 2, 3


# --- OpenCOOD's reader, re-stated (opencood/hypes_yaml/yaml_utils.py, data_utils/datasets/basedataset.py,
# --- utils/transformation_utils.py, utils/box_utils.py of DerrickXuNu/OpenCOOD)

class _OpenCOODLoader(yaml.Loader):
    """yaml.Loader plus the float resolver OpenCOOD's load_yaml adds (a subclass: yaml.Loader stays as it is)."""


_OpenCOODLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile("""^(?:
     [-+]?(?:[0-9][0-9_]*)\\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\\.[0-9_]*
    |[-+]?\\.(?:inf|Inf|INF)
    |\\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(path):
    with open(path) as stream:
        return yaml.load(stream, Loader=_OpenCOODLoader)


def scenario_database(root_dir, max_cav=7):
    """BaseDataset.__init__'s indexing: {scenario: {cav: {timestamp: {yaml, lidar, camera0}, ego}}}, len_record."""
    scenario_folders = sorted(os.path.join(root_dir, x) for x in os.listdir(root_dir)
                              if os.path.isdir(os.path.join(root_dir, x)))
    db, len_record = OrderedDict(), []
    for i, scenario_folder in enumerate(scenario_folders):
        db[i] = OrderedDict()
        cav_list = sorted(x for x in os.listdir(scenario_folder) if os.path.isdir(os.path.join(scenario_folder, x)))
        assert len(cav_list) > 0
        if int(cav_list[0]) < 0:
            cav_list = cav_list[1:] + [cav_list[0]]
        for j, cav_id in enumerate(cav_list):
            if j > max_cav - 1:
                break
            db[i][cav_id] = OrderedDict()
            cav_path = os.path.join(scenario_folder, cav_id)
            yaml_files = sorted(os.path.join(cav_path, x) for x in os.listdir(cav_path)
                                if x.endswith(".yaml") and "additional" not in x)
            timestamps = [f.split("/")[-1].replace(".yaml", "") for f in yaml_files]
            for ts in timestamps:
                db[i][cav_id][ts] = OrderedDict(
                    yaml=os.path.join(cav_path, ts + ".yaml"), lidar=os.path.join(cav_path, ts + ".pcd"),
                    camera0=[os.path.join(cav_path, f"{ts}_camera{c}.png") for c in range(4)])
            if j == 0:
                db[i][cav_id]["ego"] = True
                len_record.append(len(timestamps) + (len_record[-1] if len_record else 0))
            else:
                db[i][cav_id]["ego"] = False
    return db, len_record


def x_to_world(pose):
    x, y, z, roll, yaw, pitch = pose[:]
    c_y, s_y = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    c_r, s_r = np.cos(np.radians(roll)), np.sin(np.radians(roll))
    c_p, s_p = np.cos(np.radians(pitch)), np.sin(np.radians(pitch))
    matrix = np.identity(4)
    matrix[0, 3], matrix[1, 3], matrix[2, 3] = x, y, z
    matrix[0, 0] = c_p * c_y
    matrix[0, 1] = c_y * s_p * s_r - s_y * c_r
    matrix[0, 2] = -c_y * s_p * c_r - s_y * s_r
    matrix[1, 0] = s_y * c_p
    matrix[1, 1] = s_y * s_p * s_r + c_y * c_r
    matrix[1, 2] = -s_y * s_p * c_r + c_y * s_r
    matrix[2, 0] = s_p
    matrix[2, 1] = -c_p * s_r
    matrix[2, 2] = c_p * c_r
    return matrix


def x1_to_x2(x1, x2):
    return np.dot(np.linalg.inv(x_to_world(x2)), x_to_world(x1))


def create_bbx(extent):
    e = extent
    return np.array([[e[0], -e[1], -e[2]], [e[0], e[1], -e[2]], [-e[0], e[1], -e[2]], [-e[0], -e[1], -e[2]],
                     [e[0], -e[1], e[2]], [e[0], e[1], e[2]], [-e[0], e[1], e[2]], [-e[0], -e[1], e[2]]])


def object_corners(obj, lidar_pose):
    """project_world_objects up to the corners: (8, 3) box corners in the agent (lidar) frame."""
    loc, rot, ctr = obj["location"], obj["angle"], obj["center"]
    object_pose = [loc[0] + ctr[0], loc[1] + ctr[1], loc[2] + ctr[2], rot[0], rot[1], rot[2]]
    bbx = create_bbx(obj["extent"]).T
    bbx = np.r_[bbx, [np.ones(bbx.shape[1])]]
    return np.dot(x1_to_x2(object_pose, lidar_pose), bbx).T[:, :3]


def camera_pixels(points_lidar, camera):
    """OPV2V camera convention: ``extrinsic`` maps camera to LiDAR, both in UE axes (x forward,
    y right, z up); the image is the pinhole ``intrinsic`` of (y, -z, x)."""
    p = np.c_[points_lidar, np.ones(len(points_lidar))] @ np.linalg.inv(np.array(camera["extrinsic"])).T
    cv = np.stack([p[:, 1], -p[:, 2], p[:, 0]], -1)
    uvw = cv @ np.array(camera["intrinsic"]).T
    return uvw[:, :2] / uvw[:, 2:], cv[:, 2]


# --- swarmgen's truths

def box_corners_enu(center, size, heading):
    """(8, 3) corners of a box in swarmgen's world (x east, y north, z up)."""
    sx, sy, sz = np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")
    local = np.stack([sx, sy, sz], -1).reshape(-1, 3) * np.asarray(size) / 2
    c, s = np.cos(heading), np.sin(heading)
    return local @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + center


@pytest.fixture(scope="module")
def moving(tmp_path_factory):
    """3 drones x 6 frames at 48x40 in 3 shards, traffic: moving."""
    from swarmgen.pipeline.render import render_dataset

    cfg = small_config()
    cfg = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, traffic="moving"),
                              trajectory=dataclasses.replace(cfg.trajectory, drones=DRONES, frames=FRAMES),
                              render=RenderConfig(frames_per_shard=FPS))
    out = tmp_path_factory.mktemp("collab") / "flight"
    render_dataset(cfg, out, progress=False)
    return out


@pytest.fixture(scope="module")
def stored(moving):
    m = load_manifest(moving)
    shards = [read_shard(moving / m.shards[i]["file"]) for i in range(m.n_shards)]
    cat = {k: np.concatenate([getattr(s, k) for s in shards]) for k in ("rgb", "instance", "world_from_camera",
                                                                          "position", "time")}
    cat["veh"] = {k: np.concatenate([s.vehicles[k] for s in shards]) for k in ("position", "heading", "velocity")}
    cat["veh"].update({k: shards[0].vehicles[k] for k in ("instance_id", "size", "moving")})
    cat["K"] = shards[0].intrinsics
    return cat


@pytest.fixture(scope="module")
def exported(moving, tmp_path_factory):
    out = tmp_path_factory.mktemp("collab") / "opv2v"
    return out, export_opencood(moving, out)


def test_opencood_indexes_the_layout(exported, stored):
    out, target = exported
    assert target.written == DRONES * FRAMES * 2 + 1
    db, len_record = scenario_database(str(out))
    assert list(db) == [0] and len_record == [FRAMES]
    cavs = db[0]
    assert list(cavs) == [str(d) for d in range(DRONES)] and cavs["0"]["ego"] and not cavs["1"]["ego"]
    for d in range(DRONES):
        stamps = [k for k in cavs[str(d)] if k != "ego"]
        assert stamps == [f"{f:06d}" for f in range(FRAMES)]
        for f in (0, FRAMES - 1):
            entry = cavs[str(d)][f"{f:06d}"]
            rgb = cv2.cvtColor(cv2.imread(entry["camera0"][0]), cv2.COLOR_BGR2RGB)
            assert np.array_equal(rgb, stored["rgb"][f, d])
            params = load_yaml(entry["yaml"])
            assert {"camera0", "lidar_pose", "true_ego_pos", "ego_speed", "vehicles"} <= set(params)
            assert params["swarmgen"]["frame"] == f and params["swarmgen"]["drone"] == d
    assert (out / "flight" / "data_protocol.yaml").is_file()


def test_poses_are_carla_mirrors_of_swarmgen(exported, stored):
    out, _ = exported
    mirror = np.diag([1.0, -1.0, 1.0])
    for d in range(DRONES):
        for f in range(FRAMES):
            p = load_yaml(out / "flight" / str(d) / f"{f:06d}.yaml")
            T = stored["world_from_camera"][f, d]
            agent = x_to_world(p["lidar_pose"])
            assert np.allclose(agent[:3, 3], mirror @ T[:3, 3], atol=1e-9)  # y south
            assert np.allclose(agent[:3, 2], [0, 0, 1], atol=1e-12)  # level, z up
            # the agent's x axis is the camera's heading, mirrored (yaw = -heading)
            fwd = mirror @ (T[:3, 2] - T[:3, 1])
            fwd[2] = 0
            assert np.allclose(agent[:3, 0], fwd / np.linalg.norm(fwd), atol=1e-9)
            assert p["true_ego_pos"] == p["lidar_pose"]
            cam = p["camera0"]
            assert np.allclose(cam["extrinsic"], x1_to_x2(cam["cords"], p["lidar_pose"]), atol=1e-9)
            assert np.array_equal(cam["intrinsic"], stored["K"])
            # the UE camera frame: x forward = optical axis, z up = -image down
            cw = x_to_world(cam["cords"])
            assert np.allclose(cw[:3, 0], mirror @ T[:3, 2], atol=1e-9)
            assert np.allclose(cw[:3, 2], -(mirror @ T[:3, 1]), atol=1e-9)
            if 0 < f < FRAMES - 1:
                v = (stored["position"][f + 1, d] - stored["position"][f - 1, d]) / (
                    stored["time"][f + 1] - stored["time"][f - 1])
                assert p["ego_speed"] == pytest.approx(np.linalg.norm(v) * 3.6, rel=1e-9)


def test_vehicle_boxes_project_onto_swarmgen_pixels(exported, stored):
    """Corners from the YAML through OpenCOOD's math and the OPV2V camera convention land where
    swarmgen's projection of the stored box puts them; the listed vehicles are those with a
    pixel in the agent's instance mask."""
    out, _ = exported
    veh = stored["veh"]
    checked = 0
    for d in range(DRONES):
        for f in range(FRAMES):
            p = load_yaml(out / "flight" / str(d) / f"{f:06d}.yaml")
            seen = set(np.unique(stored["instance"][f, d]).tolist()) & set(veh["instance_id"].tolist())
            assert set(p["vehicles"]) == seen
            for iid, obj in p["vehicles"].items():
                v = int(np.flatnonzero(veh["instance_id"] == iid)[0])
                corners = object_corners(obj, p["lidar_pose"])
                uv, z = camera_pixels(corners, p["camera0"])
                truth = box_corners_enu(veh["position"][f, v], veh["size"][v], veh["heading"][f, v])
                uv_sg, z_sg = project(truth, stored["world_from_camera"][f, d], stored["K"])
                # same corners (the two corner orders differ): match them as sets of pixels
                order_a, order_b = np.lexsort(uv.T), np.lexsort(uv_sg.T)
                assert np.allclose(uv[order_a], uv_sg[order_b], atol=1e-6)
                assert np.allclose(np.sort(z), np.sort(z_sg), atol=1e-6)
                assert obj["speed"] == pytest.approx(np.linalg.norm(veh["velocity"][f, v]) * 3.6)
                checked += 1
    assert checked > 0 and veh["moving"].any()


def test_the_left_handed_world_by_hand():
    """A 4 m x 2 m x 1.5 m car at (10, 20) heading north (CCW pi/2 from east): in CARLA (y south)
    it stands at y = -20 with yaw -90, and OpenCOOD's box runs its length along -y (north)."""
    e = vehicle_entry(np.array([10.0, 20.0, 0.75]), np.array([4.0, 2.0, 1.5]), np.pi / 2, np.array([0, 5.0, 0]))
    assert e["location"] == [10.0, -20.0, 0.0] and e["center"] == [0.0, 0.0, 0.75]
    assert e["extent"] == [2.0, 1.0, 0.75] and e["angle"] == [0.0, -90.0, 0.0] and e["speed"] == 18.0
    front = x_to_world([10.0, -20.0, 0.75, *e["angle"]]) @ [2.0, 0, 0, 1]
    assert np.allclose(front[:3], [10.0, -22.0, 0.75])  # 2 m north of the centre = 2 m towards -y


def test_a_killed_export_resumes_and_the_marker_comes_last(moving, tmp_path, monkeypatch):
    out = tmp_path / "o"
    real, calls = oc_mod._dump, []

    def dying(doc):
        calls.append(1)
        if len(calls) > 5:
            raise KeyboardInterrupt
        return real(doc)

    monkeypatch.setattr(oc_mod, "_dump", dying)
    with pytest.raises(KeyboardInterrupt):
        export_opencood(moving, out)
    assert json.loads((out / MARKER).read_text())["complete"] is False
    assert not (out / "flight" / "data_protocol.yaml").exists()
    monkeypatch.setattr(oc_mod, "_dump", real)
    order = []
    write, mark = ExportDir.write, ExportDir._mark
    monkeypatch.setattr(ExportDir, "write", lambda self, rel, *a, **k: order.append(rel) or write(self, rel, *a, **k))
    monkeypatch.setattr(ExportDir, "_mark", lambda self, c: order.append(("marker", c)) or mark(self, c))
    t = export_opencood(moving, out)
    assert t.skipped == 5 + 6 and t.written == 2 * DRONES * FRAMES - 11 + 1  # 5 YAML + 6 PNG came before the kill
    assert order[-2:] == ["flight/data_protocol.yaml", ("marker", True)]
    assert json.loads((out / MARKER).read_text())["complete"] is True
    assert len(list(out.rglob("*.yaml"))) == DRONES * FRAMES + 1
    again = export_opencood(moving, out)
    assert again.written == again.skipped == 0


def test_foreign_out_is_refused(moving, tmp_path):
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    with pytest.raises(SwarmgenError, match="not empty and not a swarmgen export") as e:
        export_opencood(moving, junk)
    assert "\n" not in str(e.value) and sorted(p.name for p in junk.iterdir()) == ["notes.txt"]


def test_cli_export_opencood(moving, tmp_path, capsys):
    from tests.support import run_cli

    def run(*argv):
        return run_cli(capsys, *argv)

    rc, text, err = run("export", moving, "--format", "opencood", "--out", tmp_path / "o", "--no-progress")
    assert rc == 0 and "(opencood)" in text, err
    assert scenario_database(str(tmp_path / "o"))[1] == [FRAMES]
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "a.txt").write_text("x")
    rc, text, err = run("export", moving, "--format", "opencood", "--out", tmp_path / "junk", "--no-progress")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "not a swarmgen export" in err
    rc, text, err = run("export", moving, "--format", "opencood", "--out", tmp_path / "o", "--first-index", "1")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "only for --format airsim" in err
