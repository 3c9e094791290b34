"""The views of one frame of a dataset: every drone's RGB (clean or a stored
variant), depth, classes and pose, read from the shard that holds the frame."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import SwarmgenError
from ..store import Manifest, ShardReader, load_manifest, read_variant


@dataclass(frozen=True, eq=False)
class FrameViews:
    """All drones at one frame.

    rgb : (N, H, W, 3) uint8 (the variant's corrupted RGB when ``variant`` is set)
    depth : (N, H, W) float32 metres, 0 = invalid
    segmentation : (N, H, W) uint8 class ids
    position : (N, 3) float64 world metres; world_from_camera : (N, 4, 4)
    K : (3, 3) intrinsics; time : seconds; classes : [{"id", "name", "color"}]
    truths : the optional truths the shard holds, of this frame (``normals`` (N, H, W, 3),
             ``flow_forward`` (N, H, W, 2), ``flow_valid`` (N, H, W, 2), ``covisibility``
             (N, H, W), ``overlap`` (N, N)); empty for a dataset rendered without them
    """

    frame: int
    variant: str | None
    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    position: np.ndarray
    world_from_camera: np.ndarray
    K: np.ndarray
    time: float
    classes: list[dict]
    truths: dict = field(default_factory=dict)

    @property
    def n_drones(self) -> int:
        return int(self.rgb.shape[0])


PREVIEW_TRUTHS = ("normals", "flow_forward", "flow_valid", "covisibility", "overlap")  # read when stored


def parse_variant(key: str) -> tuple[str, int]:
    """``"mb+sn/3"`` -> ``("mb+sn", 3)``; :class:`SwarmgenError` if malformed."""
    name, sep, level = key.rpartition("/")
    if not sep or not name or not level.isdigit():
        raise SwarmgenError(f"variant {key!r}: expected CORRUPTION/INTENSITY, e.g. mb/3 or mb+sn/5")
    return name, int(level)


def check_variant(m: Manifest, key: str, directory) -> None:
    """Raise a one-line error unless variant ``key`` is stored in dataset ``m``."""
    parse_variant(key)
    if key not in m.variants:
        have = ", ".join(sorted(m.variants)) or "none"
        raise SwarmgenError(f"{directory}: variant {key!r} is not stored (stored: {have}); "
                            f"run `swarmgen corrupt {directory} --types ... --intensities ...` to add it")


def shard_of_frame(m: Manifest, frame: int, directory) -> tuple[int, int]:
    """(shard index, local frame) of global ``frame``; one-line errors when absent."""
    if not 0 <= frame < m.n_frames:
        raise SwarmgenError(f"--frame {frame} out of range: {directory} has frames 0..{m.n_frames - 1}")
    index = frame // m.frames_per_shard
    if index not in m.shards:
        raise SwarmgenError(f"{directory}: frame {frame} lies in shard {index}, which is not rendered yet; "
                            "rerun `swarmgen render` with the same --out to finish the dataset")
    return index, frame - m.shards[index]["frame_start"]


def default_frame(m: Manifest) -> int:
    """The first frame of the middle recorded shard (a frame that exists)."""
    if not m.shards:
        raise SwarmgenError("the dataset has no rendered shard yet; run `swarmgen render` first")
    idx = sorted(m.shards)
    rec = m.shards[idx[len(idx) // 2]]
    return int((rec["frame_start"] + rec["frame_stop"]) // 2)


def read_frame(directory: str | os.PathLike, frame: int | None = None, variant: str | None = None) -> FrameViews:
    """The views of global ``frame`` (None = :func:`default_frame`) of dataset ``directory``.

    ``variant``: ``"NAME/INTENSITY"`` of a stored corrupted set; its RGB replaces the clean one.
    """
    directory = Path(directory)
    m = load_manifest(directory)
    if frame is None:
        frame = default_frame(m)
    index, local = shard_of_frame(m, frame, directory)
    if variant is not None:
        check_variant(m, variant, directory)
    with ShardReader(m.shard_path(directory, index)) as r:
        shown = [t for t in PREVIEW_TRUTHS if t in r.extras]
        d = r.read(frames=[local], modalities=("rgb", "depth", "segmentation", *shown))
        classes = json.loads(r.attrs["classes"])
    rgb = d.rgb[0]
    if variant is not None:
        rec = m.variants[variant]["shards"].get(index)
        if rec is None:
            raise SwarmgenError(f"{directory}: variant {variant!r} lacks shard {index} (frame {frame}); "
                                "rerun `swarmgen corrupt` to finish it")
        rgb = read_variant(directory / rec["file"], frames=[local]).rgb[0]
    return FrameViews(frame=int(frame), variant=variant, rgb=rgb, depth=d.depth[0], segmentation=d.segmentation[0],
                      position=d.position[0], world_from_camera=d.world_from_camera[0], K=d.intrinsics,
                      time=float(d.time[0]), classes=classes,
                      truths={k: a[0] for k, a in (d.extras or {}).items()})


def read_poses(directory: str | os.PathLike) -> dict[str, np.ndarray]:
    """Pose arrays of every recorded shard, concatenated in frame order.

    Returns ``{"frame_index" (F,), "time" (F,), "position" (F, N, 3),
    "world_from_camera" (F, N, 4, 4)}`` (no images are read).
    """
    directory = Path(directory)
    m = load_manifest(directory)
    if not m.shards:
        raise SwarmgenError(f"{directory}: no rendered shard yet; run `swarmgen render` first")
    parts = []
    for i in sorted(m.shards):
        with ShardReader(m.shard_path(directory, i)) as r:
            parts.append(r.read(modalities=()))
    return {k: np.concatenate([getattr(p, k) for p in parts])
            for k in ("frame_index", "time", "position", "world_from_camera")}
