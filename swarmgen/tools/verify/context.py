"""What the checks of one file see: the open file, its manifest record, and values
computed once and shared between checks."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

RENDER_FIX = "delete it and rerun `swarmgen render` with the same --out"
CORRUPT_FIX = "delete it and rerun `swarmgen corrupt` with the same types and intensities"


def plain(v: Any) -> Any:
    """An HDF5 attribute as a plain Python value."""
    if isinstance(v, bytes):
        return v.decode()
    return v.item() if hasattr(v, "item") else v


@dataclass
class ShardContext:
    """One open shard being checked.

    ``f`` the h5py.File, ``attrs`` its root attributes as plain values, ``m`` the
    manifest, ``index`` the shard's index, ``state`` what the dataset's shards checked
    so far left for the next (the vehicle table's reference), ``cache`` values shared
    by the checks of this shard.
    """

    path: Path
    index: int
    m: Any
    f: Any
    attrs: dict
    state: dict
    cache: dict = field(default_factory=dict)

    @property
    def rec(self) -> dict:
        return self.m.shards[self.index]

    @property
    def frame_start(self) -> int:
        """The global number of the shard's first frame (messages name global frames)."""
        return int(self.rec["frame_start"])

    @property
    def n_frames(self) -> int:
        return int(self.rec["frame_stop"]) - self.frame_start

    @property
    def dims(self) -> dict:
        """F, N, H, W as the manifest says (the shard's frame range, the config's swarm and camera)."""
        cam = self.m.config["trajectory"]["camera"]
        return {"F": self.n_frames, "N": int(self.m.n_drones), "H": int(cam["height"]), "W": int(cam["width"])}

    def array(self, name: str) -> np.ndarray:
        """Dataset ``name`` read whole, once (the small per-frame and per-shard arrays)."""
        if name not in self.cache:
            self.cache[name] = self.f[name][()]
        return self.cache[name]

    def json_attr(self, name: str, default: Any = None) -> Any:
        """Root attribute ``name`` parsed as JSON (``default`` if absent or unreadable)."""
        try:
            return json.loads(self.attrs[name])
        except (KeyError, TypeError, ValueError):
            return default

    def at(self, mask: np.ndarray, frame_axis: int = 0, local: int | None = None) -> str:
        """``frame G, drone d`` (G global) of the first True of ``mask``: (F, N, ...) with
        the frame on axis 0, or (N, ...) of local frame ``local``."""
        idx = np.argwhere(mask)[0]
        if local is not None:
            return f"frame {self.frame_start + local}, drone {idx[0]}"
        return f"frame {self.frame_start + idx[0]}, drone {idx[1]}" if len(idx) >= 2 else \
            f"frame {self.frame_start + idx[0]}"


@dataclass
class VariantContext:
    """One open variant file: ``key`` (``TYPE/INTENSITY``), ``v`` its manifest entry,
    ``index`` the shard it was made from."""

    path: Path
    key: str
    v: dict
    index: int
    m: Any
    f: Any
    attrs: dict
