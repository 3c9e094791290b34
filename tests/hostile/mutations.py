"""Hostile shards: a library of ways to damage one shard of a valid dataset.

Each :class:`Mutation` changes shard :data:`SHARD` of a copy of the tiny dataset
(tests/hostile/conftest.py: N = 4 drones, F = 4 frames at H x W = 32 x 32, 2 frames per
shard, so shard 1 holds the dataset's frames 2 and 3) in place, and says what every
layer must report about it:

* ``check``: the verify check that must flag it once the manifest is re-signed
  (without re-signing, the file checks ``size`` / ``sha256`` flag every mutation);
* ``layer``: what the reader and the loader must raise, a ``ShardError`` whose message
  names the file and ...
  - ``"file"``: ``names`` (an attribute), for a file that is not a shard of this dataset;
  - ``"spec"``: ``dataset`` and ``expected`` vs ``found`` (dtype and shape), checked
    before any data is read;
  - ``"chunk"``: ``dataset`` (a compressed chunk that does not decode);
  - ``"sample"``: ``dataset``, ``frame <global index>`` and ``drone <k>`` (the per-sample
    invariants: poses finite and rigid, class ids in the class table);
  - ``None``: values the loader serves as stored (only verify's content checks see them).

:func:`hostile_copy` copies the dataset and applies one, re-signing the manifest
(``record_shard``: new size and sha256, as a buggy writer would) or not.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (blosc filter)
import numpy as np

from swarmgen import FORMAT_VERSION
from swarmgen.store import load_manifest, record_shard
from swarmgen.store.shard import filter_kwargs

N, F, H, W, FPS = 4, 4, 32, 32, 2          # the tiny dataset (conftest.py renders it)
SHARD = 1                                   # the mutated shard: the dataset's frames 2, 3
LOCAL, DRONE = 1, 2                         # the mutated view of a per-sample mutation
FRAME = SHARD * FPS + LOCAL                 # its global frame number: 3
IMAGE = {"rgb": (np.uint8, (FPS, N, H, W, 3)), "depth": (np.float32, (FPS, N, H, W)),
         "segmentation": (np.uint8, (FPS, N, H, W)), "instance": (np.uint16, (FPS, N, H, W))}


@dataclass(frozen=True)
class Mutation:
    name: str
    apply: Callable[[Path], None]
    check: str                                  # verify's check (manifest re-signed)
    layer: str | None                           # what the reader / loader raise (module docstring)
    dataset: str | None = None                  # the dataset named in the message
    expected: str | None = None                 # "float32 (2, 4, 32, 32)": the spec's dtype and shape
    found: tuple[str, ...] = ()                 # what is there: any of these spellings
    frame: int | None = None                    # global frame of a per-sample finding
    drone: int | None = None
    names: str | None = None                    # a word the message of a "file" finding holds
    image: bool = field(default=False)          # an image dataset (read view by view)

    def __str__(self) -> str:
        return self.name


def shard_path(root: Path, index: int = SHARD) -> Path:
    return Path(root) / load_manifest(root).shards[index]["file"]


def hostile_copy(src: Path, dst: Path, mutation: Mutation, resign: bool) -> Path:
    """Copy dataset ``src`` to ``dst``, apply ``mutation`` to shard :data:`SHARD`,
    re-sign the manifest if ``resign``; return the mutated file's path."""
    shutil.copytree(src, dst)
    path = shard_path(dst)
    mutation.apply(path)
    if resign:
        record_shard(dst, SHARD, path)
    return path


# --- helpers ----------------------------------------------------------------------------

def _edit(fn: Callable[[h5py.File], None]) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        with h5py.File(path, "r+") as f:
            fn(f)
    return apply


