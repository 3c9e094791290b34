"""The shared id decoding and focal length (swarmgen.render.decode), in both backends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmgen.config import CameraConfig
from swarmgen.flight import intrinsics
from swarmgen.render.decode import decode_ids, focal_length, id_colors

CAM = CameraConfig(width=64, height=48, fov=75.0)


def test_decode_ids_against_a_dict_lookup():
    rng = np.random.default_rng(0)
    part_of_code = np.array([-1, 7, -1, 0, 3, 2])  # background, a non-part code (2), parts
    codes = rng.choice([0, 1, 2, 3, 4, 5, 6, 255, 256, 70000, 2**24 - 1], size=(9, 11))
    idc = np.stack([codes & 255, (codes >> 8) & 255, codes >> 16], axis=-1).astype(np.uint8)
    table = dict(enumerate(part_of_code.tolist()))
    expect = np.vectorize(lambda c: table.get(int(c), -1))(codes)
    got = decode_ids(idc, part_of_code)
    assert got.dtype == np.int64 and got.shape == codes.shape
    assert np.array_equal(got, expect)
    assert (expect == -1).sum() > 20 and (codes >= len(part_of_code)).any()


def test_id_colors_round_trip():
    counts = [3, 1, 0, 2] + [1] * 300  # past one byte: codes use G too
    colors = id_colors(counts)
    part = decode_ids(colors[None, :, :3], np.arange(-1, len(counts)))[0]
    assert np.array_equal(part, np.repeat(np.arange(len(counts)), counts))
    assert np.all(colors[:, 3] == 255)


def test_focal_length_is_the_shard_intrinsics():
    f = CAM.width / 2 / math.tan(math.radians(CAM.fov) / 2)
    assert focal_length(CAM) == pytest.approx(f, rel=1e-15)
    assert focal_length(CAM) == intrinsics(CAM.width, CAM.height, CAM.fov)[0, 0]


def test_backend_cameras_use_that_focal_length(small_scene):
    from swarmgen.render.mujoco_backend import build_model

    f = focal_length(CAM)
    m = build_model(small_scene, CAM)
    # MuJoCo takes a vertical FOV: tan(fovy / 2) = (H / 2) / f
    assert math.tan(math.radians(m.cam_fovy[0]) / 2) == pytest.approx(CAM.height / 2 / f, rel=1e-12)


def _inject(raw: np.ndarray, rows: np.ndarray, cols: np.ndarray, code: int) -> None:
    """Write 24-bit ``code`` into the raw (bottom-first) id buffer at top-first (rows, cols)."""
    gl_rows = raw.shape[0] - 1 - rows
    raw[gl_rows, cols] = [code & 255, (code >> 8) & 255, (code >> 16) & 255]


@pytest.mark.parametrize("backend", ["mujoco", "pyrender"])
def test_unknown_code_decodes_to_nothing(gl_platform, small_scene, small_flight, backend):
    """A code that no geom / part was drawn with reads as "nothing hit" (depth 0,
    class 0, instance 0), not as a real part (MuJoCo used to clamp it to its last geom)."""
    from swarmgen.render import make_renderer

    r = make_renderer(backend, small_scene, CAM)
    try:
        r.draw(small_flight.world_from_camera[10, 3])
        ref = r._decode()
        saved = r._idc  # the id pass as read back (GL rows bottom-first)
        raw = r._idc = saved.copy()
        hit_r, hit_c = np.nonzero(ref.instance > 0)
        assert len(hit_r) > 500  # a down-looking view: mostly geometry
        n_codes = len(r._lut) if backend == "mujoco" else len(small_scene.parts) + 1
        pick = np.random.default_rng(1).choice(len(hit_r), 40, replace=False)
        rows, cols = hit_r[pick], hit_c[pick]
        _inject(raw, rows[:20], cols[:20], n_codes)  # the first code past the table
        _inject(raw, rows[20:], cols[20:], 2**24 - 1)
        out = r._decode()
        r._idc = saved
    finally:
        r.close()
    assert np.all(out.instance[rows, cols] == 0)
    assert np.all(out.segmentation[rows, cols] == 0)
    assert np.all(out.depth[rows, cols] == 0)
    keep = np.ones(ref.depth.shape, bool)
    keep[rows, cols] = False
    for field in ("depth", "segmentation", "instance", "rgb"):
        assert np.array_equal(getattr(out, field)[keep], getattr(ref, field)[keep]), field
