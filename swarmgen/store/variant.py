"""Variant files: corrupted RGB of one shard under one (corruption, intensity).

``DIR/variants/<corruption>-<intensity>/shard-00000.h5`` holds

    rgb       (F, N, H, W, 3) uint8  corrupted RGB, chunked one view per chunk
    <param>   (F, N) float64         each parameter drawn per view (e.g. ``angle``, degrees)

and root attributes ``format_version``, ``corruption``, ``intensity``, ``seed``,
``shard_index``, ``frame_start``, ``frame_stop``, ``source_sha256`` (checksum of the
clean shard it was made from) and ``params`` (JSON list of parameter names).  Files
are written atomically like shards.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_write, hdf5_file
from .shard import ShardError, filter_kwargs, shard_name


def variant_dir_name(corruption: str, intensity: int) -> str:
    return f"{corruption}-{intensity}"


def variant_path(directory: str | os.PathLike, corruption: str, intensity: int, index: int) -> Path:
    return Path(directory) / "variants" / variant_dir_name(corruption, intensity) / shard_name(index)


@dataclass(frozen=True, eq=False)
class VariantData:
    rgb: np.ndarray
    params: dict  # name -> (F, N) float64
    attrs: dict

    def __post_init__(self):
        if self.rgb.dtype != np.uint8 or self.rgb.ndim != 5 or self.rgb.shape[-1] != 3:
            raise ValueError(f"VariantData.rgb must be (F, N, H, W, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}")
        for k, v in self.params.items():
            if v.shape != self.rgb.shape[:2]:
                raise ValueError(f"VariantData.params[{k!r}] must be (F, N) = {self.rgb.shape[:2]}, got {v.shape}")


def write_variant(path: str | os.PathLike, data: VariantData, compression: str = "blosc") -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    filters = filter_kwargs(compression)
    with atomic_write(path) as tmp:
        with hdf5_file(tmp) as f:  # a full disk: DiskFullError, no temp file, HDF5 closed in order
            f.create_dataset("rgb", data=data.rgb, chunks=(1, 1) + data.rgb.shape[2:], **filters)
            for k, v in data.params.items():
                f.create_dataset(k, data=np.asarray(v, np.float64))
            for k, v in data.attrs.items():
                f.attrs[k] = v
            f.attrs["params"] = json.dumps(sorted(data.params))
    return path


def read_variant(path: str | os.PathLike, frames=None) -> VariantData:
    """Read a variant file (``frames``: local indices or slice); ShardError if unreadable."""
    path = Path(path)
    try:
        import hdf5plugin  # noqa: F401  (blosc filter)

        with h5py.File(path, "r") as f:
            sel = slice(None) if frames is None else frames
            names = json.loads(f.attrs["params"])
            return VariantData(f["rgb"][sel], {k: f[k][sel] for k in names},
                               {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()})
    except FileNotFoundError:
        raise ShardError(f"{path}: no such variant file; rerun `swarmgen corrupt` to create it") from None
    except (OSError, KeyError) as e:
        raise ShardError(f"{path}: not a complete swarmgen variant file ({e}); delete it and rerun "
                         "`swarmgen corrupt`") from None