def _rewrite(name: str, change: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    """Replace dataset ``name`` by ``change(its array)``, images chunked and compressed
    as the writer stores them (one view per chunk, blosc)."""
    def fn(f: h5py.File) -> None:
        arr = change(f[name][()])
        del f[name]
        if name in IMAGE and arr.ndim >= 4:
            f.create_dataset(name, data=arr, chunks=(1, 1) + arr.shape[2:], **filter_kwargs("blosc"))
        else:
            f.create_dataset(name, data=arr)
    return _edit(fn)


def _set(name: str, where: tuple, value) -> Callable[[Path], None]:
    def fn(f: h5py.File) -> None:
        a = f[name][()]
        a[where] = value
        f[name][...] = a
    return _edit(fn)


def _truncate(path: Path) -> None:
    os.truncate(path, path.stat().st_size * 6 // 10)


def _oversize(path: Path) -> None:
    """depth declared 1024 times as wide, its chunks never written (the file stays small;
    a reader that trusted the shape would allocate 1024 times the views)."""
    with h5py.File(path, "r+") as f:
        del f["depth"]
        f.create_dataset("depth", shape=(FPS, N, H, W * 1024), dtype=np.float32, chunks=(1, 1, H, W * 1024),
                         **filter_kwargs("blosc"))


def _corrupt_chunk(name: str) -> Callable[[Path], None]:
    """Flip the bits of the second half of view (LOCAL, 0)'s compressed chunk of
    ``name``: the blosc stream no longer decodes (its size and header stay)."""
    def apply(path: Path) -> None:
        with h5py.File(path, "r") as f:
            ds = f[name]
            info = ds.id.get_chunk_info_by_coord((LOCAL, 0) + (0,) * (ds.ndim - 2))
        with open(path, "r+b") as fh:
            fh.seek(info.byte_offset + info.size // 2)
            raw = fh.read(info.size - info.size // 2)
            fh.seek(info.byte_offset + info.size // 2)
            fh.write(bytes(b ^ 0x5A for b in raw))
    return apply


def _non_rigid(T: np.ndarray) -> np.ndarray:
    T = T.copy()
    T[LOCAL, DRONE, :3, :3] *= 1.05                 # the rotation 5 % too long
    return T


def _vehicles(name: str, change) -> Callable[[Path], None]:
    def fn(f: h5py.File) -> None:
        g = f["vehicles"]
        arr = change(g[name][()])
        del g[name]
        if arr is not None:
            g.create_dataset(name, data=arr)
    return _edit(fn)


def _spec(dtype, shape) -> str:
    """``float32 (2, 4, 32, 32)``: how the format's dtype and shape read in a message."""
    return f"{np.dtype(dtype).name} ({', '.join(map(str, shape))}{',' if len(shape) == 1 else ''})"


MISSING = ("missing", "absent")


# --- the library ------------------------------------------------------------------------

MUTATIONS: tuple[Mutation, ...] = (
    # the eight of the issue
    Mutation("truncated", _truncate, "hdf5", "file", names="HDF5"),
    Mutation("depth_float64", _rewrite("depth", lambda a: a.astype(np.float64)), "spec", "spec", "depth",
             _spec(np.float32, IMAGE["depth"][1]), (_spec(np.float64, IMAGE["depth"][1]),),
             image=True),
    Mutation("depth_byteswapped", _rewrite("depth", lambda a: a.astype(">f4")), "spec", "spec", "depth",
             _spec(np.float32, IMAGE["depth"][1]), ("big-endian", ">f4"), image=True),
    Mutation("rgb_frame_short", _rewrite("rgb", lambda a: a[:-1]), "spec", "spec", "rgb",
             _spec(np.uint8, IMAGE["rgb"][1]), (_spec(np.uint8, (FPS - 1, N, H, W, 3)),), image=True),
    Mutation("rgb_twice_as_tall", _rewrite("rgb", lambda a: np.concatenate([a, a], axis=2)), "spec", "spec", "rgb",
             _spec(np.uint8, IMAGE["rgb"][1]), (_spec(np.uint8, (FPS, N, 2 * H, W, 3)),), image=True),
    Mutation("pose_deleted", _edit(lambda f: f.__delitem__("world_from_camera")), "spec", "spec", "world_from_camera",
             _spec(np.float64, (FPS, N, 4, 4)), MISSING),
    Mutation("class_id_out_of_range", _set("segmentation", (LOCAL, DRONE, 5, 7), 200), "class_ids", "sample",
             "segmentation", frame=FRAME, drone=DRONE),
    Mutation("pose_nan", _set("world_from_camera", (LOCAL, DRONE, 0, 3), np.nan), "camera_finite", "sample",
             "world_from_camera", frame=FRAME, drone=DRONE),
    # poses and camera records
    Mutation("pose_not_rigid", _rewrite("world_from_camera", _non_rigid), "camera_rigid", "sample",
             "world_from_camera", frame=FRAME, drone=DRONE),
    Mutation("pose_float32", _rewrite("world_from_camera", lambda a: a.astype(np.float32)), "spec", "spec",
             "world_from_camera", _spec(np.float64, (FPS, N, 4, 4)), (_spec(np.float32, (FPS, N, 4, 4)),)),
    Mutation("intrinsics_4x4", _rewrite("intrinsics", lambda a: np.eye(4)), "spec", "spec", "intrinsics",
             _spec(np.float64, (3, 3)), (_spec(np.float64, (4, 4)),)),
    Mutation("position_one_drone_short", _rewrite("position", lambda a: a[:, :-1]), "spec", "spec", "position",
             _spec(np.float64, (FPS, N, 3)), (_spec(np.float64, (FPS, N - 1, 3)),)),
    Mutation("time_nan", _set("time", LOCAL, np.nan), "camera_finite", None),
    Mutation("quaternion_not_unit", _set("quaternion", (LOCAL, DRONE, 0), 2.0), "quaternion", None),
    Mutation("frame_index_shifted", _rewrite("frame_index", lambda a: a + 1), "frame_index", None),
    # images: dtypes, shapes, oversize dimensions, values
    Mutation("segmentation_uint16", _rewrite("segmentation", lambda a: a.astype(np.uint16)), "spec", "spec",
             "segmentation", _spec(np.uint8, IMAGE["segmentation"][1]),
             (_spec(np.uint16, IMAGE["segmentation"][1]),), image=True),
    Mutation("instance_extra_drone", _rewrite("instance", lambda a: np.concatenate([a, a[:, :1]], axis=1)), "spec",
             "spec", "instance", _spec(np.uint16, IMAGE["instance"][1]),
             (_spec(np.uint16, (FPS, N + 1, H, W)),), image=True),
    Mutation("instance_extra_axis", _rewrite("instance", lambda a: a[..., None]), "spec", "spec", "instance",
             _spec(np.uint16, IMAGE["instance"][1]), (_spec(np.uint16, (FPS, N, H, W, 1)),), image=True),
    Mutation("depth_oversize", _oversize, "spec", "spec", "depth", _spec(np.float32, IMAGE["depth"][1]),
             (_spec(np.float32, (FPS, N, H, W * 1024)),), image=True),
    Mutation("depth_negative", _set("depth", (LOCAL, DRONE, 3, 3), -1.0), "depth_values", None),
    Mutation("instance_beyond_table", _set("instance", (LOCAL, DRONE, 4, 4), 60000), "instance_ids", None),
    # compressed chunks that do not decode
    Mutation("depth_chunk_corrupt", _corrupt_chunk("depth"), "decode", "chunk", "depth", image=True),
    Mutation("segmentation_chunk_corrupt", _corrupt_chunk("segmentation"), "decode", "chunk", "segmentation",
             image=True),
    # attributes
    Mutation("classes_attribute_missing", _edit(lambda f: f.attrs.__delitem__("classes")), "attributes", "file",
             names="classes"),
    Mutation("format_version_newer", _edit(lambda f: f.attrs.__setitem__("format_version", FORMAT_VERSION + 1)),
             "format_version", "file", names="format_version"),
    Mutation("frame_start_as_text", _edit(lambda f: f.attrs.__setitem__("frame_start", str(SHARD * FPS))),
             "attributes", "file", names="frame_start"),
    Mutation("seed_of_another_dataset", _edit(lambda f: f.attrs.__setitem__("seed", int(f.attrs["seed"]) + 1)),
             "identity", "file", names="seed"),
    # the vehicle table (the loader reads it only with boxes: the reader's spec check sees it)
    Mutation("vehicle_heading_float32", _vehicles("heading", lambda a: a.astype(np.float32)), "spec", None,
             "vehicles/heading"),
    Mutation("vehicle_size_deleted", _vehicles("size", lambda a: None), "spec", None, "vehicles/size"),
)
BY_NAME = {m.name: m for m in MUTATIONS}
ISSUE_EIGHT = ("truncated", "depth_float64", "depth_byteswapped", "rgb_frame_short", "rgb_twice_as_tall",
               "pose_deleted", "class_id_out_of_range", "pose_nan")


def normalise(text: str) -> str:
    """``text`` without spaces: shapes match however they are spaced."""
    return "".join(text.split())
