"""Animated GIF or MP4 of the flight: one drone (RGB | depth | classes side by side)
or the whole swarm's RGB in its formation grid (``swarmgen video``)."""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..config import SwarmgenError, TrajectoryConfig, from_dict
from ..flight import grid_shape
from ..store import ShardReader, load_manifest
from .palette import colorize_depth, colorize_segmentation, depth_range
from .preview import default_path
from .sheet import fit_tile, tile_size

CAPTION_H = 18     # white strip with the frame number on top of every video frame
MAX_FRAMES = 300   # default cap: the stride is chosen so a video has at most this many frames
FORMATS = (".gif", ".mp4")


def swarm_layout(n: int, traj: TrajectoryConfig) -> tuple[int, int]:
    """(rows, cols) of the formation grid, used to arrange the drones' tiles."""
    return grid_shape(n, traj.formation.rows, traj.formation.cols)


def compose_frame(rgb: np.ndarray, depth: np.ndarray | None, seg: np.ndarray | None, classes: list[dict],
                  depth_scale: tuple[float, float], caption: str, grid: tuple[int, int] | None = None) -> np.ndarray:
    """One video frame, (CAPTION_H + rows * h, cols * w, 3) uint8.

    One drone: rgb (H, W, 3), depth (H, W), seg (H, W) -> three tiles side by side.
    Swarm: rgb (N, H, W, 3), depth = seg = None, ``grid`` = (rows, cols) -> drone i at
    row i // cols, column i % cols (black where the grid has no drone).
    Tiles are :func:`~swarmgen.tools.sheet.tile_size` big (small views enlarged).
    """
    import cv2

    if grid is None:
        size = tile_size(*rgb.shape[:2])
        tiles = [rgb, colorize_depth(depth, *depth_scale), colorize_segmentation(seg, classes)]
        body = np.concatenate([fit_tile(t, size) for t in tiles], axis=1)
    else:
        rows, cols = grid
        size = tile_size(*rgb.shape[1:3])
        if rows * cols * size[0] * size[1] > 1920 * 1920:  # keep whole-swarm frames a sensible size
            size = rgb.shape[1:3]
        body = np.zeros((rows * size[0], cols * size[1], 3), np.uint8)
        for i in range(rgb.shape[0]):
            r, c = divmod(i, cols)
            body[r * size[0]:(r + 1) * size[0], c * size[1]:(c + 1) * size[1]] = fit_tile(rgb[i], size)
    strip = np.full((CAPTION_H, body.shape[1], 3), 255, np.uint8)
    cv2.putText(strip, caption, (4, CAPTION_H - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([strip, body], axis=0)


def _write_gif(frames, path: Path, fps: float) -> int:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    if not images:
        raise SwarmgenError("no frames to write")
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], loop=0,
                   duration=max(20, int(round(1000 / fps))), optimize=False)
    return len(images)


def _write_mp4(frames, path: Path, fps: float) -> int:
    import cv2

    writer, count = None, 0
    try:
        for f in frames:
            h, w = f.shape[:2]
            f = np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)))  # codecs want even sizes
            if writer is None:
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (f.shape[1], f.shape[0]))
                if not writer.isOpened():
                    raise SwarmgenError("this OpenCV build cannot write MP4; write a .gif instead")
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
            count += 1
    finally:
        if writer is not None:
            writer.release()
    return count


def video(directory: str | os.PathLike, out: str | os.PathLike | None = None, drone: int | None = 0,
          fps: float = 10.0, stride: int | None = None) -> Path:
    """Write a GIF/MP4 (by ``out``'s suffix) of drone ``drone`` (None = the whole swarm's RGB
    in its formation grid) over every ``stride``-th recorded frame (None: at most
    :data:`MAX_FRAMES` frames).  The depth colour scale is fixed over the video (from up
    to 50 frames spread over it).  Written atomically; returns the path."""
    directory = Path(directory)
    m = load_manifest(directory)
    if not m.shards:
        raise SwarmgenError(f"{directory}: no rendered shard yet; run `swarmgen render` first")
    if drone is not None and not 0 <= drone < m.n_drones:
        raise SwarmgenError(f"--drone {drone} out of range: the dataset has drones 0..{m.n_drones - 1}")
    if not fps > 0:
        raise SwarmgenError(f"--fps must be > 0, got {fps}")
    tag = f"video-d{drone}" if drone is not None else "video-swarm"
    out = Path(out) if out else default_path(directory, tag, suffix=".gif")
    if out.suffix.lower() not in FORMATS:
        raise SwarmgenError(f"--out {out}: choose a .gif or .mp4 file name")
    recorded = [(i, f) for i in sorted(m.shards)
                for f in range(m.shards[i]["frame_start"], m.shards[i]["frame_stop"])]
    stride = stride or max(1, math.ceil(len(recorded) / MAX_FRAMES))
    chosen = recorded[::stride]
    traj = from_dict(TrajectoryConfig, m.config["trajectory"], "manifest.json config.trajectory")
    grid = None if drone is not None else swarm_layout(m.n_drones, traj)
    mods = ("rgb", "depth", "segmentation") if drone is not None else ("rgb",)

    def views():
        for i in dict.fromkeys(i for i, _ in chosen):
            with ShardReader(m.shard_path(directory, i)) as r:
                classes = __import__("json").loads(r.attrs["classes"])
                start = m.shards[i]["frame_start"]
                for f in [f for j, f in chosen if j == i]:
                    d = r.read(frames=[f - start], modalities=mods)
                    yield f, float(d.time[0]), d, classes

    scale = (0.0, 1.0)
    if drone is not None:
        sample = chosen[:: max(1, len(chosen) // 50)]
        depths = []
        for i in dict.fromkeys(i for i, _ in sample):
            with ShardReader(m.shard_path(directory, i)) as r:
                local = [f - m.shards[i]["frame_start"] for j, f in sample if j == i]
                depths.append(r.read(frames=local, modalities=("depth",)).depth[:, drone])
        scale = depth_range(*depths)

    def frames():
        for f, t, d, classes in views():
            who = f"drone {drone}" if drone is not None else f"{m.n_drones} drones"
            caption = f"{directory.resolve().name}  {who}  frame {f}  t = {t:.2f} s"
            if drone is not None:
                yield compose_frame(d.rgb[0, drone], d.depth[0, drone], d.segmentation[0, drone], classes,
                                    scale, caption + f"  depth {scale[0]:.0f}-{scale[1]:.0f} m")
            else:
                yield compose_frame(d.rgb[0], None, None, [], scale, caption, grid)

    out.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:  # written under a temporary name with the right suffix, then renamed
        tmp = tmpdir / f"video{out.suffix.lower()}"
        (_write_gif if out.suffix.lower() == ".gif" else _write_mp4)(frames(), tmp, fps)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return out
