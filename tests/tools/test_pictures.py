"""Pictures: the PNGs exist at the stated pixel size and their tiles, lines, legends and
titles hold exactly the stored data (read back independently)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.distance import pdist

from swarmgen.config import SwarmgenError, TrajectoryConfig, from_dict
from swarmgen.flight import centre_path
from swarmgen.store import load_manifest, read_shard, read_variant
from swarmgen.tools.figures import ROWS, prediction_grid, prediction_sheet
from swarmgen.tools.palette import (
    INVALID_DEPTH_RGB,
    UNKNOWN_CLASS_RGB,
    colorize_depth,
    colorize_segmentation,
    depth_lut,
    depth_range,
)
from swarmgen.tools.plots import plot_corruptions, plot_graph, plot_trajectory
from swarmgen.tools.plots.corruptions import corruptions_sheet
from swarmgen.tools.plots.graph import graph_figure, mean_degree
from swarmgen.tools.plots.trajectory import snapshot_frames, trajectory_figure
from swarmgen.tools.preview import contact_sheet, preview
from swarmgen.tools.sheet import fit_tile, tile_size
from swarmgen.tools.video import CAPTION_H, compose_frame, video
from swarmgen.tools.views import read_frame, read_poses
from tests.tools._data import FPS, LEVELS, TYPES, H, N, W


def png(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def tile(img: np.ndarray, sheet, r: int, c: int) -> np.ndarray:
    top, left = sheet.tile_origin(r, c)
    th, tw = sheet.tile
    return img[top:top + th, left:left + tw]


def stored_view(root, frame: int):
    m = load_manifest(root)
    i = frame // FPS
    return read_shard(root / m.shards[i]["file"], frames=[frame - i * FPS]), m, i


def test_palette_hand_values():
    lut = depth_lut()
    d = np.array([[0.0, 10.0], [20.0, np.nan]])
    out = colorize_depth(d, 10.0, 20.0)
    assert tuple(out[0, 0]) == INVALID_DEPTH_RGB and tuple(out[1, 1]) == INVALID_DEPTH_RGB
    assert np.array_equal(out[0, 1], lut[0]) and np.array_equal(out[1, 0], lut[255])
    classes = [{"id": 0, "name": "a", "color": [1, 2, 3]}, {"id": 7, "name": "b", "color": [9, 8, 7]}]
    seg = colorize_segmentation(np.array([[0, 7, 3]]), classes)
    assert seg[0].tolist() == [[1, 2, 3], [9, 8, 7], list(UNKNOWN_CLASS_RGB)]
    assert depth_range(np.array([0.0, 5.0, 2.0]), np.array([7.0])) == (2.0, 7.0)


def test_fit_tile_is_pixel_repetition():
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    big = fit_tile(img, (6, 9))
    assert np.array_equal(big[::3, ::3], img) and np.array_equal(big[2::3, 2::3], img)
    assert tile_size(H, W) == (H * 3, W * 3)  # 48 px views are enlarged x3 to >= 128 px
    assert tile_size(224, 224) == (224, 224) and tile_size(1000, 900) == (333, 300)


def test_preview_tiles_are_the_stored_views(dataset, tmp_path, capsys):
    frame = 5
    path = preview(dataset, frame, out=tmp_path / "p.png")
    img = png(path)
    views = read_frame(dataset, frame)
    sheet = contact_sheet(views)
    assert img.shape == (sheet.height, sheet.width, 3)
    data, m, _ = stored_view(dataset, frame)
    vmin, vmax = depth_range(data.depth[0])
    cols = min(N, 8)
    for d in range(N):
        b, c = divmod(d, cols)
        assert np.array_equal(tile(img, sheet, 3 * b, c), fit_tile(data.rgb[0, d], sheet.tile))
        expect_depth = colorize_depth(data.depth[0, d], vmin, vmax)
        assert np.array_equal(tile(img, sheet, 3 * b + 1, c), fit_tile(expect_depth, sheet.tile))
        classes = json.loads(data.attrs["classes"])
        expect_seg = colorize_segmentation(data.segmentation[0, d], classes)
        assert np.array_equal(tile(img, sheet, 3 * b + 2, c), fit_tile(expect_seg, sheet.tile))
    legend = [t.get_text() for t in sheet.fig.legends[0].get_texts()]
    assert legend == [f"{c['id']} {c['name']}" for c in classes]
    texts = [t.get_text() for t in sheet.fig.texts]
    assert f"drone {N - 1}" in texts and "RGB" in texts and "depth" in texts and "classes" in texts
    bar = [a for a in sheet.fig.axes if a.get_xlabel().startswith("depth (m)")]
    assert len(bar) == 1 and bar[0].get_xlim() == pytest.approx((vmin, vmax))


def test_preview_of_a_variant_shows_the_corrupted_rgb(dataset, tmp_path):
    frame = 9
    path = preview(dataset, frame, variant="mb+sn/3", out=tmp_path / "v.png")
    img = png(path)
    sheet = contact_sheet(read_frame(dataset, frame, "mb+sn/3"))
    m = load_manifest(dataset)
    var = read_variant(dataset / m.variants["mb+sn/3"]["shards"][2]["file"], frames=[frame - 2 * FPS]).rgb[0]
    for d in range(N):
        assert np.array_equal(tile(img, sheet, 0, d), fit_tile(var[d], sheet.tile))
    with pytest.raises(SwarmgenError, match="not stored .*mb/1"):
        preview(dataset, frame, variant="fog/2", out=tmp_path / "x.png")
    with pytest.raises(SwarmgenError, match="out of range"):
        preview(dataset, 12, out=tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_sixteen_drones_wrap_into_bands(tmp_path):
    rng = np.random.default_rng(0)
    from swarmgen.tools.views import FrameViews

    n = 16
    classes = [{"id": 0, "name": "bg", "color": [0, 0, 0]}, {"id": 1, "name": "fg", "color": [200, 10, 10]}]
    views = FrameViews(0, None, rng.integers(0, 255, (n, 20, 30, 3), dtype=np.uint8),
                       rng.uniform(1, 9, (n, 20, 30)).astype(np.float32), rng.integers(0, 2, (n, 20, 30), dtype=np.uint8),
                       np.zeros((n, 3)), np.tile(np.eye(4), (n, 1, 1)), np.eye(3), 0.0, classes)
    sheet = contact_sheet(views)
    assert (sheet.n_rows, sheet.n_cols) == (6, 8)
    img = png(sheet.save(tmp_path / "16.png"))
    assert img.shape == (sheet.height, sheet.width, 3)
    assert np.array_equal(tile(img, sheet, 3, 7), fit_tile(views.rgb[15], sheet.tile))  # band 1, column 7


def test_trajectory_plot(dataset, tmp_path):
    poses = read_poses(dataset)
    m = load_manifest(dataset)
    traj = from_dict(TrajectoryConfig, m.config["trajectory"])
    fig = trajectory_figure(poses, traj, snapshots=4)
    path = plot_trajectory(dataset, tmp_path / "t.png", snapshots=4)
    assert png(path).shape == (900, 1000, 3)
    (lines,) = [c for c in fig.axes[0].collections if c.get_gid() == "centre-path"]
    segs = np.array(lines.get_segments())
    c = centre_path(np.linspace(0, traj.duration, 1200), traj.path)
    assert np.allclose(segs[:, 0], c[:-1, :2]) and np.allclose(lines.get_array(), 0.5 * (c[:-1, 2] + c[1:, 2]))
    sel = snapshot_frames(poses["frame_index"], 4)
    assert sel.tolist() == [0, 4, 7, 11]
    centres = centre_path(poses["time"][sel], traj.path)
    for j, ax in enumerate(fig.axes[2:2 + len(sel)]):  # axes: path, its colour bar, snapshots
        (dots,) = [col for col in ax.collections if col.get_gid() == "drones"]
        assert np.allclose(dots.get_offsets(), poses["position"][sel[j], :, :2] - centres[j, :2])
        assert f"frame {sel[j]}" in ax.get_title()


def test_graph_plot_edges_and_degree(dataset, tmp_path):
    frame = 6
    path = plot_graph(dataset, [10.0, 25.0], frame, tmp_path / "g.png")
    assert png(path).shape[:2] == (480, int(round((4.2 * 2 + 0.6) * 100)))
    pos = read_poses(dataset)["position"][frame]
    fig = graph_figure(pos, [10.0, 25.0])
    dist = pdist(pos)  # independent pairwise distances
    for ax, thr in zip(fig.axes, (10.0, 25.0)):
        pairs = int((dist <= thr).sum())
        (edges,) = [c for c in ax.collections if c.get_gid() == "edges"]
        assert len(edges.get_segments()) == pairs
        assert ax.get_title().startswith(f"{thr:g} m: mean degree {2 * pairs / N:.2f}")
    allpos = read_poses(dataset)["position"]
    assert mean_degree(allpos, 25.0) == pytest.approx(np.mean([2 * (pdist(p) <= 25).sum() / N for p in allpos]))
    with pytest.raises(SwarmgenError, match="positive"):
        plot_graph(dataset, [0.0], frame, tmp_path / "bad.png")


def test_corruptions_plot_tiles(dataset, tmp_path):
    frame, drone = 2, 4
    path = plot_corruptions(dataset, frame, drone, tmp_path / "c.png")
    img = png(path)
    sheet = corruptions_sheet(dataset, frame, drone)
    assert img.shape == (sheet.height, sheet.width, 3) and (sheet.n_rows, sheet.n_cols) == (2, 1 + len(LEVELS))
    m = load_manifest(dataset)
    clean = read_shard(dataset / m.shards[0]["file"], frames=[frame]).rgb[0, drone]
    for r, kind in enumerate(TYPES):
        assert np.array_equal(tile(img, sheet, r, 0), fit_tile(clean, sheet.tile))
        for j, s in enumerate(LEVELS):
            var = read_variant(dataset / m.variants[f"{kind}/{s}"]["shards"][0]["file"], frames=[frame]).rgb[0, drone]
            assert np.array_equal(tile(img, sheet, r, 1 + j), fit_tile(var, sheet.tile))


def test_corruptions_plot_needs_variants(other_dataset, tmp_path):
    with pytest.raises(SwarmgenError, match="no corrupted variants"):
        plot_corruptions(other_dataset, out=tmp_path / "c.png")


def test_video_gif_one_drone(dataset, tmp_path):
    path = video(dataset, tmp_path / "v.gif", drone=1, fps=5, stride=2)
    gif = Image.open(path)
    assert gif.n_frames == 6  # frames 0, 2, ..., 10
    th, tw = tile_size(H, W)
    assert gif.size == (3 * tw, CAPTION_H + th)
    data, _, _ = stored_view(dataset, 4)
    gif.seek(2)  # frame 4
    got = np.asarray(gif.convert("RGB")).astype(int)
    expect = fit_tile(data.rgb[0, 1], (th, tw)).astype(int)
    assert np.abs(got[CAPTION_H:, :tw] - expect).mean() < 4.0  # GIF palette quantisation only


def test_video_compose_swarm_grid_exact():
    rgb = np.random.default_rng(1).integers(0, 255, (5, 40, 48, 3), dtype=np.uint8)
    frame = compose_frame(rgb, None, None, [], (0, 1), "x", grid=(2, 3))
    th, tw = tile_size(40, 48)
    assert frame.shape == (CAPTION_H + 2 * th, 3 * tw, 3)
    body = frame[CAPTION_H:]
    assert np.array_equal(body[th:, tw:2 * tw], fit_tile(rgb[4], (th, tw)))  # drone 4 at row 1, col 1
    assert not body[th:, 2 * tw:].any()  # no sixth drone


def test_video_mp4_swarm(dataset, tmp_path):
    import cv2

    path = video(dataset, tmp_path / "s.mp4", drone=None)
    cap = cv2.VideoCapture(str(path))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    th, tw = tile_size(H, W)
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (3 * tw, CAPTION_H + 2 * th)
    with pytest.raises(SwarmgenError, match=".gif or .mp4"):
        video(dataset, tmp_path / "s.avi")


def test_prediction_sheet(tmp_path):
    rng = np.random.default_rng(2)
    n, h, w = 3, 30, 40
    classes = [{"id": 0, "name": "background", "color": [0, 0, 0]}, {"id": 1, "name": "building", "color": [220, 60, 50]},
               {"id": 2, "name": "road", "color": [128, 64, 128]}]
    rgb = rng.integers(0, 255, (n, h, w, 3), dtype=np.uint8)
    gt_d = rng.uniform(5, 50, (n, h, w))
    gt_d[:, :3] = 0.0  # invalid rows
    pr_d = rng.uniform(1, 60, (n, h, w)).astype(np.float32)
    gt_s, pr_s = rng.integers(0, 3, (n, h, w)), rng.integers(0, 4, (n, h, w))  # 3 = unknown id
    path = prediction_sheet(rgb, gt_d, gt_s, pr_d, pr_s, classes, tmp_path / "pred.png")
    img = png(path)
    sheet = prediction_grid(rgb, gt_d, gt_s, pr_d, pr_s, classes)
    assert img.shape == (sheet.height, sheet.width, 3) and sheet.n_rows == 5
    vmin, vmax = depth_range(gt_d, pr_d)
    assert (vmin, vmax) == (float(min(gt_d[gt_d > 0].min(), pr_d.min())), float(max(gt_d.max(), pr_d.max())))
    for d in range(n):
        expect = (rgb[d], colorize_depth(gt_d[d], vmin, vmax), colorize_depth(pr_d[d], vmin, vmax),
                  colorize_segmentation(gt_s[d], classes), colorize_segmentation(pr_s[d], classes))
        for k, e in enumerate(expect):
            assert np.array_equal(tile(img, sheet, k, d), fit_tile(e, sheet.tile)), (d, ROWS[k])
    assert np.all(tile(img, sheet, 1, 0)[:9] == INVALID_DEPTH_RGB)  # 3 invalid rows x3 enlargement
    texts = {t.get_text() for t in sheet.fig.texts}
    assert set(ROWS) <= texts
    assert [t.get_text() for t in sheet.fig.legends[0].get_texts()] == ["0 background", "1 building", "2 road"]
    with pytest.raises(ValueError, match="pred_depth must have shape"):
        prediction_sheet(rgb, gt_d, gt_s, pr_d[:, :10], pr_s, classes, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()
