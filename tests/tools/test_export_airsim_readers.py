"""The AirSim export for both kinds of reader: the paper's loader (Drone0.., absolute image paths,
today's files) and AirSim's own conventions (bare file names beside ``images/``, Drone1..,
settings.json, a large sky depth, top-down PFM rows).  The files are checked against the stored
shards, and with the reader code of the ``airsim`` Python package (AirSim's own client:
``read_pfm``, ``write_pfm``, ``Quaternionr``, ``to_quaternion``, ``ImageType``) where it is
installed."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import sys
import types

import cv2
import numpy as np
import pytest

from swarmgen.config import SwarmgenError
from swarmgen.store import load_manifest
from swarmgen.tools.export import export_dataset
from swarmgen.tools.export.airsim import HALF_FLOAT_MAX, IMAGE_TYPES, image_path, read_airsim_rec
from swarmgen.tools.export.ned import airsim_pose
from swarmgen.tools.export.pfm import pfm_bytes, read_pfm
from swarmgen.tools.export.target import MARKER, export_identity
from tests.cli.test_tools_cli import run
from tests.support import needs
from tests.tools._data import LEVELS, F, H, N, W
from tests.tools.test_export_layouts import stored

AIRSIM_STYLE = dict(image_paths="names", first_index=1, sky_depth=HALF_FLOAT_MAX, pfm_rows="top-down",
                    settings=True)


@pytest.fixture(scope="module")
def data(dataset):
    return stored(dataset)


@pytest.fixture(scope="module")
def paper(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("readers") / "paper"
    export_dataset(dataset, out, "airsim")
    return out


@pytest.fixture(scope="module")
def airsim_style(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("readers") / "airsim_style"
    summary = export_dataset(dataset, out, "airsim", **AIRSIM_STYLE)
    return out, summary


@pytest.fixture(scope="module")
def airsim():
    """The ``airsim`` package (AirSim's Python client).  Its RPC modules import ``msgpackrpc``
    at import time (msgpack-rpc-python pins msgpack 0.x and tornado 4, which would replace this
    environment's msgpack); the functions used here never touch it, so a placeholder module
    stands in for it while the package is imported, when it is not installed."""
    if importlib.util.find_spec("airsim") is None:
        pytest.skip(needs("the airsim package (AirSim's Python client)", "the Makefile's install target installs it"))
    with pytest.MonkeyPatch.context() as mp:
        if importlib.util.find_spec("msgpackrpc") is None:
            mp.setitem(sys.modules, "msgpackrpc", types.ModuleType("msgpackrpc"))
        import airsim as module
    return module


def with_sky(depth, value):
    return np.where(depth == 0, np.float32(value), depth)


# --- the project's own checks -------------------------------------------------------------------

def test_top_down_pfm_rows():
    img = np.random.default_rng(1).uniform(0, 50, (4, 6)).astype(np.float32)
    raw = pfm_bytes(img, top_down=True)
    header = b"Pf\n6 4\n-1.0\n"
    body = np.frombuffer(raw[len(header):], dtype="<f4").reshape(4, 6)
    assert raw.startswith(header) and np.array_equal(body, img)  # top row first
    assert np.array_equal(read_pfm(raw, top_down=True), img)
    assert np.array_equal(read_pfm(raw), img[::-1])  # a reader that follows the specification sees it flipped
    assert pfm_bytes(img, top_down=True)[len(header):] == pfm_bytes(img[::-1])[len(header):]


def test_airsim_style_files(dataset, data, airsim_style):
    out, summary = airsim_style
    m = load_manifest(dataset)
    assert summary.written == N * F * (3 + len(m.variants)) + N + 1  # + settings.json
    assert sorted(p.name for p in out.iterdir()) == sorted([f"Drone{d + 1}" for d in range(N)]
                                                           + ["settings.json", MARKER])
    sky = data["depth"] == 0
    assert sky.sum() > 0  # the small dataset sees some sky, so the sky value is really exercised
    for d in (0, N - 1):
        rec = out / f"Drone{d + 1}" / "airsim_rec.txt"
        _, rows = read_airsim_rec(rec)
        assert len(rows) == F
        for f, row in enumerate(rows):
            assert row["VehicleName"] == f"Drone{d + 1}"
            names = [f"img_Drone{d + 1}_{t}_{f}.{'pfm' if t == 1 else 'png'}" for t in (0, 1, 5)]
            assert row["ImageFile"] == names  # bare names, as AirSim's recorder writes them
            paths = [image_path(rec, n) for n in names]
            assert paths == [out / f"Drone{d + 1}" / "images" / n for n in names]
            rgb = cv2.cvtColor(cv2.imread(str(paths[0])), cv2.COLOR_BGR2RGB)
            assert np.array_equal(rgb, data["rgb"][f, d])
            depth = read_pfm(paths[1].read_bytes(), top_down=True)
            assert np.array_equal(depth, with_sky(data["depth"][f, d], HALF_FLOAT_MAX))
            # OpenCV follows the PFM specification, so it sees these rows bottom to top
            assert np.array_equal(cv2.imread(str(paths[1]), cv2.IMREAD_UNCHANGED)[::-1], depth)
            for key, folder in (("mb/1", "corrupt_motion_blur_1"), ("mb+sn/3", "corrupt_shot_noise_3")):
                v = cv2.imread(str(out / f"Drone{d + 1}" / folder / f"img_Drone{d + 1}_0_{f}.png"))
                assert np.array_equal(cv2.cvtColor(v, cv2.COLOR_BGR2RGB), data["variants"][key][f, d])
    assert sorted(p.name for p in (out / "Drone1").iterdir()) == sorted(
        ["airsim_rec.txt", "images"] + [f"corrupt_{n}_{s}" for n in ("motion_blur", "shot_noise") for s in LEVELS])


def test_sky_depth_only_replaces_pixels_without_a_hit(dataset, data, tmp_path):
    out = tmp_path / "sky"
    export_dataset(dataset, out, "airsim", sky_depth=math.inf)
    f, d = np.argwhere((data["depth"] == 0).any(axis=(2, 3)))[0]
    got = read_pfm((out / f"Drone{d}" / "images" / f"img_Drone{d}_1_{f}.pfm").read_bytes())
    hit = data["depth"][f, d] > 0
    assert np.isinf(got[~hit]).all() and (~hit).any()
    assert np.array_equal(got[hit], data["depth"][f, d][hit])


def test_names_export_moves_with_its_folder(dataset, airsim_style, tmp_path):
    out, _ = airsim_style
    moved = tmp_path / "moved"
    shutil.copytree(out, moved)
    rec = moved / "Drone3" / "airsim_rec.txt"
    _, rows = read_airsim_rec(rec)
    assert all(image_path(rec, n).is_file() for row in rows for n in row["ImageFile"])
    again = export_dataset(dataset, moved, "airsim", **AIRSIM_STYLE)
    assert again.already_complete  # no absolute path recorded, so the moved copy is still complete


def test_settings_json(dataset, data, airsim_style):
    out, _ = airsim_style
    s = json.loads((out / "settings.json").read_text())
    cam = load_manifest(dataset).config["trajectory"]["camera"]
    assert s["SettingsVersion"] == 1.2
    assert list(s["Vehicles"]) == [f"Drone{d + 1}" for d in range(N)]
    assert [p.name for p in sorted(out.glob("Drone*"), key=lambda p: int(p.name[5:]))] == list(s["Vehicles"])
    for v in s["Vehicles"].values():
        assert v["Cameras"]["0"]["CaptureSettings"] == s["CameraDefaults"]["CaptureSettings"]
        assert all(v["Cameras"]["0"][k] == 0 for k in ("X", "Y", "Z", "Pitch", "Roll", "Yaw"))
    caps = s["CameraDefaults"]["CaptureSettings"]
    assert [c["ImageType"] for c in caps] == [0, 1, 5]
    for c in caps:
        assert (c["Width"], c["Height"]) == (W, H) and c["FOV_Degrees"] == cam["fov"]
        # AirSim's FOV_Degrees is horizontal: the stored focal length must follow from it
        assert math.isclose(data["K"][0, 0], c["Width"] / 2 / math.tan(math.radians(c["FOV_Degrees"]) / 2),
                            rel_tol=1e-9)
    assert [(c["ImageType"], c["PixelsAsFloat"]) for c in s["Recording"]["Cameras"]] == [(0, False), (1, True),
                                                                                          (5, False)]
    assert math.isclose(s["Recording"]["RecordInterval"], float(np.diff(data["time"]).mean()), rel_tol=1e-9)


def test_default_identity_is_unchanged(dataset, paper):
    """The default export's marker is what earlier versions wrote, so their exports resume."""
    marker = json.loads((paper / MARKER).read_text())
    assert marker["identity"] == export_identity(load_manifest(dataset), "airsim", out=str(paper.resolve()))
    assert not (paper / "settings.json").exists()


def test_other_options_into_the_same_out_are_refused(dataset, paper):
    with pytest.raises(SwarmgenError, match="export options"):
        export_dataset(dataset, paper, "airsim", first_index=1)
    assert not (paper / "Drone6").exists()


@pytest.mark.parametrize("options,needle", [
    (dict(sky_depth=5.0), "--sky-depth 5.0: must be 0"),
    (dict(sky_depth=999.0), "far plane (1000 m)"),
    (dict(sky_depth=-1.0), "--sky-depth"),
    (dict(sky_depth=math.nan), "--sky-depth"),
    (dict(first_index=2), "--first-index 2"),
    (dict(first_index=True), "--first-index"),
    (dict(image_paths="relative"), "--image-paths 'relative'"),
    (dict(pfm_rows="sideways"), "--pfm-rows"),
    (dict(colour="red"), "unknown option"),
])
def test_bad_options_are_refused_before_writing(dataset, tmp_path, options, needle):
    with pytest.raises(SwarmgenError, match=needle.replace("(", r"\(").replace(")", r"\)")) as e:
        export_dataset(dataset, tmp_path / "o", "airsim", **options)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "o").exists()




def test_cli_airsim_options(dataset, data, tmp_path, capsys):
    rc, out, err = run(capsys, "export", dataset, tmp_path / "o", "--format", "airsim", "--no-progress",
                       "--image-paths", "names", "--first-index", "1", "--sky-depth", "65504",
                       "--pfm-rows", "top-down", "--settings")
    assert rc == 0, err
    assert out.startswith(f"wrote {tmp_path / 'o'} (airsim): {N * F * 7 + N + 1} files written")
    assert (tmp_path / "o" / "settings.json").is_file()
    _, rows = read_airsim_rec(tmp_path / "o" / "Drone2" / "airsim_rec.txt")
    assert rows[4]["ImageFile"][1] == "img_Drone2_1_4.pfm"
    got = read_pfm((tmp_path / "o" / "Drone2" / "images" / "img_Drone2_1_4.pfm").read_bytes(), top_down=True)
    assert np.array_equal(got, with_sky(data["depth"][4, 1], 65504.0))


@pytest.mark.parametrize("argv,needle", [
    (["--format", "airsim", "--sky-depth", "12"], "--sky-depth 12.0: must be 0"),
    (["--format", "airsim", "--sky-depth", "-3"], "--sky-depth"),
    (["--format", "airsim", "--sky-depth", "nan"], "--sky-depth"),
    (["--format", "airsim", "--sky-depth", "far"], "--sky-depth"),
    (["--format", "airsim", "--first-index", "2"], "--first-index"),
    (["--format", "airsim", "--image-paths", "relative"], "--image-paths"),
    (["--format", "airsim", "--pfm-rows", "up"], "--pfm-rows"),
    (["--format", "png", "--first-index", "1"], "--first-index: only for --format airsim"),
    (["--format", "png", "--settings"], "--settings: only for --format airsim"),
])
def test_cli_bad_values_are_one_line_exit_2(dataset, tmp_path, capsys, argv, needle):
    rc, _, err = run(capsys, "export", dataset, tmp_path / "o", "--no-progress", *argv)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("swarmgen: error: ") and needle in lines[0], err
    assert not (tmp_path / "o").exists()


# --- AirSim's own reader code (the airsim package) ----------------------------------------------

def test_airsim_image_type_numbers(airsim, airsim_style):
    assert IMAGE_TYPES == (airsim.ImageType.Scene, airsim.ImageType.DepthPlanar, airsim.ImageType.Segmentation)
    s = json.loads((airsim_style[0] / "settings.json").read_text())
    assert [c["ImageType"] for c in s["CameraDefaults"]["CaptureSettings"]] == list(IMAGE_TYPES)


def test_airsim_read_pfm(airsim, data, paper, airsim_style, tmp_path):
    """``airsim.read_pfm`` returns the rows as stored (no flip, unlike the PFM specification):
    with ``--pfm-rows top-down`` it returns the image upright, byte for byte what AirSim's own
    ``write_pfm`` stores; with the default (specification) order it returns it upside down."""
    out, _ = airsim_style
    for f, d in ((0, 0), (7, 3), (F - 1, N - 1)):
        rec = out / f"Drone{d + 1}" / "airsim_rec.txt"
        name = read_airsim_rec(rec)[1][f]["ImageFile"][1]
        depth, scale = airsim.read_pfm(str(image_path(rec, name)))
        want = with_sky(data["depth"][f, d], HALF_FLOAT_MAX)
        assert scale == 1.0 and depth.dtype == np.float32 and np.array_equal(depth, want)
        airsim.write_pfm(str(tmp_path / "ref.pfm"), want)
        ref, ours = (tmp_path / "ref.pfm").read_bytes(), image_path(rec, name).read_bytes()
        assert ref.split(b"\n", 3)[:3] == [b"Pf", f"{W} {H}".encode(), b"-1.000000"]
        assert ref.split(b"\n", 3)[3] == ours.split(b"\n", 3)[3]  # same pixel bytes as AirSim's writer
        default, scale = airsim.read_pfm(str(paper / f"Drone{d}" / "images" / f"img_Drone{d}_1_{f}.pfm"))
        assert scale == 1.0 and np.array_equal(default[::-1], data["depth"][f, d])


def test_airsim_quaternion_maps_body_to_ned(airsim, data, airsim_style):
    """Back-project stored pixels by hand (K, p_world = R p_cam + t, NED = (north, east, down));
    rotate into the exported body frame with AirSim's own quaternion product q* (p - pos) q:
    AirSim's pinhole model (u = cx + f y/x, v = cy + f z/x) lands on the same pixel, x = depth."""
    out, _ = airsim_style
    K = data["K"]
    rng = np.random.default_rng(11)
    Q = airsim.Quaternionr
    for d in (0, 5):
        _, rows = read_airsim_rec(out / f"Drone{d + 1}" / "airsim_rec.txt")
        for f in (2, 9):
            r, c = rng.integers(0, H, 12), rng.integers(0, W, 12)
            z = data["depth"][f, d, r, c].astype(np.float64)
            keep = z > 0
            r, c, z = r[keep], c[keep], z[keep]
            cam = np.linalg.solve(K, np.stack([c, r, np.ones_like(z)])) * z  # (3, P) camera points
            T = data["world_from_camera"][f, d]
            world = T[:3, :3] @ cam + T[:3, 3:4]
            row = rows[f]
            q = Q(row["Q_X"], row["Q_Y"], row["Q_Z"], row["Q_W"])
            assert math.isclose(q.get_length(), 1.0, abs_tol=1e-12)
            for (e, n, u), rr, cc, zz in zip(world.T, r, c, z):
                rel = Q(n - row["POS_X"], e - row["POS_Y"], -u - row["POS_Z"], 0.0)
                b = q.conjugate() * rel * q  # NED -> body with AirSim's Hamilton product
                assert abs(b.w_val) < 1e-9
                assert math.isclose(b.x_val, zz, rel_tol=1e-9)
                assert math.isclose(K[0, 2] + K[0, 0] * b.y_val / b.x_val, cc, abs_tol=1e-6)
                assert math.isclose(K[1, 2] + K[1, 1] * b.z_val / b.x_val, rr, abs_tol=1e-6)


@pytest.mark.parametrize("what,forward,right,pitch,roll,yaw", [
    ("level, looking north", (0, 1, 0), (1, 0, 0), 0, 0, 0),
    ("looking straight down, image top = north", (0, 0, -1), (1, 0, 0), -90, 0, 0),
    ("looking north, 60 degrees down", (0, 0.5, -math.sin(math.radians(60))), (1, 0, 0), -60, 0, 0),
    ("looking east, 30 degrees down", (math.cos(math.radians(30)), 0, -math.sin(math.radians(30))), (0, -1, 0),
     -30, 0, 90),
    ("looking west, level, rolled 20 degrees right",
     (-1, 0, 0), (0, math.cos(math.radians(20)), -math.sin(math.radians(20))), 0, 20, -90),
])
def test_airsim_euler_angles_of_hand_cases(airsim, what, forward, right, pitch, roll, yaw):
    """Cameras described in words (swarmgen world: x east, y north, z up) have the exported
    orientation that AirSim's own to_quaternion gives for the same pitch / roll / yaw."""
    fwd, rgt = np.array(forward, float), np.array(right, float)
    down = np.cross(fwd, rgt)  # OpenCV: x right, y down, z forward, x cross y = z  ->  y = z cross x
    T = np.eye(4)
    T[:3, :3] = np.stack([rgt, down, fwd], axis=1)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3)) and np.isclose(np.linalg.det(T[:3, :3]), 1)
    _, q = airsim_pose(T)
    ref = airsim.to_quaternion(math.radians(pitch), math.radians(roll), math.radians(yaw))
    ref = np.array([ref.w_val, ref.x_val, ref.y_val, ref.z_val])
    assert np.allclose(q, ref, atol=1e-12) or np.allclose(q, -ref, atol=1e-12), what
    if abs(pitch) == 90:
        return  # roll and yaw are not separable straight down (gimbal lock)
    p, r, y = airsim.to_eularian_angles(airsim.Quaternionr(q[1], q[2], q[3], q[0]))
    assert np.allclose(np.degrees([p, r, y]), [pitch, roll, yaw], atol=1e-6), what
